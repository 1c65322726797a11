"""A main road of several lanes: occupancy, neighbours and collisions in the core, MV lane
changes (the action, MOBIL's decisions in the drivers, courtesy), and PettingZoo's own tests on
two and three lanes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from checker_warnings import (
    PZ_HETEROGENEOUS_AGENTS,
    PZ_UNSPAWNED_AGENTS,
    assert_only,
    warnings_of,
)
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import merge_marl
from merge_marl.sim import road
from merge_marl.sim.idm import IDMParams, param_vector
from merge_marl.sim.lane_change import _evaluate, lane_change_step, mobil_vector
from merge_marl.sim.mobil import MobilParams
from merge_marl.sim.observation import MV_INDEX, MV_OBS_DIM, decode, mv_observations
from merge_marl.sim.scenario import ScenarioError, ScenarioInstance, get_scenario
from merge_marl.sim.world import World

W = road.LANE_WIDTH


def _world(s, y, n_lanes=2, ramp=()):
    """One row: main-road vehicles at ``s`` (m) and lateral positions ``y`` (m), speed 10."""
    n = len(s)
    inst = ScenarioInstance("t", np.asarray(s, float), np.full(n, 10.0), np.full(n, 1.5),
                            np.full(n, 0.5), 100.0, 30.0, n_av=0, n_lanes=n_lanes,
                            mv_lane=np.zeros(n, np.int64))
    w = World.from_instances([inst])
    w.y[0, :n] = y
    for i in ramp:
        w.ramp[0, i], w.merged[0, i], w.y[0, i] = True, False, 0.0
    w.refresh_neighbours()
    return w


# --------------------------------------------------------------------------- the core
def test_a_changing_vehicle_occupies_both_lanes_and_neighbours_are_per_lane():
    # 0: lane 0 at s=0; 1: lane 1 at s=10; 2: half-way between them at s=20; 3: lane 0 at 40
    w = _world([0.0, 10.0, 20.0, 40.0], [W, 2 * W, 1.5 * W, W])
    assert w.lane[0, :4].tolist() == [0, 1, 1, 0]  # 1.5 W rounds to lane 1 (nearest centre)
    # lane 0 holds 0, 2, 3; lane 1 holds 1, 2
    assert w.lane_leader[0, :4, 0].tolist() == [2, 2, 3, -1]
    assert w.lane_follower[0, :4, 0].tolist() == [-1, 0, 0, 2]
    assert w.lane_leader[0, :4, 1].tolist() == [1, 2, -1, -1]
    assert w.lane_follower[0, :4, 1].tolist() == [-1, -1, 1, 2]
    # car following: the nearest ahead in any lane it occupies
    assert w.leader[0, :4].tolist() == [2, 2, 3, -1]
    assert w.follower[0, :4].tolist() == [-1, -1, 1, 2]


def test_collisions_are_checked_in_both_lanes_of_a_changing_vehicle():
    w = _world([0.0, 3.0], [2 * W, 1.2 * W])  # 3 m apart: overlapping, both in lane 1
    w.step(np.zeros((1, 2)), np.zeros((1, 2)))
    assert w.collided[0] and w.crashed[0, :2].all()
    w = _world([0.0, 3.0], [W, 2 * W])  # side by side in two lanes: no collision
    w.step(np.zeros((1, 2)), np.zeros((1, 2)))
    assert not w.collided[0]


def test_mv_lateral_motion_is_bounded_to_the_lane_centres_and_snaps():
    w = _world([0.0], [W], n_lanes=2)
    w.step(np.zeros((1, 1)), np.full((1, 1), -1.5))  # no lane to the right of lane 0
    assert w.y[0, 0] == W and w.vy[0, 0] == 0.0
    steps = 0
    while w.y[0, 0] < 2 * W:
        w.step(np.zeros((1, 1)), np.full((1, 1), 1.5))
        steps += 1
    assert steps == 24 and w.y[0, 0] == 2 * W  # 3.5 m at 0.15 m per step: 23.3 -> 24 steps
    w.step(np.zeros((1, 1)), np.full((1, 1), 1.5))  # the leftmost centre bounds it
    assert w.y[0, 0] == 2 * W and w.lane[0, 0] == 1
    w.y[0, 0] = 2 * W - 5e-7  # a hair off the centre: snapped, in one lane only
    w.step(np.zeros((1, 1)), np.zeros((1, 1)))
    assert w.y[0, 0] == 2 * W
    one = _world([0.0], [W], n_lanes=1)
    one.step(np.zeros((1, 1)), np.full((1, 1), 1.5))  # one lane: the lateral speed is ignored
    assert one.y[0, 0] == W and one.vy[0, 0] == 0.0


def test_mv_observation_shows_the_adjacent_lanes():
    w = _world([0.0, 10.0, -20.0, 30.0], [W, 2 * W, 2 * W, W])
    o = decode("mv_0", mv_observations(w)[0, 0].astype(np.float32))
    assert o["lane"] == 0 and o["y"] == W and o["left_lane"] and not o["right_lane"]
    assert o["leader_present"] and o["leader_s"] == 30.0  # its own lane
    assert (o["left_leader_s"], o["left_follower_s"]) == (10.0, -20.0)
    o1 = decode("mv_1", mv_observations(w)[0, 1].astype(np.float32))
    assert o1["lane"] == 1 and o1["right_lane"] and not o1["left_lane"]
    assert (o1["right_leader_s"], o1["right_follower_s"]) == (30.0, 0.0)
    assert not o1["leader_present"] and o1["follower_s"] == -20.0
    single = _world([0.0, 30.0], [W, W], n_lanes=1)
    assert not mv_observations(single)[0, 0, MV_INDEX["left_lane"]:].any()


# --------------------------------------------------------------------------- MOBIL in the driver
PRM = param_vector(IDMParams())
KEEP_RIGHT = mobil_vector(MobilParams(rule="keep_right"))
SYMMETRIC = mobil_vector(MobilParams(rule="symmetric"))


def _obs(**fields):
    o = np.zeros(MV_OBS_DIM)
    for name, value in fields.items():
        o[MV_INDEX[name]] = value
    return o


def _idm(v, gap, dv, T=1.5):
    """IDM by hand (section 6 parameters: a 1.5, b 2, s0 2, v0 12, delta 4)."""
    s_star = 2.0 + max(0.0, v * T + v * dv / (2.0 * math.sqrt(1.5 * 2.0)))
    return 1.5 * (1.0 - (v / 12.0) ** 4 - (s_star / gap) ** 2)


def test_mobil_advantage_by_hand_for_an_overtake_to_the_left():
    # in lane 0 behind a slow leader 20 m ahead (bumper 15 m); lane 1 free; no followers
    o = _obs(s=0.0, v=10.0, leader_present=1, leader_s=20.0, leader_v=6.0, lane=0, y=W,
             left_lane=1)
    a_c = _idm(10.0, 15.0, 4.0)
    a_c_new = 1.5 * (1.0 - (10.0 / 12.0) ** 4)  # free road
    for mob, bias in ((SYMMETRIC, 0.0), (KEEP_RIGHT, -0.2)):  # keep-right: to the left costs
        adv, counted = _evaluate(o, 19, True, True, False, max(a_c, -6.0), 1.5, 0.25, PRM, mob)
        assert adv == pytest.approx(a_c_new - max(a_c, -6.0) + bias) and not counted


def test_mobil_safety_and_politeness_by_hand():
    # lane 1 has a follower 40 m behind (bumper 35 m) closing at 2 m/s: the change is safe only
    # if IDM's braking for it stays above -b_safe now and once it responds; p weighs its loss
    o = _obs(s=0.0, v=10.0, leader_present=1, leader_s=20.0, leader_v=6.0, lane=0, y=W,
             left_lane=1, left_follower_present=1, left_follower_s=-40.0, left_follower_v=12.0)
    a_c = max(_idm(10.0, 15.0, 4.0), -6.0)  # -4.66: it brakes behind its slow leader
    a_n = 1.5 * (1.0 - 1.0)  # it drives at v0 = 12 on a free lane: 0
    a_n_new = max(_idm(12.0, 35.0, 2.0), -6.0)  # -0.89
    a_c_new = 1.5 * (1.0 - (10.0 / 12.0) ** 4)
    # 0.8 s on (reaction delay + lag): the driver braking at a_c, the follower at 12 m/s
    v_p, ds = 10.0 + 0.8 * a_c, 10.0 * 0.8 + 0.5 * a_c * 0.8 ** 2
    assert _idm(12.0, 35.0 + ds - 12.0 * 0.8, 12.0 - v_p) > -4.0  # -2.34: safe
    adv, _ = _evaluate(o, 19, True, True, False, a_c, 1.5, 0.25, PRM, SYMMETRIC)
    assert adv == pytest.approx(a_c_new - a_c + 0.25 * (a_n_new - a_n))
    # 30 m behind (bumper 25 m): safe now (-1.74) but not once the follower responds (-4.96)
    o[MV_INDEX["left_follower_s"]] = -30.0
    assert _idm(12.0, 25.0, 2.0) > -4.0 > _idm(12.0, 25.0 + ds - 9.6, 12.0 - v_p)
    assert _evaluate(o, 19, True, True, False, a_c, 1.5, 0.25, PRM, SYMMETRIC)[0] == -math.inf
    # the same follower 10 m behind (bumper 5 m): unsafe, and below the 1.5 s lag gap
    o[MV_INDEX["left_follower_s"]] = -10.0
    assert _evaluate(o, 19, True, True, False, a_c, 1.5, 0.25, PRM, SYMMETRIC)[0] == -math.inf


def test_keep_right_returns_a_driver_to_the_right_lane_that_symmetric_leaves():
    # in lane 1 on a free road, lane 0 free too: no own advantage, only the bias
    o = _obs(s=0.0, v=10.0, lane=1, y=2 * W, right_lane=1)
    a_c = 1.5 * (1.0 - (10.0 / 12.0) ** 4)
    keep = _evaluate(o, 28, False, False, True, a_c, 1.5, 0.25, PRM, KEEP_RIGHT)[0]
    sym = _evaluate(o, 28, False, False, True, a_c, 1.5, 0.25, PRM, SYMMETRIC)[0]
    assert keep == pytest.approx(0.2) and sym == pytest.approx(0.0)


def _decide(o, omega=0.5, command=0.0, reactive=False, mob=KEEP_RIGHT):
    """One step of the lane-change kernel for one driver: (direction, lateral, courtesy)."""
    one = lambda x, dt=np.float64: np.full((1, 1), x, dtype=dt)  # noqa: E731
    direction, target = one(0, np.int8), one(0.0)
    own_y, wait, courtesy, lateral = one(np.nan), one(0, np.int64), one(False, bool), one(0.0)
    lane_change_step(o.reshape(1, 1, -1), one(1.5), one(omega), PRM, mob, one(command),
                     one(reactive, bool), direction, target, own_y, wait, courtesy, lateral)
    return int(direction[0, 0]), float(lateral[0, 0]), bool(courtesy[0, 0]), float(target[0, 0])


def test_the_kernel_starts_a_change_at_the_human_lane_change_speed():
    o = _obs(s=0.0, v=10.0, leader_present=1, leader_s=20.0, leader_v=6.0, lane=0, y=W,
             left_lane=1)
    a_c = max(_idm(10.0, 15.0, 4.0), -6.0)
    direction, lateral, courtesy, target = _decide(o, command=a_c)
    assert (direction, lateral, courtesy, target) == (1, road.LANE_CHANGE_SPEED, False, 2 * W)
    # without a lane to the left, nothing
    o[MV_INDEX["left_lane"]] = 0.0
    assert _decide(o, command=a_c)[:2] == (0, 0.0)


def test_a_yield_in_lane_0_makes_a_courtesy_change_and_an_aggressive_driver_is_less_polite():
    # a ramp vehicle signals 8 m behind it (projected, bumper gap 3 m); the driver drives free;
    # lane 1 is free. Keep-right: its own gain is 0 - bias; the ramp vehicle's is weighed by p
    o = _obs(s=0.0, v=10.0, lane=0, y=W, left_lane=1, av_s=-8.0, av_v=10.0, av_signal=1)
    free = 1.5 * (1.0 - (10.0 / 12.0) ** 4)
    a_r = max(_idm(10.0, 3.0, 0.0), -6.0)  # behind the driver: clipped to -6
    for omega in (0.5, 0.95):
        p = 2 * 0.25 * (1 - omega)
        adv, counted = _evaluate(o, 19, True, True, False, free, 1.5, p, PRM, KEEP_RIGHT)
        assert counted and adv == pytest.approx(-0.2 + p * (free - a_r))
    direction, _, courtesy, _ = _decide(o, omega=0.5, command=free)
    assert direction == 1 and courtesy  # p = 0.25: 0.25 x 6.6 - 0.2 > 0.2
    # a selfish driver (omega 0.95 -> p = 0.025): 0.025 x 6.6 - 0.2 < 0.2, it stays
    assert _decide(o, omega=0.95, command=free)[0] == 0
    o[MV_INDEX["av_signal"]] = 0.0  # the ramp vehicle has merged: nothing to make room for
    assert _decide(o, omega=0.5, command=free)[0] == 0


# --------------------------------------------------------------------------- the courtesy change
def _courtesy_scenario(n_lanes):
    # one MV 5 m behind the ramp vehicle in arrival order, same speed: it must let it in
    return {"family": "fixed", "name": "courtesy", "mv_distances": [85.0], "mv_speeds": 10.0,
            "mv_headway_mean": 1.5, "mv_headway_std": 0.0, "av_distance": 80.0,
            "av_speed": 10.0, "n_lanes": n_lanes, "duration_s": 20.0}


def test_a_courtesy_lane_change_opens_the_gap_the_ramp_vehicle_then_uses():
    from merge_marl.eval.episode import run_episode
    from merge_marl.eval.lanes import courtesy_lane_changes

    two = run_episode(_courtesy_scenario(2), "ramp-idm", 0).trajectory
    one = run_episode(_courtesy_scenario(1), "ramp-idm", 0).trajectory
    m2, m1 = two.events["merged"], one.events["merged"]
    assert m2 > 0 and m1 > 0
    lat = two.lateral[:, 1]
    left = np.flatnonzero(lat > W + 1e-9)
    assert left.size and left[0] < m2  # it moved left before the ramp vehicle merged
    assert lat[m2] > 1.5 * W  # and was in lane 1 (past half-way) when it did
    assert courtesy_lane_changes(two) == 1 and courtesy_lane_changes(one) == 0
    # the gap it used was the MV's: lane 0 is empty behind the ramp vehicle as it merges, and
    # the MV, beside it in lane 1, is ahead of where it would be had it yielded in lane 0
    from merge_marl.eval.lanes import occupies

    assert not occupies(two, 0)[m2, 1] and occupies(one, 0)[m1, 1]
    assert two.s[m2, 1] > one.s[m1, 1] + 5.0
    # on one lane the MV slowed to let it in; on two it kept its speed
    assert one.v[m1, 1] < two.v[m2, 1] - 1.0


# --------------------------------------------------------------------------- PettingZoo
@pytest.mark.parametrize("n_lanes", [2, 3])
def test_pettingzoo_tests_on_several_lanes(n_lanes):
    env = merge_marl.parallel_env("random", n_lanes=n_lanes)
    assert_only(warnings_of(parallel_api_test, env, num_cycles=400), {PZ_UNSPAWNED_AGENTS})
    parallel_seed_test(lambda: merge_marl.parallel_env("random", n_lanes=n_lanes))
    aec = merge_marl.env("S1", n_lanes=n_lanes, mv_lanes=[k % n_lanes for k in range(5)])
    assert_only(warnings_of(api_test, aec, num_cycles=300), PZ_HETEROGENEOUS_AGENTS)


def test_parallel_api_on_a_two_lane_inflow_preset():
    env = merge_marl.parallel_env("inflow2-25", max_cycles=60)
    emitted = warnings_of(parallel_api_test, env, num_cycles=60)
    assert emitted <= {PZ_UNSPAWNED_AGENTS,
                       "UserWarning: No agents present but not all possible_agents are "
                       "terminated or truncated"}, sorted(emitted)


def test_an_rl_controlled_mv_changes_lanes_and_state_shows_it():
    env = merge_marl.parallel_env("S1", n_lanes=2, controlled=("mv",), av_policy="egt",
                                  mv_lanes=[0, 0, 0, 0, 1])
    env.reset(seed=0)
    n = len(env.vehicles)
    fields = env.state()[3:].reshape(n, -1)
    lane_col = list(merge_marl.envs.parallel.STATE_SLOT_FIELDS).index("lane")
    assert fields[env.vehicles.index("mv_4"), lane_col] == 1.0
    for _ in range(30):  # mv_0 steers left at 1.5 m/s for 3 s: 3.5 m, one lane
        actions = {a: np.array([0.0, 1.5 if a == "mv_0" else 0.0], np.float32)
                   for a in env.agents}
        obs, *_ = env.step(actions)
    fields = env.state()[3:].reshape(n, -1)
    i = env.vehicles.index("mv_0")
    y_col = list(merge_marl.envs.parallel.STATE_SLOT_FIELDS).index("y")
    assert fields[i, y_col] == pytest.approx(2 * W) and fields[i, lane_col] == 1.0
    assert decode("mv_0", obs["mv_0"])["lane"] == 1
    env.step({a: np.array([0.0], np.float32) for a in env.agents})  # its acceleration alone
    with pytest.raises(ValueError, match="mv_0"):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})


def test_built_in_mvs_change_lanes_and_table_ii_keeps_one_lane():
    from merge_marl.eval.episode import run_episode

    tr = run_episode("random", "pgame", 3, n_lanes=2).trajectory
    lat = tr.lateral[:, tr.mv_columns]
    assert (np.abs(lat - 2 * W) < 1e-9).any() and not tr.events["collision"] >= 0
    assert get_scenario("S1").n_lanes == 1
    assert np.all(run_episode("S1", "pgame", 3).trajectory.lateral[:, 1:] == W)


# --------------------------------------------------------------------------- scenarios
def test_lane_fields_are_validated_by_name():
    with pytest.raises(ScenarioError, match="n_lanes"):
        get_scenario("random", n_lanes=4)
    with pytest.raises(ScenarioError, match="mv_lanes"):
        get_scenario("S1", n_lanes=2, mv_lanes=[0, 0, 0, 0, 2])
    with pytest.raises(ScenarioError, match="mv_lane_rule"):
        get_scenario("S1", mv_lane_rule="left")
    with pytest.raises(ScenarioError, match="n_lanes"):
        get_scenario("inflow2-25", n_lanes=0)


def test_random_family_on_two_lanes_stacks_each_lane_without_overlap():
    sc = get_scenario("random", n_lanes=2)
    for seed in range(50):
        inst = sc.sample(np.random.default_rng(seed))
        s = inst.s[inst.n_av:]
        assert np.all(np.diff(s) >= 0)  # mv_0 the rearmost
        for k in (0, 1):
            mine = s[inst.lanes == k]
            assert np.all(np.diff(mine) >= road.VEHICLE_LENGTH + 2.0)
    # one lane: the random stream is the first release's (no extra draws)
    a = get_scenario("random").sample(np.random.default_rng(7))
    b = get_scenario("random", n_lanes=1).sample(np.random.default_rng(7))
    assert np.array_equal(a.s, b.s) and np.array_equal(a.headway, b.headway)


def test_regression_a_lane_1_driver_sees_the_nearest_merging_vehicle():
    """inflow2-25, PGame, seed 0 (docs/seeds.md, regression): an MV in lane 1 changed into lane
    0 onto a ramp vehicle merging beside it, which was not its challenger (another ramp
    vehicle arrived before it): a collision. A driver outside lane 0 now watches the nearest
    signalling ramp vehicle."""
    from merge_marl.eval.episode import run_episode

    ep = run_episode("inflow2-25", "pgame", 0)
    assert not ep.metrics["collision"]
    # the observation's rule, by hand: lane-1 MV at s = 0; ramp vehicles at -40 (arrives
    # first: its challenger on lane 0) and -3 (the nearest)
    inst = ScenarioInstance("t", np.array([-40.0, -3.0, 0.0]), np.array([10.0, 10.0, 10.0]),
                            np.full(1, 1.5), np.full(1, 0.5), 100.0, 30.0, n_av=2, n_lanes=2,
                            mv_lane=np.array([1]))
    w = World.from_instances([inst])
    w.s[0, 0] = 20.0  # av_0 in the convergence area, ahead: it arrives first
    w.refresh_neighbours()
    o = decode("mv_0", mv_observations(w)[0, 2].astype(np.float32))
    assert o["av_s"] == -3.0 and o["av_signal"]


def test_the_av_sees_the_vehicles_occupying_lane_0_changing_ones_included():
    """A planner's opponents and queue come from its observation's slots: they hold lane 0's
    occupants, so an MV changing into or out of lane 0 is in them for the whole change, and one
    in lane 1 is not."""
    from merge_marl.sim.observation import av_observations

    inst = ScenarioInstance("t", np.array([-60.0, -80.0, -50.0, -30.0]), np.full(4, 10.0),
                            np.full(3, 1.5), np.full(3, 0.5), 100.0, 30.0, n_av=1, n_lanes=2,
                            mv_lane=np.array([0, 1, 1]))
    w = World.from_instances([inst])
    w.y[0, 2] = 1.6 * W  # mv_1 changing between the lanes; mv_2 in lane 1
    w.refresh_neighbours()
    seen = {merge_marl.decode("av_0", av_observations(w, np.float32)[0])["mvs"][k]["agent"]
            for k in range(2)}
    assert seen == {"mv_0", "mv_1"}
    assert len(merge_marl.decode("av_0", av_observations(w, np.float32)[0])["mvs"]) == 2


def test_regression_the_acc_model_brakes_for_a_stopped_leader():
    """Two-lane soak, NE-MPC, seeds 60649 and 62839 (docs/seeds.md, regression): an MV stopped
    in lane 0 moved into lane 1 ahead of a driver that then closed in at -2 m/s^2 and rear-ended
    it: the constant-acceleration heuristic read 0 for a leader standing still with zero
    acceleration. It is -v^2 / (2 gap) there, by hand."""
    from merge_marl.eval.episode import run_episode
    from merge_marl.sim.idm import _acc_blend

    v, gap = 10.0, 20.0
    cah = -v * v / (2.0 * gap)  # -2.5
    a_idm = -6.0
    x = (a_idm - cah) / 2.0
    expected = 0.01 * a_idm + 0.99 * (cah + 2.0 * x / math.sqrt(1.0 + x * x))
    assert _acc_blend(a_idm, v, 0.0, 0.0, gap, 1.5, 2.0, 0.1, 0.99) == pytest.approx(expected)
    assert expected < -4.0
    for seed in (60649, 62839):
        ep = run_episode("benchmarks/scenarios/random-2lane.toml", "ne-mpc", seed)
        assert not ep.metrics["collision"]


# --------------------------------------------------------------------------- issue 22's mends
def _follow(o):
    """The reactive IDM's acceleration (m/s^2) of one driver with observation ``o``."""
    from merge_marl.sim.idm import reactive_idm

    one = lambda x, dt=np.float64: np.full((1, 1), x, dtype=dt)  # noqa: E731
    accel, reactive, yielding = one(0.0), one(False, bool), one(False, bool)
    reactive_idm(o.reshape(1, 1, -1), one(1.5), one(0.5), PRM, True, accel, reactive,
                 yielding, one(-1, np.int8), one(0, np.int64), one(0, np.int64), 0)
    return float(accel[0, 0])


