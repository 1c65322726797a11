"""Gymnasium views of the merge for single-agent RL: the AV is learned, the MVs are traffic.

* :func:`av_env` -- a ``gymnasium.Env``: one episode of the PettingZoo env
  (:class:`merge_marl.envs.parallel.MergeParallelEnv`, reused internally) where the caller drives
  the AV and every MV is driven by its own registered MV policy instance
  (``make_policy(mv_policy, headway=instance.headway[i], **mv_kwargs)``, ``reset(agent, seed)``),
  as ``merge_marl.run_episode`` does. Reward = the PettingZoo env's AV reward.
* :func:`vector_env` -- a ``gymnasium.vector.VectorEnv`` of ``num_envs`` such episodes stepped
  together on the batched :class:`merge_marl.sim.world.World` (``B = num_envs``): MV observations,
  the 0.5 s reaction delay and the reactive IDM decisions are computed for all sub-envs and all
  MVs at once (the idm policy's drivers, batched: :class:`merge_marl.sim.driver_bank.Drivers`);
  ``step`` has no Python loop over
  sub-environments or vehicles (only the autoreset of finished sub-envs loops over those).
  On several main lanes (``n_lanes > 1``) the MVs perceive their whole observation (the
  adjacent lanes MOBIL reads) and steer with the same batched drivers' lane changes.

Both share one physics implementation with the PettingZoo env and are bit-identical to it:
sub-env ``i`` of ``vector_env(B).reset(seed=k)`` equals ``av_env().reset(seed=k + i)`` step for
step (same observations, rewards, terminations, truncations) whatever ``B``. The vector env
reproduces the single env's float32 round trips (observations are float32; an MV policy's
float32 action is what the world applies) so the two agree to the bit.

**Spaces.** Observation: the AV layout of :mod:`merge_marl.sim.observation`,
``Box(-1e5, 1e5, (56,), float32)``. Action: ``Box([-6, -1.5], [3, 1.5], float32)`` =
[longitudinal acceleration m/s^2, lateral speed m/s]; values outside are clipped (counted in
``info["clipped"]``), NaN/inf raise ``ValueError``. The vector env's ``observation_space`` and
``action_space`` are Gymnasium's batched spaces (``gymnasium.vector.utils.batch_space``) of
``single_observation_space``/``single_action_space``.

**Autoreset** (vector env): Gymnasium's ``AutoresetMode.NEXT_STEP`` (the 1.x default,
``metadata["autoreset_mode"]``): the step on which sub-env ``i`` terminates or truncates returns
its final observation; the *next* ``step`` ignores its action, resets it and returns its first
observation with reward 0 and ``terminated = truncated = False``. With
``autoreset_mode="same_step"`` (what Stable-Baselines3 expects, :mod:`merge_marl.envs.sb3`) the
step on which sub-env ``i`` ends resets it at once and returns its *first* observation, the
final one in ``info["final_obs"][i]`` (mask ``info["_final_obs"]``), and the other info entries
(``collision``, ``merged``, ...) of the episode that ended. Sub-env ``i``'s generator is
``numpy.random.default_rng(k + i)`` after ``reset(seed=k)`` and continues across autoresets,
exactly like ``av_env().reset(seed=k + i)`` followed by ``reset()`` calls.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from merge_marl.envs import GYM_ENV_ID as ENV_ID
from merge_marl.envs.actions import AV_ACTION_HIGH, AV_ACTION_LOW, clip_actions
from merge_marl.envs.parallel import OBS_BOUND, MergeParallelEnv
from merge_marl.envs.vector_common import check_autoreset_mode, check_vector_args, row_seeds
from merge_marl.registry import Policy, get_factory
from merge_marl.sim import road
from merge_marl.sim.delay import DelayLine
from merge_marl.sim.driver_bank import Drivers, idm_styles
from merge_marl.sim.human import driver_kwargs, scenario_kwargs
from merge_marl.sim.idm import driver_config
from merge_marl.sim.observation import (
    AV_OBS_DIM,
    MV_INDEX,
    MV_OBS_DIM,
    av_observations,
    mv_observations,
)
from merge_marl.sim.rewards import add_social_terms, reward_vector, vehicle_reward
from merge_marl.sim.scenario import AnyScenario, ScenarioInstance, get_scenario, is_inflow
from merge_marl.sim.world import World

AV_AGENT = "av_0"


def single_spaces() -> tuple[spaces.Box, spaces.Box]:
    """One AV's observation and action spaces (the ``av_env`` ones)."""
    obs = spaces.Box(-OBS_BOUND, OBS_BOUND, (AV_OBS_DIM,), np.float32)
    act = spaces.Box(AV_ACTION_LOW, AV_ACTION_HIGH, dtype=np.float32)
    return obs, act


