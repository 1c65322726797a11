"""A human ramp driver: IDM on the ramp and in the convergence area, gap acceptance to merge.

The built-in human driver of a ramp vehicle (docs/spec.md section 13, policy ``ramp-idm``): the
reference "what a human would do" in the AV's place, and the driver of the human ramp vehicles
of the mixed-autonomy plan. It plugs into the AV slot through the same policy interface as every
planner and reads only the AV observation (:mod:`merge_marl.sim.observation`).

* **Longitudinal**: IDM (:func:`merge_marl.sim.idm.idm_acceleration`, the section-6 parameters,
  its own time headway) to the nearest vehicle ahead: on the ramp and in the convergence area,
  the end of the convergence area is a stopped virtual leader
  (:func:`merge_marl.sim.gap_acceptance.lane_end_gap`), so a driver that finds no acceptable gap
  stops short of it and waits; the ramp vehicle ahead of it in the ramp lane (its ramp leader,
  several ramp vehicles); once the lateral move has started, the main-lane vehicle ahead (the
  nearest binds). **After the merge it is a main-road driver**: the MV model's reactive IDM
  (:func:`merge_marl.sim.idm.reactive_idm`, its headway, style ``omega(T)``, the decision
  hysteresis) with the signalling ramp vehicle cutting in ahead of it (observation fields 6-9)
  as its challenger: a human who has merged yields to the next ramp vehicle as any MV does.
* **Lateral**: in the convergence area, the driver starts its lane change when the gap beside
  it passes the critical-gap test on both sides
  (:func:`merge_marl.sim.gap_acceptance.accepts_gap`, its own lead and lag critical time gaps
  drawn once per episode with :func:`~merge_marl.sim.gap_acceptance.sample_critical_gaps`), and
  moves at ``LATERAL_SPEED`` = 1.2 m/s (as EGT: exiD car merges peak at 1.0-1.35 m/s) to the main
  lane's centre (the env counts the merge from half a lane); a started move is not aborted.
* **Human timing**: it acts on what it perceived ``reaction_delay`` (0.5 s) ago and its applied
  acceleration follows the command through the MV model's response lag (0.3 s,
  :func:`merge_marl.sim.idm.lag_step`, the same recursion and emergency bypass).

Ids in the observation are MV indices; "ahead" and "behind" are by position along the main road
(the ramp vehicle's ``s`` is its projected position).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from merge_marl import games
from merge_marl.planning.priority import Observed, unpack_av_obs
from merge_marl.sim import road
from merge_marl.sim.delay import DelayLine
from merge_marl.sim.gap_acceptance import (
    CriticalGap,
    accepts_gap,
    lane_end_gap,
    sample_critical_gaps,
    situational_critical_gap,
)
from merge_marl.sim.human import check_mv_model, omega_from_headway
from merge_marl.sim.idm import (
    IDMParams,
    acc_acceleration,
    anticipate,
    idm_acceleration,
    lag_step,
    param_vector,
    rate_bounds,
    reactive_idm,
    relax_headway,
)
from merge_marl.sim.observation import MV_OBS_DIM

#: Lateral speed of the lane change (m/s): the road's human-like one, as EGT's.
LATERAL_SPEED = road.LANE_CHANGE_SPEED


def _nearest(u: Observed) -> tuple[int, int]:
    """Indices (into the observed arrays) of the nearest main-lane vehicle at or ahead of the
    ramp vehicle's position and of the nearest behind it (-1 for none)."""
    ahead, behind = u.mv_s >= u.s, u.mv_s < u.s
    lead = int(np.argmin(np.where(ahead, u.mv_s, np.inf))) if ahead.any() else -1
    lag = int(np.argmax(np.where(behind, u.mv_s, -np.inf))) if behind.any() else -1
    return lead, lag


def _sv(u: Observed, j: int) -> tuple[float, float]:
    return (float(u.mv_s[j]), float(u.mv_v[j])) if j >= 0 else (math.nan, math.nan)


def neighbours(obs: np.ndarray) -> tuple[float, float, float, float]:
    """``(lead_s, lead_v, lag_s, lag_v)``: the nearest observed MV at or ahead of the ramp
    vehicle's position and the nearest behind it (NaN for none), from an AV observation."""
    u = unpack_av_obs(obs)
    lead, lag = _nearest(u)
    return _sv(u, lead) + _sv(u, lag)