def test_a_driver_changing_lanes_follows_the_leaders_of_both_lanes():
    """Development seed 21293 of inflow2-0: a driver changing left followed only the nearer of
    the two leaders (a fast one in lane 1), closed in on the braking one in lane 0 it still
    occupied, and braked at -5.4 m/s^2. Mid-change it takes the lower of its accelerations
    behind each lane's leader; at a lane centre the adjacent lane's leader does not count."""
    base = dict(s=0.0, v=10.0, lane=0, left_lane=1)
    fast = dict(leader_present=1, leader_s=15.0, leader_v=12.0)  # the nearest, pulling away
    behind_fast = _follow(_obs(**base, **fast, y=W))
    behind_slow = _follow(_obs(**base, leader_present=1, leader_s=25.0, leader_v=6.0, y=W))
    assert behind_slow < behind_fast
    both = _obs(**base, **fast, y=W, left_leader_present=1, left_leader_s=25.0,
                left_leader_v=6.0)
    assert _follow(both) == pytest.approx(behind_fast)  # at its lane's centre: its own leader
    both[MV_INDEX["y"]] = 1.4 * W  # moving left: in both lanes
    assert _follow(both) == pytest.approx(behind_slow)
    both[MV_INDEX["y"]] = 0.8 * W  # off-centre to the right: the left lane is not its
    assert _follow(both) == pytest.approx(behind_fast)