class MergeAVEnv(gymnasium.Env):
    """Single-agent view: the caller drives ``av_0``; MVs follow ``mv_policy`` (module docs)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(self, scenario: str | AnyScenario | dict = "S1",
                 mv_policy: str | Callable[..., Policy] = "idm", max_cycles: int = 300,
                 render_mode: str | None = None, mv_kwargs: dict[str, Any] | None = None,
                 **overrides: Any) -> None:
        """``scenario``/``overrides``/``max_cycles``/``render_mode`` as for
        :func:`merge_marl.parallel_env`; ``mv_policy`` a registered MV policy name (or a
        factory), built per MV with ``headway=`` the MV's time headway and ``**mv_kwargs``."""
        self._env = MergeParallelEnv(scenario, max_cycles=max_cycles, render_mode=render_mode,
                                     **overrides)
        self._factory = get_factory(mv_policy) if isinstance(mv_policy, str) else mv_policy
        if not callable(self._factory):
            raise ValueError(f"mv_policy must be a registered policy name or a factory, got "
                             f"{mv_policy!r}")
        role = getattr(self._factory, "role", "mv")
        if role != "mv":
            raise ValueError(f"mv_policy {mv_policy!r} drives role {role!r}, not 'mv'")
        self._mv_kwargs = dict(mv_kwargs or {})
        self.render_mode = render_mode
        self.observation_space, self.action_space = single_spaces()
        self.mv_policies: dict[str, Policy] = {}
        self._obs: dict[str, np.ndarray] = {}

    @property
    def parallel_env(self) -> MergeParallelEnv:
        """The underlying PettingZoo env (``.instance``, ``.world``, ``.agents``)."""
        return self._env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self._env.reset(seed=seed, options=options)
        inst = self._env.instance
        self.mv_policies = {}
        for i, agent in enumerate(self._env.agents[1:]):
            policy = self._factory(headway=float(inst.headway[i]),
                                   **driver_kwargs(self._factory, inst, self._mv_kwargs))
            policy.reset(agent, seed)
            self.mv_policies[agent] = policy
        self._obs = obs
        return obs[AV_AGENT], infos[AV_AGENT]

    def step(self, action: Any):
        if not self._env.agents:
            raise RuntimeError("the episode is over (or reset() was not called); call reset()")
        actions = {agent: p.act(self._obs[agent]) for agent, p in self.mv_policies.items()}
        actions[AV_AGENT] = action
        obs, rewards, terms, truncs, infos = self._env.step(actions)
        self._obs = obs
        return (obs[AV_AGENT], rewards[AV_AGENT], terms[AV_AGENT], truncs[AV_AGENT],
                infos[AV_AGENT])

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
        super().close()


def av_env(scenario: str | AnyScenario | dict = "S1",
           mv_policy: str | Callable[..., Policy] = "idm", **kwargs: Any) -> MergeAVEnv:
    """The single-agent Gymnasium env (:class:`MergeAVEnv`); ``kwargs``: ``max_cycles``,
    ``render_mode``, ``mv_kwargs``, ``reward``, ``social_weights`` and scenario field overrides."""
    return MergeAVEnv(scenario, mv_policy=mv_policy, **kwargs)


#: The MV observation fields the reactive IDM reads (the rest are never delayed or copied;
#: tests check that ``mv_acceleration`` ignores every other field).
PERCEIVED_MV = ("s", "v", "leader_present", "leader_s", "leader_v", "y")
PERCEIVED_AV = ("av_s", "av_v", "av_a", "av_y", "av_signal")
_MV_ROWS = np.array([MV_INDEX[f] for f in PERCEIVED_MV])
_AV_ROWS = np.array([MV_INDEX[f] for f in PERCEIVED_AV])
#: Rows per block of the IDM evaluation: its ~100 temporaries then stay in the CPU cache
#: (elementwise arithmetic, so the result does not depend on the block size).
CHUNK_ROWS = 2048


