"""The vector env of the inflow family: ``num_envs`` continuous-traffic episodes on one batched
world, every AV of every episode driven by the caller (:func:`merge_marl.vector_env` on an
inflow scenario returns it).

Each row is one :class:`merge_marl.envs.parallel.MergeParallelEnv` episode with
``roster="fixed"`` and ``controlled=("av",)``: the same vehicles, arrivals
(:mod:`merge_marl.sim.traffic_row`), exits, built-in drivers and rewards, bit for bit, step for
step, whatever ``num_envs`` (tests: ``tests/test_traffic_vector.py``). The main-road MVs are the
``idm`` policy's drivers, all rows and MVs in one :class:`merge_marl.sim.driver_bank.DriverBank`
call a step; the human ramp drivers (``hv_k``, presets below 100% AVs) are ``hv_policy``
instances (default ``ramp-idm``), one per vehicle on the road, called one by one.

**Spaces.** A row has ``E = scenario.n_av`` AVs (the exact count of every episode of the
scenario): ``single_observation_space`` ``Box(-1e5, 1e5, (E, AV_OBS_DIM), float32)``, row ``e``
the AV layout of ``av_e`` (zeros while it is not on the road; the step it leaves at the exit, its
last one); ``single_action_space`` ``Box`` of shape ``(E, 2)``, ``[acceleration m/s^2, lateral
speed m/s]`` per AV, the PettingZoo AV box (outside: clipped and counted; NaN/inf:
``ValueError``); an absent AV's action is ignored. Rewards ``(B, E)``: each AV's PettingZoo
reward (0 while it is not on the road). ``terminated``/``truncated`` ``(B,)``: the episode's
(a collision or a merge failure; the horizon), as every agent of the fixed roster has them.
Infos: ``active``, ``merged``, ``exited`` (this step), ``clipped`` (cumulative) ``(B, E)`` and
``collision``, ``merge_failed``, ``step`` ``(B,)``, each with its ``_key`` mask.

**Autoreset and seeding** as :class:`merge_marl.envs.gym_env.MergeVectorEnv`: ``NEXT_STEP``
(or ``autoreset_mode="same_step"``), ``reset(seed=k)`` seeds row ``i`` with ``k + i`` and its
later episodes continue that generator (a PettingZoo env's ``reset()`` after its first).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from merge_marl.envs.actions import AV_ACTION_HIGH, AV_ACTION_LOW, clip_actions
from merge_marl.envs.drivers import agent_kind, build_driver, hv_factory
from merge_marl.envs.parallel import OBS_BOUND
from merge_marl.envs.vector_common import check_autoreset_mode, check_vector_args, row_seeds
from merge_marl.sim import road
from merge_marl.sim.driver_bank import DriverBank
from merge_marl.sim.observation import AV_OBS_DIM, observations
from merge_marl.sim.rewards import add_social_terms, reward_vector, row_rewards
from merge_marl.sim.scenario import AnyScenario, get_scenario, is_inflow
from merge_marl.sim.traffic_row import enter_due, start_row
from merge_marl.sim.world import KIND_AV, KIND_HV, KIND_MV, KIND_NAMES, World


@njit(cache=True)
def _rewards(s, v, a, y, active, ramp, merged, crashed, forced_stop, conv_length,
             merge_failed, n_lanes, a_before, merged_before, forced_before, failed_before,
             social, cands, out):  # pragma: no cover - compiled
    """Every slot's PettingZoo reward of every row after a step (``envs.step_kernel.env_step``'s
    reward part, row by row): :func:`merge_marl.sim.rewards.row_rewards`, then with a non-empty
    ``social`` the social terms."""
    for b in range(s.shape[0]):
        row_rewards(v[b], a[b], a_before[b], crashed[b], ramp[b], merged[b], merged_before[b],
                    forced_stop[b], forced_before[b], s[b], conv_length[b],
                    merge_failed[b] and not failed_before[b], out[b])
        if social.shape[0] > 0:
            add_social_terms(s, v, a, a_before[b], y, active, ramp, merged, n_lanes, b, social,
                             cands, out[b])


class MergeTrafficVectorEnv(VectorEnv):
    """``num_envs`` inflow episodes, every AV controlled, on one batched world (module docs)."""

    metadata = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(self, num_envs: int, scenario: str | AnyScenario | dict = "inflow-100",
                 max_cycles: int = 300, mv_kwargs: dict[str, Any] | None = None,
                 mv_policy: str = "idm", hv_policy: Any = "ramp-idm",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 reward: str = "default", social_weights: Mapping[str, float] | None = None,
                 **overrides: Any) -> None:
        """Arguments as for :class:`merge_marl.envs.gym_env.MergeVectorEnv`; ``hv_policy``
        drives the human ramp drivers (a registered name or a factory, as for the PettingZoo
        env)."""
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self._mv_kwargs = check_vector_args(num_envs, max_cycles, mv_policy, mv_kwargs)
        self.scenario = get_scenario(scenario, **overrides)
        if not is_inflow(self.scenario):
            raise ValueError("MergeTrafficVectorEnv runs the inflow family; use "
                             "MergeVectorEnv for the Table II and random families")
        self.num_envs = int(num_envs)
        self.max_cycles = max_cycles
        self.horizon = min(max_cycles, round(self.scenario.duration_s / road.TS))
        self._sampled = self.scenario.over(self.horizon * road.TS)
        self.vehicles = self._sampled.agents()
        self._slot = {a: i for i, a in enumerate(self.vehicles)}
        self._kind = np.array([KIND_NAMES.index(agent_kind(a)) for a in self.vehicles],
                              dtype=np.int64)
        self._numbers = np.array([int(a.split("_", 1)[1]) for a in self.vehicles],
                                 dtype=np.int64)
        self.n_slots = len(self.vehicles)
        self._mv_slots = np.flatnonzero(self._kind == KIND_MV)  # mv_k at column k
        self._av_slots = np.array([self._slot[f"av_{k}"] for k in
                                   range(int(np.count_nonzero(self._kind == KIND_AV)))],
                                  dtype=np.int64)
        self.n_av = len(self._av_slots)
        if self.n_av == 0:
            raise ValueError(f"scenario '{self.scenario.name}' has no AV within {self.horizon}"
                             " steps: nothing to control")
        self._hv_slots = np.flatnonzero(self._kind == KIND_HV)
        self._egos_slots = np.concatenate((self._av_slots, self._hv_slots))
        self._new_hv = hv_factory(hv_policy)
        self.reward = reward
        self._social = reward_vector(reward, social_weights)
        obs = spaces.Box(-OBS_BOUND, OBS_BOUND, (self.n_av, AV_OBS_DIM), np.float32)
        act = spaces.Box(np.tile(AV_ACTION_LOW, (self.n_av, 1)),
                         np.tile(AV_ACTION_HIGH, (self.n_av, 1)), dtype=np.float32)
        self.single_observation_space, self.single_action_space = obs, act
        self.observation_space = batch_space(obs, self.num_envs)
        self.action_space = batch_space(act, self.num_envs)
        B, N = self.num_envs, self.n_slots
        self._low = np.tile(AV_ACTION_LOW.astype(np.float64), B * self.n_av)
        self._high = np.tile(AV_ACTION_HIGH.astype(np.float64), B * self.n_av)
        # every slot's action box (the PettingZoo env clips built-in drivers' actions too)
        self._slot_low = [np.tile(np.full(N, float(AV_ACTION_LOW[f])), B) for f in (0, 1)]
        self._slot_high = [np.tile(np.full(N, float(AV_ACTION_HIGH[f])), B) for f in (0, 1)]
        self._cands = np.zeros(N, dtype=np.int64)
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(B)]
        self._seeds: list[int | None] = [None] * B
        self.world: World | None = None

    # ------------------------------------------------------------------ resets
    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Reset every row; ``seed=k`` seeds row ``i`` with ``k + i`` (a list: one per row)."""
        B = self.num_envs
        if seed is not None:
            seeds = row_seeds(seed, B)
            self._rngs = [np.random.default_rng(s) for s in seeds]
            self._seeds = [int(s) for s in seeds]
        else:
            self._seeds = [None] * B
        self.world = World.empty(B, self.n_slots)
        self.instances: list[Any] = [None] * B
        self._arrivals: list[Any] = [None] * B
        self._next_due = np.full(B, np.inf)  # each row's next arrival time (s)
        self._hv: list[dict[int, Any]] = [{} for _ in range(B)]
        self._clipped = np.zeros((B, self.n_av), dtype=np.int64)
        self._autoreset = np.zeros(B, dtype=bool)
        self._bank: DriverBank | None = None
        self._start_rows(np.arange(B))
        self._exited = np.zeros((B, self.n_av), dtype=bool)
        obs = self._observe(np.zeros((B, self.n_slots), dtype=bool))
        return obs, self._infos()

    def _start_rows(self, rows: np.ndarray) -> None:
        """New episodes in ``rows``: their instances, initial roads, arrivals and drivers."""
        w = self.world
        for b in rows.tolist():
            inst = self._sampled.sample(self._rngs[b])
            self.instances[b] = inst
            ramp_slots = [self._slot[a] for a in inst.ramp_agents]
            self._arrivals[b] = start_row(w, b, inst, self.scenario, ramp_slots)
            self._next_due[b] = self._arrivals[b].next_due
            self._hv[b] = {}
        insts = [self.instances[b] for b in rows.tolist()]
        if self._bank is None:  # (reset: every row)
            self._bank = DriverBank.of_instances(insts, len(self._mv_slots), self._mv_kwargs)
        else:
            self._bank.restart(rows, insts)
        self._clipped[rows] = 0
        w.refresh_neighbours()

    # ------------------------------------------------------------------ step
    def _validated(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        shape = (self.num_envs, self.n_av, 2)
        try:
            act = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be a numeric array of shape {shape}") from None
        if act.shape != shape:
            raise ValueError(f"actions must have shape {shape} = (num_envs, AVs, [accel, "
                             f"lateral speed]), got {act.shape}")
        act = np.ascontiguousarray(act)
        out = np.empty_like(act)
        flags = np.empty(shape, dtype=bool)
        first, _ = clip_actions(act.reshape(-1), self._low, self._high, out.reshape(-1),
                                flags.reshape(-1))
        if first >= 0:
            bad = sorted({(int(b), int(e)) for b, e in
                          zip(*np.nonzero(~np.isfinite(act).all(axis=2)), strict=True)})
            raise ValueError(f"non-finite AV action at (sub-env, AV) {bad}")
        return out, flags.any(axis=2)

    def step(self, actions: Any):
        """Step every row with its AVs' actions ``actions[i, e] = [accel, lateral speed]``."""
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        act, clipped = self._validated(actions)
        w = self.world
        on = w.active.copy()  # who is on the road before the step
        accel, lateral = self._commands(act, on)
        slot_rewards = self._advance(accel, lateral)
        exited = on & ~w.active  # left at the exit this step
        resetting = self._autoreset
        self._clipped += clipped & on[:, self._av_slots]
        terminated = w.collided | w.merge_failed
        truncated = ~terminated & (w.step_count >= self.horizon)
        self._enter_arrivals(~resetting)  # a row about to be reset need not: its episode is over
        # an AV's reward: its slot's, while it is on the road (entered this step included) or
        # in the step it leaves
        reward = np.where((w.active | exited)[:, self._av_slots],
                          slot_rewards[:, self._av_slots], 0.0)
        self._exited = exited[:, self._av_slots]
        # NEXT_STEP: rows that ended last step were reset at the start of this one (below, in
        # the order of the single env: its reset is a call of its own)
        reward[resetting] = 0.0
        terminated[resetting] = False
        truncated[resetting] = False
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            infos = self._infos()
            rows = np.flatnonzero(terminated | truncated)
            if rows.size:
                infos["final_obs"] = self._observe(exited)
                infos["_final_obs"] = terminated | truncated
                self._restart(rows, exited)
            return self._observe(exited), reward, terminated, truncated, infos
        self._restart(np.flatnonzero(resetting), exited)
        self._autoreset = terminated | truncated
        infos = self._infos()
        return self._observe(exited), reward, terminated, truncated, infos

    def _commands(self, act: np.ndarray, on: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every slot's acceleration and lateral speed ``(B, N)`` for this step, clipped into
        the action box as the PettingZoo env clips every slot: the AVs' from ``act``, the MVs'
        from the bank on what they perceived, the human ramp drivers' from their policies; 0
        for a vehicle not on the road (``on``)."""
        B, N = self.num_envs, self.n_slots
        accel = np.zeros((B, N))
        lateral = np.zeros((B, N))
        with np.errstate(all="ignore"):  # the bank's columns of vehicles not on the road
            a_mv, l_mv = self._bank.act(self._mv_obs)
        mv_on = on[:, self._mv_slots]
        accel[:, self._mv_slots] = np.where(mv_on, a_mv, 0.0)
        lateral[:, self._mv_slots] = np.where(mv_on, l_mv, 0.0)
        av_on = on[:, self._av_slots]
        accel[:, self._av_slots] = np.where(av_on, act[:, :, 0], 0.0)
        lateral[:, self._av_slots] = np.where(av_on, act[:, :, 1], 0.0)
        for b, i in zip(*np.nonzero(on[:, self._hv_slots]), strict=True):
            slot = int(self._hv_slots[i])
            x = self._hv[b][slot].act(self._hv_obs[b, i])
            accel[b, slot], lateral[b, slot] = float(x[0]), float(x[1])
        for f, values in enumerate((accel, lateral)):
            flat = values.reshape(-1)
            clip_actions(flat.copy(), self._slot_low[f], self._slot_high[f], flat,
                         np.empty(flat.shape, dtype=bool))
        return accel, lateral

    def _advance(self, accel: np.ndarray, lateral: np.ndarray) -> np.ndarray:
        """One physical step of every row; every slot's reward ``(B, N)``."""
        w = self.world
        a_before, merged_before = w.a.copy(), w.merged.copy()
        forced_before, failed_before = w.forced_stop.copy(), w.merge_failed.copy()
        w.step(accel, lateral, checked=False)
        slot_rewards = np.zeros(w.s.shape)
        _rewards(w.s, w.v, w.a, w.y, w.active, w.ramp, w.merged, w.crashed, w.forced_stop,
                 w.conv_length, w.merge_failed, w.n_lanes, a_before, merged_before,
                 forced_before, failed_before, self._social, self._cands, slot_rewards)
        return slot_rewards

    def _enter_arrivals(self, rows: np.ndarray) -> None:
        """Insert the arrivals due in the rows ``rows`` (bool ``(B,)``) after the step, as the
        PettingZoo env does, and start their drivers."""
        w = self.world
        due = rows & (w.step_count * road.TS + 1e-9 >= self._next_due)  # enter_due's own test
        entered = []
        for b in np.flatnonzero(due).tolist():
            entered += [(b, i) for i in enter_due(w, b, self._arrivals[b], self.instances[b],
                                                  self._kind, self._numbers)]
            self._next_due[b] = self._arrivals[b].next_due
        if entered:
            w.refresh_neighbours()
        for b, i in sorted(entered):
            self._new_driver(b, i)

    def _restart(self, rows: np.ndarray, exited: np.ndarray) -> None:
        """New episodes in ``rows`` (indices), nobody of them just exited."""
        if rows.size:
            self._start_rows(rows)
            self._exited[rows] = False
            exited[rows] = False

    def _new_driver(self, b: int, i: int) -> None:
        """The built-in driver of the vehicle that entered slot ``i`` of row ``b``: an MV's
        column of the bank starts afresh, a human ramp driver gets its policy."""
        kind = self._kind[i]
        if kind == KIND_MV:
            self._bank.start((b, int(self._numbers[i])))
        elif kind == KIND_HV:
            agent = self.vehicles[i]
            driver = build_driver(agent, self.instances[b], None, None, self._new_hv)
            driver.reset(agent, self._seeds[b])
            self._hv[b][i] = driver

    def _observe(self, exited: np.ndarray) -> np.ndarray:
        """The AVs' observations (zeros for an AV not on the road, its last one the step it
        left) and, for the next step's drivers, every MV column's and the human ramp
        drivers'."""
        w = self.world
        seen = (w.active | exited)[:, self._egos_slots]
        egos = np.ascontiguousarray(np.where(seen, self._egos_slots, -1), dtype=np.int64)
        mv, av = observations(w, egos, np.float32, self._mv_slots)
        self._mv_obs = mv
        self._hv_obs = av[:, self.n_av:]
        return np.ascontiguousarray(av[:, :self.n_av])

    def _infos(self) -> dict[str, np.ndarray]:
        w = self.world
        av = self._av_slots
        arrived = w.active[:, av] | w.exited[:, av]  # on the road, or gone at the exit
        info = {"active": w.active[:, av].copy(), "merged": w.merged[:, av] & arrived,
                "exited": self._exited.copy(), "clipped": self._clipped.copy(),
                "collision": w.collided.copy(), "merge_failed": w.merge_failed.copy(),
                "step": w.step_count.copy()}
        every = np.ones(self.num_envs, dtype=bool)
        return {**info, **{f"_{k}": every for k in info}}

    def close_extras(self, **kwargs: Any) -> None:
        self.world = None


__all__ = ["MergeTrafficVectorEnv"]