def test_a_lane_1_driver_sees_a_ramp_vehicle_mid_merge_as_lane_0s_neighbour():
    """Development seed 21294 of inflow2-0: a driver in lane 1 watching another (nearer)
    signalling ramp vehicle changed right onto one mid-merge. A ramp vehicle that has begun its
    lateral move is lane 0's leader or follower in the fields of a vehicle outside lane 0,
    and nobody else's neighbours change."""
    # 0: lane 1 at s=0; 1: lane 0 at s=40; 2: ramp, mid-move at s=15; 3: ramp, waiting at -10
    w = _world([0.0, 40.0, 15.0, -10.0], [2 * W, W, 1.0, 0.0], ramp=(2, 3))
    w.y[0, 2] = 1.0
    w.refresh_neighbours()
    assert w.lane_leader[0, 0, 0] == 2 and w.lane_follower[0, 0, 0] == -1
    assert w.leader[0, 1] == -1 and w.follower[0, 1] == -1  # lane 0's own order: unchanged
    o = decode("mv_0", mv_observations(w)[0, 0].astype(np.float32))
    assert o["right_leader_s"] == 15.0
    w.y[0, 2] = 0.0  # not moving yet: only the signal shows it
    w.refresh_neighbours()
    assert w.lane_leader[0, 0, 0] == 1


