"""Run one recorded, scored episode: :func:`run_episode` -> :class:`Episode`.

The AV is driven by ``av_policy`` (a registered name or an instance); every MV by its own
instance of ``mv_policy`` built with that MV's IDM time headway from the scenario instance
(``env.instance.headway``). The trajectory's ``omega_true`` is each MV policy's ``omega`` when it
has one (so an ``omega`` override in ``mv_kwargs`` is the recorded truth), else the scenario's
``omega(T)``. The AV never sees the styles: it gets its observation only. Every
policy is reset with ``(agent, seed)``. Each step the AV's ``last_decision`` (when it has one) is
handed to the env for rendering and recorded; its ``act`` is timed with ``time.perf_counter``
and the latency kept apart from the physics.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from merge_marl.envs.drivers import av_factory, batchable_mvs, mv_factory
from merge_marl.envs.parallel import parallel_env
from merge_marl.eval import metrics
from merge_marl.eval.trajectory import Episode, Recorder
from merge_marl.registry import Policy, policy_name
from merge_marl.sim import road
from merge_marl.sim.scenario import AnyScenario

#: Where the counterfactual parks the merging vehicle of a Table II or random scenario (m up
#: the ramp: the scenarios' limit), braking to a standstill at once, so that it never arrives.
COUNTERFACTUAL_DISTANCE = 2000.0


class _Parked:
    """The counterfactual's AV: brakes to a standstill far up the ramp and stays there."""

    role = "av"

    def reset(self, agent: str, seed: int | None = None) -> None:
        pass

    def act(self, obs: Any) -> np.ndarray:
        return np.array([road.A_MIN, 0.0], dtype=np.float32)


def run_counterfactual(scenario: str | AnyScenario | dict, seed: int | None,
                       mv_policy: str | Callable[..., Policy] = "idm",
                       mv_kwargs: dict | None = None, **overrides: Any) -> Episode:
    """The episode of ``seed`` without its merging vehicles: the same main-road vehicles, with
    the same initial states, styles and drivers, and nothing on the ramp that reaches them.

    Table II and random: the AV parked ``COUNTERFACTUAL_DISTANCE`` m up the ramp (the random
    family draws the AV's distance last, so the MVs' draws are unchanged); inflow: no ramp
    arrivals (``ramp_flow = 0``; the main road and its arrivals are drawn first). Used for
    the merge-induced hard-braking count (:mod:`merge_marl.eval.braking`)."""
    from merge_marl.sim.scenario import RandomScenario, get_scenario, is_inflow

    sc = get_scenario(scenario, **overrides)
    if is_inflow(sc):
        fields = {"ramp_flow": 0.0}
    elif isinstance(sc, RandomScenario):
        fields = {"av_distance_range": (COUNTERFACTUAL_DISTANCE, COUNTERFACTUAL_DISTANCE)}
    else:
        fields = {"av_distance": COUNTERFACTUAL_DISTANCE}
    return run_episode(dataclasses.replace(sc, **fields), _Parked(), seed, mv_policy=mv_policy,
                       mv_kwargs=mv_kwargs)


