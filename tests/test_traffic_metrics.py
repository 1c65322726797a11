"""Traffic metrics against tiny hand-built arrays with hand-computed answers, plus edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from merge_marl.eval import traffic as tm
from merge_marl.eval.metrics import METRIC_INFO
from merge_marl.eval.traffic import TRAFFIC_METRIC_INFO, compute_traffic

nan = math.nan
DT = 1.0     # s between rows (a round step keeps the hand arithmetic readable)
EXIT = 100.0  # m

# Three vehicles, five rows (4 s of episode time):
#   A, main road, leaves early: crosses the exit between rows 0 and 1, gone after row 2
#   B, ramp, enters late at row 1 and reaches the merge point s = 0 at row 4
#   C, main road, stopped all episode
S = np.array([
    # A      B      C
    [90.0, nan, 50.0],
    [100.0, -10.0, 50.0],
    [110.0, -5.0, 50.0],
    [nan, -2.0, 50.0],
    [nan, 0.0, 50.0],
])
V = np.array([
    [10.0, nan, 0.0],
    [10.0, 5.0, 0.0],
    [10.0, 3.0, 0.0],
    [nan, 1.5, 0.0],
    [nan, 1.0, 0.0],
])
IS_RAMP = np.array([False, True, False])
MERGED = np.array([False, True, False])


def test_throughput_hand_computed():
    # one crossing (A: 90 -> 100 reaches the exit at row 1) over (5 - 1) * 1 s = 4 s
    assert tm.throughput_vph(S, DT, EXIT) == pytest.approx(1 / 4 * 3600)  # 900 veh/h
    # the same rows 0.1 s apart: 1 / 0.4 s
    assert tm.throughput_vph(S, 0.1, EXIT) == pytest.approx(9000.0)
    # an exit at 110: A's last position reaches it exactly; at 110.01 nobody crosses
    assert tm.throughput_vph(S, DT, 110.0) == pytest.approx(900.0)
    assert tm.throughput_vph(S, DT, 110.01) == 0.0
    # an exit at 95: A started below it and crossed; C at 50 never did
    assert tm.throughput_vph(S, DT, 95.0) == pytest.approx(900.0)


def test_vehicle_starting_beyond_the_exit_does_not_count():
    s = np.array([[101.0, 99.0], [102.0, 101.0]])
    assert tm.throughput_vph(s, DT, EXIT) == pytest.approx(1 / 1 * 3600)  # only the second


def test_mean_speed_hand_computed():
    # A: 10 + 10 + 10, B: 5 + 3 + 1.5 + 1, C: 0 x 5  ->  40.5 over 12 samples
    assert tm.mean_speed(S, V) == pytest.approx(40.5 / 12)  # 3.375 m/s


def test_total_delay_hand_computed():
    # v_free = 10 m/s:
    #   A: observed rows 0..2 = 2 s, 20 m -> free 2 s, delay 0
    #   B: rows 1..4 = 3 s, 10 m -> free 1 s, delay 2 s
    #   C: rows 0..4 = 4 s, 0 m (stopped) -> delay 4 s
    assert tm.total_delay_s(S, DT, v_free=10.0) == pytest.approx(6.0)
    # v_free = 8 m/s: A is faster than free flow (2 s < 2.5 s), clipped to 0, not -0.5 s;
    # B: 3 - 10/8 = 1.75 s; C: 4 s
    assert tm.total_delay_s(S, DT, v_free=8.0) == pytest.approx(5.75)
    # default v_free is the IDM v0 = 12 m/s: A 2 - 20/12 = 1/3 s, B 3 - 10/12 = 13/6 s, C 4 s
    assert tm.total_delay_s(S, DT) == pytest.approx(1 / 3 + 13 / 6 + 4)


def test_ramp_merge_rate_hand_computed():
    assert tm.ramp_merge_rate(S, IS_RAMP, MERGED) == 1.0  # B reached s = 0 (>=) and merged
    # five ramp vehicles over 3 rows: merged; reached but waiting; never reached (excluded);
    # reached and merged; a main-road vehicle (ignored even if flagged merged)
    s = np.array([
        [-5.0, 80.0, -60.0, nan, 10.0],
        [5.0, 95.0, -55.0, -1.0, 20.0],
        [15.0, 98.0, -50.0, 0.5, 30.0],
    ])
    is_ramp = np.array([True, True, True, True, False])
    merged = np.array([True, False, False, True, True])
    assert tm.ramp_merge_rate(s, is_ramp, merged) == pytest.approx(2 / 3)
    # measured from 50 m instead: only the waiting vehicle got that far -> 0 of 1
    assert tm.ramp_merge_rate(s, is_ramp, merged, conv_start=50.0) == 0.0


def test_ramp_wait_hand_computed():
    # B's steps 1->2 (5 m/s), 2->3 (3 m/s), 3->4 (1.5 m/s < 2): 1 step of 1 s; its last row's
    # 1.0 m/s is held over no step. Only B is a ramp vehicle.
    assert tm.ramp_wait_s(S, V, DT, IS_RAMP) == pytest.approx(1.0)
    # every vehicle treated as a ramp vehicle: A 0 s, B 1 s, C stopped 4 steps = 4 s -> 5/3
    assert tm.ramp_wait_s(S, V, DT, np.ones(3, bool)) == pytest.approx(5 / 3)
    # the threshold is strict: B's 1.5 m/s is not below a 1.5 m/s threshold
    assert tm.ramp_wait_s(S, V, DT, IS_RAMP, v_wait=1.5) == 0.0
    assert tm.ramp_wait_s(S, V, 0.1, IS_RAMP) == pytest.approx(0.1)


def test_collisions_per_vehicle_km_hand_computed():
    # distance: A 20 m, B 10 m, C 0 m -> 0.03 veh-km
    assert tm.vehicle_km(S) == pytest.approx(0.03)
    assert tm.collisions_per_vehicle_km(S, 1) == pytest.approx(1 / 0.03)
    assert tm.collisions_per_vehicle_km(S, 0) == 0.0


def test_no_ramp_vehicles_is_nan():
    none = np.zeros(3, dtype=bool)
    assert math.isnan(tm.ramp_merge_rate(S, none, none))
    assert math.isnan(tm.ramp_wait_s(S, V, DT, none))
    # a ramp vehicle that never appears counts as none
    s = np.array([[10.0, nan], [20.0, nan]])
    v = np.array([[10.0, nan], [10.0, nan]])
    ramp = np.array([False, True])
    assert math.isnan(tm.ramp_merge_rate(s, ramp, ramp))
    assert math.isnan(tm.ramp_wait_s(s, v, DT, ramp))


def test_zero_travel():
    # one stopped vehicle: no distance, all its time is delay and waiting
    s = np.full((4, 1), 30.0)
    v = np.zeros((4, 1))
    assert tm.vehicle_km(s) == 0.0
    assert math.isnan(tm.collisions_per_vehicle_km(s, 1))
    assert tm.total_delay_s(s, DT) == pytest.approx(3.0)
    assert tm.mean_speed(s, v) == 0.0
    assert tm.throughput_vph(s, DT, EXIT) == 0.0
    assert tm.ramp_wait_s(s, v, DT, np.array([True])) == pytest.approx(3.0)


def test_single_row_and_empty_episodes():
    s1, v1 = S[:1], V[:1]
    assert math.isnan(tm.throughput_vph(s1, DT, EXIT))  # no time elapsed
    assert tm.total_delay_s(s1, DT) == 0.0               # each present once: 0 s observed
    assert tm.mean_speed(s1, v1) == pytest.approx(10 / 2)  # A 10, C 0
    assert tm.ramp_wait_s(s1, v1, DT, np.array([False, False, True])) == 0.0
    for shape in ((0, 3), (5, 0)):
        e = np.zeros(shape)
        assert math.isnan(tm.mean_speed(e, e))
        assert tm.total_delay_s(e, DT) == 0.0 and tm.vehicle_km(e) == 0.0
        assert math.isnan(tm.collisions_per_vehicle_km(e, 0))
        flags = np.zeros(shape[1], dtype=bool)
        assert math.isnan(tm.ramp_merge_rate(e, flags, flags))
        assert math.isnan(tm.ramp_wait_s(e, e, DT, flags))
    assert math.isnan(tm.throughput_vph(np.zeros((0, 3)), DT, EXIT))
    assert tm.throughput_vph(np.zeros((5, 0)), DT, EXIT) == 0.0
    all_nan = np.full((3, 2), nan)
    assert math.isnan(tm.mean_speed(all_nan, all_nan))
    assert tm.total_delay_s(all_nan, DT) == 0.0


def test_speeds_outside_the_lifetime_are_ignored():
    v = V.copy()
    v[np.isnan(S)] = 99.0  # junk where the vehicle is absent
    assert tm.mean_speed(S, v) == tm.mean_speed(S, V)
    assert tm.ramp_wait_s(S, v, DT, IS_RAMP) == tm.ramp_wait_s(S, V, DT, IS_RAMP)


def test_compute_traffic_and_info():
    m = compute_traffic(S, V, DT, IS_RAMP, MERGED, EXIT, collisions=0, v_free=10.0)
    assert list(m) == list(TRAFFIC_METRIC_INFO)
    assert m == {"throughput_vph": pytest.approx(900.0), "mean_speed": pytest.approx(3.375),
                 "total_delay_s": pytest.approx(6.0), "ramp_merge_rate": 1.0,
                 "ramp_wait_s": pytest.approx(1.0), "collisions_per_vehicle_km": 0.0}
    assert all(isinstance(x, float) for x in m.values())
    # the same shape as metrics.METRIC_INFO: unit (str), better (higher/lower/None), description
    sample = next(iter(METRIC_INFO.values()))
    for name, info in TRAFFIC_METRIC_INFO.items():
        assert set(info) == set(sample), name
        assert isinstance(info["unit"], str) and isinstance(info["description"], str)
        assert info["better"] in ("higher", "lower", None)
    # merged into the one table, unchanged
    assert all(METRIC_INFO[name] == info for name, info in TRAFFIC_METRIC_INFO.items())


def test_v_free_default_is_the_idm_desired_speed():
    from merge_marl.sim.idm import IDMParams

    assert tm.V_FREE == IDMParams().v0


def test_bad_input_names_the_problem():
    with pytest.raises(ValueError, match=r"\(T, N\)"):
        tm.mean_speed(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="shape of s"):
        tm.mean_speed(S, V[:, :2])
    v = V.copy()
    v[1, 0] = nan  # A is present at row 1
    with pytest.raises(ValueError, match="finite wherever s is"):
        tm.mean_speed(S, v)
    for dt in (0.0, -0.1, nan, "0.1"):
        with pytest.raises(ValueError, match="dt"):
            tm.throughput_vph(S, dt, EXIT)
    with pytest.raises(ValueError, match="is_ramp"):
        tm.ramp_merge_rate(S, np.array([0, 1, 0]), MERGED)
    with pytest.raises(ValueError, match="merged"):
        tm.ramp_merge_rate(S, IS_RAMP, MERGED[:2])
    with pytest.raises(ValueError, match="v_free"):
        tm.total_delay_s(S, DT, v_free=0.0)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="collisions"):
            tm.collisions_per_vehicle_km(S, bad)
