"""Batched IDM car-following with the reactive merge decision (docs/spec.md section 6).

Pure functions of MV observations (layout in :mod:`merge_marl.sim.observation`), compiled with
Numba, so the single-agent policy (``merge_marl.policies.idm``) and the vector env run the same
loop on arrays of any leading shape (bit-identical results whatever the batch).

IDM (Treiber): ``a = a_max * [1 - (v / v0)^delta - (s* / gap)^2]``,
``s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))``, ``dv = v - v_leader``, ``gap`` the
bumper-to-bumper distance floored at :data:`MIN_GAP`; no leader means the free-road term only.

Reactive mode: an MV is *challenged* while the AV signals (has not merged) and, at current speeds,
the AV would reach the conflict point before the MV but not before the MV's real leader (the MV
is the one immediately behind the AV in arrival order). It then decides each step:

* ``rule="game"``: its best response to AV Merge in the paper's 2x2 game with its true omega
  (:func:`merge_marl.games.mv_yields_to_merge`);
* ``rule="gap"``: plain gap acceptance, Yield iff the AV is ahead by at least ``s0 + v T``
  (bumper to bumper).

Yield: the AV's projected position becomes a virtual leader, ``a = min(IDM(real), ACC(AV))``;
while that projected position is not yet *ahead* of the MV (behind it: a faster AV that will
arrive first; or level with it, the two bodies overlapping, a negative bumper gap), there is
no leader to follow: the lagged (human) driver eases off with the paper's law toward
arriving ``T`` after the AV, ``min(max(2 (d - v t) / t^2, IDM(AV)), 0)`` with ``t = t_AV + T``
(the instant driver of the first release, ``response_lag = 0``, brakes behind it);
where ACC is IDM blended with the constant-acceleration heuristic (Treiber & Kesting's ACC model):
the AV is still on the ramp, so a yielding driver opens the gap progressively instead of braking
as if a car had materialised in front of it (plain IDM brakes at -6 m/s^2 for a projected gap of a
few metres at equal speeds).
Accelerate: the MV ignores the AV and closes up, IDM to its real leader with the desired speed
raised by ``boost_speed`` (the documented boost; keeping IDM's interaction term keeps it
collision-free with its real leader), capped at ``a_max``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from merge_marl import games
from merge_marl.sim import road
from merge_marl.sim.human import (
    BRAKE_ONSET_JERK,
    COMFORT_JERK,
    CONFLICT_TTC,
    DECISION_RULES,
    EMERGENCY_DECEL,
    MV_MODELS,
    REACTION_DELAY,
    RESPONSE_LAG,
    STANDSTILL_SPEED,
    START_RELAX_TIME,
    YIELD_DECEL,
    YIELD_PATIENCE,
    check_mv_model,
    check_reaction_delay,
    check_response_lag,
    check_rule,
)
from merge_marl.sim.mobil import MOBIL_RULES
from merge_marl.sim.observation import MV_INDEX

#: Floor on the gap (m) in IDM's interaction term; a smaller or negative gap brakes fully.
MIN_GAP = 0.1
#: merge_v3: the arrival margin (s) over which the planned yield takes over from car following
#: once a ramp vehicle is to arrive first (chosen).
YIELD_ONSET = 1.0
#: merge_v3: the shortest time (s) over which a yielding driver plans to open its gap; a plan
#: over less (the ramp vehicle almost in the lane) would swing with every metre (chosen).
YIELD_HORIZON = 3.0
#: The ACC model's coolness factor c (Treiber & Kesting, Traffic Flow Dynamics, sec. 11.3.7).
ACC_COOLNESS = 0.99


@dataclass(frozen=True)
class IDMParams:
    """IDM parameters: ``v0`` (m/s), ``a_max`` and ``b`` (m/s^2), ``s0`` (m), ``delta``,
    ``boost_speed`` (m/s added to v0 when accelerating against a cut-in), ``reaction_delay``
    (s; the MV acts on what it perceived that long ago), ``response_lag`` (s; the time constant
    of the first-order lag from commanded to applied acceleration, 0 = instant),
    ``emergency_decel`` (m/s^2; commanded braking beyond it bypasses the lag) and
    ``decision_hold`` (s; a Yield/Accelerate decision is held at least that long before it may
    change: hysteresis against chatter; None: the reaction time with a lagged response, none
    with the instant one) and ``ease_off_gap`` (m; a lagged yielding MV eases off instead of
    following the projected ramp vehicle while that bumper gap is below it and the vehicle is
    still on the ramp, upstream of the merge point: 0, the first release's, behind or
    overlapping only; the inflow family uses the jam distance s0 = 2 m, for ramp vehicles that
    enter level with an MV) and ``ease_off_decel`` (m/s^2; the most the easing off brakes:
    None, no limit, the first release's, whose law brakes at -6 m/s^2 for a ramp vehicle
    driving level with the MV in the convergence area; the inflow family uses IDM's comfortable
    b = 2) and
    ``anticipation`` (temporal anticipation of the Human Driver Model: the driver extrapolates
    what it perceived ``reaction_delay`` ago to now at constant acceleration,
    :func:`anticipate`, before deciding; False, the first release's; True in inflow, where a
    queue of drivers with 0.5 s headways and a 0.5 s delay is otherwise string-unstable and
    rear-ends at the bottleneck) and ``model`` (``"v2"``, merge_v2's driver, or ``"v3"``, the
    default, merge_v3's: the planned yield braking at most ``yield_decel`` m/s^2 unless a vehicle
    cutting in is a real conflict, TTC below ``conflict_ttc`` s; braking built up at most at
    ``brake_jerk`` m/s^3 when urgent (a command below ``-b``), any other change of
    acceleration at most at ``comfort_jerk`` m/s^3; the headway relaxation after the start or a
    cut-in over ``relax_time`` s; docs/drivers.md) and ``lane_rule``, MOBIL's incentive rule on
    several lanes (``"keep_right"`` or ``"symmetric"``, :mod:`merge_marl.sim.mobil`)."""

    v0: float = 12.0
    a_max: float = 1.5
    b: float = 2.0
    s0: float = 2.0
    delta: int = 4
    boost_speed: float = 3.0
    reaction_delay: float = REACTION_DELAY
    response_lag: float = RESPONSE_LAG
    emergency_decel: float = EMERGENCY_DECEL
    decision_hold: float | None = None
    ease_off_gap: float = 0.0
    ease_off_decel: float | None = None
    anticipation: bool = False
    model: str = MV_MODELS[0]
    yield_decel: float = YIELD_DECEL
    conflict_ttc: float = CONFLICT_TTC
    brake_jerk: float = BRAKE_ONSET_JERK
    comfort_jerk: float = COMFORT_JERK
    relax_time: float = START_RELAX_TIME
    lane_rule: str = "keep_right"

    def __post_init__(self) -> None:
        check_reaction_delay(self.reaction_delay)
        check_response_lag(self.response_lag)
        if self.decision_hold is not None:
            check_reaction_delay(self.decision_hold, "decision_hold")
        if not (isinstance(self.ease_off_gap, int | float) and math.isfinite(self.ease_off_gap)
                and 0.0 <= self.ease_off_gap <= 10.0):
            raise ValueError(f"ease_off_gap must be a gap in [0, 10] m, got "
                             f"{self.ease_off_gap!r}")
        if self.ease_off_decel is not None and not (
                isinstance(self.ease_off_decel, int | float) and self.ease_off_decel > 0):
            raise ValueError(f"ease_off_decel must be a deceleration > 0 m/s^2 (None: no "
                             f"limit), got {self.ease_off_decel!r}")
        if not (math.isfinite(self.emergency_decel) and self.emergency_decel > 0):
            raise ValueError(f"emergency_decel must be a positive deceleration (m/s^2), got "
                             f"{self.emergency_decel!r}")
        check_mv_model(self.model)
        if self.lane_rule not in MOBIL_RULES:
            raise ValueError(f"unknown lane_rule {self.lane_rule!r}; valid: {list(MOBIL_RULES)}")
        for name, lo, hi in (("yield_decel", 0.5, 6.0), ("conflict_ttc", 0.5, 10.0),
                             ("brake_jerk", 1.0, 100.0), ("comfort_jerk", 0.5, 100.0),
                             ("relax_time", 0.1, 120.0)):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")

    @property
    def ease_off(self) -> bool:
        """Whether a yielding MV whose (projected) AV is not yet ahead of it eases off toward
        arriving ``T`` after the AV instead of following it as an IDM leader: part of the
        human response (on with a response lag; ``response_lag = 0`` is the first release's
        instant driver exactly, which brakes behind that virtual leader)."""
        return self.response_lag > 0

    @property
    def starts_lagged(self) -> bool:
        """Whether a driver's first command already goes through the lag (and the rate
        bounds): merge_v3's drivers enter cruising at acceleration 0; merge_v2's apply their
        first command as it is."""
        return self.model == "v3" and self.response_lag > 0

    @property
    def hold_steps(self) -> int:
        """Steps a Yield/Accelerate decision is held before it may change (hysteresis). By
        default the reaction time when the response is lagged, and 0 for the instant response
        (``response_lag = 0`` is exactly the first release's driver)."""
        if self.decision_hold is not None:
            return round(self.decision_hold / road.TS)
        return self.delay_steps if self.response_lag > 0 else 0

    @property
    def lag_gain(self) -> float:
        """``Ts / tau`` of the lag recursion (1 with no lag)."""
        return road.TS / self.response_lag if self.response_lag > 0 else 1.0

    @property
    def delay_steps(self) -> int:
        return round(self.reaction_delay / road.TS)


@dataclass(frozen=True)
class DriverConfig:
    """The built-in human MV driver's settings besides its headway: IDM ``params``, decision
    ``rule`` (:data:`DECISION_RULES`) and an ``omega`` override (None: ``omega(T)``)."""

    params: IDMParams
    rule: str
    omega: float | None


def driver_config(rule: str = "game", params: IDMParams | None = None,
                  omega: float | None = None, **idm_overrides: float) -> DriverConfig:
    """Validated :class:`DriverConfig`; ``idm_overrides`` replace fields of ``params`` (default
    :class:`IDMParams`). The ``idm`` policy and the vector env both build their drivers here."""
    check_rule(rule, "rule")
    base = params or IDMParams()
    if idm_overrides:
        known = set(base.__dict__)
        unknown = sorted(set(idm_overrides) - known)
        if unknown:
            raise TypeError(f"unknown IDM parameter(s) {unknown}; valid: {sorted(known)}")
        base = IDMParams(**{**base.__dict__, **idm_overrides})
    if omega is not None and not (isinstance(omega, int | float) and 0.0 <= omega <= 1.0):
        raise ValueError(f"omega must be a style in [0, 1], got {omega!r}")
    return DriverConfig(base, rule, None if omega is None else float(omega))


# the kernel reads observation fields by position
assert [MV_INDEX[f] for f in ("s", "v", "leader_present", "leader_s", "leader_v", "av_s", "av_v",
                              "av_a", "av_signal", "y", "left_leader_present",
                              "left_follower_present", "right_leader_present",
                              "right_follower_present")] == [0, 1, 3, 4, 5, 11, 12, 13, 15, 18,
                                                             20, 24, 29, 33]

# The parameter vector handed to the compiled kernels (constants travel as arguments: Numba's
# disk cache would not notice a changed constant imported from another module):
# s0, a_max, b, delta, v0, boost, min_gap, coolness, length, v_min, T_game, t_min, a_min, a_lim,
# ease_off, ease_off_gap, ease_off_decel, v3, yield_decel, conflict_ttc, main_lane_y,
# lane_change_speed, lane0_y (an MV whose y is below it occupies main lane 0), lane_width,
# yield patience (steps), standstill speed


@functools.lru_cache(maxsize=64)
def param_vector(p: IDMParams) -> np.ndarray:
    return np.array([p.s0, p.a_max, p.b, float(p.delta), p.v0, p.boost_speed, MIN_GAP,
                     ACC_COOLNESS, road.VEHICLE_LENGTH, games.V_MIN, games.SAFE_HEADWAY,
                     games.T_MIN, road.A_MIN, road.A_MAX, float(p.ease_off), p.ease_off_gap,
                     math.inf if p.ease_off_decel is None else p.ease_off_decel,
                     float(p.model == "v3"), p.yield_decel, p.conflict_ttc, road.MAIN_LANE_Y,
                     road.LANE_CHANGE_SPEED, 2.0 * road.LANE_WIDTH - 1.0e-6,
                     road.LANE_WIDTH, round(YIELD_PATIENCE / road.TS), STANDSTILL_SPEED])


@njit(cache=True)
def _desired_gap(v, dv, T, s0, a_max, b):
    """IDM's desired bumper gap ``s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))`` (m)."""
    return s0 + max(0.0, v * T + v * dv / (2.0 * math.sqrt(a_max * b)))


@njit(cache=True)
def _idm(v, gap, dv, has_leader, T, s0, a_max, b, delta, v0, min_gap):
    """IDM acceleration; ``has_leader`` false means the free-road term only."""
    s_star = _desired_gap(v, dv, T, s0, a_max, b)
    ratio = s_star / max(gap, min_gap)
    interaction = ratio * ratio if has_leader else 0.0
    x = v / v0
    free = x
    for _ in range(delta - 1):  # integer power by repeated multiplication
        free = free * x
    return a_max * (1.0 - free - interaction)


@njit(cache=True)
def _acc_blend(a_idm, v, v_lead, a_lead, gap, a_max, b, min_gap, coolness):
    """Treiber & Kesting's ACC model: IDM blended with the constant-acceleration heuristic
    (CAH), which keeps IDM from over-braking when a vehicle appears in a small gap at a
    similar speed (a cut-in); ``tanh`` replaced by the algebraic sigmoid ``x / sqrt(1 + x^2)``."""
    a_l = min(a_lead, a_max)
    g = max(gap, min_gap)
    dv = v - v_lead
    # the leader brakes to a stop before the gap closes. Strict: a leader standing still with
    # a_l = 0 is the other branch, -v^2 / (2 gap) (with <= the first branch's 0 / 0 read 0, and
    # the blend let a driver close in on a stopped vehicle at -2 m/s^2: a rear-end on two
    # lanes, soak seeds 60649 and 62839). The branches agree at the boundary otherwise.
    if v_lead * dv < -2.0 * g * a_l:
        a_cah = v * v * a_l / max(v_lead * v_lead - 2.0 * g * a_l, 1e-9)
    else:
        closing = max(dv, 0.0)
        a_cah = a_l - closing * closing / (2.0 * g)
    if a_idm >= a_cah:
        return a_idm
    x = (a_idm - a_cah) / b
    return (1.0 - coolness) * a_idm + coolness * (a_cah + b * x / math.sqrt(1.0 + x * x))


@njit(cache=True)
def _real_conflict(av_y, v, av_s, av_v, av_gap, length, conflict_ttc):
    """merge_v3: the ramp vehicle is a real conflict, one a driver brakes for whether it
    yields or not: in the convergence area and moving over (lateral offset > 0), beside the
    driver's front (bumper gap down to minus a car length behind it) or ahead and closing with
    a TTC below ``conflict_ttc``."""
    if not (av_s >= 0.0 and av_y > 0.0 and av_gap > -2.0 * length):
        return False
    closing = v - av_v
    return av_gap <= 0.0 or (closing > 0.0 and av_gap < conflict_ttc * closing)


@njit(cache=True)
def _planned_yield(s, v, av_s, av_v, av_a, x_arrive, t_arrive, hw, s0, a_max, b, length,
                   yield_decel):
    """The merge_v3 yield (docs/drivers.md): the driver plans to have its own desired gap
    ``s*(v, v_av)`` (IDM's, with the ramp vehicle's speed) behind the ramp vehicle when that
    vehicle can first be in its lane (``t_arrive`` s from now, at ``x_arrive``), over at least
    :data:`YIELD_HORIZON` s (the vehicle moving on at its speed meanwhile; a braking one,
    ``av_a < 0``, no further than it gets braking on at ``av_a`` from ``av_s``, stopping
    if it would): a constant acceleration ``2 (x_then - L - s* - s - v t) / t^2`` with ``t =
    max(t_arrive, horizon)``, braking at most ``yield_decel`` (comfortable) and never
    accelerating beyond ``a_max``. Only a real conflict (:func:`_real_conflict`) brakes
    harder, whatever the decision."""
    s_star = _desired_gap(v, v - av_v, hw, s0, a_max, b)
    t = max(t_arrive, YIELD_HORIZON)
    x_then = x_arrive + max(av_v, 0.0) * (t - t_arrive)  # where the ramp vehicle is at t
    if av_a < 0.0:  # seen braking: it gets no further than braking on (to a stop)
        u = max(av_v, 0.0)
        travel = u * u / (-2.0 * av_a) if u + av_a * t <= 0.0 else u * t + 0.5 * av_a * t * t
        x_then = min(x_then, av_s + travel)
    a_plan = games.mean_acceleration(x_then - length - s_star - s, v, t)
    return min(max(a_plan, -yield_decel), a_max)


@njit(cache=True)
def reactive_idm(obs, headway, omega, prm, game, accel, reactive, yielding, last, since, stood,
                 hold):
    """The reactive IDM of every MV: ``obs`` ``(B, M, MV_OBS_DIM)`` (any strides),
    ``headway``/``omega`` ``(B, M)``, ``prm`` from :func:`param_vector`; writes ``accel``,
    ``reactive`` and ``yielding`` ``(B, M)``. Field indices as in merge_marl.sim.observation.

    Decision hysteresis: ``last`` ``(B, M)`` (int8: -1 none yet, 0 Yield, 1 Accelerate) and
    ``since`` (steps since it last changed) are the drivers' state, updated in place; a new
    Yield/Accelerate decision replaces the last one only after it was held ``hold`` steps
    (``hold = 0``: every step decides afresh, the stateless path).

    merge_v3's yield patience: ``stood`` ``(B, M)`` (int64, updated in place) counts the steps
    a yielding driver has stood still (below ``STANDSTILL_SPEED``) behind a ramp vehicle that
    stands still too; from ``YIELD_PATIENCE`` s on it no longer yields to it (it drives on,
    braking only for a real conflict) until it is no longer challenged."""
    s0, a_max, b, delta, v0, boost = prm[0], prm[1], prm[2], int(prm[3]), prm[4], prm[5]
    min_gap, cool, length, v_min, T, t_min = prm[6], prm[7], prm[8], prm[9], prm[10], prm[11]
    a_min, a_lim, ease_off, ease_gap = prm[12], prm[13], prm[14] > 0.5, prm[15]
    ease_decel = prm[16]
    v3, yield_decel, conflict_ttc = prm[17] > 0.5, prm[18], prm[19]
    main_y, lc_speed, lane0_y, lane_w = prm[20], prm[21], prm[22], prm[23]
    patience, v_stand = prm[24], prm[25]
    for i in range(obs.shape[0]):
        for k in range(obs.shape[1]):
            o = obs[i, k]
            s, v = o[0], o[1]
            has_leader = o[3] > 0.5
            gap = o[4] - s - length
            dv = v - o[5]
            hw = headway[i, k]
            a_real = _idm(v, gap, dv, has_leader, hw, s0, a_max, b, delta, v0, min_gap)
            if has_leader and (o[19] > 0.5 or o[28] > 0.5):
                # several lanes: vehicles cut in ahead; the ACC model (IDM with the
                # constant-acceleration heuristic) is Treiber & Kesting's car following for
                # them (plain IDM brakes at -3 m/s^2 for a vehicle changing in 17 m ahead
                # at 2 m/s slower)
                a_real = _acc_blend(a_real, v, o[5], o[6], gap, a_max, b, min_gap, cool)
            off = o[18] - (o[17] + 1.0) * lane_w  # changing lanes: in both, it follows both
            a2 = math.inf  # behind the other lane's leader (every branch below)
            if abs(off) > 1e-6 and (o[19] > 0.5 or o[28] > 0.5):
                side = 19 if off > 0.0 else 28
                if o[side] > 0.5 and o[side + 1] > 0.5:
                    g2 = o[side + 2] - s - length
                    a2 = _idm(v, g2, v - o[side + 3], True, hw, s0, a_max, b, delta, v0,
                              min_gap)
                    a2 = _acc_blend(a2, v, o[side + 3], o[side + 4], g2, a_max, b, min_gap,
                                    cool)
                    a_real = min(a_real, a2)
            # challenged: the AV arrives first, the MV's real leader arrives before the AV
            av_s, av_v = o[11], o[12]
            conflict = games.conflict_point(av_s)
            d_av, d_mv = conflict - av_s, conflict - s
            va, vm = max(av_v, v_min), max(v, v_min)
            t_av = d_av / va
            t_lead = (conflict - o[4]) / max(o[5], v_min) if has_leader else -math.inf
            # only a driver in lane 0 (wholly or changing lanes) meets the merging vehicle
            is_reactive = (o[15] > 0.5 and t_av < d_mv / vm and t_lead <= t_av
                           and o[18] < lane0_y)
            reactive[i, k] = is_reactive
            since[i, k] += 1
            yielding[i, k] = False
            if not is_reactive:
                stood[i, k] = 0
                accel[i, k] = min(max(a_real, a_min), a_lim)
                continue
            av_gap = av_s - s - length
            impatient = stood[i, k] >= patience  # it only counts with merge_v3
            if impatient:  # it stood long enough for a ramp vehicle that does not go: it goes
                yields = False
            elif game:
                yields = games.mv_best_response_yields(d_av, va, d_mv, vm, omega[i, k], t_lead,
                                                       T, t_min)
            else:
                yields = av_gap >= s0 + v * hw
            choice = 0 if yields else 1
            if hold > 0 and last[i, k] >= 0 and choice != last[i, k] and since[i, k] < hold:
                choice = last[i, k]  # too soon to change its mind
                yields = choice == 0
            if choice != last[i, k]:
                last[i, k] = choice
                since[i, k] = 0
            yielding[i, k] = yields
            if v3 and not impatient:
                stood[i, k] = stood[i, k] + 1 if (yields and v < v_stand and av_v < v_stand) \
                    else 0
            if yields and v3:
                # it is in the lane at the earliest once it has reached the conflict point and
                # moved over at a human lane-change speed: when, and where it is then
                t_lateral = max(main_y - o[14], 0.0) / lc_speed
                t_arrive = t_av + t_lateral
                x_arrive = conflict + va * t_lateral
                a_yield = min(a_real, _planned_yield(s, v, av_s, av_v, o[13], x_arrive,
                                                     t_arrive, hw, s0, a_max, b, length,
                                                     yield_decel))
                # the yield takes over as the ramp vehicle's lead in arrival grows (the
                # challenge begins at a margin of 0): continuous in the driver's state
                w = min((d_mv / vm - t_av) / YIELD_ONSET, 1.0)
                a = a_real + w * (a_yield - a_real)
            elif yields:
                a_virtual = _idm(v, av_gap, v - av_v, True, hw, s0, a_max, b, delta, v0,
                                 min_gap)
                if ease_off and (av_gap < 0.0 or (av_gap < ease_gap and av_s < 0.0)):
                    # the projected AV is not ahead of the MV's front bumper (behind it, or
                    # level and overlapping; with ease_off_gap > 0, closer than that while it
                    # is still on the ramp): no IDM leader, whose gap would be negative or tiny
                    # (IDM then brakes fully: an MV level with an AV 20 m up the ramp stopped
                    # dead; ACC's (1 - c) IDM share alone brakes at -6 m/s^2 behind a ramp
                    # vehicle entering its ramp 0.5 m ahead; beside it in the convergence area
                    # the vehicle is a real leader: a stopped one must be stopped behind);
                    # the MV eases off to reach the conflict point T after the AV (the paper's
                    # mean-acceleration law), never braking harder than IDM would
                    t_after = max(t_av + T, t_min)
                    law = games.mean_acceleration(d_mv, vm, t_after)
                    a_virtual = max(min(max(law, a_virtual), 0.0), -ease_decel)
                else:
                    a_virtual = _acc_blend(a_virtual, v, av_v, o[13], av_gap, a_max, b,
                                           min_gap, cool)
                a = min(a_real, a_virtual)
            else:
                a = min(_idm(v, gap, dv, has_leader, hw, s0, a_max, b, delta, v0 + boost,
                             min_gap), a_max, a2)
            if v3 and _real_conflict(o[14], v, av_s, av_v, av_gap, length, conflict_ttc):
                a_idm = _idm(v, av_gap, v - av_v, True, hw, s0, a_max, b, delta, v0, min_gap)
                a = min(a, _acc_blend(a_idm, v, av_v, o[13], av_gap, a_max, b, min_gap, cool))
            accel[i, k] = min(max(a, a_min), a_lim)


@njit(cache=True)
def _ahead(o, q, base, tau):
    """Vehicle fields ``s, v, a`` at ``o[base:base + 3]`` moved ``tau`` s ahead into ``q``."""
    s, v, a = o[base], o[base + 1], o[base + 2]
    t = tau
    if a < 0.0 and v + a * tau < 0.0:
        t = v / -a  # it stops before tau: its position is where it stops
    q[base] = s + v * t + 0.5 * a * t * t
    q[base + 1] = max(v + a * tau, 0.0)


@njit(cache=True)
def anticipate(obs, tau, out):
    """The Human Driver Model's temporal anticipation (Treiber, Kesting & Helbing, "Delays,
    inaccuracies and anticipation in microscopic traffic models", Physica A 360, 2006): every
    vehicle of MV observations ``obs`` ``(B, M, MV_OBS_DIM)`` (the driver itself, its leader,
    follower and challenger, when present) moved ``tau`` s ahead at constant acceleration,
    ``s + v tau + a tau^2 / 2`` and ``max(v + a tau, 0)``, into ``out`` (same shape; the other
    fields copied)."""
    for i in range(obs.shape[0]):
        for k in range(obs.shape[1]):
            o, q = obs[i, k], out[i, k]
            for f in range(obs.shape[2]):
                q[f] = o[f]
            _ahead(o, q, 0, tau)
            if o[3] > 0.5:
                _ahead(o, q, 4, tau)
            if o[7] > 0.5:
                _ahead(o, q, 8, tau)
            if o[15] > 0.5 or o[16] > 0.5:
                _ahead(o, q, 11, tau)
            for base in (20, 24, 29, 33):  # the adjacent lanes' leaders and followers
                if o[base] > 0.5:
                    _ahead(o, q, base + 1, tau)


@njit(cache=True)
def lag_step(applied, commanded, gain, emergency_decel, lagged, brake_step=math.inf,
             comfort_step=math.inf, comfort_decel=math.inf):
    """The response lag of every driver: ``applied`` ``(B, M)`` (the last applied
    accelerations, m/s^2) moves toward ``commanded`` by ``gain = Ts / tau`` of the difference,
    ``a <- a + (Ts / tau) (a_cmd - a)``, in place; where ``lagged`` ``(B, M)`` is False (the
    driver's first step, or no lag) the command is applied as it is. Emergency: when the
    command brakes harder than ``emergency_decel`` the applied value is ``min(lagged, a_cmd)``,
    so smoothing never delays an emergency stop.

    merge_v3's rate bounds (merge_v2 passes inf for all three): a command braking harder than
    ``comfort_decel`` (m/s^2) is urgent, and braking builds up at most ``brake_step`` per step
    (the human brake-onset rate ``J_onset Ts``), so an emergency stop takes the brake-onset
    time, never one step; any other command is reached changing the acceleration at most
    ``comfort_step`` per step (``J_comfort Ts``), either way."""
    for i in range(applied.shape[0]):
        for k in range(applied.shape[1]):
            cmd = commanded[i, k]
            if not lagged[i, k]:
                a = cmd
            else:
                prev = applied[i, k]
                a = prev + gain * (cmd - prev)
                if cmd < -emergency_decel:
                    a = min(a, cmd)
                if cmd < -comfort_decel:
                    a = max(a, prev - brake_step)
                else:
                    a = min(max(a, prev - comfort_step), prev + comfort_step)
            applied[i, k] = a


@njit(cache=True)
def relax_headway(obs, headway, effective, last_gap, gain, length, s0, v_min):
    """merge_v3's headway relaxation (Laval & Leclercq 2008; docs/drivers.md): ``effective``
    ``(B, M)`` time headways (s) the drivers follow with. When a driver finds itself closer to
    its leader than it would choose, at its first step (a NaN entry) or when a new leader
    appears at least a vehicle length closer than the last one (a vehicle cut in), its
    effective headway drops to the time gap it is in, ``(gap - s0) / max(v, v_min)`` (so that
    IDM's desired gap is the gap it has), and every step it relaxes toward its own
    ``headway``, ``T_eff <- T_eff + (Ts / tau)(T - T_eff)``. ``last_gap`` ``(B, M)`` keeps each
    driver's last bumper gap to its leader (inf without one)."""
    for i in range(obs.shape[0]):
        for k in range(obs.shape[1]):
            T = headway[i, k]
            o = obs[i, k]
            gap = o[4] - o[0] - length if o[3] > 0.5 else math.inf
            in_gap = max((gap - s0) / max(o[1], v_min), 0.0)
            if effective[i, k] != effective[i, k]:  # NaN: the first step
                effective[i, k] = min(T, in_gap)
            elif gap < last_gap[i, k] - length:  # a new leader, closer: a cut-in
                effective[i, k] = min(effective[i, k], in_gap)
            last_gap[i, k] = gap
            effective[i, k] += gain * (T - effective[i, k])


def rate_bounds(p: IDMParams) -> tuple[float, float, float]:
    """``(brake_step, comfort_step, comfort_decel)`` of :func:`lag_step` for drivers with
    parameters ``p``: merge_v3's ``brake_jerk Ts``, ``comfort_jerk Ts`` (m/s^2 per step) and
    ``b`` (m/s^2); merge_v2 has no rate bound (inf, inf, inf)."""
    if p.model != "v3":
        return math.inf, math.inf, math.inf
    return float(p.brake_jerk) * road.TS, float(p.comfort_jerk) * road.TS, float(p.b)


def desired_gap(v, v_leader, T, p: IDMParams = IDMParams()):
    """IDM desired bumper gap (m) ``s* = s0 + max(0, v T + v (v - v_leader) / (2 sqrt(a_max
    b)))`` at speed ``v`` and leader speed ``v_leader`` (m/s) with time headway ``T`` (s), NumPy
    broadcasting (a float for scalars): the ``s*`` of :func:`_idm`, for code outside the
    compiled kernels (the inflow entry rule)."""
    if type(v) is float and type(v_leader) is float and type(T) is float:  # one arrival's
        return float(_desired_gap(v, v - v_leader, T, p.s0, p.a_max, p.b))
    args = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (v, v_leader, T)))
    flat = [np.ascontiguousarray(x).reshape(-1) for x in args]
    out = np.empty(flat[0].shape[0])
    _desired_gap_many(*flat, p.s0, p.a_max, p.b, out)
    return out.reshape(args[0].shape) if args[0].ndim else float(out[0])