def run_episode(scenario: str | AnyScenario | dict, av_policy: str | Policy, seed: int | None,
                mv_policy: str | Callable[..., Policy] = "idm", av_kwargs: dict | None = None,
                mv_kwargs: dict | None = None,
                on_step: Callable[[Any], None] | None = None, counterfactual: bool = False,
                **overrides: Any) -> Episode:
    """Run one episode of ``scenario`` and return its trajectory and metrics.

    ``av_policy``: a registered name or a policy class (built with ``av_kwargs``), or an
    instance (used as is).
    ``mv_policy``: a registered name or a factory, called once per MV as
    ``factory(headway=T_i, **mv_kwargs)``. ``seed`` seeds the env's reset and every policy's
    reset. ``overrides`` go to :func:`merge_marl.parallel_env` (scenario fields such as
    ``duration_s``, or ``max_cycles``, or ``render_mode``). ``on_step(env)``, when given, is
    called after the reset and after every step (e.g. to collect rendered frames).
    ``counterfactual``: also simulate the same seed without the merging vehicles
    (:func:`run_counterfactual`) for the ``merge_induced_hard_brakes`` metric (NaN without it).

    Table II with several AVs (``n_av=k``): every AV its own ``av_policy`` instance; the
    trajectory has every vehicle's lateral position and lane occupancy, the AV metrics and the
    recorded decisions are ``av_0``'s, the latency the AVs' mean ``act`` time. An inflow
    scenario runs :func:`merge_marl.eval.traffic_episode.run_traffic_episode` (every AV its own
    ``av_policy`` instance, human ramp drivers ``ramp-idm``; its trajectory is the traffic form
    and its metrics the traffic metrics). Both record through
    :class:`merge_marl.eval.trajectory.Recorder`.
    """
    from merge_marl.sim.scenario import get_scenario, is_inflow

    if is_inflow(get_scenario(scenario)):  # several AVs and human ramp drivers, in traffic
        from merge_marl.eval.traffic_episode import run_traffic_episode
        ep = run_traffic_episode(scenario, av_policy, seed, mv_policy=mv_policy,
                                 av_kwargs=av_kwargs, mv_kwargs=mv_kwargs, on_step=on_step,
                                 **overrides)
        return _with_counterfactual(ep, scenario, seed, mv_policy, mv_kwargs, overrides) \
            if counterfactual else ep
    mv_kwargs = dict(mv_kwargs or {})
    # idm MVs are driven inside the env, as one batch (the same drivers to the bit, faster);
    # any other MV policy, one instance per MV, here
    batched = batchable_mvs(mv_policy, mv_kwargs)
    env = (parallel_env(scenario, controlled=("av",), mv_policy=mv_policy, mv_kwargs=mv_kwargs,
                        **overrides) if batched else parallel_env(scenario, **overrides))
    n_av = env.scenario.n_av
    new_av = av_factory(av_policy, n_av, av_kwargs)  # checks av_kwargs and the name
    new_mv = mv_factory(mv_policy, mv_kwargs)
    obs, _ = env.reset(seed=seed)
    inst = env.instance
    agents = env.vehicles[:n_av + inst.n_mv]  # every vehicle of the episode, slot order
    avs = {agent: new_av(env.scenario) for agent in agents[:n_av]}  # one instance per AV
    mvs = {} if batched else {agent: new_mv(float(h), inst)
                              for agent, h in zip(agents[n_av:], inst.headway, strict=True)}
    for agent, policy in (avs | mvs).items():
        policy.reset(agent, seed)

    if on_step is not None:
        on_step(env)
    av = avs["av_0"]
    has_decision = hasattr(av, "last_decision")
    recorder = Recorder(agents, env.horizon, world=env.world)
    record = recorder.record_step
    clock = time.perf_counter
    others = [(agent, policy) for agent, policy in avs.items() if agent != "av_0"]
    while env.agents:
        t0 = clock()
        av_action = av.act(obs["av_0"])
        elapsed = clock() - t0
        decision = av.last_decision if has_decision else None
        if has_decision:
            env.set_av_decision(decision)
        actions = {agent: policy.act(obs[agent]) for agent, policy in mvs.items()}
        actions["av_0"] = av_action
        if others:  # several AVs: each its own instance; the latency is their mean
            for agent, policy in others:
                t0 = clock()
                actions[agent] = policy.act(obs[agent])
                elapsed += clock() - t0
            elapsed /= n_av
        obs, _, _, _, _ = env.step(actions)
        record(env.world, decision, elapsed)
        if on_step is not None:
            on_step(env)

    # the style each MV actually drives with (an ``omega`` override in mv_kwargs included)
    omega = (env.mv_omega[:inst.n_mv].tolist() if batched else
             [float(getattr(p, "omega", w)) for p, w in zip(mvs.values(), inst.omega, strict=True)])
    traj = recorder.finish(env.world, scenario=inst.name, seed=seed, omega_true=omega,
                           headway=inst.headway, conv_length=inst.conv_length,
                           av_policy=policy_name(av_policy), mv_policy=policy_name(mv_policy))
    env.close()
    ep = Episode(trajectory=traj, metrics=metrics.compute(traj))
    return _with_counterfactual(ep, scenario, seed, mv_policy, mv_kwargs, overrides) \
        if counterfactual else ep


def _with_counterfactual(ep: Episode, scenario: Any, seed: int | None, mv_policy: Any,
                         mv_kwargs: dict | None, overrides: dict[str, Any]) -> Episode:
    """``ep`` with its ``merge_induced_hard_brakes`` from the counterfactual of its seed."""
    scenario_fields = {k: v for k, v in overrides.items() if k not in ("max_cycles",
                                                                         "render_mode")}
    cf = run_counterfactual(scenario, seed, mv_policy, mv_kwargs, **scenario_fields)
    ep.metrics["merge_induced_hard_brakes"] = metrics.merge_induced_hard_brakes(
        ep.trajectory, cf.trajectory)
    return ep