def test_an_arrival_enters_behind_a_vehicle_beside_the_entry():
    """Development seed 21294 of inflow2-0: an arrival placed beside a vehicle of the other
    lane that was starting to change into its lane (it could not have seen it) was hit. The
    window, by hand, and the episode without the collision."""
    from merge_marl.eval.traffic_episode import run_traffic_episode
    from merge_marl.sim.human import REACTION_DELAY
    from merge_marl.sim.inflow import entry_side_window

    assert REACTION_DELAY == 0.5
    assert entry_side_window(12.0) == pytest.approx(5.0 + 12.0 * 0.6)
    ep = run_traffic_episode("benchmarks/scenarios/inflow2-0.toml", "egt", 21294)
    assert not ep.metrics["collision"]


def test_a_car_moves_sideways_only_while_it_rolls():
    """Two-lane soak, NE-MPC, seed 107195: a driver standing beside the waiting AV moved into
    lane 1 and back at 0 m/s. Its lateral speed is at most 0.6 times its speed: no change starts
    below 2 m/s, and one in progress slows with it."""
    o = _obs(s=0.0, v=10.0, leader_present=1, leader_s=20.0, leader_v=6.0, lane=0, y=W,
             left_lane=1)
    a_c = max(_idm(10.0, 15.0, 4.0), -6.0)
    assert _decide(o, command=a_c)[0] == 1
    o[MV_INDEX["v"]] = 1.9  # below 2 m/s: it stays
    o[MV_INDEX["leader_v"]] = 0.0
    assert _decide(o, command=-2.0)[:2] == (0, 0.0)
    # a change in progress at 1 m/s: 0.6 m/s sideways
    one = lambda x, dt=np.float64: np.full((1, 1), x, dtype=dt)  # noqa: E731
    o[MV_INDEX["v"]], o[MV_INDEX["y"]] = 1.0, 1.5 * W
    direction, target, own_y = one(1, np.int8), one(2 * W), one(1.5 * W)
    wait, courtesy, lateral = one(0, np.int64), one(False, bool), one(0.0)
    lane_change_step(o.reshape(1, 1, -1), one(1.5), one(0.5), PRM, KEEP_RIGHT, one(0.0),
                     one(False, bool), direction, target, own_y, wait, courtesy, lateral)
    assert lateral[0, 0] == pytest.approx(0.6) and own_y[0, 0] == pytest.approx(1.5 * W + 0.06)


