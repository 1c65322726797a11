"""The shared metric suite (docs/spec.md section 9): pure functions of a recorded
:class:`Trajectory`.

Every comparison in the project is scored by :func:`compute`. Conventions shared by the metrics:

* **Jerk** is the finite difference of the *applied* longitudinal accelerations divided by the
  step, ``(a[k+1] - a[k]) / dt`` for rows ``k = 1 .. T-2`` (m/s^3). Row 0's acceleration is the
  initial state's (0 in every scenario: nothing was applied yet), so the first applied
  acceleration is not differenced against it; otherwise every policy would be charged the same
  start-up "jerk" of IDM traffic setting off from cruise. An episode of fewer than two steps has
  no jerk (NaN).
* **Undefined is NaN**: a metric without data (no closing pair for TTC, no merge for
  ``merge_time``, no opponent or estimate for ``style_error``, no timed decision for the latency)
  is ``float("nan")``; aggregate it with NaN-aware functions (:mod:`merge_marl.eval.aggregate`).
* Booleans are Python ``bool``, agent ids ``str`` (``""`` for none), numbers ``float``
  (``solver_failures`` an ``int``).

:data:`METRIC_INFO` gives each metric's unit, which direction is better, and a description, for
tables and the leaderboard. ``docs/metrics.md`` has the same definitions in prose.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from merge_marl import games
from merge_marl.eval import lanes
from merge_marl.eval.braking import (
    HARD_BRAKING,
    hard_braking_events,
    merge_induced_hard_braking,
)
from merge_marl.eval.traffic import TRAFFIC_METRIC_INFO
from merge_marl.eval.trajectory import Trajectory
from merge_marl.sim import road
from merge_marl.sim.road import COMFORT_A_MAX, COMFORT_A_MIN, COMFORT_JERK_MAX  # their home

#: TTC values above this (s) are capped before averaging; so is ``min_ttc``.
TTC_CAP = 10.0
#: TTC threshold (s) of the exposure measures TET and TIT (Minderhoud & Bovy 2001).
TTC_STAR = 3.0

NAN = float("nan")


# ---------------------------------------------------------------------- small helpers
def _mean(x: np.ndarray) -> float:
    return float(x.mean()) if x.size else NAN


def _max(x: np.ndarray) -> float:
    return float(x.max()) if x.size else NAN


def _min(x: np.ndarray) -> float:
    return float(x.min()) if x.size else NAN


def _quantile_sorted(x: np.ndarray, q: float) -> float:
    """``numpy.quantile(x, q)`` (linear interpolation) of an already sorted ``x``; NaN if empty.
    (``np.percentile`` costs tens of microseconds of overhead per call.)"""
    if x.size == 0:
        return NAN
    h = (x.size - 1) * q
    lo = int(h)
    hi = min(lo + 1, x.size - 1)
    return float(x[lo] + (h - lo) * (x[hi] - x[lo]))


# ---------------------------------------------------------------------- jerk and comfort
def jerk(traj: Trajectory) -> np.ndarray:
    """``(T-2, N)`` longitudinal jerk (m/s^3): ``(a[k+1] - a[k]) / dt`` for ``k = 1..T-2`` (the
    applied accelerations; see the module docstring). Empty when the episode has < 2 steps."""
    applied = traj.a[1:]
    if applied.shape[0] < 2:
        return np.zeros((0, applied.shape[1]))
    return np.diff(applied, axis=0) / traj.dt


def _mv_jerk(traj: Trajectory) -> np.ndarray:
    """|jerk| samples (m/s^3) of the MV columns, where defined (a traffic-form trajectory has
    none outside a vehicle's lifetime, nor over its first step on the road)."""
    x = np.abs(jerk(traj)[:, traj.mv_columns])
    return x[np.isfinite(x)]


def mean_jerk_mv(traj: Trajectory) -> float:
    """Mean of |jerk| (m/s^3) over every MV and every jerk sample; NaN without samples."""
    return _mean(_mv_jerk(traj))


def max_jerk_mv(traj: Trajectory) -> float:
    """Max of |jerk| (m/s^3) over every MV and every jerk sample; NaN without samples."""
    return _max(_mv_jerk(traj))


def mv_hard_brakes(traj: Trajectory) -> int:
    """Hard-braking events of the MVs (:func:`merge_marl.eval.braking.hard_braking_events`: a
    run of consecutive steps below -3 m/s^2 is one event), summed over the MVs."""
    return int(hard_braking_events(traj.a[1:, traj.mv_columns]).sum())


def merge_induced_hard_brakes(traj: Trajectory, counterfactual: Trajectory | None,
                              threshold: float = HARD_BRAKING) -> float:
    """The MVs' hard-braking events beyond those of ``counterfactual``, the same seed simulated
    without the merging vehicles (:func:`merge_marl.eval.episode.run_counterfactual`), summed
    over the MVs present in both (matched by agent name; the counterfactual's rows cut to the
    episode's length, so an episode that ended early is compared over the same time); NaN
    without a counterfactual. ``threshold`` (m/s^2) as in :mod:`merge_marl.eval.braking`."""
    if counterfactual is None:
        return NAN
    theirs = set(counterfactual.mv_agents)
    shared = [a for a in traj.mv_agents if a in theirs]
    rows = min(traj.a.shape[0], counterfactual.a.shape[0])
    with_merge = traj.a[1:rows][:, [traj.index(a) for a in shared]]
    without = counterfactual.a[1:rows][:, [counterfactual.index(a) for a in shared]]
    return int(merge_induced_hard_braking(with_merge, without, threshold).sum())


def mean_jerk_av(traj: Trajectory) -> float:
    """Mean of the AV's |jerk| (m/s^3) over the episode; NaN without samples."""
    return _mean(np.abs(jerk(traj)[:, 0]))


def max_jerk_av(traj: Trajectory) -> float:
    """Max of the AV's |jerk| (m/s^3) over the episode; NaN without samples."""
    return _max(np.abs(jerk(traj)[:, 0]))


def _violations(a: np.ndarray, abs_jerk: np.ndarray) -> int:
    return (int(np.count_nonzero((a < COMFORT_A_MIN) | (a > COMFORT_A_MAX)))
            + int(np.count_nonzero(abs_jerk >= COMFORT_JERK_MAX)))


def comfort_violations(traj: Trajectory) -> int:
    """Number of (row, vehicle) samples outside the comfort bounds: acceleration outside
    ``[COMFORT_A_MIN, COMFORT_A_MAX]`` (every row) plus ``|jerk| >= COMFORT_JERK_MAX``
    (every jerk sample), AV and MVs alike."""
    return _violations(traj.a, np.abs(jerk(traj)))


def comfortable(traj: Trajectory) -> bool:
    """True iff the nuPlan-style bounds held throughout for the AV and every MV: longitudinal
    acceleration in [-4.05, 2.40] m/s^2 and |jerk| < 4.13 m/s^3 (see :func:`comfort_violations`)."""
    return comfort_violations(traj) == 0


def av_comfortable(traj: Trajectory) -> bool:
    """True iff the comfort bounds of :func:`comfortable` held throughout for the ramp
    vehicles alone (the AVs of a Table II episode): the AV's own comfort, which the MVs'
    reactions do not decide."""
    ramp = ~traj.mv_columns
    return _violations(traj.a[:, ramp], np.abs(jerk(traj)[:, ramp])) == 0


def min_accel_av(traj: Trajectory) -> float:
    """The AV's lowest applied longitudinal acceleration (m/s^2) over the episode (rows 1..:
    the accelerations of the steps taken); NaN without a step."""
    return _min(traj.a[1:, 0])


def max_accel_av(traj: Trajectory) -> float:
    """The AV's highest applied longitudinal acceleration (m/s^2) over the episode (rows 1..);
    NaN without a step."""
    return _max(traj.a[1:, 0])


def lane_change_s(traj: Trajectory) -> float:
    """Duration (s) of the AV's lateral move: from the first row with ``y > 0`` to the first
    with ``y >= LANE_WIDTH`` (in the main lane's centre); NaN if it never completed."""
    moving = np.flatnonzero(traj.y > 0.0)
    done = np.flatnonzero(traj.y >= road.LANE_WIDTH - 1e-9)
    if not moving.size or not done.size:
        return NAN
    return float(traj.t[done[0]] - traj.t[moving[0]])


# ---------------------------------------------------------------------- speeds
def min_speed_av(traj: Trajectory) -> float:
    """The AV's lowest speed (m/s) over the episode."""
    return _min(traj.v[:, 0])


def terminal_speeds(traj: Trajectory) -> dict[str, float]:
    """Speed (m/s) of every MV at episode end (last row), keyed by agent id."""
    return {a: float(traj.v[-1, i]) for i, a in enumerate(traj.agents) if i > 0}


def terminal_speed_tail(traj: Trajectory) -> float:
    """Speed (m/s) at episode end of the rearmost MV (smallest ``s`` on the last row; ``mv_0``
    in the presets, the paper's MV1); NaN without MVs."""
    if len(traj.agents) < 2:
        return NAN
    tail = 1 + int(np.argmin(traj.s[-1, 1:]))
    return float(traj.v[-1, tail])


# ---------------------------------------------------------------------- events
def collision(traj: Trajectory) -> bool:
    """True iff the episode ended in a collision (aggregated as a collision rate)."""
    return traj.events["collision"] >= 0


def merged(traj: Trajectory) -> bool:
    """True iff the AV merged (its lateral offset reached half a lane: it occupies the main
    lane)."""
    return traj.events["merged"] >= 0


def merge_failed(traj: Trajectory) -> bool:
    """True iff the AV reached the end of the convergence area without merging."""
    return traj.events["merge_failed"] >= 0


def merge_time(traj: Trajectory) -> float:
    """Time (s) from the episode start to the merge, ``t[merge step]``; NaN if it never merged."""
    k = traj.events["merged"]
    return float(traj.t[k]) if k >= 0 else NAN


def _merge_neighbours(traj: Trajectory) -> tuple[str, str]:
    k = traj.events["merged"]
    if k < 0:
        return "", ""
    s_av = traj.s[k, 0]
    mv_s = traj.s[k, 1:]
    # the lane it merged into (on one lane, the main lane)
    mv_main = (traj.in_main[k, 1:] if lanes.lane_count(traj) == 1
               else lanes.occupies(traj, 0)[k, 1:])
    behind = np.flatnonzero(mv_main & (mv_s < s_av))
    ahead = np.flatnonzero(mv_main & (mv_s >= s_av))
    follower = traj.agents[1 + behind[np.argmax(mv_s[behind])]] if behind.size else ""
    leader = traj.agents[1 + ahead[np.argmin(mv_s[ahead])]] if ahead.size else ""
    return follower, leader


def merged_ahead_of(traj: Trajectory) -> str:
    """Agent id of the MV directly behind the AV in the main lane at the merge step (the MV the
    AV merged ahead of); ``""`` if it did not merge or merged behind every MV (last)."""
    return _merge_neighbours(traj)[0]


def merged_behind(traj: Trajectory) -> str:
    """Agent id of the MV directly ahead of the AV in the main lane at the merge step (an MV at
    the AV's exact position counts as ahead); ``""`` if it did not merge or merged first."""
    return _merge_neighbours(traj)[1]


#: Style bounds of the case study (docs/spec.md section 7): an MV below ``CONSERVATIVE`` should
#: let the AV in ahead of it, one above ``AGGRESSIVE`` should not.
CONSERVATIVE, AGGRESSIVE = 0.3, 0.6


def first_opponent(traj: Trajectory) -> str:
    """The MV immediately behind the AV in projected arrival at the merge point at the start
    (row 0, current speeds): the AV's first opponent in the priority queue, whatever the
    planner; ``""`` if every MV arrives first."""
    d_av, v_av, d_mv, v_mv = games.game_distances(traj.s[0, 0], traj.v[0, 0], traj.s[0],
                                                  traj.v[0])
    t = d_mv / v_mv  # every vehicle's arrival at the conflict point (index 0: the AV's own)
    t[0] = d_av / v_av
    later = [i for i in range(1, len(traj.agents)) if t[i] > t[0]]
    return traj.agents[min(later, key=lambda i: t[i])] if later else ""


def style_consistent_gaps(traj: Trajectory, ahead: bool = True) -> list[str]:
    """The merge outcomes (``merged_ahead_of`` values) the MVs' true styles make right.

    Walking rearward (by initial position) from :func:`first_opponent`: an MV with ``omega <
    CONSERVATIVE`` is a right gap and ends the walk, one in between is a right gap and the walk
    goes on, one above ``AGGRESSIVE`` is passed; ``""`` (merging last) is right when the walk
    passes every MV. Forward of the first opponent the same rule reads: the AV may end up
    ahead of an MV that was ahead of it only if that MV, and every MV from the first opponent
    up to it, is not aggressive (``omega <= AGGRESSIVE``: only such a driver lets a car in).
    ``ahead=False`` is the literal rearward walk alone (no gap ahead of the first opponent is
    right), the stricter reading reported beside it by ``benchmarks/egt_case_study.py``."""
    first = first_opponent(traj)
    if not first:
        return [""]
    s0 = traj.s[0]
    start = traj.index(first)
    truth = traj.omega_by_agent
    mvs = range(1, len(traj.agents))
    rearward = sorted((i for i in mvs if s0[i] <= s0[start]), key=lambda i: -s0[i])
    forward = sorted((i for i in mvs if s0[i] > s0[start]), key=lambda i: s0[i])
    right = []
    if ahead and truth.get(first, float("nan")) <= AGGRESSIVE:
        for i in forward:  # nearest first: each may be passed only if all before it may
            if not truth.get(traj.agents[i], float("nan")) <= AGGRESSIVE:
                break
            right.append(traj.agents[i])
    for i in rearward:
        agent = traj.agents[i]
        w = truth.get(agent, float("nan"))
        if w < CONSERVATIVE:
            right.append(agent)
            return right
        if w <= AGGRESSIVE:
            right.append(agent)
    right.append("")
    return right


def merge_matches_styles(traj: Trajectory) -> bool:
    """True iff the AV merged into a gap the MVs' true styles make right
    (:func:`style_consistent_gaps`): the paper's claim that the AV "chooses to merge into the
    gap in front of more conservative vehicles"."""
    return merged(traj) and merged_ahead_of(traj) in style_consistent_gaps(traj)


# ---------------------------------------------------------------------- time to collision
def ttc_samples(traj: Trajectory) -> np.ndarray:
    """Every defined TTC sample (s), uncapped: for every row and every pair of consecutive
    vehicles in the main lane whose follower is an MV (the AV counts as a leader from its merge
    on; "the time MV takes to collide"), ``gap / (v_follower - v_leader)`` when the follower is
    closing in (``v_follower > v_leader``); ``gap`` is bumper to bumper, ``s_leader - s_follower
    - VEHICLE_LENGTH``, floored at 0. On several lanes, the pairs of every lane (its
    occupants, :func:`merge_marl.eval.lanes.occupies`: a vehicle changing lanes has a leader in
    both)."""
    if traj.s.shape[1] < 2:
        return np.zeros(0)
    n_lanes = lanes.lane_count(traj)
    if n_lanes > 1:
        return np.concatenate([_ttc_in(traj, lanes.occupies(traj, k)) for k in range(n_lanes)])
    return _ttc_in(traj, traj.in_main)


def _ttc_in(traj: Trajectory, lane: np.ndarray) -> np.ndarray:
    """:func:`ttc_samples` of the vehicles ``lane`` ``(T, N)`` marks, ordered by ``s``."""
    T, n = traj.s.shape
    key = np.where(lane, traj.s, -np.inf)
    order = np.argsort(key, axis=1, kind="stable")
    flat = (order + n * np.arange(T)[:, None]).reshape(-1)
    s = traj.s.reshape(-1).take(flat).reshape(T, n)
    v = traj.v.reshape(-1).take(flat).reshape(T, n)
    main = lane.reshape(-1).take(flat).reshape(T, n)
    closing = v[:, :-1] - v[:, 1:]  # follower minus leader, per consecutive pair
    ok = main[:, 1:] & main[:, :-1] & (closing > 0.0) & traj.mv_columns[order[:, :-1]]
    gap = np.maximum(s[:, 1:] - s[:, :-1] - road.VEHICLE_LENGTH, 0.0)
    return gap[ok] / closing[ok]


def mean_ttc(traj: Trajectory) -> float:
    """Mean TTC (s) over the samples of :func:`ttc_samples` below ``TTC_CAP`` = 10 s (the
    critical range; a sample above it says no conflict is near); NaN if there is none."""
    x = ttc_samples(traj)
    return _mean(x[x < TTC_CAP])


def min_ttc(traj: Trajectory) -> float:
    """Smallest TTC sample (s); NaN if no MV ever closed in on its leader."""
    return _min(ttc_samples(traj))


def ttc_exposure(traj: Trajectory) -> float:
    """Time exposed time-to-collision, TET (s): the time, summed over the MVs, spent with a TTC
    below ``TTC_STAR`` = 3 s, ``Ts * #{samples < TTC*}`` (Minderhoud & Bovy, "Extended
    time-to-collision measures for road traffic safety assessment", Accident Analysis &
    Prevention 33(1), 2001). 0 when no sample is that low."""
    x = ttc_samples(traj)
    return float(np.count_nonzero(x < TTC_STAR) * traj.dt)


def ttc_integrated(traj: Trajectory) -> float:
    """Time integrated time-to-collision, TIT (s^2): ``sum over samples below TTC* of (TTC* -
    TTC) * Ts`` (Minderhoud & Bovy 2001): how far below the threshold, and how long."""
    x = ttc_samples(traj)
    low = x[x < TTC_STAR]
    return float(np.sum(TTC_STAR - low) * traj.dt)


# ---------------------------------------------------------------------- the AV's decisions
def opponents(traj: Trajectory) -> list[str]:
    """MV agent ids that were the AV's ``opponent`` in some decision record, first seen first."""
    seen: dict[str, None] = {}
    for _, _, rec in traj.distinct_decisions():
        opp = rec.get("opponent")
        if opp is not None and opp != "":
            seen.setdefault(_agent_id(opp), None)
    return list(seen)


def _agent_id(x: Any) -> str:
    """Accept ``"mv_2"`` or an MV index ``2``."""
    if isinstance(x, int | float) and not isinstance(x, bool):
        return f"mv_{int(x)}"
    return str(x)


def final_estimates(traj: Trajectory) -> dict[str, float]:
    """Each MV's last style estimate: for every MV, ``omega_hat`` of the latest decision record
    that holds one for it."""
    out: dict[str, float] = {}
    latest_first = sorted(traj.distinct_decisions(), key=lambda d: d[1], reverse=True)
    for _, _, rec in latest_first:
        for agent, value in (rec.get("omega_hat") or {}).items():
            out.setdefault(_agent_id(agent), float(value))
    return out


def style_error(traj: Trajectory) -> float:
    """Mean over the AV's opponents (:func:`opponents`) of ``|omega_hat - omega_true|``, with
    ``omega_hat`` the final estimate (:func:`final_estimates`); opponents without an estimate or
    a known true style are skipped. NaN if none remains (e.g. a policy that estimates nothing)."""
    opp = opponents(traj)
    if not opp:
        return NAN
    est = final_estimates(traj)
    truth = traj.omega_by_agent
    errs = [abs(est[a] - truth[a]) for a in opp
            if a in est and a in truth and np.isfinite(truth[a]) and np.isfinite(est[a])]
    return float(np.mean(errs)) if errs else NAN


def solver_failures(traj: Trajectory) -> int:
    """Solver failures in the episode: the largest ``solver_failures`` (a cumulative count) in
    the AV's decision records; 0 when the policy reports none."""
    counts = [rec.get("solver_failures") or 0 for _, _, rec in traj.distinct_decisions()]
    return int(max(counts, default=0))


def decision_ms(traj: Trajectory) -> np.ndarray:
    """The AV policy's ``act`` wall-clock times (ms), one per step, sorted (NaN-free)."""
    x = traj.decision_ms
    return np.sort(x[np.isfinite(x)])


def decision_ms_median(traj: Trajectory) -> float:
    """Median of the AV's per-step ``act`` latency (ms); NaN without timings."""
    return _quantile_sorted(decision_ms(traj), 0.5)


def decision_ms_p95(traj: Trajectory) -> float:
    """95th percentile (linear interpolation, as ``numpy.percentile``) of the AV's ``act``
    latency (ms); NaN without timings."""
    return _quantile_sorted(decision_ms(traj), 0.95)


# ---------------------------------------------------------------------- everything
METRIC_INFO: dict[str, dict[str, Any]] = {
    "mean_jerk_mv": {"unit": "m/s^3", "better": "lower",
                     "description": "mean |jerk| over all MVs and steps"},
    "max_jerk_mv": {"unit": "m/s^3", "better": "lower",
                    "description": "max |jerk| over all MVs and steps"},
    "mv_hard_brakes": {"unit": "count", "better": "lower",
                       "description": "MV hard-braking events (a run of steps below -3 m/s^2 is "
                                      "one event)"},
    "merge_induced_hard_brakes": {"unit": "count", "better": "lower",
                                  "description": "MV hard-braking events beyond those of the "
                                                 "same seed without the merging vehicles"},
    "mean_jerk_av": {"unit": "m/s^3", "better": "lower", "description": "mean |jerk| of the AV"},
    "max_jerk_av": {"unit": "m/s^3", "better": "lower", "description": "max |jerk| of the AV"},
    "min_accel_av": {"unit": "m/s^2", "better": "higher",
                     "description": "the AV's lowest longitudinal acceleration"},
    "max_accel_av": {"unit": "m/s^2", "better": None,
                     "description": "the AV's highest longitudinal acceleration"},
    "min_speed_av": {"unit": "m/s", "better": "higher", "description": "the AV's lowest speed"},
    "lane_change_s": {"unit": "s", "better": None,
                      "description": "duration of the AV's lateral move (y > 0 to a full lane)"},
    "terminal_speed_tail": {"unit": "m/s", "better": "higher",
                            "description": "speed of the rearmost MV at episode end"},
    "collision": {"unit": "bool", "better": "lower",
                  "description": "the episode ended in a collision"},
    "mean_ttc": {"unit": "s", "better": "higher",
                 "description": "mean TTC of MVs closing in on their leader, samples below 10 s"},
    "min_ttc": {"unit": "s", "better": "higher",
                "description": "smallest TTC of an MV closing in on its leader"},
    "ttc_exposure": {"unit": "s", "better": "lower",
                     "description": "TET: time with TTC below 3 s, summed over MVs"},
    "ttc_integrated": {"unit": "s^2", "better": "lower",
                       "description": "TIT: sum of (3 s - TTC) * Ts over samples below 3 s"},
    "merged": {"unit": "bool", "better": "higher", "description": "the AV merged"},
    "merge_time": {"unit": "s", "better": "lower", "description": "time of the merge"},
    "merged_ahead_of": {"unit": "agent", "better": None,
                        "description": "MV directly behind the AV when it merged"},
    "merged_behind": {"unit": "agent", "better": None,
                      "description": "MV directly ahead of the AV when it merged"},
    "merge_failed": {"unit": "bool", "better": "lower",
                     "description": "the AV ran out of convergence area"},
    "merge_matches_styles": {"unit": "bool", "better": "higher",
                             "description": "merged into a gap the MVs' true styles make right"},
    "style_error": {"unit": "1", "better": "lower",
                    "description": "mean |omega_hat - omega| over the AV's opponents at the end"},
    "comfortable": {"unit": "bool", "better": "higher",
                    "description": "accel in [-4.05, 2.40] m/s^2 and |jerk| < 4.13 m/s^3 "
                                   "throughout, every vehicle"},
    "comfort_violations": {"unit": "count", "better": "lower",
                           "description": "(step, vehicle) samples outside the comfort bounds"},
    "av_comfortable": {"unit": "bool", "better": "higher",
                       "description": "the comfort bounds of 'comfortable' held throughout for "
                                      "the AV(s) alone"},
    "solver_failures": {"unit": "count", "better": "lower",
                        "description": "the AV policy's solver failures"},
    "decision_ms_median": {"unit": "ms", "better": "lower",
                           "description": "median wall time of the AV policy's act()"},
    "decision_ms_p95": {"unit": "ms", "better": "lower",
                        "description": "95th percentile wall time of the AV policy's act()"},
    "steps": {"unit": "steps", "better": None, "description": "env steps in the episode"},
    "mv_lane_changes": {"unit": "count", "better": None,
                        "description": "lane changes of the MVs (several main lanes)"},
    "lane_changes_per_vkm": {"unit": "1/(veh km)", "better": None,
                             "description": "MV lane changes per vehicle-km the MVs travelled"},
    "courtesy_lane_changes": {"unit": "count", "better": None,
                              "description": "MV changes out of lane 0 begun within 50 m of "
                                             "a ramp vehicle that has not merged"},
    "courtesy_per_merge": {"unit": "1", "better": None,
                           "description": "courtesy lane changes per ramp vehicle merged"},
    # inflow episodes (merge_marl.eval.traffic_episode): the traffic metrics and per-AV outcomes
    **TRAFFIC_METRIC_INFO,
    "all_avs_merged": {"unit": "bool", "better": "higher",
                       "description": "every AV that reached the convergence area merged"},
    "av_merge_rate": {"unit": "fraction", "better": "higher",
                      "description": "fraction of the AVs that reached the convergence area "
                                     "which merged"},
    "forced_stops": {"unit": "count", "better": "lower",
                     "description": "ramp vehicles stopped by the end of the convergence area"},
    "n_av": {"unit": "count", "better": None, "description": "AVs in the episode"},
    **{f"throughput_vph_lane{k}": {"unit": "veh/h", "better": None,
                                   "description": f"vehicles crossing the exit in lane {k} per "
                                                  "hour (NaN: no such lane)"}
       for k in range(road.MAX_LANES)},
}

#: The metrics only an inflow episode has (merge_marl.eval.traffic_episode.traffic_metrics).
INFLOW_ONLY_METRICS = (*TRAFFIC_METRIC_INFO, "all_avs_merged", "av_merge_rate", "forced_stops",
                       "n_av", *(f"throughput_vph_lane{k}" for k in range(road.MAX_LANES)))

#: Metrics that are wall-clock timings (excluded from reproducibility comparisons).
TIMING_METRICS = ("decision_ms_median", "decision_ms_p95")


def metric_info(name: str) -> dict[str, Any]:
    """:data:`METRIC_INFO` entry of ``name``, including the per-MV ``terminal_speed_<agent>``."""
    if name in METRIC_INFO:
        return METRIC_INFO[name]
    if name.startswith("terminal_speed_"):
        agent = name.removeprefix("terminal_speed_")
        return {"unit": "m/s", "better": "higher",
                "description": f"speed of {agent} at episode end"}
    if name == "collision_rate":
        return {"unit": "fraction", "better": "lower",
                "description": "fraction of episodes ending in a collision"}
    raise KeyError(f"unknown metric {name!r}")


def compute(traj: Trajectory, counterfactual: Trajectory | None = None
            ) -> dict[str, float | bool | str | int]:
    """Every metric of the suite for one episode (keys: :data:`METRIC_INFO` plus
    ``terminal_speed_<agent>`` for every MV), each by its function above; ``counterfactual``
    (the same seed without the merging vehicles) for ``merge_induced_hard_brakes``."""
    return {
        "mean_jerk_mv": mean_jerk_mv(traj),
        "max_jerk_mv": max_jerk_mv(traj),
        "mv_hard_brakes": mv_hard_brakes(traj),
        "merge_induced_hard_brakes": merge_induced_hard_brakes(traj, counterfactual),
        "mean_jerk_av": mean_jerk_av(traj),
        "max_jerk_av": max_jerk_av(traj),
        "min_accel_av": min_accel_av(traj),
        "max_accel_av": max_accel_av(traj),
        "min_speed_av": min_speed_av(traj),
        "lane_change_s": lane_change_s(traj),
        "terminal_speed_tail": terminal_speed_tail(traj),
        **{f"terminal_speed_{a}": v for a, v in terminal_speeds(traj).items()},
        "collision": collision(traj),
        "mean_ttc": mean_ttc(traj),
        "min_ttc": min_ttc(traj),
        "ttc_exposure": ttc_exposure(traj),
        "ttc_integrated": ttc_integrated(traj),
        "merged": merged(traj),
        "merge_time": merge_time(traj),
        "merged_ahead_of": merged_ahead_of(traj),
        "merged_behind": merged_behind(traj),
        "merge_failed": merge_failed(traj),
        "merge_matches_styles": merge_matches_styles(traj),
        "style_error": style_error(traj),
        "comfortable": comfortable(traj),
        "comfort_violations": comfort_violations(traj),
        "av_comfortable": av_comfortable(traj),
        "solver_failures": solver_failures(traj),
        "decision_ms_median": decision_ms_median(traj),
        "decision_ms_p95": decision_ms_p95(traj),
        "steps": traj.n_steps,
        **lane_metrics(traj),
    }


def lane_metrics(traj: Trajectory) -> dict[str, float | int]:
    """The lane metrics (:mod:`merge_marl.eval.lanes`; 0 lane changes on one lane)."""
    return {
        "mv_lane_changes": len(lanes.lane_changes(traj)),
        "lane_changes_per_vkm": lanes.lane_changes_per_vehicle_km(traj),
        "courtesy_lane_changes": lanes.courtesy_lane_changes(traj),
        "courtesy_per_merge": lanes.courtesy_per_merge(traj),
    }