class RampIDMPolicy:
    """Human ramp driver: IDM plus a critical-gap lane change (module docstring)."""

    role = "av"
    description = ("human ramp driver: IDM, lane change when its critical lead and lag gaps "
                   "are met (per-driver, log-normal), waits at the end of the convergence area")

    #: The scenario field it reads when it drives the AV slot (the env's own human ramp drivers
    #: get theirs through ``params``): the main-road driver model, merge_v2 or merge_v3.
    scenario_kwargs: ClassVar[dict[str, str]] = {"mv_model": "model"}

    def __init__(self, headway: float = 1.5, critical: CriticalGap | None = None,
                 params: IDMParams | None = None, lane_change_acc: bool = False,
                 model: str | None = None) -> None:
        """``headway``: IDM time headway (s); ``critical``: fixed critical gaps (None: drawn
        per episode from the reset seed); ``params``: IDM, reaction delay and response lag;
        ``lane_change_acc``: during its lane change follow the main-lane vehicle ahead with
        ACC (IDM blended with the constant-acceleration heuristic) instead of plain IDM, which
        brakes at -6 m/s^2 right after accepting a short lead gap at a conservative headway
        (the env's human ramp drivers in the inflow family; False in the AV slot of Table
        II); ``model``: the driver model (``"v2"`` or ``"v3"``) replacing ``params.model``
        (None: keep it)."""
        if not (isinstance(headway, int | float) and math.isfinite(headway) and headway > 0):
            raise ValueError(f"headway must be a positive number of seconds, got {headway!r}")
        self.headway = float(headway)
        self.params = IDMParams() if params is None else params
        if model is not None:
            self.params = dataclasses.replace(self.params, model=check_mv_model(model))
        self._v3 = self.params.model == "v3"
        # merge_v3's ramp drivers always move into their gap with ACC
        self.lane_change_acc = bool(lane_change_acc) or self._v3
        self.fixed_critical = critical
        self.critical = critical or CriticalGap()
        self._delay = DelayLine(self.params.delay_steps)
        self._applied = np.zeros((1, 1))
        self._lagged = np.zeros((1, 1), dtype=bool)
        self._changing = False
        # after the merge it drives as the MV model does (a main-road driver): its reactive IDM
        # with the decision hysteresis, style omega(T)
        self._prm = param_vector(self.params)
        self._rates = rate_bounds(self.params)  # merge_v3's jerk bounds (merge_v2: none)
        self._omega = np.full((1, 1), float(omega_from_headway(self.headway)))
        self._hw = np.full((1, 1), self.headway)  # the headway it follows with (s)
        # merge_v3: after cutting in at a short gap it follows at the gap it took and relaxes
        # to its own headway (relax_headway, as the MV model's drivers)
        self._own_hw = np.full((1, 1), self.headway)
        self._last_gap = np.full((1, 1), np.inf)
        self._seen = np.zeros((1, 1, MV_OBS_DIM))
        self._mv_out = (np.zeros((1, 1)), np.zeros((1, 1), dtype=bool),
                        np.zeros((1, 1), dtype=bool))
        self._last = np.full((1, 1), -1, dtype=np.int8)
        self._since = np.zeros((1, 1), dtype=np.int64)
        self._stood = np.zeros((1, 1), dtype=np.int64)  # merge_v3 yield patience
        self.last_decision: dict = {}

    def reset(self, agent: str, seed: int | None = None) -> None:
        if self.fixed_critical is None:
            lead, lag = sample_critical_gaps(1, np.random.default_rng(seed))
            self.critical = CriticalGap(float(lead[0]), float(lag[0]))
        self._delay.reset()
        self._applied[:] = 0.0
        self._lagged[:] = self.params.starts_lagged
        self._changing = False
        self._hw[:] = np.nan if self._v3 else self.headway
        self._last_gap[:] = np.inf
        self._last[:] = -1
        self._since[:] = 0
        self._stood[:] = 0
        self.last_decision = {}

    def _as_main_road_driver(self, o: np.ndarray, u: Observed, lead: int, lag: int) -> float:
        """The MV model's commanded acceleration (m/s^2) for this driver once merged, from its
        (delayed) AV-layout observation ``o`` (unpacked: ``u``): its main-lane leader and
        follower (indices ``lead``, ``lag`` of :func:`_nearest`), its challenger (fields 6-9:
        the signalling ramp vehicle cutting in ahead) as the "AV"."""
        mv = np.zeros(MV_OBS_DIM)
        mv[0:3] = o[0:3]
        if lead >= 0:
            mv[3:7] = [1.0, u.mv_s[lead], u.mv_v[lead], u.mv_a[lead]]
        if lag >= 0:
            mv[7:11] = [1.0, u.mv_s[lag], u.mv_v[lag], u.mv_a[lag]]
        if u.ramp_vehicle is not None:
            mv[11:14] = u.ramp_vehicle
            mv[15] = 1.0  # it signals: it has not merged
        accel, reactive, yielding = self._mv_out
        seen = mv.reshape(1, 1, -1)
        if self.params.anticipation:  # as the MV model's drivers (IDMParams.anticipation)
            ahead = np.empty_like(seen)
            anticipate(seen, self.params.reaction_delay, ahead)
            seen = ahead
        reactive_idm(seen, self._hw, self._omega, self._prm, True, accel,
                     reactive, yielding, self._last, self._since, self._stood,
                     self.params.hold_steps)
        return float(accel[0, 0])

    def _relaxed_headway(self, s: float, v: float, lead_s: float, lead_v: float,
                         merged: bool) -> float:
        """merge_v3: the headway (s) it follows with, from the MV model's relaxation
        (:func:`merge_marl.sim.idm.relax_headway`); its leader is the main-lane vehicle ahead
        once its lane change has started, so the gap it accepted is a cut-in."""
        seen = self._seen
        seen[0, 0, 0:2] = s, v
        follows = (self._changing or merged) and not math.isnan(lead_s)
        seen[0, 0, 3:6] = (1.0, lead_s, lead_v) if follows else (0.0, 0.0, 0.0)
        relax_headway(seen, self._own_hw, self._hw, self._last_gap,
                      road.TS / self.params.relax_time, road.VEHICLE_LENGTH, self.params.s0,
                      games.V_MIN)
        return float(self._hw[0, 0])

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = self._delay.push(np.asarray(obs, dtype=np.float64))
        s, v, merged = float(o[0]), float(o[1]), bool(o[5] > 0.5)
        conv_end = s + float(o[4])
        u = unpack_av_obs(o)
        lead, lag = _nearest(u)
        (lead_s, lead_v), (lag_s, lag_v) = _sv(u, lead), _sv(u, lag)
        in_conv = s >= 0.0 and not merged
        if in_conv and not self._changing:
            critical = self.critical
            if self._v3:  # merge_v3: shorter gaps as the area runs out, cooperation
                critical = situational_critical_gap(critical, s, float(o[4]), v, lag_v)
            self._changing = bool(accepts_gap(s, v, lead_s, lead_v, lag_s, lag_v, critical))
        headway = self._relaxed_headway(s, v, lead_s, lead_v, merged) if self._v3 \
            else self.headway
        gaps = []  # (bumper gap, leader speed) of everything this driver follows
        if not merged:
            gaps.append((lane_end_gap(s, conv_end), 0.0))
            if o[6] > 0.5:  # the ramp vehicle ahead of it in the ramp lane
                gaps.append((float(o[7]) - s - road.VEHICLE_LENGTH, float(o[8])))
        if not math.isnan(lead_s) and self._changing and not merged and not self.lane_change_acc:
            gaps.append((lead_s - s - road.VEHICLE_LENGTH, lead_v))
        if not merged:
            cmd = min(idm_acceleration(v, g, v - lv, headway, self.params)
                      for g, lv in gaps)
            if not math.isnan(lead_s) and self._changing and self.lane_change_acc:
                # the gap it moves into, with ACC (a short accepted gap is opened gently)
                cmd = min(cmd, acc_acceleration(v, lead_s - s - road.VEHICLE_LENGTH, lead_v,
                                                float(u.mv_a[lead]), headway, self.params))
        else:
            cmd = self._as_main_road_driver(o, u, lead, lag)
        cmd = min(max(cmd, road.A_MIN), road.A_MAX)
        lag_step(self._applied, np.array([[cmd]]), self.params.lag_gain,
                 self.params.emergency_decel, self._lagged, *self._rates)
        self._lagged[:] = self.params.response_lag > 0
        # a started lane change runs on to the main lane's centre (merged from half a lane)
        lateral = LATERAL_SPEED if self._changing and float(o[3]) < road.LANE_WIDTH else 0.0
        self.last_decision = {"decision": "merge" if self._changing or merged else "wait",
                              "critical_gap": [self.critical.lead_s, self.critical.lag_s]}
        return np.array([self._applied[0, 0], lateral], dtype=np.float32)
