"""The merge_v3 MV driver (``mv_model = "v3"``, in development; docs/drivers.md) against
hand-computed responses: the planned yield, no braking for a ramp vehicle that pulls away, a
real conflict, an emergency brake that builds up, the comfort jerk, the relaxed start, a ramp
vehicle seen braking, and the v3 ramp driver's situational gaps. merge_v2's driver is unchanged
(benchmarks/trajectory_hashes.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import merge_marl
from merge_marl.sim.driver_bank import OneDriver
from merge_marl.sim.human import BRAKE_ONSET_JERK
from merge_marl.sim.idm import IDMParams, mv_acceleration
from merge_marl.sim.observation import MV_FIELDS, MV_INDEX
from merge_marl.sim.scenario import ScenarioError, get_scenario

V3 = IDMParams(model="v3")
V2 = IDMParams(model="v2")
A_MAX, B, S0, V0, L = 1.5, 2.0, 2.0, 12.0, 5.0
LATERAL_TIME = 1.75 / 1.2  # half a lane at the human lane-change speed (s)


def _obs(**fields) -> np.ndarray:
    o = np.zeros(len(MV_FIELDS))
    for k, v in fields.items():
        o[MV_INDEX[k]] = v
    return o


def _free(v: float) -> float:
    return A_MAX * (1.0 - (v / V0) ** 4)


def test_v3_is_the_default_everywhere():
    assert IDMParams().model == "v3"
    for name in ("S1", "S2", "S3", "random", "inflow-25"):
        assert get_scenario(name).mv_model == "v3"
    with pytest.raises(ScenarioError, match="'mv_model' must be one of"):
        get_scenario("S1", mv_model="v4")
    with pytest.raises(ValueError, match="yield_decel"):
        IDMParams(model="v3", yield_decel=0.0)


def test_planned_yield_by_hand():
    """MV at -60 m, 10 m/s, T = 1.5 s, no leader; the AV on the ramp at -40 m, 10 m/s, 2 s
    ahead in arrival (past the 1 s onset: the plan applies in full). The AV can be in the lane
    at the earliest after reaching the merge point (4 s) and moving half a lane over at 1.2 m/s
    (1.4583 s), 14.583 m past the merge point (beyond the 3 s planning horizon). The MV plans its
    desired gap ``s* = 2 + 10 * 1.5 = 17 m`` behind that: ``a = 2 (14.583 - 5 - 17 + 60 - 10 *
    5.4583) / 5.4583^2 = -0.13426`` (merge_v2 follows the projected AV with ACC: about -1.0)."""
    obs = _obs(s=-60.0, v=10.0, av_s=-40.0, av_v=10.0, av_signal=1)
    t = 4.0 + LATERAL_TIME
    expect = 2.0 * (10.0 * LATERAL_TIME - L - 17.0 + 60.0 - 10.0 * t) / t**2
    assert expect == pytest.approx(-0.13426, abs=1e-5)
    acc, reactive, yielding = mv_acceleration(obs, 1.5, 0.05, V3)
    assert reactive and yielding and acc == pytest.approx(expect, rel=1e-9)
    v2, _, _ = mv_acceleration(obs, 1.5, 0.05, V2)
    assert v2 < -0.9
    # the plan never brakes harder than the comfortable yield deceleration
    # (MV at -45 m, 12 m/s, the AV at -27 m, 10 m/s, 1.05 s ahead: the plan asks -2.6 m/s^2)
    acc, _, yielding = mv_acceleration(_obs(s=-45.0, v=12.0, av_s=-27.0, av_v=10.0,
                                            av_signal=1), 1.5, 0.05, V3)
    assert yielding and acc == pytest.approx(-2.0)


def test_no_braking_for_a_ramp_vehicle_ahead_and_pulling_away():
    """Issue 20's case: the MV at -18.8 m doing 7 m/s, the ramp vehicle 2.4 m ahead in projection
    at 11.4 m/s. In the lane at the earliest 1.4386 + 1.4583 = 2.8969 s from now, 16.625 m past
    the merge point, and 17.80 m at the 3 s horizon; the MV's desired gap behind a faster
    vehicle is ``s0`` (IDM's dynamic term is negative): the plan asks ``+1.91 m/s^2``, so the
    MV keeps its free-road acceleration,
    ``1.5 (1 - (7/12)^4) = 1.3263``. merge_v2 brakes in this state (its ease-off law toward
    arriving 1.5 s after the AV)."""
    obs = _obs(s=-18.8, v=7.0, av_s=-16.4, av_v=11.4, av_signal=1)
    acc, reactive, yielding = mv_acceleration(obs, 1.0, 0.05, V3)
    assert reactive and yielding
    assert acc == pytest.approx(_free(7.0), rel=1e-12) == pytest.approx(1.3263, abs=1e-4)
    assert mv_acceleration(obs, 1.0, 0.05, V2)[0] < 0.0


def test_a_vehicle_cutting_in_close_is_a_real_conflict():
    """In the convergence area 5 m ahead (bumper), 4 m/s slower and moving over (y = 1 m): TTC
    1.25 s < 3 s, followed with ACC. By hand: ``s* = 2 + 18 + 12 * 4 / (2 sqrt 3) = 33.856``,
    ``a_IDM = -1.5 (33.856 / 5)^2 = -68.77``, CAH ``-4^2 / 10 = -1.6``, ``a_ACC = 0.01 a_IDM +
    0.99 (-1.6 + 2 x / sqrt(1 + x^2))`` with ``x = (a_IDM + 1.6) / 2``: -4.2509. Not yet moving
    over (y = 0), the same vehicle gets the planned yield: the plan asks far more than -2 m/s^2
    (bounded there), and 0.8333 s into the 1 s onset it is blended with the free road's 0:
    ``0 + 0.8333 (-2 - 0) = -1.6667``."""
    s_star = 2.0 + 18.0 + 48.0 / (2.0 * math.sqrt(3.0))
    a_idm = -A_MAX * (s_star / 5.0) ** 2
    x = (a_idm + 1.6) / B
    a_acc = 0.01 * a_idm + 0.99 * (-1.6 + B * x / math.sqrt(1.0 + x * x))
    assert a_acc == pytest.approx(-4.2509, abs=1e-4)
    cut_in = dict(s=10.0, v=12.0, av_s=20.0, av_v=8.0, av_signal=1)
    acc, reactive, yielding = mv_acceleration(_obs(**cut_in, av_y=1.0), 1.5, 0.05, V3)
    assert reactive and yielding and acc == pytest.approx(a_acc, rel=1e-9)
    acc, _, _ = mv_acceleration(_obs(**cut_in, av_y=0.0), 1.5, 0.05, V3)
    assert acc == pytest.approx((10.0 / 12.0) * -2.0, rel=1e-9)
    # a driver that does not yield (the gap rule: 5 m < s0 + v T = 20 m) brakes for the real
    # conflict all the same; merge_v2's accelerates with its boosted desired speed
    acc, reactive, yielding = mv_acceleration(_obs(**cut_in, av_y=1.0), 1.5, 0.95, V3,
                                              rule="gap")
    assert reactive and not yielding and acc == pytest.approx(a_acc, rel=1e-9)
    assert mv_acceleration(_obs(**cut_in, av_y=1.0), 1.5, 0.95, V2, rule="gap")[0] > 0.0


def test_an_emergency_brake_builds_up_over_the_onset_time():
    """A stopped vehicle appears 2 m ahead of a driver at 10 m/s: the command is the -6 m/s^2
    limit at once; merge_v2 applies it in one step, merge_v3 builds up at the UN R157 reference
    driver's 0.774 g in 0.6 s, 1.2655 m/s^2 per step, from where it was."""
    step = BRAKE_ONSET_JERK * 0.1
    assert step == pytest.approx(0.774 * 9.81 / 0.6 * 0.1) == pytest.approx(1.26549, abs=1e-5)
    free = _obs(s=-100.0, v=10.0)
    blocked = _obs(s=-100.0, v=10.0, leader_present=1, leader_s=-93.0, leader_v=0.0)
    for model, expect in (("v2", [-6.0] * 6), ("v3", None)):
        drv = OneDriver(IDMParams(model=model, reaction_delay=0.0), "game", 1.5, 0.5)
        first = drv(free)[0]
        # merge_v2 applies the first command as it is; merge_v3 enters cruising (0) and moves
        # toward its free-road 0.7766 at most at the comfort jerk, 2 m/s^3 x 0.1 s
        assert first == pytest.approx(_free(10.0) if model == "v2" else 0.2)
        got = [drv(blocked)[0] for _ in range(6)]
        if expect is None:
            expect = [max(first - step * (k + 1), -6.0) for k in range(6)]
            assert expect[-1] == -6.0 and expect[3] > -6.0  # about 0.5 s to the limit
        assert got == pytest.approx(expect, abs=1e-12)


def test_the_start_relaxes_from_the_gap_a_driver_is_in():
    """A driver of T = 3 s starting 10.5 m behind its leader at 10 m/s (S3's MV4 behind MV5):
    merge_v2 brakes at the limit at once; merge_v3 starts at the time gap it is in,
    ``(10.5 - 2) / 10 = 0.85 s``, relaxed one step toward 3 s (``0.85 + 0.01 * 2.15 =
    0.8715``): ``s* = 2 + 8.715``, ``a = 1.5 (1 - (10/12)^4 - (10.715 / 10.5)^2) = -0.7854``."""
    obs = _obs(s=-85.5, v=10.0, leader_present=1, leader_s=-70.0, leader_v=10.0)
    T_eff = 0.85 + 0.01 * (3.0 - 0.85)
    expect = _free(10.0) - A_MAX * ((S0 + 10.0 * T_eff) / 10.5) ** 2
    assert expect == pytest.approx(-0.7854, abs=1e-4)
    v3 = OneDriver(V3, "game", 3.0, 0.05)
    # the command; the applied value starts from cruising (0) and moves at most 0.2 m/s^2
    assert v3(obs)[0] == pytest.approx(-0.2, rel=1e-12)
    assert v3.last_command == pytest.approx(expect, rel=1e-9)
    assert OneDriver(V2, "game", 3.0, 0.05)(obs)[0] == -6.0


def test_v3_runs_in_every_family_and_in_the_vector_env():
    for name in ("S1", "random", "inflow-10"):
        ep = merge_marl.run_episode(name, "egt", 0, mv_model="v3", counterfactual=True)
        assert np.isfinite(ep.metrics["mv_hard_brakes"])
    env = merge_marl.vector_env(2, "S3", mv_model="v3")
    env.reset(seed=0)
    env.step(np.zeros((2, 2), np.float32))


def test_the_comfort_jerk_bounds_normal_driving_not_an_urgent_brake():
    """``lag_step`` by hand (gain 1/3, 0.1 s steps): from 0, a command of +1.5 m/s^2 moves the
    lag 0.5 but the comfort jerk 2 m/s^3 allows 0.2; a command of -1.5 (comfortable) likewise
    -0.2; a command of -2.5 (beyond b = 2: urgent) takes the lag's -0.8333, bounded only by the
    brake-onset 1.2655; a command of -4 (beyond the 3 m/s^2 emergency) is applied at once up to
    the onset bound, -1.2655. merge_v2's bounds (inf) leave the lag's values."""
    from merge_marl.sim.idm import lag_step, rate_bounds

    for cmd, v3, v2 in ((1.5, 0.2, 0.5), (-1.5, -0.2, -0.5), (-2.5, -2.5 / 3, -2.5 / 3),
                        (-4.0, -BRAKE_ONSET_JERK * 0.1, -4.0)):
        for params, expect in ((V3, v3), (V2, v2)):
            applied = np.zeros((1, 1))
            lag_step(applied, np.array([[cmd]]), params.lag_gain, params.emergency_decel,
                     np.ones((1, 1), dtype=bool), *rate_bounds(params))
            assert applied[0, 0] == pytest.approx(expect, rel=1e-12), (cmd, params.model)


def test_a_ramp_vehicle_seen_braking_is_planned_for_braking_on():
    """MV at 80 m doing 6 m/s, T = 0.5 s, no leader; the ramp vehicle in the convergence area
    at 88 m doing 5 m/s and braking at -1.5 m/s^2, not yet moving over (y = 0). It is to be in
    the lane 1.4583 s from now (half a lane at 1.2 m/s) at 88 + 5 x 1.4583 = 95.29 m, and at
    the 3 s horizon at 103 m at constant speed; braking on it stops after 5^2 / 3 = 8.333 m,
    at 96.333 m. The desired gap behind it: ``s* = 2 + 6 x 0.5 + 6 x 1 / (2 sqrt 3) =
    6.7321``; the plan ``2 (96.333 - 5 - 6.7321 - 80 - 18) / 9 = -2.9775`` brakes at the
    comfortable -2 (at constant speed: ``2 (103 - 5 - 6.7321 - 80 - 18) / 9 = -1.4960``)."""
    obs = _obs(s=80.0, v=6.0, av_s=88.0, av_v=5.0, av_a=-1.5, av_signal=1)
    s_star = 2.0 + 3.0 + 6.0 / (2.0 * math.sqrt(3.0))
    braking_on = 2.0 * (88.0 + 25.0 / 3.0 - L - s_star - 80.0 - 18.0) / 9.0
    constant = 2.0 * (88.0 + 5.0 * 3.0 - L - s_star - 80.0 - 18.0) / 9.0
    assert braking_on == pytest.approx(-2.9775, abs=1e-4)
    assert constant == pytest.approx(-1.4960, abs=1e-4)
    acc, reactive, yielding = mv_acceleration(obs, 0.5, 0.95, V3)
    assert reactive and yielding and acc == pytest.approx(-2.0)
    obs[MV_INDEX["av_a"]] = 0.0
    acc, _, yielding = mv_acceleration(obs, 0.5, 0.95, V3)
    assert yielding and acc == pytest.approx(constant, rel=1e-9)


def test_the_v3_ramp_driver_accepts_shorter_gaps_as_the_area_runs_out_and_when_the_lag_yields():
    """``situational_critical_gap`` by hand: own gaps 1.2 s lead and 2.0 s lag, floor 0.5 s. On
    the ramp: its own. 30 m into a 100 m area (70 m left): ``0.5 + 0.7 x 0.7 = 0.99`` s lead and
    ``0.5 + 1.5 x 0.7 = 1.55`` s lag; a lag vehicle not closing in (9 m/s behind the driver's
    10) is accepted at 0.5 s; at the end both are 0.5 s."""
    from merge_marl.sim.gap_acceptance import CriticalGap, situational_critical_gap

    own = CriticalGap(1.2, 2.0)
    assert situational_critical_gap(own, -10.0, 110.0, 10.0, 11.0) == own
    mid = situational_critical_gap(own, 30.0, 70.0, 10.0, 11.0)
    assert (mid.lead_s, mid.lag_s) == pytest.approx((0.99, 1.55), rel=1e-12)
    assert situational_critical_gap(own, 30.0, 70.0, 10.0, 9.0).lag_s == 0.5
    assert situational_critical_gap(own, 30.0, 70.0, 10.0, math.nan).lag_s == mid.lag_s
    end = situational_critical_gap(own, 100.0, 0.0, 10.0, 11.0)
    assert (end.lead_s, end.lag_s) == (0.5, 0.5)
