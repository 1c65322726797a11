"""The PettingZoo parallel env of the on-ramp merge: :class:`MergeParallelEnv` and its factories.

Users import the versioned module, :mod:`merge_marl.merge_v1` (or ``merge_marl.parallel_env``,
always the newest); its docstring is the env's specification (spaces, dynamics, rewards,
arguments, version history). The physics is the batched core of :mod:`merge_marl.sim` with one
row (``B = 1``).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from merge_marl.envs.actions import (
    AV_ACTION_HIGH,
    AV_ACTION_LOW,
    MV_ACTION_HIGH,
    MV_ACTION_LOW,
    clip_actions,
)
from merge_marl.envs.drivers import agent_kind, check_controlled, mv_factory
from merge_marl.registry import Policy, make_policy
from merge_marl.sim import road
from merge_marl.sim.observation import (
    AV_OBS_DIM,
    MV_OBS_DIM,
    ObsView,
    av_observations,
    mv_observations,
)
from merge_marl.sim.rewards import agent_rewards
from merge_marl.sim.scenario import AnyScenario, ScenarioInstance, get_scenario
from merge_marl.sim.world import World

#: Bound (m, m/s, m/s^2) of every observation entry; positions stay far inside it.
OBS_BOUND = 1.0e5



def _as_floats(agent: str, action: Any) -> list[float]:
    """The action as a flat list of Python floats, or a ValueError naming the agent."""
    if isinstance(action, np.ndarray) and action.ndim == 1 and action.dtype.kind == "f":
        return action.tolist()  # the common case, without a conversion round trip
    try:
        return np.asarray(action, dtype=np.float64).reshape(-1).tolist()
    except (TypeError, ValueError):
        raise ValueError(f"action for agent {agent!r} is not numeric: {action!r}") from None


def mv_agent(i: int) -> str:
    """Agent id of the i-th MV (``mv_0`` = the paper's MV1, the rearmost)."""
    return f"mv_{i}"


class MergeParallelEnv(ParallelEnv):
    """PettingZoo parallel env of the on-ramp merge; the spec is :mod:`merge_marl.merge_v1`'s
    docstring."""

    metadata = {  # noqa: RUF012 - PettingZoo convention
        "name": "merge_v1",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(self, scenario: str | AnyScenario | dict = "S1", max_cycles: int = 300,
                 render_mode: str | None = None, controlled: tuple[str, ...] = ("av", "mv"),
                 av_policy: str | Policy | None = None, mv_policy: str | Any = "idm",
                 mv_kwargs: dict | None = None, **overrides: Any) -> None:
        """``scenario``: a preset name (``S1``, ``S2``, ``S3``, ``random``), a ``.toml``/``.json``
        path, a mapping of fields or a scenario object; ``overrides`` replace scenario fields
        (e.g. ``duration_s=20``); ``max_cycles`` caps the episode length in steps.

        ``controlled``: the vehicle kinds that are agents (``"av"``, ``"mv"``; default both).
        The others are driven inside the env by their built-in policies, exactly as
        :func:`merge_marl.run_episode` drives them: MVs by one ``mv_policy`` each (a registered
        name or a factory, built with their headway, the scenario's driver fields and
        ``mv_kwargs``), the AV by ``av_policy`` (a registered name or an instance; required when
        the AV is not controlled). Every built-in driver is reset with the env's reset seed."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; "
                             f"valid: {self.metadata['render_modes']}")
        if not isinstance(max_cycles, int) or max_cycles < 1:
            raise ValueError(f"max_cycles must be a positive integer, got {max_cycles!r}")
        self.controlled = check_controlled(controlled)
        if "av" in self.controlled and av_policy is not None:
            raise ValueError("av_policy drives the AV inside the env: give it only when 'av' is "
                             f"not in controlled (controlled={self.controlled!r})")
        if "av" not in self.controlled and av_policy is None:
            raise ValueError("the AV is not controlled: give av_policy, the policy that drives "
                             "it inside the env (a registered name such as 'egt')")
        self.scenario = get_scenario(scenario, **overrides)
        self.max_cycles = max_cycles
        self.render_mode = render_mode
        self.n_mv_max = int(self.scenario.n_mv_max)
        #: every vehicle's agent id, vehicle index order (the AV first)
        self._vehicles = ["av_0"] + [mv_agent(i) for i in range(self.n_mv_max)]
        self._index = {a: i for i, a in enumerate(self._vehicles)}
        self.possible_agents = [a for a in self._vehicles if agent_kind(a) in self.controlled]
        self._av_driver = (None if av_policy is None else
                           make_policy(av_policy) if isinstance(av_policy, str) else av_policy)
        self._new_mv = (None if "mv" in self.controlled else
                        mv_factory(mv_policy, dict(mv_kwargs or {})))
        self._drivers: dict[str, Any] = {}
        self._all_obs: dict[str, np.ndarray] = {}
        self.agents: list[str] = []
        self._rng = np.random.default_rng()
        self.instance: ScenarioInstance | None = None
        self.world: World | None = None
        self.av_decision: dict = {}
        self._renderer = None
        n = 1 + self.n_mv_max
        self.state_space = spaces.Box(-np.inf, np.inf, (1 + 4 * n + 5,), np.float32)
        # the flat action vector of _validated_actions: [AV accel, MV accels, AV lateral speed]
        self._act_low = np.concatenate(([AV_ACTION_LOW[0]], np.full(n - 1, MV_ACTION_LOW[0]),
                                        [AV_ACTION_LOW[1]])).astype(np.float64)
        self._act_high = np.concatenate(([AV_ACTION_HIGH[0]], np.full(n - 1, MV_ACTION_HIGH[0]),
                                         [AV_ACTION_HIGH[1]])).astype(np.float64)
        self._act_buf = np.zeros(n + 1)
        self._act_out = np.zeros(n + 1)
        self._act_clipped = np.zeros(n + 1, dtype=bool)
        self._reward_buf = np.zeros(n)

    # ------------------------------------------------------------------ spaces
    @functools.cache  # noqa: B019 - one env, a handful of agents
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        dim = AV_OBS_DIM if agent == "av_0" else MV_OBS_DIM
        return spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        if agent == "av_0":
            return spaces.Box(AV_ACTION_LOW, AV_ACTION_HIGH, dtype=np.float32)
        return spaces.Box(MV_ACTION_LOW, MV_ACTION_HIGH, dtype=np.float32)

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; possible agents: {self.possible_agents}")

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.instance = self.scenario.sample(self._rng)
        self.world = World.from_instances([self.instance], n_slots=1 + self.n_mv_max)
        self._live = self._vehicles[: 1 + self.instance.n_mv]
        self.agents = [a for a in self._live if agent_kind(a) in self.controlled]
        self._agent_slots = [(a, self._index[a]) for a in self.agents]
        self.horizon = min(self.max_cycles, round(self.instance.duration_s / road.TS))
        self._clipped = dict.fromkeys(self.agents, 0)
        self._act_buf[:] = 0.0  # padding slots of a smaller layout stay 0
        self.av_decision = {}
        self._reset_drivers(seed)
        obs = self._observations()
        infos = self._infos(obs)
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict[str, Any]):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        accel, lateral = self._validated_actions(actions)  # raises before any state change
        w = self.world
        a_before = w.a[0].copy()
        merged_before = bool(w.merged[0])
        w.step(accel, lateral)
        merged = bool(w.merged[0])
        agent_rewards(w.v[0], w.a[0], a_before, w.crashed[0], merged and not merged_before,
                      bool(w.merge_failed[0]), len(self._live), self._reward_buf)

        terminated = bool(w.done()[0])
        truncated = not terminated and int(w.step_count[0]) >= self.horizon
        obs = self._observations()
        infos = self._infos(obs)
        values = self._reward_buf.tolist()
        rewards = {a: values[i] for a, i in self._agent_slots}
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _reset_drivers(self, seed: int | None) -> None:
        """The built-in drivers of the vehicles that are not agents, reset with ``seed``."""
        self._drivers = {}
        if self._av_driver is not None:
            self._drivers["av_0"] = self._av_driver
        if self._new_mv is not None:
            for agent, h in zip(self._live[1:], self.instance.headway, strict=True):
                self._drivers[agent] = self._new_mv(float(h), self.instance)
        for agent, driver in self._drivers.items():
            driver.reset(agent, seed)

    def _validated_actions(self, actions: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict keyed by agent id, got "
                             f"{type(actions).__name__}")
        unknown = [a for a in actions if a not in self._clipped]
        if unknown:
            raise ValueError(f"unknown agent key(s) {unknown} in actions; live agents: "
                             f"{self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing action for agent(s) {missing}")
        # one flat vector [AV accel, MV accels (padding: 0), AV lateral speed], checked and
        # clipped in one call; accel and lateral speed are views of the result
        buf = self._act_buf
        self._fill(buf, actions, self._agent_slots)
        if self._drivers:
            if not np.isfinite(buf).all():  # name the agent before a built-in driver moves on
                self._raise_not_finite(actions, buf)
            # the built-in drivers act on their current observations
            driven = {agent: driver.act(self._all_obs[agent])
                      for agent, driver in self._drivers.items()}
            if self._av_driver is not None:
                self.av_decision = getattr(self._av_driver, "last_decision", None) or {}
            self._fill(buf, driven, [(a, self._index[a]) for a in driven])
            actions = {**actions, **driven}
        first, n_clipped = clip_actions(buf, self._act_low, self._act_high, self._act_out,
                                        self._act_clipped)
        if first >= 0:
            self._raise_not_finite(actions, buf)
        if n_clipped:
            flags = self._act_clipped
            for agent, i in self._agent_slots:
                if flags[i] or (i == 0 and flags[-1]):
                    self._clipped[agent] += 1
        out = self._act_out
        return out[None, :-1], out[-1:]

    def _fill(self, buf: np.ndarray, actions: dict[str, Any],
              slots: list[tuple[str, int]]) -> None:
        """Write the actions of ``slots`` (agent, vehicle index) into the flat action vector (a
        ValueError naming an agent whose action has the wrong size)."""
        for agent, i in slots:
            values = _as_floats(agent, actions[agent])
            dim = 2 if i == 0 else 1
            if len(values) != dim:
                raise ValueError(f"action for agent {agent!r} must have {dim} "
                                 f"value(s), got {len(values)}")
            buf[i] = values[0]
            if i == 0:
                buf[-1] = values[1]

    def _raise_not_finite(self, actions: dict[str, Any], buf: np.ndarray) -> None:
        bad = int(np.flatnonzero(~np.isfinite(buf))[0])
        agent = self._vehicles[0 if bad == len(buf) - 1 else bad]
        raise ValueError(f"action for agent {agent!r} is not finite: "
                         f"{_as_floats(agent, actions[agent])}")

    def _observations(self) -> dict[str, np.ndarray]:
        """The agents' observations; every live vehicle's is kept for the built-in drivers."""
        w = self.world
        obs = {"av_0": av_observations(w, np.float32)[0]}
        mv = mv_observations(w, np.float32)[0]
        obs.update(zip(self._live[1:], mv, strict=False))
        self._all_obs = obs
        if len(self.agents) == len(self._live):
            return obs
        return {a: obs[a] for a in self.agents}

    def _infos(self, obs: dict[str, np.ndarray]) -> dict[str, dict]:
        w = self.world
        events = {"collision": bool(w.collided[0]), "merged": bool(w.merged[0]),
                  "merge_failed": bool(w.merge_failed[0]), "step": int(w.step_count[0])}
        return {a: {"view": ObsView(a, obs[a]), "clipped": self._clipped[a], **events}
                for a in obs}

    def state(self) -> np.ndarray:
        """Global state: ``[t (s)]`` + per vehicle slot ``[active, s, v, a]`` (AV first) +
        ``[y, vy, merged, collided, merge_failed]``."""
        if self.world is None:
            raise RuntimeError("call reset() before state()")
        w = self.world
        per_vehicle = np.stack([w.active[0], w.s[0], w.v[0], w.a[0]], axis=1).reshape(-1)
        tail = [w.y[0], w.vy[0], w.merged[0], w.collided[0], w.merge_failed[0]]
        return np.concatenate(([w.step_count[0] * road.TS], per_vehicle, tail)).astype(np.float32)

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


def parallel_env(scenario: str | AnyScenario | dict = "S1", max_cycles: int = 300,
                 render_mode: str | None = None, **overrides: Any) -> MergeParallelEnv:
    """The parallel env (see :class:`MergeParallelEnv`)."""
    return MergeParallelEnv(scenario, max_cycles=max_cycles, render_mode=render_mode, **overrides)


def raw_env(scenario: str | AnyScenario | dict = "S1", max_cycles: int = 300,
            render_mode: str | None = None, **overrides: Any):
    """The AEC form without PettingZoo's order-enforcing wrapper."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper
    return parallel_to_aec_wrapper(parallel_env(scenario, max_cycles, render_mode, **overrides))


def env(scenario: str | AnyScenario | dict = "S1", max_cycles: int = 300,
        render_mode: str | None = None, **overrides: Any):
    """The AEC form (``pettingzoo.utils.parallel_to_aec``), for PettingZoo's AEC test suite."""
    from pettingzoo.utils import parallel_to_aec
    return parallel_to_aec(parallel_env(scenario, max_cycles, render_mode, **overrides))
