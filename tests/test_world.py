"""The batched physics core against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from merge_marl.sim import road
from merge_marl.sim.scenario import ScenarioInstance
from merge_marl.sim.world import World


def _instance(s, v, conv_length=100.0):
    s, v = np.asarray(s, float), np.asarray(v, float)
    n = len(s) - 1
    return ScenarioInstance("t", s, v, np.full(n, 1.5), np.full(n, 0.5), conv_length, 30.0)


def _step(w, accel, lateral=0.0):
    w.step(np.asarray([accel], float), np.asarray([lateral], float))


def test_forward_euler_kinematics():
    w = World.from_instances([_instance([-50.0, -100.0], [10.0, 8.0])])
    _step(w, [1.0, -2.0])
    # s += v Ts with the old speed, then v += a Ts
    assert w.s[0].tolist() == pytest.approx([-49.0, -99.2])
    assert w.v[0].tolist() == pytest.approx([10.1, 7.8])
    assert w.a[0].tolist() == pytest.approx([1.0, -2.0])
    _step(w, [1.0, -2.0])
    assert w.s[0].tolist() == pytest.approx([-49.0 + 1.01, -99.2 + 0.78])


def test_accelerations_are_clipped_and_speed_never_negative():
    w = World.from_instances([_instance([-50.0, -100.0], [0.3, 8.0])])
    _step(w, [-100.0, 100.0])
    assert w.v[0, 0] == 0.0  # 0.3 - 6 * 0.1 < 0 -> stopped
    assert w.a[0, 0] == pytest.approx(-3.0)  # the applied acceleration is what changed v
    assert w.v[0, 1] == pytest.approx(8.0 + road.A_MAX * road.TS)


def test_lateral_motion_only_in_convergence_area_and_merge_event():
    w = World.from_instances([_instance([-0.5, -300.0], [10.0, 10.0])])
    _step(w, [0.0, 0.0], lateral=1.5)  # s was -0.5 -> now 0.5; moves only when s >= 0 after
    y_after_first = w.y[0, 0]
    assert y_after_first == pytest.approx(0.15)
    steps = 1
    while not w.merged[0, 0]:
        _step(w, [0.0, 0.0], lateral=1.5)
        steps += 1
    # 1.75 m at 0.15 m per step -> 12 steps
    assert steps == 12 and w.merge_step[0, 0] == 12
    _step(w, [0.0, 0.0], lateral=-1.5)  # no way back to the ramp once merged
    assert w.y[0, 0] >= road.MAIN_LANE_Y


def test_upstream_lateral_speed_has_no_effect():
    w = World.from_instances([_instance([-50.0, -300.0], [10.0, 10.0])])
    for _ in range(5):
        _step(w, [0.0, 0.0], lateral=1.5)
    assert w.y[0, 0] == 0.0


def test_collision_in_main_lane_only():
    # AV on the ramp beside an MV: no collision (different lanes)
    w = World.from_instances([_instance([-20.0, -20.0], [10.0, 10.0])])
    _step(w, [0.0, 0.0])
    assert not w.collided[0]
    # two MVs 5.5 m apart (centres) closing at 10 m/s: overlap after one step
    w = World.from_instances([_instance([-200.0, -105.5, -100.0], [10.0, 11.0, 1.0])])
    _step(w, [0.0, 0.0, 0.0])
    assert w.collided[0]
    assert w.crashed[0].tolist() == [False, True, True]


def test_merged_av_collides_with_mv():
    w = World.from_instances([_instance([2.0, 6.0], [10.0, 10.0])])
    for _ in range(11):
        _step(w, [0.0, 0.0], lateral=1.5)
    assert not w.merged[0, 0]
    _step(w, [0.0, 0.0], lateral=1.5)  # y = 1.8 -> in the main lane, 4 m behind the MV
    assert w.merged[0, 0] and w.collided[0]


def test_merge_failure_at_end_of_convergence_area():
    w = World.from_instances([_instance([95.0, -300.0], [10.0, 10.0], conv_length=100.0)])
    for _ in range(4):
        _step(w, [0.0, 0.0])
        assert not w.merge_failed[0]
    _step(w, [0.0, 0.0])  # s = 100
    assert w.merge_failed[0] and w.done()[0]


def test_neighbours_and_padding():
    insts = [_instance([-50.0, -120.0, -80.0, -60.0], [10, 10, 10, 10]),
             _instance([-50.0, -90.0], [10, 10])]
    w = World.from_instances(insts)
    assert w.n_slots == 4 and w.active[1].tolist() == [True, True, False, False]
    # row 0: order by s: mv_0 (-120) < mv_1 (-80) < mv_2 (-60); AV on the ramp not included
    assert w.leader[0].tolist() == [-1, 2, 3, -1]
    assert w.follower[0].tolist() == [-1, -1, 1, 2]
    assert w.leader[1].tolist() == [-1, -1, -1, -1]
    assert not w.active[1, 2:].any()
    w.a[1, 2:] = 0.7  # World.step must reset a padding slot's applied acceleration to 0
    s_before, v_before = w.s[1, 2:].copy(), w.v[1, 2:].copy()
    accel = np.full((2, 4), 2.0)  # padding entries get a non-zero command: it must be ignored
    accel[1, 2:] = [1.0, -2.0]
    for _ in range(3):
        w.step(accel, np.zeros(2))
        # padding never moves: s and v as before the step, a = 0
        assert np.array_equal(w.s[1, 2:], s_before)
        assert np.array_equal(w.v[1, 2:], v_before)
        assert np.array_equal(w.a[1, 2:], np.zeros(2))
        assert w.leader[1].tolist() == [-1, -1, -1, -1]  # ... nor appears as a neighbour
    # the active slots of the same row did move
    assert w.s[1, 1] == pytest.approx(-90.0 + 1.0 + 1.02 + 1.04)
    assert w.v[1, 1] == pytest.approx(10.6)
    assert not w.collided.any()


def test_batched_rows_are_independent():
    inst_a = _instance([-50.0, -100.0], [10.0, 8.0])
    inst_b = _instance([-30.0, -60.0], [5.0, 12.0])
    both = World.from_instances([inst_a, inst_b])
    alone = World.from_instances([inst_b])
    rng = np.random.default_rng(0)
    for _ in range(50):
        acc = rng.uniform(-3, 2, (2, 2))
        lat = rng.uniform(-1, 1.5, 2)
        both.step(acc, lat)
        alone.step(acc[1:], lat[1:])
    assert np.array_equal(both.s[1], alone.s[0]) and np.array_equal(both.y[1:], alone.y)
