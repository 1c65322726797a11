"""Each metric against a hand-built trajectory with a hand-computed answer, plus edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from traj_builders import DT, make_traj

from merge_marl.eval import metrics
from merge_marl.eval.metrics import METRIC_INFO, compute


def test_constant_jerk_profile():
    T = 21
    k = np.arange(T)[:, None]
    jerks = np.array([-1.0, 2.0, 0.5])  # AV, mv_0, mv_1 (m/s^3)
    a = jerks * k * DT  # a[k] = j * t_k, so (a[k+1] - a[k]) / dt = j exactly
    traj = make_traj([-100.0, -50.0, -20.0], [10.0, 10.0, 10.0], a)
    j = metrics.jerk(traj)
    assert j.shape == (T - 2, 3)
    np.testing.assert_allclose(j, np.broadcast_to(jerks, j.shape), atol=1e-9)
    m = compute(traj)
    assert m["mean_jerk_av"] == pytest.approx(1.0)
    assert m["max_jerk_av"] == pytest.approx(1.0)
    assert m["mean_jerk_mv"] == pytest.approx(1.25)  # mean of |2| and |0.5|
    assert m["max_jerk_mv"] == pytest.approx(2.0)


def test_jerk_ignores_the_initial_states_acceleration():
    # the first applied acceleration (1 m/s^2 from a standing start of 0) is not a jerk sample
    a = np.zeros((5, 2))
    a[1:] = 1.0
    traj = make_traj([-100.0, -50.0], [10.0, 10.0], a)
    assert compute(traj)["max_jerk_mv"] == 0.0
    assert compute(traj)["comfortable"]


def test_ttc_two_vehicles_closing_at_known_speed():
    # mv_0 at -100.05 m doing 12 m/s behind mv_1 at -70 m doing 10 m/s: bumper gap 25.05 m
    # closing at 2 m/s, so TTC_k = 12.525 - 0.1 k s. The AV stays on the ramp.
    T = 51
    traj = make_traj([-300.0, -100.05, -70.0], [10.0, 12.0, 10.0], rows=T)
    x = metrics.ttc_samples(traj)
    np.testing.assert_allclose(x, 12.525 - 0.1 * np.arange(T), atol=1e-9)
    m = compute(traj)
    # samples below the 10 s cap: k = 26..50, TTC 9.925 .. 7.525
    assert m["mean_ttc"] == pytest.approx((9.925 + 7.525) / 2)
    assert m["min_ttc"] == pytest.approx(7.525)
    assert m["ttc_exposure"] == 0.0 and m["ttc_integrated"] == 0.0  # never below 3 s


def test_ttc_exposure_and_integrated_hand_computed():
    # gap 5 m closing at 2 m/s: TTC_k = 2.5 - 0.1 k for k = 0..9 (the gap shrinks 0.2 m/step)
    traj = make_traj([-300.0, -100.0, -90.0], [10.0, 12.0, 10.0], rows=10)
    np.testing.assert_allclose(metrics.ttc_samples(traj), 2.5 - 0.1 * np.arange(10), atol=1e-9)
    m = compute(traj)
    assert m["ttc_exposure"] == pytest.approx(1.0)           # 10 samples below 3 s, 0.1 s each
    tit = sum((3.0 - (2.5 - 0.1 * k)) * 0.1 for k in range(10))
    assert tit == pytest.approx(0.95)
    assert m["ttc_integrated"] == pytest.approx(tit)
    assert m["mean_ttc"] == pytest.approx(2.05) and m["min_ttc"] == pytest.approx(1.6)


def test_ttc_above_the_cap_only_gives_nan_mean():
    # bumper gap 95 m closing at 1 m/s: every sample ~95 s, above the cap
    traj = make_traj([-300.0, -200.0, -100.0], [10.0, 11.0, 10.0], rows=5)
    m = compute(traj)
    assert math.isnan(m["mean_ttc"]) and m["min_ttc"] == pytest.approx(95.0 - 0.4)


def test_ttc_counts_the_av_as_leader_never_as_follower():
    # AV merged at step 0 directly behind mv_0 and closing on it at 1 m/s: no sample (the AV is
    # the follower); mv_1 behind the AV closing at 2 m/s from a 5 m gap: samples 2.5, 2.4, 2.3
    traj = make_traj([-40.0, -20.0, -50.0], [11.0, 10.0, 13.0], rows=3, events={"merged": 0},
                     y=np.full(3, 2.0))
    np.testing.assert_allclose(metrics.ttc_samples(traj), [2.5, 2.4, 2.3], atol=1e-9)


def test_ttc_gap_is_floored_at_zero_when_overlapping():
    traj = make_traj([-300.0, -24.0, -20.0], [10.0, 12.0, 10.0], rows=1)
    assert metrics.ttc_samples(traj).tolist() == [0.0]


def test_no_closing_pair_gives_nan_ttc():
    traj = make_traj([-300.0, -100.0, -70.0], [10.0, 10.0, 12.0], rows=30)
    m = compute(traj)
    assert math.isnan(m["mean_ttc"]) and math.isnan(m["min_ttc"]) and m["ttc_exposure"] == 0.0


def test_merge_at_known_step_between_two_known_mvs():
    # MVs at -30, 0, 30 m (mv_0, mv_1, mv_2), all at 10 m/s; the AV at -15 m also at 10 m/s
    # merges at row 20: it is between mv_0 (behind) and mv_1 (ahead)
    T = 40
    y = np.where(np.arange(T) >= 20, 2.0, 0.0)
    traj = make_traj([-15.0, -30.0, 0.0, 30.0], [10.0] * 4, rows=T, y=y, events={"merged": 20})
    m = compute(traj)
    assert m["merged"] is True
    assert m["merge_time"] == pytest.approx(2.0)
    assert m["merged_ahead_of"] == "mv_0"
    assert m["merged_behind"] == "mv_1"
    assert m["merge_failed"] is False and m["collision"] is False
    assert traj.in_main[19, 0] == False and traj.in_main[20, 0] == True  # noqa: E712


def test_merged_first_and_last():
    first = make_traj([10.0, -30.0, 0.0], [10.0] * 3, rows=5, events={"merged": 2})
    assert (compute(first)["merged_ahead_of"], compute(first)["merged_behind"]) == ("mv_1", "")
    last = make_traj([-50.0, -30.0, 0.0], [10.0] * 3, rows=5, events={"merged": 2})
    assert (compute(last)["merged_ahead_of"], compute(last)["merged_behind"]) == ("", "mv_0")


def test_comfort_bound_violation_at_one_step():
    a = np.zeros((30, 3))
    ok = make_traj([-100.0, -50.0, -20.0], [10.0] * 3, a)
    assert compute(ok)["comfortable"] and compute(ok)["comfort_violations"] == 0
    # one MV brakes at -4.2 m/s^2 for a single step: outside [-4.05, 2.40], and the jump in
    # and out of it is a 42 m/s^3 jerk twice
    a_bad = a.copy()
    a_bad[10, 2] = -4.2
    bad = make_traj([-100.0, -50.0, -20.0], [10.0] * 3, a_bad)
    assert not compute(bad)["comfortable"]
    assert compute(bad)["comfort_violations"] == 3
    assert compute(bad)["av_comfortable"]  # an MV's brake: the AV itself stayed comfortable
    # jerk only: 0 -> 0.42 m/s^2 in one step is 4.2 m/s^3 >= 4.13, acceleration in bounds
    a_jerk = a.copy()
    a_jerk[10:, 0] = 0.42
    jerky = make_traj([-100.0, -50.0, -20.0], [10.0] * 3, a_jerk)
    assert not compute(jerky)["comfortable"] and compute(jerky)["comfort_violations"] == 1
    assert not compute(jerky)["av_comfortable"]  # column 0 is the AV's
    a_mild = a.copy()
    a_mild[10:, 0] = 0.41  # 4.1 m/s^3 < 4.13
    assert compute(make_traj([-100.0, -50.0, -20.0], [10.0] * 3, a_mild))["comfortable"]


def test_single_mv():
    a = np.zeros((20, 2))
    a[5:, 1] = -1.0
    traj = make_traj([-110.0, -120.0], [10.0, 10.0], a)
    m = compute(traj)
    assert m["terminal_speed_tail"] == pytest.approx(10.0 - 1.0 * 15 * DT)
    assert m["terminal_speed_mv_0"] == m["terminal_speed_tail"]
    assert math.isnan(m["mean_ttc"])  # alone in the main lane
    assert m["merged_ahead_of"] == "" and m["merged"] is False


def test_collision_on_the_first_step():
    traj = make_traj([-20.0, -30.0, -18.0], [10.0, 10.0, 10.0], rows=2,
                     events={"collision": 1}, crashed=["mv_0", "mv_1"])
    m = compute(traj)
    assert m["collision"] is True and m["steps"] == 1
    assert math.isnan(m["mean_jerk_mv"]) and math.isnan(m["max_jerk_av"])  # no jerk sample
    assert math.isnan(m["merge_time"]) and m["merged_ahead_of"] == ""
    assert m["comfortable"]


def test_horizon_without_merging():
    traj = make_traj([-300.0, -100.0, -70.0], [5.0, 10.0, 10.0], rows=301)
    m = compute(traj)
    assert m["merged"] is False and m["merge_failed"] is False and m["collision"] is False
    assert math.isnan(m["merge_time"])
    assert m["merged_ahead_of"] == "" and m["merged_behind"] == ""
    assert m["steps"] == 300


def test_merge_failed_event():
    traj = make_traj([95.0, -100.0], [10.0, 10.0], rows=6, events={"merge_failed": 5})
    m = compute(traj)
    assert m["merge_failed"] is True and m["merged"] is False


def test_terminal_speed_tail_is_the_rearmost_mv():
    traj = make_traj([-100.0, -60.0, -90.0, -20.0], [10.0, 7.0, 8.0, 9.0], rows=3)
    m = compute(traj)
    assert m["terminal_speed_tail"] == 8.0  # mv_1 is the rearmost here
    assert [m[f"terminal_speed_mv_{i}"] for i in range(3)] == [7.0, 8.0, 9.0]


def test_style_error_over_opponents_at_episode_end():
    decisions = [
        {"opponent": "mv_2", "omega_hat": {"mv_2": 0.5}},
        {"opponent": "mv_2", "omega_hat": {"mv_2": 0.6}},
        {"opponent": "mv_1", "omega_hat": {"mv_1": 0.5, "mv_2": 0.6}},
        {"opponent": None, "omega_hat": {"mv_0": 0.9, "mv_1": 0.3}},
        {},
    ]
    traj = make_traj([-110.0, -170.0, -150.0, -120.0], [10.0] * 4, rows=5, decisions=decisions,
                     omega_true=[0.25, 0.25, 0.75])
    assert metrics.opponents(traj) == ["mv_2", "mv_1"]
    assert metrics.final_estimates(traj) == {"mv_0": 0.9, "mv_1": 0.3, "mv_2": 0.6}
    # mean of |0.6 - 0.75| and |0.3 - 0.25|; mv_0 was never an opponent
    assert compute(traj)["style_error"] == pytest.approx(0.1)


def test_style_error_nan_without_opponents_or_estimates():
    plain = make_traj([-110.0, -170.0], [10.0] * 2, rows=3, omega_true=[0.25])
    assert math.isnan(compute(plain)["style_error"])
    no_est = make_traj([-110.0, -170.0], [10.0] * 2, rows=3, omega_true=[0.25],
                       decisions=[{"opponent": "mv_0"}, {"opponent": "mv_0"}, {}])
    assert math.isnan(compute(no_est)["style_error"])


def test_solver_failures_and_latency():
    decisions = [{"solver_failures": 0}, {"solver_failures": 1}, {}, {"solver_failures": 3}, {}]
    ms = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    traj = make_traj([-110.0, -170.0], [10.0] * 2, rows=5, decisions=decisions, decision_ms=ms)
    m = compute(traj)
    assert m["solver_failures"] == 3
    assert m["decision_ms_median"] == 2.5
    assert m["decision_ms_p95"] == pytest.approx(np.percentile([1, 2, 3, 4], 95))
    none = make_traj([-110.0, -170.0], [10.0] * 2, rows=5)
    assert compute(none)["solver_failures"] == 0
    assert math.isnan(compute(none)["decision_ms_median"])


def test_metric_info_covers_every_metric():
    traj = make_traj([-110.0, -170.0, -150.0], [10.0] * 3, rows=5)
    m = compute(traj)
    required = {"mean_jerk_mv", "max_jerk_mv", "mean_jerk_av", "max_jerk_av",
                "terminal_speed_tail", "collision", "mean_ttc", "min_ttc", "merged",
                "merge_time", "merged_ahead_of", "merged_behind", "merge_failed", "style_error",
                "comfortable", "solver_failures", "decision_ms_median", "decision_ms_p95",
                "terminal_speed_mv_0", "terminal_speed_mv_1"}
    assert required <= set(m)
    for name in m:
        info = metrics.metric_info(name)
        assert set(info) == {"unit", "better", "description"}
        assert info["better"] in ("lower", "higher", None)
    assert set(METRIC_INFO) - set(metrics.INFLOW_ONLY_METRICS) <= set(m)
    with pytest.raises(KeyError):
        metrics.metric_info("nope")


def _table_ii(omegas, av_s=-110.0, rows=2, **kw):
    s0 = [av_s, -173.2, -147.4, -121.6, -85.5, -70.0]
    return make_traj(s0, [10.0] * 6, rows=rows, omega_true=omegas, **kw)


def test_first_opponent_is_the_mv_right_behind_the_av_in_arrival():
    assert metrics.first_opponent(_table_ii([0.5] * 5)) == "mv_2"  # MV3, as in the paper
    assert metrics.first_opponent(_table_ii([0.5] * 5, av_s=-200.0)) == ""  # the AV is last


def test_style_consistent_gaps_walk_rearward_and_forward():
    # mv_2 aggressive (passed), mv_1 conservative: ahead of mv_1 and nowhere else
    assert metrics.style_consistent_gaps(_table_ii([0.9, 0.2, 0.7, 0.5, 0.9])) == ["mv_1"]
    # mv_2 in between (right, walk on), mv_1 and mv_0 aggressive (passed): ahead of mv_2 or
    # last; forward, mv_3 (0.4) may have let the AV in, mv_4 (0.9) not
    assert metrics.style_consistent_gaps(_table_ii([0.9, 0.9, 0.5, 0.4, 0.9])) == [
        "mv_3", "mv_2", ""]
    # the literal rearward walk alone drops the gap ahead
    assert metrics.style_consistent_gaps(_table_ii([0.9, 0.9, 0.5, 0.4, 0.9]), ahead=False) == [
        "mv_2", ""]
    # every MV aggressive: only last is right
    assert metrics.style_consistent_gaps(_table_ii([0.9] * 5)) == [""]


def test_merge_matches_styles_reads_the_merge_position():
    # merged at row 0 at -130 m: between mv_1 (-147.4) and mv_2 (-121.6), ahead of mv_1
    traj = _table_ii([0.9, 0.2, 0.7, 0.5, 0.9], av_s=-110.0, events={"merged": 1},
                     y=np.array([0.0, 2.0]))
    traj.s[1, 0] = -130.0
    assert metrics.merged_ahead_of(traj) == "mv_1" and metrics.merge_matches_styles(traj)
    traj.s[1, 0] = -100.0  # ahead of mv_2, which is aggressive
    assert metrics.merged_ahead_of(traj) == "mv_2" and not metrics.merge_matches_styles(traj)


def test_av_comfort_and_lane_change_metrics_hand_computed():
    a = np.zeros((40, 2))
    a[5:8, 0] = -3.0       # the AV brakes for 0.3 s
    y = np.concatenate([np.zeros(10), np.linspace(0.1, 3.5, 28), [3.5, 3.5]])  # moves 27 steps
    traj = make_traj([-50.0, -100.0], [10.0, 10.0], a, y=y)
    m = compute(traj)
    assert m["min_accel_av"] == -3.0 and m["max_accel_av"] == 0.0
    assert m["min_speed_av"] == pytest.approx(10.0 - 0.9)
    assert m["lane_change_s"] == pytest.approx(2.7)
    assert math.isnan(compute(make_traj([-50.0, -100.0], [10.0, 10.0], rows=5))["lane_change_s"])