# Compiled loops of the vector env's own per-step work (the physics and the IDM are the shared
# implementations). Constants are arguments, not globals: Numba's on-disk cache would not see a
# change of a constant defined in another module.

@njit(cache=True)
def _perceive_kernel(s, v, a, y, merged, leader, per_mv, per_av):  # pragma: no cover - compiled
    """Fill ``per_mv`` (PERCEIVED_MV, B, N-1) and ``per_av`` (PERCEIVED_AV, B) (float32)."""
    B, N = s.shape
    for b in range(B):
        for i in range(1, N):
            k = i - 1
            per_mv[0, b, k] = s[b, i]
            per_mv[1, b, k] = v[b, i]
            j = leader[b, i]
            if j >= 0:
                per_mv[2, b, k] = 1.0
                per_mv[3, b, k] = s[b, j]
                per_mv[4, b, k] = v[b, j]
            else:
                per_mv[2, b, k] = 0.0
                per_mv[3, b, k] = 0.0
                per_mv[4, b, k] = 0.0
            per_mv[5, b, k] = y[b, i]  # in lane 0 or not: whether the merge concerns it
        per_av[0, b] = s[b, 0]
        per_av[1, b] = v[b, 0]
        per_av[2, b] = a[b, 0]
        per_av[3, b] = y[b, 0]  # its lateral position: merge_v3's real-conflict test reads it
        per_av[4, b] = 0.0 if merged[b] else 1.0


@njit(cache=True)
def _unpack_kernel(per_mv, per_av, lo, hi, mv_rows, av_rows, out):  # pragma: no cover
    """Rows ``lo:hi`` of the delayed perception into the fields-first float64 ``out``."""
    M = per_mv.shape[2]
    for f in range(mv_rows.shape[0]):
        r = mv_rows[f]
        for b in range(lo, hi):
            for k in range(M):
                out[r, b - lo, k] = per_mv[f, b, k]
    for f in range(av_rows.shape[0]):
        r = av_rows[f]
        for b in range(lo, hi):
            x = per_av[f, b]
            for k in range(M):
                out[r, b - lo, k] = x


# cached on disk like every kernel: it inlines merge_marl.sim.rewards' functions, and the cache
# guard (merge_marl._numba_cache) clears the cache when any source changes (uncached, its 15 s
# compile was paid by every process that built a vector env)
@njit(cache=True)
def _outcome_kernel(s, v, a, y, active, ramp, merged_all, n_lanes, a_before, merged_before,
                    merged, crashed, collided, merge_failed, step_count, horizon, resetting,
                    social, cands, scratch, reward, terminated,
                    truncated):  # pragma: no cover - compiled
    """The PettingZoo env's AV reward and episode flags per row, in its order of operations
    (the social terms, with a non-empty ``social``, added after the default reward as there;
    ``a_before`` ``(B, N)``, ``cands`` and ``scratch`` ``(N,)``); rows ``resetting``
    (NEXT_STEP autoreset) get reward 0 and no flags."""
    for b in range(v.shape[0]):
        if resetting[b]:
            reward[b] = 0.0
            terminated[b] = False
            truncated[b] = False
            continue
        scratch[0] = vehicle_reward(v[b, 0], a[b, 0], a_before[b, 0], crashed[b, 0],
                                    merged[b] and not merged_before[b], merge_failed[b])
        if social.shape[0] > 0:
            add_social_terms(s, v, a, a_before[b], y, active, ramp, merged_all, n_lanes, b,
                             social, cands, scratch)
        reward[b] = scratch[0]
        term = collided[b] or merge_failed[b]
        terminated[b] = term
        truncated[b] = (not term) and step_count[b] >= horizon[b]