@njit(cache=True)
def _desired_gap_many(v, v_leader, T, s0, a_max, b, out):
    """:func:`_desired_gap` over flat arrays."""
    for i in range(v.shape[0]):
        out[i] = _desired_gap(v[i], v[i] - v_leader[i], T[i], s0, a_max, b)


def equilibrium_gap(v, T, p: IDMParams = IDMParams()):
    """IDM equilibrium bumper gap (m) of a driver keeping speed ``v`` (m/s) with time headway
    ``T`` (s) behind a leader at the same speed: ``s_e(v) = (s0 + v T) / sqrt(1 - (v /
    v0)^delta)`` (the IDM's steady state, Treiber & Kesting, *Traffic Flow Dynamics*, 2013);
    NumPy broadcasting."""
    v = np.asarray(v, dtype=float)
    return (p.s0 + v * np.asarray(T, dtype=float)) / np.sqrt(1.0 - (v / p.v0) ** p.delta)


def equilibrium_flow(v, T: float, p: IDMParams = IDMParams(), length: float | None = None):
    """IDM steady-state flow (veh/h) of a single lane where every driver keeps speed ``v`` (m/s)
    with time headway ``T`` (s): ``3600 v / (s_e(v) + L)``, ``s_e`` the
    :func:`equilibrium_gap` and ``L`` the vehicle length (m, default the road's)."""
    L = road.VEHICLE_LENGTH if length is None else float(length)
    return 3600.0 * np.asarray(v, dtype=float) / (equilibrium_gap(v, T, p) + L)


