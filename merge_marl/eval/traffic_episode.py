"""Run one recorded, scored inflow episode: :func:`run_traffic_episode` -> ``Episode``.

The inflow family's counterpart of :func:`merge_marl.eval.episode.run_episode` (which calls it
for an inflow scenario). Every vehicle is an agent of the PettingZoo env, driven here by its own
policy instance, built when the vehicle enters: each AV (``av_k``) by ``av_policy``, each MV by
``mv_policy`` (its headway, the scenario's driver fields, ``mv_kwargs``), each human ramp driver
(``hv_k``) by ``hv_policy`` (its headway and critical gaps); exactly the factories the env's
``controlled`` option uses, so a built-in driver and this loop's drive a vehicle identically.
Each policy is reset with ``(agent, seed)`` when its vehicle enters.

Recorded (:class:`merge_marl.eval.trajectory.Trajectory`, traffic form): every row of the
episode, every vehicle in slot order, NaN outside its lifetime; the decision records of
``av_0`` (the first AV to arrive); ``decision_ms`` per row, the mean wall time of the AVs'
``act`` on that row's observations (NaN where no AV acted); in ``extra``: every AV's
opponents and its last ``omega_hat`` (for the per-AV style error), the AVs' solver failures,
the forced stops and the exit position.

Metrics (:func:`traffic_metrics`, keys :data:`TRAFFIC_EPISODE_METRICS`): the traffic metrics
of :mod:`merge_marl.eval.traffic`, the episode's collision, MV comfort and TTC exposure (the
suite's functions on the traffic form), per-AV outcomes aggregated over the episode's AVs
(``all_avs_merged`` and ``av_merge_rate`` over the AVs that reached the convergence area,
``style_error`` the mean of the AVs' own style errors), ``forced_stops``, the AVs' solver
failures and decision latency, the lane metrics (:mod:`merge_marl.eval.lanes`) and the
throughput per lane (NaN for lanes the road does not have).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from merge_marl.envs.drivers import (
    agent_kind,
    av_factory,
    batchable_mvs,
    build_driver,
    hv_factory,
    mv_factory,
)
from merge_marl.envs.parallel import parallel_env
from merge_marl.eval import lanes, metrics, traffic
from merge_marl.eval.trajectory import Episode, Recorder, Trajectory
from merge_marl.registry import Policy, policy_name
from merge_marl.sim import road

NAN = float("nan")


def run_traffic_episode(scenario: Any, av_policy: str | Policy | type, seed: int | None,
                        mv_policy: str | Callable[..., Policy] = "idm",
                        av_kwargs: dict | None = None, mv_kwargs: dict | None = None,
                        hv_policy: str | Callable[..., Policy] = "ramp-idm",
                        on_step: Callable[[Any], None] | None = None, **overrides: Any):
    """Run one inflow episode and return its ``Episode`` (trajectory in the traffic form and
    :func:`traffic_metrics`). ``av_policy``: a registered name or a class (one instance per
    AV, built with ``av_kwargs``); ``overrides`` go to the env (scenario fields, ``max_cycles``,
    ``render_mode``); ``on_step(env)`` is called after the reset and after every step."""
    env = parallel_env(scenario, **overrides)
    # idm MVs are driven inside the env, as one batch (the same drivers to the bit, faster),
    # when there is a ramp vehicle to act for; the fixed roster keeps every step a recorded
    # step while no ramp vehicle is on the road
    batched = batchable_mvs(mv_policy, mv_kwargs) and any(
        agent_kind(a) != "mv" for a in env.possible_agents)
    if batched:
        env = parallel_env(scenario, controlled=("av", "hv"), roster="fixed",
                           mv_policy=mv_policy, mv_kwargs=mv_kwargs, **overrides)
    # one instance per AV (an instance drives one AV only)
    new_av = av_factory(av_policy, env.scenario.n_av, av_kwargs)
    new_mv = mv_factory(mv_policy, dict(mv_kwargs or {}))
    new_hv = hv_factory(hv_policy)

    obs, infos = env.reset(seed=seed)
    inst, w = env.instance, env.world
    vehicles = list(env.vehicles)
    arr = inst.arrivals
    drivers: dict[str, Policy] = {}

    def driver(agent: str) -> Policy:
        if agent not in drivers:
            p = build_driver(agent, inst, new_av, new_mv, new_hv)
            p.reset(agent, seed)
            drivers[agent] = p
        return drivers[agent]

    recorder = Recorder(vehicles, env.horizon, world=env.world, traffic=True)
    if on_step is not None:
        on_step(env)
    opponents: dict[str, dict[str, None]] = {}
    last_decision: dict[str, dict] = {}
    clock = time.perf_counter
    while env.agents:
        actions, times = {}, []
        for agent in env.agents:
            if batched and not infos[agent]["active"]:  # not on the road: the env ignores it
                continue
            p = driver(agent)
            if agent_kind(agent) == "av":
                t0 = clock()
                actions[agent] = p.act(obs[agent])
                times.append(clock() - t0)
                d = getattr(p, "last_decision", None) or {}
                last_decision[agent] = d
                opp = d.get("opponent")
                if opp not in (None, ""):
                    opponents.setdefault(agent, {})[metrics._agent_id(opp)] = None
            else:
                actions[agent] = p.act(obs[agent])
        d0 = last_decision.get("av_0") if "av_0" in actions else None
        if "av_0" in actions:
            env.set_av_decision(last_decision.get("av_0") or {})
        obs, _, _, _, infos = env.step(actions)
        recorder.record_step(w, d0, float(np.mean(times)) if times else NAN)
        if on_step is not None:
            on_step(env)

    failures = sum(int(d.get("solver_failures") or 0) for d in last_decision.values())
    extra = {
        "exit_s": float(env.scenario.exit_length),
        "av_opponents": {a: list(o) for a, o in opponents.items()},
        "av_omega_hat": {a: {metrics._agent_id(k): float(v)
                             for k, v in (d.get("omega_hat") or {}).items()}
                         for a, d in last_decision.items()},
        "av_solver_failures": failures,
        "forced_stops": [a for i, a in enumerate(vehicles) if w.forced_stop[0, i]],
        "n_av": int(arr.ramp_is_av.sum()),
    }
    traj = recorder.finish(
        w, scenario=inst.name, seed=seed, omega_true=inst.omega, headway=inst.headway,
        conv_length=inst.conv_length, av_policy=policy_name(av_policy),
        mv_policy=policy_name(mv_policy), extra=extra)
    env.close()
    return Episode(trajectory=traj, metrics=traffic_metrics(traj))


#: The metrics of an inflow episode, in :data:`merge_marl.eval.metrics.METRIC_INFO`.
TRAFFIC_EPISODE_METRICS = (
    *traffic.TRAFFIC_METRIC_INFO, "collision", "mean_jerk_mv", "max_jerk_mv", "mv_hard_brakes",
    "merge_induced_hard_brakes", "ttc_exposure",
    "min_ttc", "all_avs_merged", "av_merge_rate", "style_error", "forced_stops",
    "solver_failures", "decision_ms_median", "decision_ms_p95", "steps", "n_av",
    "mv_lane_changes", "lane_changes_per_vkm", "courtesy_lane_changes", "courtesy_per_merge",
    *(f"throughput_vph_lane{k}" for k in range(road.MAX_LANES)))


def _av_style_errors(traj: Trajectory) -> list[float]:
    truth = traj.omega_by_agent
    out = []
    for av, opps in traj.extra.get("av_opponents", {}).items():
        est = traj.extra.get("av_omega_hat", {}).get(av, {})
        errs = [abs(est[o] - truth[o]) for o in opps if o in est and o in truth]
        if errs:
            out.append(float(np.mean(errs)))
    return out


def traffic_metrics(traj: Trajectory) -> dict[str, Any]:
    """Every metric of an inflow episode (:data:`TRAFFIC_EPISODE_METRICS`) from its traffic-form
    trajectory."""
    ramp = traj.ramp_columns
    merged = np.any(traj.in_main[:, ramp], axis=0)
    full = np.zeros(len(traj.agents), dtype=bool)
    full[ramp] = merged
    collided = traj.events["collision"] >= 0
    out: dict[str, Any] = traffic.compute_traffic(
        traj.s, traj.v, traj.dt, ramp, full, traj.extra["exit_s"], int(collided))
    avs = np.array([a.startswith("av_") for a in traj.agents])
    # AVs that reached the convergence area (as ramp_merge_rate counts ramp vehicles)
    reached = np.any(np.nan_to_num(traj.s, nan=-np.inf) >= 0.0, axis=0)
    av_merged = full[avs & reached]
    errs = _av_style_errors(traj)
    out.update({
        "collision": bool(collided),
        "mean_jerk_mv": metrics.mean_jerk_mv(traj),
        "max_jerk_mv": metrics.max_jerk_mv(traj),
        "mv_hard_brakes": metrics.mv_hard_brakes(traj),
        "merge_induced_hard_brakes": NAN,  # run_episode(..., counterfactual=True) fills it
        "ttc_exposure": metrics.ttc_exposure(traj),
        "min_ttc": metrics.min_ttc(traj),
        "all_avs_merged": bool(av_merged.all()) if av_merged.size else NAN,
        "av_merge_rate": float(av_merged.mean()) if av_merged.size else NAN,
        "style_error": float(np.mean(errs)) if errs else NAN,
        "forced_stops": len(traj.extra.get("forced_stops", [])),
        "solver_failures": int(traj.extra.get("av_solver_failures", 0)),
        "decision_ms_median": metrics.decision_ms_median(traj),
        "decision_ms_p95": metrics.decision_ms_p95(traj),
        "steps": traj.n_steps,
        "n_av": int(avs.sum()),
        **metrics.lane_metrics(traj),
        **{f"throughput_vph_lane{k}": x
           for k, x in enumerate(lanes.throughput_by_lane(traj, road.MAX_LANES))},
    })
    return out


__all__ = ["TRAFFIC_EPISODE_METRICS", "run_traffic_episode", "traffic_metrics"]
