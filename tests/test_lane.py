"""The end-of-lane cap (planning/lane.py) against hand-computed values."""

from __future__ import annotations

import math

import pytest

from merge_marl.planning.lane import END_MARGIN, end_of_lane_cap


def test_plain_cap_stops_at_the_margin():
    # 10 m/s with 55 m left: stop in 50 m -> -100 / 100 = -1 m/s^2
    assert end_of_lane_cap(10.0, 55.0, -4.0) == pytest.approx(-1.0)
    assert end_of_lane_cap(0.0, 55.0, -4.0) == 0.0  # a stopped AV may not move
    assert end_of_lane_cap(3.0, END_MARGIN + 0.4, -4.0) == -4.0  # at the stopping point


def test_reserve_lets_the_av_speed_up_while_it_can_still_stop():
    # stopped, 55 m left, reserve 2 m/s^2: room 50 m, a <= sqrt(2 * 2 * 50) / 0.1 = 141.4
    assert end_of_lane_cap(0.0, 55.0, -4.0, 2.0) == pytest.approx(math.sqrt(200.0) / 0.1)
    # 10 m/s, 30 m left: room 25 - 1 = 24 m, a <= (sqrt(96) - 10) / 0.1 = -2.02 ...
    want = (math.sqrt(2 * 2.0 * 24.0) - 10.0) / 0.1
    # ... but the plain cap, -100 / 50 = -2, is higher and wins
    assert want < -2.0
    assert end_of_lane_cap(10.0, 30.0, -4.0, 2.0) == pytest.approx(-2.0)
    # the bound it returns is exact: one step at it, then 2 m/s^2, stops at the margin
    v, left = 4.0, 40.0
    a = end_of_lane_cap(v, left, -4.0, 2.0)
    v1 = v + 0.1 * a
    assert v * 0.1 + v1 * v1 / (2 * 2.0) == pytest.approx(left - END_MARGIN)
