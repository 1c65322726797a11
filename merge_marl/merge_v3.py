"""# Highway on-ramp merge: `merge_v3` (PettingZoo parallel environment)

```python
from merge_marl import merge_v3

env = merge_v3.parallel_env(scenario="S1")   # AEC: merge_v3.env(), merge_v3.raw_env()
env = merge_v3.parallel_env("inflow-25")     # continuous traffic: AVs, human ramp drivers
env = merge_v3.parallel_env("random", n_lanes=2)   # a two-lane main road, MVs change lanes
env = merge_v3.parallel_env("inflow2-25")    # two-lane traffic (1,520 + 480 veh/h)
```

| | |
|---|---|
| Import | `from merge_marl import merge_v3` (newest: `merge_marl.parallel_env`) |
| Actions | Continuous |
| Parallel API | Yes |
| Manual control | No |
| Agents | Table II: `["av_0", "mv_0", ..., "mv_{n-1}"]` (`n_av` AVs `av_k` first); inflow: the episode's vehicles `mv_k`, `av_k`, `hv_k` (`controlled` selects kinds) |
| Number of agents | Table II: `n_av + n` (random family: `possible_agents` holds the maximum); inflow: every vehicle of the episode (`inflow-25`: 43), joining on entry, leaving after exit |
| Action (every agent) | `Box([-6, -1.5], [3, 1.5], float32)`: [longitudinal accel. m/s^2, lateral speed m/s] (an MV changes lanes with it on several lanes; its acceleration alone is accepted) |
| AV / human ramp driver observation | `Box(-1e5, 1e5, (60,), float32)`, layout in `merge_marl.sim.observation` |
| MV observation | `Box(-1e5, 1e5, (37,), float32)`, layout in `merge_marl.sim.observation` |
| State | `Box(-inf, inf, (3 + 9 N,), float32)`, N = vehicle slots, see `state()` |
| Step | 0.1 s; horizon `min(max_cycles, duration_s / Ts)` (S1-S3: 30 s, inflow: 120 s) |

**Scenarios.** The paper's Table II (`S1`, `S2`, `S3`), the `random` family, and the `inflow`
family (`inflow-10`, `inflow-25`, `inflow-33`, `inflow-100`: 760 + 240 veh/h, 10/25/33/100% of
the ramp arrivals AVs, human ramp drivers `hv_k` the rest, 120 s; `merge_marl.sim.inflow`;
`inflow2-10` ... `inflow2-100`: the same on a two-lane main road, 1,520 + 480 veh/h, 72% of
the two-lane capacity). Every family has the field `n_lanes` (1 to 3 main lanes, 1 in Table II:
the ramp joins lane 0, the rightmost).
A Table II scenario has `n_av` AVs on the ramp (default 1; AV k > 0 starts 30 m behind AV
k - 1 at the same speed) and a platoon of MVs. An inflow episode starts with the main road at
the demand's steady state; vehicles arrive at random times (exact counts: every episode has
the same vehicles), enter at the main-road or ramp entry (behind the last vehicle when the
entry is occupied) and leave at the exit 250 m past the merge point.

**Dynamics** (`merge_marl.sim.world`): double integrator, forward Euler, `Ts = 0.1 s`; speeds stay
`>= 0`. On one main lane MVs keep it; on several an MV changes lanes with its lateral speed
(`|vy| <= 1.5 m/s`), occupying both lanes while it changes (collisions are checked in both).
A ramp vehicle moves laterally only in the convergence area and
occupies the main lane once its lateral offset reaches 1.75 m (half a lane): that is its
*merge*. Ramp vehicles follow each other in the ramp lane; the MV model reacts to the ramp
vehicle ahead of it in arrival order (its *challenger*: motion and signal, never who drives).
It stays in lane 0 once merged. The built-in MVs (`idm`) change lanes with MOBIL (keep-right by
default, `mv_lane_rule`), with courtesy changes for a merging vehicle (docs/drivers.md).

**Agents entering and leaving** (inflow). An agent joins `agents` in the step its vehicle
enters: that step's dicts hold it (observation, reward 0, not terminated or truncated). It
leaves after the step in which its vehicle passes the exit: `terminations[agent] = True`,
`infos[agent]["exited"] = True`. With `controlled` kinds that have no vehicle on the road, the
env runs on by itself (reset too) until one enters. `possible_agents` is fixed per env
(it follows `max_cycles`: only vehicles that arrive within the horizon).

**Episode end.** A collision (two 5 m x 2 m vehicles overlapping in the same lane; a vehicle
changing lanes is in both) terminates
every agent. Table II: a ramp vehicle reaching the end of the convergence area unmerged is a
merge failure, which terminates every agent; inflow: the lane end stops it there (a forced
stop, `infos[agent]["forced_stop"]`) and the episode goes on. Otherwise every agent is
truncated at the horizon.

**Actions** outside the box are clipped and counted in `infos[agent]["clipped"]` (cumulative
in the episode); a NaN/inf action, an action of the wrong shape, or a missing or unknown agent
key raises `ValueError` naming the agent, before any state changes.

**Rewards** (for RL; benchmark scoring never uses them), per agent per step
(`merge_marl.sim.rewards`): `0.1 * min(v, 15 m/s) * Ts` (progress, per m, capped at 15 m/s)
`- 0.01 * jerk^2 * Ts` (jerk in m/s^3), `-10` to each vehicle involved in a collision, and for
a ramp vehicle (each AV: the first release's AV reward, per AV) `+5` on merging and `-10` on a
merge failure or a forced stop. With `reward="social"` each ramp vehicle also pays for the MVs
it affects (those whose observation's "AV" fields describe it: with one AV, every MV on the
road): `0.1 * min(a, 0)^2 * Ts + 0.01 * jerk^2 * Ts` per MV and `2` per hard-braking event
(below -3 m/s^2) an MV starts, and `0.1` per comfort bound its own acceleration or jerk breaks
in a step (docs/spec.md section 5).

**Infos**, every value a number (bool or int): `collision`, `merge_failed` (episode events
so far), `merged` (a ramp vehicle: its own merge; an MV: every ramp vehicle so far has
merged), `all_merged`, `exited`, `forced_stop` (ramp vehicles), `active` (its vehicle is on
the road after the step), `clipped`, and `step`. No
wall-clock values. The named view of an observation is `merge_marl.decode(agent, obs)`.

**Seeding**: `reset(seed=k)` draws the scenario's sampled quantities (headways in S1-S3; the
whole layout in the random family; the steady-state road, the arrivals and the human drivers'
critical gaps in the inflow family) from `numpy.random.default_rng(k)`; `reset()` without a
seed continues the generator of the last seeded reset. Agent spaces are seeded with the
agent's index in `possible_agents` when created.

## Arguments

```python
merge_v3.parallel_env(scenario="S1", max_cycles=None, render_mode=None,
                      controlled=("av", "mv", "hv"), av_policy=None, mv_policy="idm",
                      mv_kwargs=None, hv_policy="ramp-idm", roster="dynamic",
                      reward="default", social_weights=None, **overrides)
```

* `scenario`: a preset name (`"S1"`, `"S2"`, `"S3"`: the paper's Table II; `"random"`: a
  different layout per seed; `"inflow-10"`, `"inflow-25"`, `"inflow-33"`, `"inflow-100"`:
  continuous traffic), a `.toml`/`.json` scenario file (`family = "inflow"` for the inflow
  family), a mapping of scenario fields, or a scenario object.
* `max_cycles`: the most steps an episode lasts (None: the scenario's `duration_s`; the horizon
  is `min(max_cycles, duration_s / Ts)`). In the inflow family it also sizes the pool: only
  the vehicles that arrive within the horizon are `possible_agents`.
* `render_mode`: `None`, `"rgb_array"` (a top-down frame as an `(H, W, 3)` uint8 array) or
  `"human"` (a window).
* `controlled`: the vehicle kinds that are agents, from `"av"`, `"mv"` and `"hv"` (default all:
  every vehicle is an agent). The others are driven inside the env by their built-in policies,
  exactly as `merge_marl.run_episode` drives them (the same trajectories): each MV by its own
  `mv_policy` (a registered name or a factory, built with its headway, the scenario's driver
  fields and `mv_kwargs`), each human ramp driver by `hv_policy` (default `ramp-idm`, with its
  headway and critical gaps), each AV by its own instance of `av_policy` (a registered name or
  a class; an instance for a single AV; required when AVs are not controlled, refused when
  they are); each is reset with the env's reset seed when its vehicle enters.
  `possible_agents`, observations, rewards and infos hold the agents only; an action for a
  built-in vehicle is an unknown agent key.
* `roster`: `"dynamic"` (default: `agents` are the controlled vehicles on the road) or
  `"fixed"` (every possible agent from reset to the end of the episode, for TorchRL and
  BenchMARL: an absent vehicle has a zero observation, reward 0, `infos[agent]["active"] ==
  False` and its action ignored; nobody terminates before the episode ends; docs/spec.md
  section 5).
* `reward`: `"default"` (above) or `"social"` (the default reward plus the social terms of
  each ramp vehicle); `social_weights`: a mapping of `decel` (default 0.1), `jerk` (0.01),
  `hard_braking` (2.0), `comfort` (0.1) and `delay` (0: off; the ramp vehicle's own delay per
  second against 12 m/s), each `>= 0`, overriding the social terms' weights.
* `**overrides`: scenario fields replaced for this env, validated like the rest, e.g.
  `duration_s=20`, `conv_length=80`, `mv_headway_mean=1.0` (one number: every MV), `n_av=2`,
  `av_share=0.5`, `n_lanes=2` (Table II: `mv_lanes`, each MV's starting lane). The fields `reaction_delay` (s, a whole number of steps, default 0.5),
  `mv_rule` (`"game"` or `"gap"`), `response_lag` (s, 0 or >= 0.1, default 0.3),
  `mv_ease_off_gap`, `mv_ease_off_decel`, `mv_anticipation`, `mv_model` (`"v3"`, the
  default, or `"v2"`, merge_v2's drivers bit for bit) and `mv_lane_rule` (MOBIL's
  `"keep_right"`, the default, or `"symmetric"`) describe the built-in human
  drivers (`merge_marl.sim.human`, `merge_marl.sim.idm.IDMParams`): this env never filters an
  action, so they reach the drivers that `run_episode`, the runner, `av_env` and `vector_env`
  build.

## Version History

* v3 (merge-marl 0.3, third release, human-calibrated drivers): the built-in human drivers are
  merge_v3's (`mv_model = "v3"`, docs/drivers.md): a yielding MV plans its own desired gap
  behind the ramp vehicle braking at most 2 m/s^2, brakes harder only for a real conflict
  (TTC below 3 s), builds up braking at most at 12.65 m/s^3 and changes its acceleration at
  most at 2 m/s^3 otherwise, relaxes its headway after the start and a cut-in; human ramp
  drivers accept shorter gaps as the convergence area runs out and behind a lag vehicle that
  is not closing in. Every trajectory with built-in drivers changes. The scenario field
  `mv_model = "v2"` gives merge_v2 bit for bit (benchmarks/trajectory_hashes.json). Gymnasium
  id `merge_marl/MergeAV-v3`.
  Several main lanes, in the same release: the field `n_lanes` (1 to 3), MOBIL lane changes
  of the built-in MVs with courtesy, the `inflow2-*` presets. The MV action gains a lateral
  speed (`(1,) -> (2,)`, the AV's box; one value is still accepted), the MV observation grows
  from 17 to 37 floats (its lane and lateral position, the leader and follower of the lanes
  beside it; fields 0-16 unchanged), the AV observation's slots hold the vehicles occupying
  lane 0, and the state's slots gain `lane` (`3 + 9 N`). With `n_lanes = 1` (every Table II
  scenario) every trajectory is unchanged (the hash file). Before the release closed, the
  two-lane drivers' lane changes became safe once the new follower responds and impose at most
  2 m/s^2, a driver mid-change follows both lanes' leaders, a lane-1 driver sees a ramp vehicle
  mid-merge, and an arrival enters behind a vehicle beside the entry, and a driver standing
  behind a ramp vehicle that stands too gives up yielding to it after 2 s (yield patience; two-lane
  trajectories change; one lane's do not). Infos carry no named view any more (`infos[agent]["view"]` is
  gone; `merge_marl.decode(agent, obs)` gives it): every info value is a number, which RL
  libraries that turn infos into tensors need (TorchRL); infos gain `active`; the argument
  `roster="fixed"` keeps every possible agent for the whole episode. Trajectories are
  unchanged. The argument `reward="social"` (the default reward is unchanged), and its
  `delay` weight (default 0: `reward="social"` unchanged). Built-in `idm` MVs are driven
  as one batch; every trajectory is unchanged.

* v2 (merge-marl 0.2, second release, mixed autonomy): several AVs and human ramp drivers. The AV observation grows from 56 to
  60 floats (fields 6-9: the ramp vehicle that concerns it, its ramp leader before its merge
  and the ramp vehicle cutting in ahead after it); an observation slot's `id` is `kind *
  100000 + number` (MVs unchanged); the state vector is fixed-size per vehicle slot
  (`3 + 8 N`); the inflow family with agents joining and leaving; `n_av` on the Table II
  scenarios; `controlled` takes `"hv"`; human ramp drivers (`ramp-idm`) and AVs each driven by
  their own policy instance inside the env; spaces seeded per agent. Table II trajectories with
  `n_av = 1` are unchanged (the MV observation layout too); the shipped `ppo` was retrained.
* v1 (merge-marl 0.2 in development, credible interaction): the built-in human MV drivers respond like humans: after the reaction
  delay their applied acceleration follows the commanded one through a first-order lag
  (`response_lag`, default 0.3 s, bypassed when braking harder than 3 m/s^2) and a
  Yield/Accelerate decision is held at least the reaction time (hysteresis); their options
  `reaction_delay`, `mv_rule`, `response_lag` are scenario fields. The env's own dynamics,
  spaces and rewards are unchanged, but every trajectory with built-in drivers changes.
  `response_lag=0` gives v0's drivers exactly. A yielding lagged driver eases off while the AV
  is behind it or level with it (it no longer brakes fully behind an overlapping AV). New
  argument `controlled` (default: every vehicle an agent, as in v0).
* v0 (merge-marl 0.1): first release: one AV, a platoon of IDM MVs, Table II presets and the
  random family.

A change that can alter trajectories or learning (dynamics, observations, rewards, episode end,
the built-in traffic) ships under the next suffix, and only the newest module is kept.
"""

from __future__ import annotations

from merge_marl.envs.parallel import MergeParallelEnv, env, parallel_env, raw_env

__all__ = ["MergeParallelEnv", "env", "parallel_env", "raw_env"]