def perceive(world: World) -> tuple[np.ndarray, np.ndarray]:
    """What every MV perceives now, as float32 like a policy's observation, fields first:
    ``(len(PERCEIVED_MV), B, N - 1)`` per MV and ``(len(PERCEIVED_AV), B)`` about the AV.

    Equals the corresponding entries of :func:`merge_marl.sim.observation.mv_observations` (cast
    to float32); built without the other fields, because this is the vector env's hot path.
    """
    B, N = world.s.shape
    per_mv = np.empty((len(PERCEIVED_MV), B, N - 1), dtype=np.float32)
    per_av = np.empty((len(PERCEIVED_AV), B), dtype=np.float32)
    _perceive_kernel(world.s, world.v, world.a, world.y, world.merged[:, 0], world.leader, per_mv,
                     per_av)
    return per_mv, per_av


class MergeVectorEnv(VectorEnv):
    """``num_envs`` AV episodes with reactive IDM traffic on one batched world (module docs)."""

    metadata = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(self, num_envs: int, scenario: str | AnyScenario | dict = "S1",
                 max_cycles: int = 300, mv_kwargs: dict[str, Any] | None = None,
                 mv_policy: str = "idm",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 reward: str = "default", social_weights: Mapping[str, float] | None = None,
                 **overrides: Any) -> None:
        """``num_envs`` sub-envs of ``scenario`` (with field ``overrides``); ``max_cycles``
        caps an episode's steps; ``mv_kwargs`` are the IDM MVs' keyword arguments
        (as for :class:`merge_marl.policies.idm.IDMPolicy`: ``rule``, ``params``, ``omega``,
        IDM parameter overrides; the headway always comes from the scenario instance).
        ``mv_policy`` must be ``"idm"``: the batched path is the IDM's (use :func:`av_env` for
        any other registered MV policy). ``autoreset_mode``: ``NEXT_STEP`` (default) or
        ``SAME_STEP`` (module docstring). ``reward`` and ``social_weights``: the AV's reward,
        as for :class:`merge_marl.envs.parallel.MergeParallelEnv`."""
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        mv_kwargs = check_vector_args(num_envs, max_cycles, mv_policy, mv_kwargs)
        self.scenario = get_scenario(scenario, **overrides)
        if is_inflow(self.scenario) or self.scenario.n_av != 1:
            raise ValueError("MergeVectorEnv runs one AV per sub-env on the Table II and random "
                             "families (n_av = 1); vector_env gives MergeTrafficVectorEnv for "
                             "inflow traffic, and several AVs on Table II run in the PettingZoo "
                             "env")
        # several main lanes: the MVs perceive the whole observation (the adjacent lanes that
        # MOBIL reads) and steer; one lane keeps the lean perception of PERCEIVED_* fields
        self.lanes = self.scenario.n_lanes > 1
        # the idm policy's own settings and validation: scenario fields, mv_kwargs on top
        driver = driver_config(**{**scenario_kwargs(self.scenario), **mv_kwargs})
        self._idm_params = driver.params
        self._rule = driver.rule
        self._omega_override = driver.omega
        self.num_envs = int(num_envs)
        self.max_cycles = max_cycles
        self.n_slots = 1 + int(self.scenario.n_mv_max)
        self.reward = reward
        self._social = reward_vector(reward, social_weights)
        self._cands = np.zeros(self.n_slots, dtype=np.int64)
        self._scratch = np.zeros(self.n_slots)
        self.single_observation_space, self.single_action_space = single_spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._act_low = np.tile(AV_ACTION_LOW.astype(np.float64), self.num_envs)
        self._act_high = np.tile(AV_ACTION_HIGH.astype(np.float64), self.num_envs)
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._delay = DelayLine(self._idm_params.delay_steps, copy=False)
        self.world: World | None = None
        self.instances: list[ScenarioInstance] = []

    # ------------------------------------------------------------------ resets
    def _sample(self, rows: Sequence[int]) -> list[ScenarioInstance]:
        insts = [self.scenario.sample(self._rngs[b]) for b in rows]
        for b, inst in zip(rows, insts, strict=True):
            self.instances[b] = inst
        return insts

    def _per_env(self, insts: Sequence[ScenarioInstance]) -> tuple[np.ndarray, ...]:
        """Headway (s), omega (:func:`merge_marl.sim.driver_bank.idm_styles`) and horizon
        (steps) arrays of ``insts``, padded to the width."""
        headway, omega = idm_styles(insts, self.n_slots - 1, self._omega_override)
        horizon = np.array([min(self.max_cycles, round(inst.duration_s / road.TS))
                            for inst in insts], dtype=np.int64)
        return headway, omega, horizon

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Reset every sub-env; ``seed=k`` seeds sub-env ``i`` with ``k + i`` (a list gives one
        seed per sub-env; ``None`` continues each sub-env's generator)."""
        if seed is not None:
            self._rngs = [np.random.default_rng(s) for s in row_seeds(seed, self.num_envs)]
        self.instances = [None] * self.num_envs  # type: ignore[list-item]
        insts = self._sample(range(self.num_envs))
        self.world = World.from_instances(insts, n_slots=self.n_slots)
        self._lateral = np.zeros((self.num_envs, self.n_slots))
        self._headway, self._omega, self._horizon = self._per_env(insts)
        self._clipped = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        # fields-first float64 MV observations of one chunk of rows, handed to the driver kernel
        # (contiguous columns; fields it does not read stay zero)
        self._perceived = np.zeros((MV_OBS_DIM, min(self.num_envs, CHUNK_ROWS),
                                    self.n_slots - 1))
        self._mv_obs = self._perceive()
        self._delay.reset()  # the first step's push fills the history
        # the built-in drivers of every MV (the idm policy's, batched): decisions and lag state
        self._drivers = Drivers(self._idm_params, self._rule, self._headway, self._omega)
        obs = av_observations(self.world, np.float32)
        return obs, self._infos()

    def _reset_rows(self, rows: np.ndarray) -> None:
        """Autoreset the sub-envs ``rows`` (after the batched step overwrote them)."""
        insts = self._sample(rows.tolist())
        fresh = World.from_instances(insts, n_slots=self.n_slots)
        w = self.world
        for f in dataclasses.fields(World):
            getattr(w, f.name)[rows] = getattr(fresh, f.name)
        h, o, hz = self._per_env(insts)
        self._headway[rows] = h
        self._omega[rows] = o
        self._horizon[rows] = hz
        self._clipped[rows] = 0
        self._drivers.reset(rows)  # new episodes: their first command is applied as it is

    # ------------------------------------------------------------------ step
    def _validated(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        try:
            act = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("actions must be a numeric array of shape "
                             f"({self.num_envs}, 2)") from None
        if act.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) = (num_envs, "
                             f"[accel, lateral speed]), got {act.shape}")
        act = np.ascontiguousarray(act)
        out = np.empty_like(act)
        flags = np.empty(act.shape, dtype=bool)
        first, _ = clip_actions(act.reshape(-1), self._act_low, self._act_high,
                                out.reshape(-1), flags.reshape(-1))
        if first >= 0:
            bad = np.flatnonzero(~np.isfinite(act).all(axis=1)).tolist()
            raise ValueError(f"non-finite AV action in sub-env(s) {bad}")
        return out, flags.any(axis=1)

    def step(self, actions: Any):
        """Step every sub-env with its AV action ``actions[i] = [accel, lateral speed]``."""
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        act, clipped = self._validated(actions)
        w = self.world
        # MVs act on what they perceived reaction_delay ago (float32 obs, as a policy sees it)
        accel = np.empty((self.num_envs, self.n_slots))
        accel[:, 0] = act[:, 0]
        if self.lanes:
            seen = self._delay.push(self._mv_obs)[0]
            with np.errstate(all="ignore"):
                for lo in range(0, self.num_envs, CHUNK_ROWS):
                    hi = min(lo + CHUNK_ROWS, self.num_envs)
                    applied = self._drivers.step(seen[lo:hi].astype(np.float64), lo, hi)
                    accel[lo:hi, 1:] = applied.astype(np.float32)
            self._lateral[:, 1:] = self._drivers.lateral.astype(np.float32)
        else:
            per_mv, per_av = self._delay.push(self._mv_obs)
            with np.errstate(all="ignore"):  # padded slots hold far-away dummies
                for lo in range(0, self.num_envs, CHUNK_ROWS):
                    hi = min(lo + CHUNK_ROWS, self.num_envs)
                    obs64 = self._perceived[:, :hi - lo]
                    _unpack_kernel(per_mv, per_av, lo, hi, _MV_ROWS, _AV_ROWS, obs64)
                    applied = self._drivers.step(obs64.transpose(1, 2, 0), lo, hi)
                    accel[lo:hi, 1:] = applied.astype(np.float32)  # the policy's float32 action
        a_before = w.a.copy() if self._social.shape[0] else w.a[:, :1].copy()  # updated in place
        merged_before = w.merged[:, 0].copy()
        self._lateral[:, 0] = act[:, 1]  # the AV's lateral speed (MVs': theirs, on lanes)
        w.step(accel, self._lateral, checked=False)

        resetting = self._autoreset
        reward = np.empty(self.num_envs)
        terminated = np.empty(self.num_envs, dtype=bool)
        truncated = np.empty(self.num_envs, dtype=bool)
        _outcome_kernel(w.s, w.v, w.a, w.y, w.active, w.ramp, w.merged, w.n_lanes, a_before,
                        merged_before, w.merged[:, 0], w.crashed, w.collided, w.merge_failed,
                        w.step_count, self._horizon, resetting, self._social, self._cands,
                        self._scratch, reward, terminated, truncated)
        self._clipped += clipped

        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            # the rows that ended are reset now: their final observation and info go in infos
            rows = np.flatnonzero(terminated | truncated)
            infos = self._infos()
            if rows.size:
                final = av_observations(w, np.float32)
                self._reset_rows(rows)
                infos["final_obs"] = final
                infos["_final_obs"] = terminated | truncated
        else:
            rows = np.flatnonzero(resetting)
            if rows.size:  # NEXT_STEP: these rows ended last step, their action is ignored
                self._reset_rows(rows)
            self._autoreset = terminated | truncated
            infos = self._infos()
        self._mv_obs = self._perceive()
        if rows.size:
            self._delay.fill_rows(rows, self._mv_obs, axis=0 if self.lanes else 1)
        obs = av_observations(w, np.float32)
        return obs, reward, terminated, truncated, infos

    def _perceive(self):
        """What the MVs perceive now (float32): on one lane the lean :func:`perceive` fields,
        on several their whole observations, ``((B, N - 1, MV_OBS_DIM),)``."""
        if self.lanes:
            return (mv_observations(self.world, np.float32)[:, 1:],)
        return perceive(self.world)

    def _infos(self) -> dict[str, np.ndarray]:
        w = self.world
        info = {"collision": w.collided.copy(), "merged": w.merged[:, 0].copy(),
                "merge_failed": w.merge_failed.copy(), "step": w.step_count.copy(),
                "clipped": self._clipped.copy()}
        every = np.ones(self.num_envs, dtype=bool)
        return {**info, **{f"_{k}": every for k in info}}

    def close_extras(self, **kwargs: Any) -> None:
        self.world = None


def vector_env(num_envs: int, scenario: str | AnyScenario | dict = "S1",
               **kwargs: Any) -> MergeVectorEnv:
    """The batched Gymnasium vector env: :class:`MergeVectorEnv` (the Table II and random
    families, one AV per sub-env) or, on an inflow scenario,
    :class:`merge_marl.envs.traffic_vector.MergeTrafficVectorEnv` (every AV of each episode);
    ``kwargs``: ``max_cycles``, ``mv_kwargs``, ``reward``, ``autoreset_mode`` and scenario field
    overrides."""
    fields = {k: v for k, v in kwargs.items() if k not in _VECTOR_OPTIONS}
    if is_inflow(get_scenario(scenario, **fields)):
        from merge_marl.envs.traffic_vector import MergeTrafficVectorEnv

        return MergeTrafficVectorEnv(num_envs, scenario, **kwargs)
    return MergeVectorEnv(num_envs, scenario, **kwargs)


#: vector_env's keyword arguments that are options, not scenario fields
_VECTOR_OPTIONS = ("max_cycles", "mv_kwargs", "mv_policy", "hv_policy", "autoreset_mode",
                   "reward", "social_weights")


__all__ = ["ENV_ID", "MergeAVEnv", "MergeVectorEnv", "av_env", "vector_env"]