def lane_capacity(T: float, p: IDMParams = IDMParams(), length: float | None = None
                  ) -> tuple[float, float]:
    """``(capacity (veh/h), speed (m/s) at it)``: the maximum of :func:`equilibrium_flow` over
    ``0 < v < v0`` (bounded scalar search). With the section-6 IDM (v0 = 12 m/s, s0 = 2 m,
    delta = 4, L = 5 m) and T = 1.5 s: about 1,396 veh/h at 7.9 m/s. (``v0 / (s0 + v0 T + L)``,
    1,728 veh/h, is not the capacity: it ignores the free-road term, which makes the
    equilibrium gap grow without bound as v approaches v0.)"""
    from scipy.optimize import minimize_scalar

    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"T must be a positive time headway (s), got {T!r}")
    res = minimize_scalar(lambda v: -float(equilibrium_flow(v, T, p, length)),
                          bounds=(1e-6, p.v0 * (1.0 - 1e-9)), method="bounded",
                          options={"xatol": 1e-8})
    return float(-res.fun), float(res.x)


@njit(cache=True)
def _idm_many(v, gap, dv, T, v0, prm, out):
    """:func:`_idm` over flat arrays; ``gap = inf`` means no leader."""
    for i in range(v.shape[0]):
        lead = math.isfinite(gap[i])
        out[i] = _idm(v[i], gap[i] if lead else 1.0, dv[i] if lead else 0.0, lead, T[i],
                      prm[0], prm[1], prm[2], int(prm[3]), v0[i], prm[6])


