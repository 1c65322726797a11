"""The human ramp driver's gap acceptance: hand-computed thresholds, missing and stopped
neighbours, vectorised against scalar calls, and the sampled critical-gap distribution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from merge_marl.sim import gap_acceptance as ga
from merge_marl.sim.gap_acceptance import CriticalGap, accepts_gap, sample_critical_gaps

L = 5.0  # vehicle length (m), road.VEHICLE_LENGTH
CRIT = CriticalGap(lead_s=1.0, lag_s=1.5)
FAR_LAG = -math.inf  # no lag vehicle


def _lead(lead_s, s=50.0, v=10.0):
    """Only the lead side decides (no lag vehicle)."""
    return accepts_gap(s, v, lead_s, 10.0, FAR_LAG, math.nan, CRIT)


def _lag(lag_s, lag_v, s=50.0, v=10.0):
    """Only the lag side decides (no lead vehicle)."""
    return accepts_gap(s, v, math.inf, math.nan, lag_s, lag_v, CRIT)


def test_constants_match_the_idm_and_road():
    from merge_marl.sim import road
    from merge_marl.sim.idm import IDMParams

    assert ga.MIN_SPACE_GAP == IDMParams().s0 == 2.0
    assert road.VEHICLE_LENGTH == L
    assert CriticalGap() == CriticalGap(ga.LEAD_MEDIAN_S, ga.LAG_MEDIAN_S)


def test_lead_side_either_side_of_the_threshold():
    # ramp vehicle at 50 m doing 10 m/s, critical lead 1.0 s: needs a 10 m bumper gap,
    # i.e. the lead's centre at 50 + 5 + 10 = 65 m
    assert _lead(65.01)          # gap 10.01 m = 1.001 s
    assert _lead(65.0)           # exactly 1.0 s: accepted (>=)
    assert not _lead(64.99)      # gap 9.99 m = 0.999 s
    # the lead's speed is not in the time gap (the ramp vehicle's own), only in the safety
    # criterion: a *stopped* lead 10 m ahead at 10 m/s needs 10^2 <= 2 * 4 * (10 - 10 * 0.8)
    assert not accepts_gap(50.0, 10.0, 65.01, 0.0, FAR_LAG, math.nan, CRIT)
    assert accepts_gap(50.0, 10.0, 65.01, 9.0, FAR_LAG, math.nan, CRIT)  # 1 <= 8 * 9.2


def test_lag_side_either_side_of_the_threshold():
    # lag doing 8 m/s, critical lag 1.5 s: needs a 12 m bumper gap, lag centre at 50-5-12 = 33
    assert _lag(32.9, 8.0)       # gap 12.1 m / 8 = 1.5125 s
    assert not _lag(33.1, 8.0)   # gap 11.9 m / 8 = 1.4875 s
    assert _lag(30.0, 8.0)       # gap 15 m / 8 = 1.875 s
    # a faster lag needs a longer gap: 15 m at 12 m/s is 1.25 s
    assert not _lag(30.0, 12.0)


def test_both_sides_must_pass():
    ok_lead, bad_lead, ok_lag, bad_lag = 65.01, 64.99, 32.9, 33.1
    assert accepts_gap(50.0, 10.0, ok_lead, 10.0, ok_lag, 8.0, CRIT)
    assert not accepts_gap(50.0, 10.0, bad_lead, 10.0, ok_lag, 8.0, CRIT)
    assert not accepts_gap(50.0, 10.0, ok_lead, 10.0, bad_lag, 8.0, CRIT)
    assert not accepts_gap(50.0, 10.0, bad_lead, 10.0, bad_lag, 8.0, CRIT)


def test_missing_lead_or_lag_passes_that_side():
    for none in (math.nan, math.inf):
        assert accepts_gap(50.0, 10.0, none, math.nan, 32.9, 8.0, CRIT)
        assert not accepts_gap(50.0, 10.0, none, math.nan, 33.1, 8.0, CRIT)
    for none in (math.nan, -math.inf):
        assert accepts_gap(50.0, 10.0, 65.01, 10.0, none, math.nan, CRIT)
        assert not accepts_gap(50.0, 10.0, 64.99, 10.0, none, math.nan, CRIT)
    assert accepts_gap(50.0, 10.0, math.nan, math.nan, math.nan, math.nan, CRIT)  # empty road


def test_stopped_ramp_vehicle_at_the_end_needs_the_space_gap():
    # stopped at 95 m behind a stopped lead: the time gap is gap / 0.1 m/s (huge), so only the
    # 2 m space gap binds: the lead's centre must be at >= 95 + 5 + 2 = 102 m
    assert not accepts_gap(95.0, 0.0, 101.9, 0.0, FAR_LAG, math.nan, CRIT)  # 1.9 m
    assert accepts_gap(95.0, 0.0, 102.1, 0.0, FAR_LAG, math.nan, CRIT)      # 2.1 m = 21 s
    # a stopped lag: 0.6 m behind is accepted (6 s >= 1.5 s), 0.4 m is not (MIN_LAG_SPACE_GAP)
    assert ga.MIN_LAG_SPACE_GAP == 0.5
    assert accepts_gap(95.0, 0.0, math.inf, math.nan, 89.4, 0.0, CRIT)
    assert not accepts_gap(95.0, 0.0, math.inf, math.nan, 89.6, 0.0, CRIT)
    # a crawling lag: 2.1 m at 1 m/s = 2.1 s passes, at 2 m/s = 1.05 s does not
    assert accepts_gap(95.0, 0.0, math.inf, math.nan, 87.9, 1.0, CRIT)
    assert not accepts_gap(95.0, 0.0, math.inf, math.nan, 87.9, 2.0, CRIT)


def test_speed_floor_keeps_a_near_stop_finite():
    # ramp speed 0.05 m/s is floored at V_MIN = 0.1: the lead time gap of 2.05 m is 20.5 s,
    # so a critical lead of 25 s rejects it (an unfloored 41 s would have passed)
    crit = CriticalGap(lead_s=25.0, lag_s=1.5)
    assert not accepts_gap(95.0, 0.05, 102.05, 0.0, FAR_LAG, math.nan, crit)
    assert accepts_gap(95.0, 0.05, 102.05, 0.0, FAR_LAG, math.nan, CriticalGap(20.0, 1.5))


def test_overlap_and_unknown_speeds_are_rejected():
    assert not _lead(52.0)                      # centres 2 m apart: negative gap
    assert not _lag(48.0, 0.0)
    assert not _lag(30.0, math.nan)             # a lag whose speed is unknown
    assert not accepts_gap(50.0, math.nan, 80.0, 10.0, FAR_LAG, math.nan, CRIT)


def test_scalar_inputs_give_python_bool():
    assert type(_lead(65.01)) is bool
    out = accepts_gap(np.array([50.0]), 10.0, 65.01, 10.0, FAR_LAG, math.nan, CRIT)
    assert isinstance(out, np.ndarray) and out.dtype == np.bool_ and out.shape == (1,)


def test_vectorised_equals_a_scalar_loop():
    rng = np.random.default_rng(7)
    n = 2000
    s = rng.uniform(0.0, 100.0, n)
    v = rng.uniform(0.0, 14.0, n)
    lead_s = s + rng.uniform(0.0, 40.0, n)
    lead_v = rng.uniform(0.0, 14.0, n)
    lag_s = s - rng.uniform(0.0, 40.0, n)
    lag_v = rng.uniform(0.0, 14.0, n)
    lead_s[rng.random(n) < 0.1] = math.nan
    lead_s[rng.random(n) < 0.05] = math.inf
    lag_s[rng.random(n) < 0.1] = math.nan
    lag_s[rng.random(n) < 0.05] = -math.inf
    v[:50] = 0.0
    lag_v[50:100] = 0.0
    lead, lag = sample_critical_gaps(n, rng)
    out = accepts_gap(s, v, lead_s, lead_v, lag_s, lag_v, (lead, lag))
    loop = [accepts_gap(*(float(x[i]) for x in (s, v, lead_s, lead_v, lag_s, lag_v)),
                        CriticalGap(float(lead[i]), float(lag[i]))) for i in range(n)]
    assert out.shape == (n,) and out.tolist() == loop
    assert 0.1 < out.mean() < 0.9  # both outcomes are exercised


def test_broadcasts_one_driver_over_many_gaps():
    lead_s = np.array([64.99, 65.0, 65.01, np.nan])
    np.testing.assert_array_equal(
        accepts_gap(50.0, 10.0, lead_s, 10.0, FAR_LAG, np.nan, CRIT), [False, True, True, True])


def test_sampled_distribution_statistics():
    lead, lag = sample_critical_gaps(40_000, np.random.default_rng(0))
    lo, hi = ga.CLIP_S
    assert lead.shape == lag.shape == (40_000,) and lead.dtype == np.float64
    assert lo <= lead.min() and lead.max() <= hi and lo <= lag.min() and lag.max() <= hi
    assert np.median(lead) == pytest.approx(ga.LEAD_MEDIAN_S, rel=0.02)
    assert np.median(lag) == pytest.approx(ga.LAG_MEDIAN_S, rel=0.02)
    # log-normal spread: interquartile range of ln(gap) is 2 * 0.6745 sigma (the clip only
    # touches ~1% of the tails, far outside the quartiles)
    for x, med in ((lead, ga.LEAD_MEDIAN_S), (lag, ga.LAG_MEDIAN_S)):
        q1, q3 = np.quantile(np.log(x / med), [0.25, 0.75])
        assert (q3 - q1) / (2 * 0.6745) == pytest.approx(ga.LOG_SIGMA, rel=0.05)
    # tails at the clip: P(z < ln(0.5) / 0.3) = P(lag z > ln(2) / 0.3) = 1.04%
    assert np.mean(lead == lo) == pytest.approx(0.0104, abs=0.003)
    assert np.mean(lag == hi) == pytest.approx(0.0104, abs=0.003)
    r = np.corrcoef(np.log(lead), np.log(lag))[0, 1]
    assert r == pytest.approx(ga.LEAD_LAG_RHO, abs=0.03)


def test_sampling_is_deterministic_and_seeded():
    a = sample_critical_gaps(100, np.random.default_rng(42))
    b = sample_critical_gaps(100, np.random.default_rng(42))
    c = sample_critical_gaps(100, 42)  # a seed works too
    d = sample_critical_gaps(100, np.random.default_rng(43))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a, c, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], d[0])
    assert sample_critical_gaps(0, 1)[0].shape == (0,)


def test_degenerate_sampling_settings():
    lead, lag = sample_critical_gaps(5, 1, sigma=0.0)
    np.testing.assert_array_equal(lead, ga.LEAD_MEDIAN_S)
    np.testing.assert_array_equal(lag, ga.LAG_MEDIAN_S)
    lead, lag = sample_critical_gaps(2000, 1, rho=1.0, clip=(0.01, 100.0))
    np.testing.assert_allclose(np.log(lead / ga.LEAD_MEDIAN_S), np.log(lag / ga.LAG_MEDIAN_S))


def test_bad_input_names_the_problem():
    with pytest.raises(ValueError, match="lead_s"):
        CriticalGap(lead_s=0.0, lag_s=1.0)
    with pytest.raises(ValueError, match="lag_s"):
        CriticalGap(lead_s=1.0, lag_s=math.nan)
    with pytest.raises(ValueError, match="n must"):
        sample_critical_gaps(-1, 0)
    with pytest.raises(ValueError, match="clip"):
        sample_critical_gaps(3, 0, clip=(0.0, 3.0))
    with pytest.raises(ValueError, match="rho"):
        sample_critical_gaps(3, 0, rho=1.5)


def test_lane_end_gap():
    assert ga.lane_end_gap(90.0) == 10.0 and type(ga.lane_end_gap(90.0)) is float
    np.testing.assert_allclose(ga.lane_end_gap(np.array([0.0, 98.0]), conv_length=80.0),
                               [80.0, -18.0])


def test_mobil_safety_criterion_by_hand():
    """c^2 <= 2 b_safe (gap - 0.8 c): a lead stopped 30 m ahead of a ramp driver at 10 m/s
    needs 100 <= 8 * (30 - 8) = 176: accepted; 20 m: 100 > 8 * 12 = 96: not. A lag closing at
    4 m/s (12 vs 8 m/s) from 12 m: 16 <= 8 * (12 - 3.2) = 70.4 (the 1.5 s time gap fails
    first at 12 m / 12 m/s = 1 s; from 20 m both pass)."""
    big = CriticalGap(0.1, 0.1)
    assert accepts_gap(50.0, 10.0, 85.0, 0.0, FAR_LAG, math.nan, big)      # gap 30 m
    assert not accepts_gap(50.0, 10.0, 75.0, 0.0, FAR_LAG, math.nan, big)  # gap 20 m
    assert ga.B_SAFE == 4.0 and ga.SAFETY_REACTION_S == 0.8
    # lag: v = 8, lag at 12 m/s; gap 2 m: 16 > 8 * max(2 - 3.2, 0) = 0 -> not accepted
    assert not accepts_gap(50.0, 8.0, math.nan, math.nan, 43.0, 12.0, big)
    assert accepts_gap(50.0, 8.0, math.nan, math.nan, 33.0, 12.0, big)     # gap 12 m