def test_a_changing_vehicle_observes_its_own_lanes_leader():
    """Two-lane soak, NE-MPC, seed 109360: a driver changing into lane 0 followed the nearer
    leader of lane 1 and never saw the braking one of lane 0. On several lanes an MV's own
    leader and follower are its lane's (the lane its centre is in); the other lane it occupies
    is in the adjacent fields."""
    # 0 changing from lane 1 into lane 0 (centre in lane 0) at s=0; 1 in lane 1 at 10; 2 in
    # lane 0 at 30
    w = _world([0.0, 10.0, 30.0], [1.4 * W, 2 * W, W])
    assert w.leader[0, 0] == 1  # the nearest in either lane it occupies
    o = decode("mv_0", mv_observations(w)[0, 0].astype(np.float32))
    assert o["lane"] == 0 and o["leader_s"] == 30.0 and o["left_leader_s"] == 10.0


@pytest.mark.parametrize("seed", [72359, 73973, 107195, 109360])
def test_regression_a_change_out_of_the_lane_end_standoff_is_safe_once_the_follower_responds(
        seed):
    """Two-lane soak, NE-MPC, seeds 72359 and 73973 (docs/seeds.md, regression): an MV braking
    to a stop beside NE-MPC's waiting AV changed into lane 1 ahead of a fast follower, which saw
    it 0.5 s late and rear-ended it. The safety check now holds 0.8 s on as well, with the
    changer braking as it does (tests above, by hand)."""
    from merge_marl.eval.episode import run_episode

    ep = run_episode("benchmarks/scenarios/random-2lane.toml", "ne-mpc", seed)
    assert not ep.metrics["collision"]


