"""The core with several ramp vehicles (the inflow family, ``n_av > 1``), against hand-computed
values: both lanes' orders, collisions in the ramp lane, the lane end that stops a vehicle, the
exit, the MV's challenger, the AV observation's ramp fields and the entry rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from merge_marl.sim import inflow, road
from merge_marl.sim.idm import IDMParams, desired_gap, idm_acceleration
from merge_marl.sim.observation import MV_INDEX, av_observations, mv_observations
from merge_marl.sim.scenario import ScenarioInstance, get_scenario
from merge_marl.sim.world import KIND_AV, KIND_HV, KIND_MV, World

L = road.VEHICLE_LENGTH


def _world(vehicles, conv_length=100.0, exit_s=math.inf, wait=False):
    """``vehicles`` = [(kind, number, s, v), ...] in slot order."""
    w = World.empty(1, len(vehicles))
    for i, (kind, number, s, v) in enumerate(vehicles):
        w.place(0, i, s, v, kind, number)
    w.conv_length[0], w.exit_s[0], w.wait_at_end[0] = conv_length, exit_s, wait
    w.refresh_neighbours()
    return w


def _step(w, accel, lateral=None):
    n = w.n_slots
    lat = np.zeros((1, n)) if lateral is None else np.asarray([lateral], float)
    w.step(np.asarray([accel], float), lat)


def test_two_lanes_have_their_own_orders():
    # slots: AV at -50 (ramp), HV at -80 (ramp), MVs at -60 and -20 (main)
    w = _world([(KIND_AV, 0, -50.0, 10.0), (KIND_HV, 0, -80.0, 10.0),
                (KIND_MV, 0, -60.0, 10.0), (KIND_MV, 1, -20.0, 10.0)])
    assert w.leader[0].tolist() == [-1, -1, 3, -1] and w.follower[0].tolist() == [-1, -1, -1, 2]
    assert w.ramp_leader[0].tolist() == [-1, 0, -1, -1]
    assert w.ramp_follower[0].tolist() == [1, -1, -1, -1]


def test_ramp_vehicles_collide_with_each_other_not_with_mvs_beside_them():
    # HV 5.5 m behind the AV, closing at 1 m/s: overlap after one step (5.5 - 0.1 * 6 < 5)
    w = _world([(KIND_AV, 0, -50.0, 4.0), (KIND_HV, 0, -55.5, 10.0), (KIND_MV, 0, -50.0, 10.0)])
    _step(w, [0.0, 0.0, 0.0])
    assert w.collided[0] and w.crashed[0].tolist() == [True, True, False]


def test_the_lane_end_stops_a_ramp_vehicle_in_the_inflow_family():
    w = _world([(KIND_HV, 0, 99.5, 10.0), (KIND_MV, 0, -200.0, 10.0)], wait=True)
    _step(w, [1.0, 0.0])
    # s would be 100.5 (>= 100): stopped there, v = 0, the applied acceleration is the change
    assert w.s[0, 0] == 100.0 and w.v[0, 0] == 0.0
    assert w.a[0, 0] == pytest.approx(-10.0 / road.TS)
    assert w.forced_stop[0, 0] and not w.merge_failed[0] and not w.done()[0]
    _step(w, [0.0, 0.0], [1.5, 0.0])  # it may still move over from there
    assert w.y[0, 0] == pytest.approx(0.15)
    # the Table II rule: a merge failure ends the episode
    w = _world([(KIND_AV, 0, 99.5, 10.0), (KIND_MV, 0, -200.0, 10.0)])
    _step(w, [0.0, 0.0])
    assert w.merge_failed[0] and w.done()[0] and not w.forced_stop[0, 0]


def test_vehicles_leave_at_the_exit_after_the_step():
    w = _world([(KIND_MV, 0, 249.5, 10.0), (KIND_MV, 1, 200.0, 10.0)], exit_s=250.0)
    assert w.leader[0, 1] == 0
    _step(w, [0.0, 0.0])
    assert not w.active[0, 0] and w.exited[0, 0] and w.s[0, 0] == 250.5
    assert w.active[0, 1] and w.leader[0, 1] == -1  # the one behind has a free road now
    _step(w, [0.0, 0.0])
    assert w.s[0, 0] == 250.5  # a vehicle that left does not move


def test_an_mv_reacts_to_the_ramp_vehicle_just_ahead_of_it_in_arrival_order():
    # MV at -60 m, 10 m/s: arrives at the merge point in 6 s. Ramp vehicles: A at -40 m (4 s),
    # B at -55 m (5.5 s), C at -90 m (9 s). Its challenger: B (the last to arrive before it).
    w = _world([(KIND_AV, 0, -40.0, 10.0), (KIND_HV, 0, -55.0, 10.0), (KIND_AV, 1, -90.0, 10.0),
                (KIND_MV, 0, -60.0, 10.0)])
    obs = mv_observations(w)[0]
    o = obs[3]
    assert o[MV_INDEX["av_s"]] == -55.0 and o[MV_INDEX["av_signal"]] == 1.0
    assert not obs[:3].any()  # ramp slots have no MV observation
    # no ramp vehicle arrives before it: the first to arrive after it (C alone left)
    w = _world([(KIND_AV, 0, -90.0, 10.0), (KIND_MV, 0, -60.0, 10.0)])
    assert mv_observations(w)[0, 1, MV_INDEX["av_s"]] == -90.0
    # every ramp vehicle merged: the nearest, signal off (the paper's single AV after its merge)
    w = _world([(KIND_AV, 0, 10.0, 10.0), (KIND_MV, 0, -60.0, 10.0)])
    w.y[0, 0], w.merged[0, 0] = road.LANE_WIDTH, True
    w.refresh_neighbours()
    o = mv_observations(w)[0, 1]
    assert o[MV_INDEX["av_s"]] == 10.0 and o[MV_INDEX["av_signal"]] == 0.0
    assert o[MV_INDEX["av_in_main"]] == 1.0 and o[MV_INDEX["leader_s"]] == 10.0


def test_the_av_observation_shows_its_ramp_leader_then_its_challenger():
    w = _world([(KIND_AV, 0, -50.0, 9.0), (KIND_HV, 0, -30.0, 8.0), (KIND_MV, 3, -45.0, 10.0),
                (KIND_HV, 1, 20.0, 7.0)])
    o = av_observations(w, egos=np.array([[0]]))[0, 0]
    assert o[6:10].tolist() == [1.0, -30.0, 8.0, 0.0]  # its ramp leader
    assert o[10:15].tolist() == [1.0, 3.0, -45.0, 10.0, 0.0]  # mv_3, the only main-lane one
    # hv_1 merged: it is a main-lane vehicle with id 200001
    w.y[0, 3], w.merged[0, 3] = road.LANE_WIDTH, True
    w.refresh_neighbours()
    o = av_observations(w, egos=np.array([[0]]))[0, 0]
    assert o[10:15].tolist() == [1.0, 3.0, -45.0, 10.0, 0.0]
    assert o[15:20].tolist() == [1.0, 200001.0, 20.0, 7.0, 0.0]
    # a merged AV sees the ramp vehicle that would cut in ahead of it (its challenger)
    w = _world([(KIND_AV, 0, 30.0, 10.0), (KIND_HV, 0, 35.0, 8.0)])
    w.y[0, 0], w.merged[0, 0] = road.LANE_WIDTH, True
    w.refresh_neighbours()
    o = av_observations(w, egos=np.array([[0]]))[0, 0]
    assert o[5] == 1.0 and o[6:10].tolist() == [1.0, 35.0, 8.0, 0.0]


def test_n_av_places_each_av_30_m_behind_the_previous():
    inst = get_scenario("S1", n_av=3).sample(np.random.default_rng(0))
    assert isinstance(inst, ScenarioInstance) and inst.n_av == 3
    assert inst.s[:3].tolist() == [-110.0, -140.0, -170.0] and inst.v[:3].tolist() == [10.0] * 3
    w = World.from_instances([inst])
    assert w.kind[0, :4].tolist() == [KIND_AV] * 3 + [KIND_MV]
    assert w.number[0, :4].tolist() == [0, 1, 2, 0] and w.ramp_leader[0, :3].tolist() == [-1, 0, 1]


def test_insertion_by_hand():
    p = IDMParams()
    # empty lane, or a clear entry: at the entry at the entry speed
    assert inflow.insertion(-300.0, 11.5, None, 0.0, 1.5) == (-300.0, 11.5)
    assert inflow.insertion(-300.0, 11.5, -250.0, 11.5, 1.5) == (-300.0, 11.5)  # gap 45 m
    # the last vehicle 10 m ahead at 6 m/s: the entrant comes at 6 m/s, s0 + 6 * 1.5 = 11 m
    # behind its rear: s = -290 - 5 - 11 = -306 (upstream of the entry)
    s, v = inflow.insertion(-300.0, 11.5, -290.0, 6.0, 1.5)
    assert (s, v) == (pytest.approx(-306.0), 6.0)
    gap = -290.0 - s - L
    assert gap == pytest.approx(desired_gap(6.0, 6.0, 1.5))
    assert idm_acceleration(v, gap, 0.0, 1.5, p) == pytest.approx(-p.a_max * (6.0 / 12.0) ** 4)


def test_fused_observations_equal_the_two_builders():
    """``observations`` (one compiled call) gives exactly ``mv_observations`` and
    ``av_observations`` of the same egos, along a two-lane inflow episode."""
    import merge_marl
    from merge_marl.sim.observation import observations

    env = merge_marl.parallel_env("inflow2-25")
    env.reset(seed=2)
    steps = 0
    while env.agents and steps < 120:
        w = env.world
        ramp = np.flatnonzero(w.ramp[0])
        egos = np.array([[*ramp.tolist(), -1]], dtype=np.int64)
        mv, av = observations(w, egos, np.float32)
        assert np.array_equal(mv, mv_observations(w, np.float32))
        assert np.array_equal(av, av_observations(w, np.float32, egos))
        none, av_only = observations(w, egos, mv_slots=np.empty(0, dtype=np.int64))
        assert none.shape == (1, 0, mv.shape[2])
        assert np.array_equal(av_only, av_observations(w, egos=egos))
        some = np.array([i for i in range(w.n_slots) if i % 3 != 1][::-1], dtype=np.int64)
        picked, _ = observations(w, egos, np.float32, mv_slots=some)  # rows of the full layout
        assert np.array_equal(picked[0], mv[0, some])
        env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
        steps += 1
    assert steps > 50
