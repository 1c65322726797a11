"""The PettingZoo parallel env of the on-ramp merge: :class:`MergeParallelEnv` and its factories.

Users import the versioned module, :mod:`merge_marl.merge_v3` (or ``merge_marl.parallel_env``,
always the newest); its docstring is the env's specification (spaces, dynamics, rewards,
arguments, version history). The physics is the batched core of :mod:`merge_marl.sim` with one
row (``B = 1``); one slot per vehicle of the episode (:mod:`merge_marl.sim.world`).
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from merge_marl.envs.actions import (
    AV_ACTION_HIGH,
    AV_ACTION_LOW,
    MV_ACTION_HIGH,
    MV_ACTION_LOW,
    scatter_actions,
)
from merge_marl.envs.drivers import (
    KINDS,
    agent_kind,
    av_factory,
    batchable_mvs,
    build_driver,
    check_controlled,
    hv_factory,
    mv_factory,
)
from merge_marl.envs.step_kernel import env_step
from merge_marl.games import V_MIN
from merge_marl.sim import road
from merge_marl.sim.driver_bank import DriverBank
from merge_marl.sim.observation import AV_OBS_DIM, AV_SLOTS, MV_OBS_DIM, observer
from merge_marl.sim.rewards import reward_vector
from merge_marl.sim.scenario import AnyScenario, get_scenario, is_inflow
from merge_marl.sim.traffic_row import enter_due, start_row
from merge_marl.sim.world import KIND_MV, KIND_NAMES, World

#: Bound (m, m/s, m/s^2) of every observation entry; positions stay far inside it.
OBS_BOUND = 1.0e5
#: Per-slot fields of :meth:`MergeParallelEnv.state`, after ``[t, collided, merge_failed]``.
STATE_SLOT_FIELDS = ("active", "kind", "s", "v", "a", "y", "vy", "merged", "lane")
#: ``roster`` modes: ``"dynamic"`` (agents join and leave with their vehicles) or ``"fixed"``
#: (every possible agent from reset to the end; absent vehicles inactive).
ROSTERS = ("dynamic", "fixed")


def _as_floats(agent: str, action: Any) -> list[float]:
    """The action as a flat list of Python floats, or a ValueError naming the agent."""
    if isinstance(action, np.ndarray) and action.ndim == 1 and action.dtype.kind == "f":
        return action.tolist()  # the common case, without a conversion round trip
    try:
        return np.asarray(action, dtype=np.float64).reshape(-1).tolist()
    except (TypeError, ValueError):
        raise ValueError(f"action for agent {agent!r} is not numeric: {action!r}") from None


class _Observed(NamedTuple):
    """Who one observation call serves: the MV ids and their slots, the ramp vehicles' ids and
    their slots as the ``(1, E)`` egos array."""

    mvs: list[str]
    mv_slots: np.ndarray
    ramp: list[str]
    egos: np.ndarray


def _picker(slots: list[int]) -> Callable[[list], tuple]:
    """A function giving the entries at ``slots`` of a per-slot list, as a tuple (in C for two
    or more: the per-agent rewards of a step)."""
    if len(slots) > 1:
        return operator.itemgetter(*slots)
    return lambda values: tuple(values[i] for i in slots)


def mv_agent(i: int) -> str:
    """Agent id of the i-th MV (``mv_0`` = the paper's MV1, the rearmost)."""
    return f"mv_{i}"


class MergeParallelEnv(ParallelEnv):
    """PettingZoo parallel env of the on-ramp merge; the spec is :mod:`merge_marl.merge_v3`'s
    docstring."""

    #: Whether a step with no arrival due observes inside its compiled call (False: always
    #: in a call of its own, the same observations; benchmarks/fused_observation.py compares).
    _fused_observation = True

    metadata = {  # noqa: RUF012 - PettingZoo convention
        "name": "merge_v3",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(self, scenario: str | AnyScenario | dict = "S1", max_cycles: int | None = None,
                 render_mode: str | None = None, controlled: tuple[str, ...] = KINDS,
                 av_policy: Any = None, mv_policy: Any = "idm", mv_kwargs: dict | None = None,
                 hv_policy: Any = "ramp-idm", roster: str = "dynamic",
                 reward: str = "default", social_weights: Mapping[str, float] | None = None,
                 **overrides: Any) -> None:
        """``scenario``: a preset name (``S1``-``S3``, ``random``, ``inflow-10/25/33/100``), a
        ``.toml``/``.json`` path, a mapping of fields or a scenario object; ``overrides``
        replace scenario fields (e.g. ``duration_s=20``); ``max_cycles`` caps the episode
        length in steps (None: the scenario's ``duration_s``).

        ``controlled``: the vehicle kinds that are agents (``"av"``, ``"mv"``, ``"hv"``; default
        all). The others are driven inside the env by their built-in policies: MVs by one
        ``mv_policy`` each (a registered name or a factory, built with their headway, the
        scenario's driver fields and ``mv_kwargs``, exactly as :func:`merge_marl.run_episode`
        builds them), human ramp drivers by ``hv_policy`` (default ``ramp-idm``, with their
        headway and critical gaps), AVs by ``av_policy`` (a registered name or a class, one
        instance per AV; an instance for a single AV; required when AVs are not controlled).
        Every built-in driver is reset with the env's reset seed when its vehicle enters.

        ``roster``: ``"dynamic"`` (default: ``agents`` are the controlled vehicles on the road;
        they join and leave with them) or ``"fixed"`` (for libraries that need a fixed set of
        agents, such as TorchRL and BenchMARL: every possible agent is in ``agents`` from reset
        to the end of the episode; a vehicle not on the road, not yet arrived or gone, has a
        zero observation, reward 0 and ``infos[agent]["active"] == False``, its action is
        ignored, and nobody terminates before the episode ends; every step is one 0.1 s step).

        ``reward``: ``"default"`` or ``"social"`` (each ramp vehicle also pays for the
        deceleration, jerk and hard braking of the MVs it affects; ``social_weights``, a mapping
        of :class:`merge_marl.sim.rewards.SocialWeights` fields, overrides its weights)."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; "
                             f"valid: {self.metadata['render_modes']}")
        self.controlled = check_controlled(controlled)
        if roster not in ROSTERS:
            raise ValueError(f"unknown roster {roster!r}; valid: {list(ROSTERS)}")
        self.roster = roster
        self._fixed = roster == "fixed"
        self._social = reward_vector(reward, social_weights)
        self.reward = reward
        if "av" in self.controlled and av_policy is not None:
            raise ValueError("av_policy drives the AVs inside the env: give it only when 'av' "
                             f"is not in controlled (controlled={self.controlled!r})")
        self.scenario = get_scenario(scenario, **overrides)
        self.inflow = is_inflow(self.scenario)
        n_av = self.scenario.n_av
        if "av" not in self.controlled and av_policy is None and n_av > 0:
            raise ValueError("the AVs are not controlled: give av_policy, the policy that "
                             "drives them inside the env (a registered name such as 'egt')")
        self.render_mode = render_mode
        self._new_av = None if av_policy is None else av_factory(av_policy, n_av)
        self._new_mv = (None if "mv" in self.controlled else
                        mv_factory(mv_policy, dict(mv_kwargs or {})))
        # built-in ``idm`` MVs are driven as one batch (a DriverBank over every MV slot): the
        # same drivers to the bit as one idm policy per MV, in one compiled call a step
        self._bank_kwargs = (dict(mv_kwargs or {}) if self._new_mv is not None
                             and batchable_mvs(mv_policy, mv_kwargs) else None)
        self._bank: DriverBank | None = None
        self._new_hv = None if "hv" in self.controlled else hv_factory(hv_policy)
        self._max_cycles: int | None = None
        self.possible_agents: list[str] = []
        self.max_cycles = max_cycles  # sizes the pool (possible_agents) and the spaces
        self.agents: list[str] = []
        self._acting: list[str] = []  # the controlled vehicles on the road (slot order)
        self._rng = np.random.default_rng()
        self.instance: Any = None
        self.world: World | None = None
        self.av_decision: dict = {}
        self._renderer = None

    # ------------------------------------------------------------------ configuration
    @property
    def max_cycles(self) -> int:
        """The most steps an episode lasts. Setting it (between episodes) re-sizes an inflow
        env's pool: only the vehicles that can arrive within the horizon are its agents."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:
        steps = round(self.scenario.duration_s / road.TS)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {value!r}")
        if self.inflow and getattr(self, "agents", None):
            raise RuntimeError("max_cycles sizes an inflow env's pool: set it between episodes "
                               "(before reset), not while agents are on the road")
        self._max_cycles = steps if value is None else value
        self.horizon = min(self._max_cycles, steps)
        if self.inflow:
            self._sampled = self.scenario.over(self.horizon * road.TS)
            vehicles = self._sampled.agents()
        else:
            self._sampled = self.scenario
            vehicles = ([f"av_{k}" for k in range(self.scenario.n_av)]
                        + [mv_agent(i) for i in range(int(self.scenario.n_mv_max))])
        #: every vehicle's agent id, in slot order
        self._vehicles = vehicles
        self._slot = {a: i for i, a in enumerate(vehicles)}
        self._kind = np.array([KIND_NAMES.index(agent_kind(a)) for a in vehicles], dtype=np.int64)
        self._numbers = np.array([int(a.split("_", 1)[1]) for a in vehicles], dtype=np.int64)
        self._is_ramp = (self._kind != KIND_MV).tolist()
        self._ramp_slots = [i for i, r in enumerate(self._is_ramp) if r]
        #: the MV slots in MV number order (``mv_k`` is the bank's column ``k``)
        self._mv_slots = np.array([self._slot[mv_agent(k)] for k in
                                   range(int(np.count_nonzero(self._kind == KIND_MV)))],
                                  dtype=np.int64)
        agents = [a for a in vehicles if agent_kind(a) in self.controlled]
        if not agents:
            raise ValueError(f"scenario '{self.scenario.name}' has no vehicle of the "
                             f"controlled kinds {self.controlled} within {self.horizon} steps")
        self.possible_agents[:] = agents
        self._ramp_agents = [a for a in agents if self._is_ramp[self._slot[a]]]
        self._possible_set = frozenset(agents)
        n = len(vehicles)
        self.n_slots = n
        self.state_space = spaces.Box(-np.inf, np.inf, (3 + len(STATE_SLOT_FIELDS) * n,),
                                      np.float32)
        ramp = self._kind != KIND_MV
        self._act_low = np.concatenate((np.where(ramp, AV_ACTION_LOW[0], MV_ACTION_LOW[0]),
                                        np.where(ramp, AV_ACTION_LOW[1], MV_ACTION_LOW[1])))
        self._act_high = np.concatenate((np.where(ramp, AV_ACTION_HIGH[0], MV_ACTION_HIGH[0]),
                                         np.where(ramp, AV_ACTION_HIGH[1], MV_ACTION_HIGH[1])))
        self._act_buf = np.zeros(2 * n)
        self._act_out = np.zeros(2 * n)
        # the (1, N) accelerations and lateral speeds the core reads, views of _act_out
        self._act_views = (self._act_out[None, :n], self._act_out[None, n:])
        self._act_clipped = np.zeros(2 * n, dtype=bool)
        self._reward_buf = np.zeros(n)
        self._cands = np.zeros(n, dtype=np.int64)  # the social reward's scratch
        # scratch for the state before a step: accelerations, merged and forced-stop flags
        self._before = (np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        self._no_merge = np.zeros(n, dtype=bool)

    @property
    def vehicles(self) -> list[str]:
        """Every vehicle of an episode by agent id, in slot order (the world's columns; a
        superset of ``possible_agents`` when ``controlled`` leaves some kinds out)."""
        return list(self._vehicles)

    # ------------------------------------------------------------------ spaces
    # Spaces are seeded at creation with the agent's index in possible_agents: an agent that
    # joins mid-episode samples the same actions in two envs (PettingZoo's seed test seeds
    # only the agents present at reset); seed them again for another stream.
    @functools.cache  # noqa: B019 - one env, a bounded pool of agents
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        dim = MV_OBS_DIM if agent_kind(agent) == "mv" else AV_OBS_DIM
        return spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32,
                          seed=self.possible_agents.index(agent))

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        seed = self.possible_agents.index(agent)
        if agent_kind(agent) == "mv":
            return spaces.Box(MV_ACTION_LOW, MV_ACTION_HIGH, dtype=np.float32, seed=seed)
        return spaces.Box(AV_ACTION_LOW, AV_ACTION_HIGH, dtype=np.float32, seed=seed)

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; possible agents: {self.possible_agents}")

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._seed = seed
        self.instance = self._sampled.sample(self._rng)
        self.world = World.empty(1, self.n_slots)
        w = self.world  # row 0's views, made once (a view costs more than a small kernel's work)
        self._row = (w.merged[0], w.forced_stop[0], w.exited[0], w.active[0])
        self._step_arrays = w.step_arrays()
        self._status = (False, False, 0)  # (collided, merge_failed, step) after the last step
        self._observations = observer(w)
        # the step kernel's observation arguments: the world's, and empty ones for a step that
        # observes after its arrivals (in Python, :meth:`_observe`)
        self._obs_world = (w.kind, w.number)
        self._no_obs = (np.empty((1, 0), dtype=np.int64), np.empty(0, dtype=np.int64),
                        np.empty((1, 0, MV_OBS_DIM), dtype=np.float32),
                        np.empty((1, 0, AV_OBS_DIM), dtype=np.float32))
        self._roster_key: list[str] | None = None
        self._drivers: dict[str, Any] = {}
        self._clipped: dict[str, int] = {}  # agent -> clipped steps (only those with any)
        self.av_decision = {}
        # the built-in idm MVs, configured as mv_factory builds each policy
        self._bank = (None if self._bank_kwargs is None else DriverBank.of_instances(
            [self.instance], len(self._mv_slots), self._bank_kwargs))
        if self.inflow:
            self._start_inflow()
        else:
            self.world.load(0, self.instance)
            self._live = self._vehicles[: self.instance.n_av + self.instance.n_mv]
            for agent in self._live:
                self._new_driver(agent)
        self.world.refresh_neighbours()
        if self._fixed:
            self.agents = list(self.possible_agents)
        self._set_live(self._live)
        self._observe(self._live)
        while not self._acting and not self._fixed:  # no agent on the road yet: traffic runs
            if self._advance(self._validated_actions({}))[3]:
                raise RuntimeError(f"no vehicle of the controlled kinds {self.controlled} "
                                   f"entered within the horizon of {self.horizon} steps")
        obs = self._reported_obs(self.agents)
        infos = self._infos(obs, ())
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict[str, Any]):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        actions = self._validated_actions(actions)  # raises before any state change
        if self._fixed:
            return self._fixed_step(actions)
        before, pick = list(self._acting), self._pick  # (the roster may change in _advance)
        _, exited, entered, over = self._advance(actions)
        every = len(self._all_obs) == len(before)  # every observed vehicle is an agent
        obs = self._all_obs if every else {a: self._all_obs[a] for a in before}
        rewards = dict(zip(before, pick(self._reward_buf.tolist()), strict=True))
        while not over and not self._acting:  # no agent on the road: traffic runs on alone
            _, more_exited, more, over = self._advance(self._validated_actions({}))
            exited += more_exited
            entered += [a for a in more if agent_kind(a) in self.controlled]
        new = [a for a in entered if agent_kind(a) in self.controlled]
        reported = before + new
        if new:
            obs = {**obs, **{a: self._all_obs[a] for a in new}}
        infos = self._infos(obs, exited)
        collided, failed, _ = self._status
        terminated = collided or failed
        truncated = over and not terminated
        terminations = dict.fromkeys(reported, terminated)
        truncations = dict.fromkeys(reported, truncated)
        for a in exited:  # left at the exit: terminated, not truncated
            if a in terminations:
                terminations[a], truncations[a] = True, False
        if new:  # an agent that entered this step has earned nothing yet
            rewards = {a: rewards.get(a, 0.0) for a in reported}
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _fixed_step(self, actions: dict[str, Any]):
        """``step`` with the fixed roster: one physical step, every possible agent reported."""
        agents = self.agents
        _, exited, _, over = self._advance(actions)
        obs = self._reported_obs(agents)
        values = self._reward_buf.tolist()
        on = self.world.active[0].tolist()
        rewards = {a: values[self._slot[a]] if on[self._slot[a]] or a in exited else 0.0
                   for a in agents}
        infos = self._infos(obs, exited)
        collided, failed, _ = self._status
        terminated = collided or failed
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, over and not terminated)
        if over:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _reported_obs(self, agents: list[str]) -> dict[str, np.ndarray]:
        """The observations of ``agents``: their vehicles' (a vehicle that left this step: its
        last one), zeros for the fixed roster's absent vehicles."""
        seen = self._all_obs
        if len(self._acting) == len(agents) == len(seen):  # every agent on the road, no other
            return seen
        return {a: seen[a] if a in seen else
                np.zeros(self.observation_space(a).shape, dtype=np.float32) for a in agents}

    def _advance(self, actions: dict[str, Any]) -> tuple[list[str], list[str], list[str], bool]:
        """One physical step with the action vector :meth:`_validated_actions` filled
        (``actions``, every vehicle's, names a non-finite one): rewards into ``_reward_buf``,
        exits, arrivals; returns ``(stepped, exited, entered, over)`` (vehicle ids) and updates
        ``_live`` and ``agents``."""
        gone_flags = self._row[2]
        # with no arrival due after this step, the stepped vehicles' observations come from the
        # same compiled call
        observe = self._fused_observation and not self._arrival_due(self._status[2] + 1)
        if observe:
            roster = self._observed(self._live)
            egos, mv_slots = roster.egos, roster.mv_slots
            mv_out = np.empty((1, mv_slots.shape[0], MV_OBS_DIM), dtype=np.float32)
            av_out = np.empty((1, egos.shape[1], AV_OBS_DIM), dtype=np.float32)
        else:
            egos, mv_slots, mv_out, av_out = self._no_obs
        # clip, World.step, the rewards and the observations in one compiled call (nothing
        # moves on a NaN)
        first, n_clipped, any_exit, collided, failed, step = env_step(
            *self._step_arrays, self._act_buf, self._act_low, self._act_high,
            self._act_clipped, self._act_out, *self._act_views, *self._before,
            self._reward_buf, self._social, self._cands, *self._obs_world, egos, AV_SLOTS,
            V_MIN, mv_slots, mv_out, av_out, observe)
        if first >= 0:
            self._raise_not_finite(actions, self._act_buf)
        if n_clipped:
            flags, n = self._act_clipped, self.n_slots
            for agent in self._acting:
                i = self._slot[agent]
                if flags[i] or flags[n + i]:
                    self._clipped[agent] = self._clipped.get(agent, 0) + 1
        self._status = (collided, failed, step)
        stepped = self._live
        exited, entered = [], []
        if self.inflow:
            if any_exit:
                exited = [a for a in stepped if gone_flags[self._slot[a]]]
            if self._arrival_due(step):
                entered = self._enter_arrivals()
        over = collided or failed or step >= self.horizon
        if over:
            self._set_live([])
        elif exited or entered:
            gone = set(exited)
            self._set_live(sorted((a for a in stepped + entered if a not in gone),
                                  key=self._slot.__getitem__))
        # the agents' (the leaving ones' last) and the built-in drivers' observations
        if observe:
            self._publish(mv_out, av_out)
        else:
            self._observe(stepped + [a for a in entered if a not in stepped] if entered
                          else stepped)
        return stepped, exited, entered, over

    def _set_live(self, live: list[str]) -> None:
        """The vehicles on the road (slot order) and, of them, the acting agents (the dynamic
        roster's ``agents``)."""
        self._live = live
        self._acting = [a for a in live if agent_kind(a) in self.controlled]
        self._agent_set = frozenset(self._acting)
        # per roster: where each agent's action goes and its reward comes from
        slots = [self._slot[a] for a in self._acting]
        self._pick = _picker(slots)
        self._fill_slots = np.array(slots, dtype=np.int64)
        self._fill_fast = True  # (see _fill_agents)
        if self._bank is not None:  # the built-in MVs on the road: their slots and columns
            cols = np.array([self._numbers[self._slot[a]] for a in live
                             if agent_kind(a) == "mv"], dtype=np.int64)
            self._bank_live = (self._mv_slots[cols], cols)
        if not self._fixed:
            self.agents = self._acting

    # ------------------------------------------------------------------ traffic
    def _start_inflow(self) -> None:
        inst = self.instance
        self._arrivals = start_row(self.world, 0, inst, self.scenario,
                                   [self._slot[a] for a in inst.ramp_agents])
        self._live = self._vehicles[:inst.n_initial]
        for agent in self._live:
            self._new_driver(agent)
        self._next_arrival = self._arrivals.next_due

    def _arrival_due(self, step: int) -> bool:
        """Whether an arrival is due by step ``step`` (never on a road without inflow)."""
        return self.inflow and step * road.TS + 1e-9 >= self._next_arrival

    def _enter_arrivals(self) -> list[str]:
        """Insert every arrival due by now (:func:`merge_marl.sim.traffic_row.enter_due`), main
        road and ramp alike; return the agent ids that entered, in slot order."""
        slots = enter_due(self.world, 0, self._arrivals, self.instance, self._kind,
                          self._numbers)
        self._next_arrival = self._arrivals.next_due
        entered = [self._vehicles[i] for i in slots]
        if entered:
            self.world.refresh_neighbours()
        for agent in entered:
            self._new_driver(agent)
        return sorted(entered, key=self._slot.__getitem__)

    def _new_driver(self, agent: str) -> None:
        """Build and reset the built-in driver of a vehicle that is not an agent."""
        if agent_kind(agent) in self.controlled:
            return
        if self._bank is not None and agent_kind(agent) == "mv":
            self._bank.start((0, int(self._numbers[self._slot[agent]])))  # its column, afresh
            return
        driver = build_driver(agent, self.instance, self._new_av, self._new_mv, self._new_hv)
        driver.reset(agent, self._seed)
        self._drivers[agent] = driver

    @property
    def mv_omega(self) -> np.ndarray | None:
        """The style each built-in ``idm`` MV drives with (``mv_k``'s at ``k``), or None when
        the MVs are agents or another policy drives them."""
        return None if self._bank is None else self._bank.drivers.omega[0].copy()

    # ------------------------------------------------------------------ actions
    def _validated_actions(self, actions: dict[str, Any]) -> dict[str, Any]:
        """Check ``actions`` (a ValueError naming a bad key or agent), write them and the
        built-in drivers' into the flat action vector ``_act_buf``; return every vehicle's
        action by id (what :meth:`_advance` names a non-finite value from)."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict keyed by agent id, got "
                             f"{type(actions).__name__}")
        live = self._agent_set
        if actions.keys() != live:  # (the common case, one set comparison, needs no lists)
            unknown = [a for a in actions if a not in live]
            if unknown and self._fixed:  # an absent vehicle's action is ignored
                unknown = [a for a in unknown if a not in self._possible_set]
                actions = {a: x for a, x in actions.items() if a in live}
            if unknown:
                raise ValueError(f"unknown agent key(s) {unknown} in actions; live agents: "
                                 f"{self.agents}")
            missing = [a for a in self._acting if a not in actions]
            if missing:
                raise ValueError(f"missing action for agent(s) {missing}")
        # one flat vector [accelerations per slot, lateral speeds per slot], checked and
        # clipped in one call (an inactive slot's entries are finite and ignored by the core)
        buf = self._act_buf
        self._fill_agents(buf, actions)
        drivers = [a for a in self._live if a in self._drivers] if self._drivers else ()
        # name the agent before a built-in driver moves on (the agents' values only, so far)
        if (drivers or self._bank is not None) and not np.isfinite(buf).all():
            self._raise_not_finite(actions, buf)
        if self._bank is not None:
            with np.errstate(all="ignore"):  # the columns of MVs not on the road: ignored
                accel, lateral = self._bank.act(self._mv_obs)
            slots, cols = self._bank_live
            buf[slots] = accel[0, cols]
            buf[self.n_slots + slots] = lateral[0, cols]
        if drivers:
            driven = {agent: self._drivers[agent].act(self._all_obs[agent])
                      for agent in drivers}
            av = next((a for a in drivers if agent_kind(a) == "av"), None)
            if av is not None:
                self.av_decision = getattr(self._drivers[av], "last_decision", None) or {}
            self._fill(buf, driven, drivers)
            actions = {**actions, **driven}
        return actions

    def _fill_agents(self, buf: np.ndarray, actions: dict[str, Any]) -> None:
        """Write the acting agents' actions into the flat action vector: in one conversion when
        every one is two floats (the common case), else agent by agent (:meth:`_fill`)."""
        agents = self._acting
        if self._fill_fast:
            try:  # a dict built in the roster's order (the usual comprehension): its values
                values = np.array(list(actions.values()) if list(actions) == agents else
                                  [actions[a] for a in agents])
            except (TypeError, ValueError):  # ragged or not numeric: the per-agent path
                values = None
            if values is not None and values.shape == (len(agents), 2) and \
                    values.dtype.kind == "f":
                scatter_actions(buf, self._fill_slots, values)
                return
            self._fill_fast = False  # (e.g. MVs giving one value: not tried again this roster)
        self._fill(buf, actions, agents)

    def _fill(self, buf: np.ndarray, actions: dict[str, Any], agents: list[str]) -> None:
        """Write the actions of ``agents`` into the flat action vector (a ValueError naming an
        agent whose action has the wrong size)."""
        n = self.n_slots
        for agent in agents:
            values = _as_floats(agent, actions[agent])
            i = self._slot[agent]
            # [accel, lateral speed]; an MV may give its acceleration alone (no lane change)
            if len(values) == 2:
                buf[n + i] = values[1]
            elif len(values) == 1 and not self._is_ramp[i]:
                buf[n + i] = 0.0
            else:
                raise ValueError(f"action for agent {agent!r} must have 2 values [acceleration,"
                                 f" lateral speed]{'' if self._is_ramp[i] else ' (or 1)'}, got "
                                 f"{len(values)}")
            buf[i] = values[0]

    def _raise_not_finite(self, actions: dict[str, Any], buf: np.ndarray) -> None:
        bad = int(np.flatnonzero(~np.isfinite(buf))[0]) % self.n_slots
        agent = self._vehicles[bad]
        given = actions[agent] if agent in actions else [buf[bad], buf[self.n_slots + bad]]
        raise ValueError(f"action for agent {agent!r} is not finite: "
                         f"{_as_floats(agent, given)}")

    # ------------------------------------------------------------------ observations
    def _observe(self, vehicles: list[str]) -> None:
        """Compute the observations of ``vehicles`` into ``_all_obs`` (the agents' and the
        built-in drivers'; a vehicle that has left gets its last one)."""
        roster = self._observed(vehicles)
        # only the observed MVs' rows (an inflow world has a slot for every vehicle)
        self._publish(*self._observations(roster.egos, np.float32, roster.mv_slots))

    def _observed(self, vehicles: list[str]) -> _Observed:
        """Who an observation of ``vehicles`` serves (:class:`_Observed`), kept while the list
        is the same."""
        if vehicles is not self._roster_key and (  # who is observed changed: the slot lists
                self._roster_key is None or vehicles != self._roster_key):
            slots = [self._slot[a] for a in vehicles]
            kinds = [int(self._kind[i]) for i in slots]
            mvs = [a for a, k in zip(vehicles, kinds, strict=True) if k == KIND_MV]
            mv_slots = np.array([i for i, k in zip(slots, kinds, strict=True) if k == KIND_MV],
                                dtype=np.int64)
            if self._bank is not None:  # the bank's MVs are no agents: every MV column, no ids
                mvs, mv_slots = [], self._mv_slots
            ramp = [a for a, k in zip(vehicles, kinds, strict=True) if k != KIND_MV]
            egos = np.array([[self._slot[a] for a in ramp]], dtype=np.int64)
            self._roster_key, self._roster = vehicles, _Observed(mvs, mv_slots, ramp, egos)
        return self._roster

    def _publish(self, mv: np.ndarray, av: np.ndarray) -> None:
        """``_all_obs`` from the observation arrays of the current roster (:meth:`_observed`):
        one row view per observed vehicle."""
        mvs, ramp = self._roster.mvs, self._roster.ramp
        obs: dict[str, np.ndarray] = {}
        if self._bank is not None:
            self._mv_obs = mv  # (1, M, MV_OBS_DIM): what the bank's drivers see now
        if mvs:
            mv = mv[0]
            for q, a in enumerate(mvs):
                obs[a] = mv[q]
        if ramp:
            av = av[0]
            for k, a in enumerate(ramp):
                obs[a] = av[k]
        self._all_obs = obs

    def _infos(self, obs: dict[str, np.ndarray], exited) -> dict[str, dict]:
        merged_row, forced_row, exited_row, active_row = self._row
        merged = merged_row.tolist()
        forced = forced_row.tolist()
        on = active_row.tolist()
        gone = exited_row.tolist() if self.inflow else None
        # every ramp vehicle on the road or gone has merged (Table II: every slot is on it)
        all_merged = True
        for i in self._ramp_slots:
            if not merged[i] and (gone is None or on[i] or gone[i]):
                all_merged = False
                break
        collided, failed, step = self._status
        base = {"collision": collided, "merge_failed": failed, "step": step,
                "all_merged": all_merged, "exited": False, "merged": all_merged}
        slot = self._slot
        template = {**base, "active": True, "clipped": 0}
        out = {a: template.copy() for a in obs}  # (a copy is cheaper than building the dict)
        if exited or self._fixed:  # the dynamic roster reports a vehicle off the road only
            for a, info in out.items():  # in the step it leaves
                if not on[slot[a]]:
                    info["active"] = False
        for a, count in self._clipped.items():
            if a in out:
                out[a]["clipped"] = count
        # the ramp agents reported: the fixed roster's (every one), or observed ones
        for a in self._ramp_agents if self._fixed else self._roster.ramp:
            info = out.get(a)
            if info is not None:  # the fixed roster's vehicle that has not arrived: not merged
                i = slot[a]
                arrived = gone is None or on[i] or gone[i]
                info["merged"] = merged[i] and arrived
                info["forced_stop"] = forced[i] and arrived
        for a in exited:
            if a in out:
                out[a]["exited"] = True
        return out

    def state(self) -> np.ndarray:
        """Global state, fixed size (``state_space``): ``[t (s), collided, merge_failed]`` then
        per vehicle slot (slot order = the pool's, ``STATE_SLOT_FIELDS``) ``[active, kind (0 MV,
        1 AV, 2 human ramp driver), s, v, a, y (lateral position, m), vy, merged, lane (the
        main lane its centre is in, 0 = rightmost; -1 on the ramp or off the road)]``; a slot
        whose vehicle has not entered or has left has ``active = 0``."""
        if self.world is None:
            raise RuntimeError("call reset() before state()")
        w = self.world
        per_slot = np.stack([w.active[0], w.kind[0], w.s[0], w.v[0], w.a[0], w.y[0], w.vy[0],
                             w.merged[0], w.lane[0]], axis=1).reshape(-1)
        head = [w.step_count[0] * road.TS, w.collided[0], w.merge_failed[0]]
        return np.concatenate((head, per_slot)).astype(np.float32)

    def set_av_decision(self, decision: dict) -> None:
        """Tell the renderer what the AV's policy decided (its ``last_decision``)."""
        self.av_decision = decision or {}  # read only by the renderer: no copy per step

    def render(self):
        if self.render_mode is None:
            import gymnasium
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode="
                                  "'rgb_array' or 'human' to the env")
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        from merge_marl.envs.rendering import Renderer  # matplotlib only when rendering
        if self._renderer is None:
            self._renderer = Renderer()
        frame = self._renderer.frame(self.world, self.instance, self.av_decision)
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(scenario: str | AnyScenario | dict = "S1", max_cycles: int | None = None,
                 render_mode: str | None = None, **overrides: Any) -> MergeParallelEnv:
    """The parallel env (see :class:`MergeParallelEnv`)."""
    return MergeParallelEnv(scenario, max_cycles=max_cycles, render_mode=render_mode, **overrides)


def raw_env(scenario: str | AnyScenario | dict = "S1", max_cycles: int | None = None,
            render_mode: str | None = None, **overrides: Any):
    """The AEC form without PettingZoo's order-enforcing wrapper."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper
    return parallel_to_aec_wrapper(parallel_env(scenario, max_cycles, render_mode, **overrides))


def env(scenario: str | AnyScenario | dict = "S1", max_cycles: int | None = None,
        render_mode: str | None = None, **overrides: Any):
    """The AEC form (``pettingzoo.utils.parallel_to_aec``), for PettingZoo's AEC test suite."""
    from pettingzoo.utils import parallel_to_aec
    return parallel_to_aec(parallel_env(scenario, max_cycles, render_mode, **overrides))