def test_a_yielding_driver_standing_behind_a_standing_ramp_vehicle_gives_up_after_its_patience():
    """Two-lane soak, NE-MPC, seed 110176: the AV waited at the end of the convergence area and
    the lane-0 driver yielding to it stood 1.4 m behind its tail, too close for the AV to cut
    in; each waited for the other to the end of the episode. merge_v3's yield patience: after
    YIELD_PATIENCE s standing still behind a ramp vehicle that stands still too, the driver no
    longer yields to it and drives on (its road ahead is free); it yields again to the next
    one (the counter restarts once it is no longer challenged)."""
    from merge_marl.sim.human import YIELD_PATIENCE
    from merge_marl.sim.idm import reactive_idm

    one = lambda x, dt=np.float64: np.full((1, 1), x, dtype=dt)  # noqa: E731
    o = _obs(s=88.6, v=0.0, lane=0, y=W, av_s=95.0, av_v=0.0, av_signal=1).reshape(1, 1, -1)
    accel, reactive, yielding = one(0.0), one(False, bool), one(False, bool)
    last, since, stood = one(-1, np.int8), one(0, np.int64), one(0, np.int64)
    steps = round(YIELD_PATIENCE / 0.1)
    history = []
    for _ in range(steps + 3):
        reactive_idm(o, one(1.5), one(0.5), PRM, True, accel, reactive, yielding, last, since,
                     stood, 10)
        history.append((bool(reactive[0, 0]), bool(yielding[0, 0]), float(accel[0, 0])))
    assert all(r for r, _, _ in history)
    assert all(y and a <= 0.0 for _, y, a in history[:steps])  # it waits its patience out
    assert all(not y and a > 0.5 for _, y, a in history[steps:])  # then drives on
    # the ramp vehicle rolling (above the standstill speed) keeps it patient
    moving = o.copy()
    moving[0, 0, MV_INDEX["av_v"]] = 0.5
    last[:], since[:], stood[:] = -1, 0, 0
    for _ in range(steps + 3):
        reactive_idm(moving, one(1.5), one(0.5), PRM, True, accel, reactive, yielding, last,
                     since, stood, 10)
    assert yielding[0, 0] and stood[0, 0] == 0
    # once past it (no longer challenged) the count restarts
    stood[:] = steps
    past = o.copy()
    past[0, 0, MV_INDEX["s"]] = 101.0
    reactive_idm(past, one(1.5), one(0.5), PRM, True, accel, reactive, yielding, last, since,
                 stood, 10)
    assert not reactive[0, 0] and stood[0, 0] == 0