def acc_acceleration(v: float, gap: float, v_lead: float, a_lead: float, T: float,
                     p: IDMParams = IDMParams(), v0: float | None = None) -> float:
    """Treiber & Kesting's ACC acceleration (m/s^2) of one vehicle at speed ``v`` (m/s) behind
    a leader ``gap`` m ahead (bumper to bumper) at ``v_lead`` (m/s) accelerating at ``a_lead``
    (m/s^2): IDM with time headway ``T`` (s) blended with the constant-acceleration heuristic
    (the MV model's response to a cut-in, :func:`_acc_blend`)."""
    a_idm = idm_acceleration(float(v), float(gap), float(v) - float(v_lead), float(T), p, v0)
    return float(_acc_blend(a_idm, float(v), float(v_lead), float(a_lead), float(gap), p.a_max,
                            p.b, MIN_GAP, ACC_COOLNESS))


def idm_acceleration(v, gap, dv, T, p: IDMParams = IDMParams(), v0: float | None = None):
    """IDM acceleration (m/s^2), broadcasting; ``gap = inf`` means no leader (free road)."""
    v0 = p.v0 if v0 is None else v0
    if all(isinstance(x, float | int) for x in (v, gap, dv, T, v0)):  # one vehicle: no arrays
        lead = math.isfinite(gap)
        return _idm(float(v), float(gap) if lead else 1.0, float(dv) if lead else 0.0, lead,
                    float(T), p.s0, p.a_max, p.b, p.delta, float(v0), MIN_GAP)
    args = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in
                                 (v, gap, dv, T, v0)))
    flat = [np.ascontiguousarray(a).reshape(-1) for a in args]
    out = np.empty(flat[0].shape[0])
    _idm_many(*flat, param_vector(p), out)
    return out.reshape(args[0].shape) if args[0].ndim else float(out[0])


