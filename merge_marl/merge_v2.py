"""# Highway on-ramp merge: `merge_v2` (PettingZoo parallel environment)

```python
from merge_marl import merge_v2

env = merge_v2.parallel_env(scenario="S1")   # AEC: merge_v2.env(), merge_v2.raw_env()
```

| | |
|---|---|
| Import | `from merge_marl import merge_v2` (newest: `merge_marl.parallel_env`) |
| Actions | Continuous |
| Parallel API | Yes |
| Manual control | No |
| Agents | `["av_0", "mv_0", ..., "mv_{n-1}"]` (S1-S3: n = 5; `controlled` selects kinds) |
| Number of agents | 1 + n (random family: 3..11; `possible_agents` holds the maximum) |
| AV action | `Box([-6, -1.5], [3, 1.5], float32)`: [longitudinal accel. m/s^2, lateral speed m/s] |
| MV action | `Box([-6], [3], float32)`: longitudinal acceleration m/s^2 |
| AV observation | `Box(-1e5, 1e5, (56,), float32)`, layout in `merge_marl.sim.observation` |
| MV observation | `Box(-1e5, 1e5, (17,), float32)`, layout in `merge_marl.sim.observation` |
| State | `Box(-inf, inf, (1 + 4 N + 5,), float32)`, N = 1 + max MVs, see `state()` |
| Step | 0.1 s; default horizon 30 s = 300 steps (`duration_s`, `max_cycles`) |

One AV on a single-lane ramp merges into a single-lane main road carrying a platoon of MVs.
The merge point is at `s = 0`; from there a 100 m convergence area lets the AV move laterally
into the main lane. Every vehicle is an agent (by default: see `controlled`). Typically the AV
is driven by a planner under test and the MVs by `merge_marl.policies.idm.IDMPolicy` (see
`merge_marl.run_episode`), but any agent may be trained or scripted through this API.

**Dynamics** (`merge_marl.sim.world`): double integrator, forward Euler, `Ts = 0.1 s`; speeds stay
`>= 0`. MVs keep their lane. The AV moves laterally only in the convergence area and occupies the
main lane once its lateral offset reaches 1.75 m (half a lane): that is the *merge*.

**Episode end.** A collision (two 5 m x 2 m vehicles overlapping in the same lane) or a merge
failure (the AV reaches the end of the convergence area without having merged) terminates every
agent; otherwise every agent is truncated at the horizon `min(max_cycles, duration_s / Ts)`. All
agents stay until then: the agent list never shrinks mid-episode.

**Actions** outside the box are clipped and counted in `infos[agent]["clipped"]` (cumulative
in the episode); a NaN/inf action, an action of the wrong shape, or a missing or unknown agent
key raises `ValueError` naming the agent, before any state changes.

**Rewards** (for RL; benchmark scoring never uses them), per agent per step
(`merge_marl.sim.rewards`): `0.1 * min(v, 15 m/s) * Ts` (progress, per m, capped at 15 m/s)
`- 0.01 * jerk^2 * Ts` (jerk in m/s^3), `-10` to each vehicle involved in a collision, and for
the AV `+5` on merging and `-10` on a merge failure.

**Infos**: `view` (the named observation, a read-only mapping equal to
`merge_marl.sim.observation.decode(agent, obs)`, decoded on first access), `collision`,
`merged`, `merge_failed` (episode events so far), `clipped`, and `step`. No wall-clock values.

**Seeding**: `reset(seed=k)` draws the scenario's sampled quantities (headways in S1-S3; the
whole layout in the random family) from `numpy.random.default_rng(k)`; `reset()` without a seed
continues the generator of the last seeded reset.

## Arguments

```python
merge_v2.parallel_env(scenario="S1", max_cycles=300, render_mode=None,
                      controlled=("av", "mv"), av_policy=None, mv_policy="idm",
                      mv_kwargs=None, **overrides)
```

* `scenario`: a preset name (`"S1"`, `"S2"`, `"S3"`: the paper's Table II; `"random"`: a
  different layout per seed), a `.toml`/`.json` scenario file, a mapping of scenario fields, or a
  `merge_marl.Scenario` / `merge_marl.RandomScenario` object.
* `max_cycles`: the most steps an episode lasts (the horizon is `min(max_cycles, duration_s /
  Ts)`).
* `render_mode`: `None`, `"rgb_array"` (a top-down frame as an `(H, W, 3)` uint8 array) or
  `"human"` (a window).
* `controlled`: the vehicle kinds that are agents, `"av"` and/or `"mv"` (default both: every
  vehicle is an agent). The others are driven inside the env by their built-in policies,
  exactly as `merge_marl.run_episode` drives them (the same trajectories): each MV by its own
  `mv_policy` (a registered name or a factory, built with its headway, the scenario's driver
  fields and `mv_kwargs`), the AV by `av_policy` (a registered name or an instance, required
  when the AV is not controlled, refused when it is); each is reset with the env's reset seed.
  `possible_agents`, observations, rewards and infos hold the agents only; an action for a
  built-in vehicle is an unknown agent key.
* `**overrides`: scenario fields replaced for this env, validated like the rest, e.g.
  `duration_s=20`, `conv_length=80`, `mv_headway_mean=1.0` (one number: every MV). The fields
  `reaction_delay` (s, a whole number of steps, default 0.5), `mv_rule` (`"game"` or `"gap"`)
  and `response_lag` (s, 0 or >= 0.1, default 0.3) describe the built-in human MV drivers
  (`merge_marl.sim.human`): this env never filters an action, so they reach the drivers that
  `run_episode`, the runner, `av_env` and `vector_env` build.

## Version History

* v1 (merge-marl 0.2): the built-in human MV drivers respond like humans: after the reaction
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