def mv_acceleration(obs: np.ndarray, headway, omega, p: IDMParams = IDMParams(),
                    rule: str = "game"):
    """Acceleration (m/s^2) of MVs from their observations ``obs`` ``(..., MV_OBS_DIM)``.

    Returns ``(accel, reactive, yielding)``: the acceleration clipped to the bounds, whether the
    MV is challenged by the AV this step, and whether it yields (only true where reactive).
    ``headway`` (s) and ``omega`` broadcast against ``obs[..., 0]``. A single observation
    (1-D) returns Python floats/bools. One compiled loop serves every shape, so a batch gives
    bit-identical results to the same MVs evaluated one by one.
    """
    if rule not in DECISION_RULES:
        raise ValueError(f"unknown MV decision rule {rule!r}; valid: {list(DECISION_RULES)}")
    obs = np.asarray(obs, dtype=np.float64)
    prm = param_vector(p)
    if obs.ndim == 1:  # one MV: the compiled loop on a 1 x 1 batch
        out = np.empty((1, 1))
        flags = np.empty((2, 1, 1), dtype=np.bool_)
        reactive_idm(obs.reshape(1, 1, -1), np.full((1, 1), float(headway)),
                      np.full((1, 1), float(omega)), prm, rule == "game", out, flags[0],
                      flags[1], np.full((1, 1), -1, np.int8), np.zeros((1, 1), np.int64),
                      np.zeros((1, 1), np.int64), 0)
        return float(out[0, 0]), bool(flags[0, 0, 0]), bool(flags[1, 0, 0])
    lead = obs.shape[:-1]
    view = obs.reshape((1,) * (2 - len(lead)) + lead + obs.shape[-1:]) if len(lead) <= 2 \
        else obs.reshape(-1, 1, obs.shape[-1])  # (B, M, F): any strides, no copy for <= 3-D
    shape2 = view.shape[:2]
    hw = np.ascontiguousarray(np.broadcast_to(np.asarray(headway, np.float64), lead)
                              ).reshape(shape2)
    om = np.ascontiguousarray(np.broadcast_to(np.asarray(omega, np.float64), lead)
                              ).reshape(shape2)
    accel = np.empty(shape2)
    reactive = np.empty(shape2, dtype=np.bool_)
    yielding = np.empty(shape2, dtype=np.bool_)
    reactive_idm(view, hw, om, prm, rule == "game", accel, reactive, yielding,
                  np.full(shape2, -1, np.int8), np.zeros(shape2, np.int64),
                  np.zeros(shape2, np.int64), 0)
    return accel.reshape(lead), reactive.reshape(lead), yielding.reshape(lead)
