"""The social reward (``reward="social"``, :mod:`merge_marl.sim.rewards`): hand-computed terms,
the episode sum against the hard-braking metric, the attribution to the watched ramp vehicle
against the MVs' observations, the vector env against the PettingZoo env, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test
from test_gym_env import _run_both

import merge_marl
from merge_marl.eval.braking import hard_braking_events
from merge_marl.sim import road
from merge_marl.sim.observation import MV_INDEX, mv_observations
from merge_marl.sim.rewards import SocialWeights, add_social_terms, reward_vector
from merge_marl.sim.world import KIND_AV, World

TS = road.TS


def _row(a_before: list[float], a: list[float]) -> World:
    """One row: the AV in slot 0 on the ramp, MVs in slots 1..3 ahead of it in lane 0, slot 4
    inactive padding."""
    w = World.empty(1, 5)
    w.s[0, :4] = [-30.0, 10.0, 40.0, 70.0]
    w.v[0, :4] = 10.0
    w.a[0, :4] = a
    w.active[0, :4] = True
    w.ramp[0, 0], w.merged[0, 0], w.y[0, 0], w.kind[0, 0] = True, False, 0.0, KIND_AV
    w.refresh_neighbours()
    return w


def _social(w: World, a_before: list[float], weights: SocialWeights | None = None) -> np.ndarray:
    out = np.zeros(w.n_slots)
    add_social_terms(w.s, w.v, w.a, np.array([*a_before, 0.0]), w.y, w.active, w.ramp, w.merged,
                     w.n_lanes, 0, (weights or SocialWeights()).vector(),
                     np.zeros(w.n_slots, dtype=np.int64), out)
    return out


def test_terms_by_hand():
    # MV1 starts a hard brake (-2.5 -> -3.5), MV2 holds -1, MV3 speeds up (+0.5 -> +1.0)
    a_before = [0.0, -2.5, -1.0, 0.5]
    w = _row(a_before, [0.0, -3.5, -1.0, 1.0])
    mv1 = 0.1 * 3.5 ** 2 * TS + 0.01 * 10.0 ** 2 * TS + 2.0  # 0.1225 + 0.1 + 2
    mv2 = 0.1 * 1.0 * TS                                      # 0.01, no jerk
    mv3 = 0.01 * 5.0 ** 2 * TS                                # no deceleration: 0.025
    out = _social(w, a_before)
    assert out[0] == pytest.approx(-(mv1 + mv2 + mv3), abs=1e-12)  # -2.2575
    assert out[0] == pytest.approx(-2.2575, abs=1e-12)
    assert (out[1:] == 0.0).all()  # the MVs' own rewards carry no social term
    # weights scale their own terms; zero weights: nothing
    assert _social(w, a_before, SocialWeights(0.0, 0.0, 0.0))[0] == 0.0
    only_hard = _social(w, a_before, SocialWeights(decel=0.0, jerk=0.0, hard_braking=1.5))
    assert only_hard[0] == -1.5


def test_the_ramp_vehicles_own_comfort_by_hand():
    a_before = [2.0, 0.0, 0.0, 0.0]
    only = SocialWeights(decel=0.0, jerk=0.0, hard_braking=0.0, comfort=0.5)
    w = _row(a_before, [2.5, 0.0, 0.0, 0.0])  # above 2.40 m/s^2 and 5 m/s^3 of jerk: both
    assert _social(w, a_before, only)[0] == -1.0
    w = _row(a_before, [2.3, 0.0, 0.0, 0.0])  # inside the bounds, 3 m/s^3: neither
    assert _social(w, a_before, only)[0] == 0.0
    w = _row([-3.9, 0.0, 0.0, 0.0], [-4.1, 0.0, 0.0, 0.0])  # below -4.05 m/s^2 only
    assert _social(w, [-3.9, 0.0, 0.0, 0.0], only)[0] == -0.5


def test_a_brake_continued_is_not_a_new_event_and_an_absent_mv_costs_nothing():
    a_before = [0.0, -3.5, 0.0, 0.0]
    w = _row(a_before, [0.0, -4.0, 0.0, 0.0])
    assert _social(w, a_before)[0] == pytest.approx(-(0.1 * 16.0 * TS + 0.01 * 25.0 * TS))
    w.active[0, 1] = False
    assert _social(w, a_before)[0] == 0.0
    w.active[0, 1], w.active[0, 0] = True, False  # no ramp vehicle on the road: nobody pays
    assert _social(w, a_before)[0] == 0.0


def _s1_run(scenario: str, seed: int, reward: str):
    env = merge_marl.parallel_env(scenario, controlled=("av",), reward=reward)
    env.reset(seed=seed)
    act = {"av_0": np.array([1.0, 1.0], dtype=np.float32)}
    rewards, accel, states = [], [env.world.a[0].copy()], []
    while env.agents:
        _, r, *_ = env.step(act)
        rewards.append(r["av_0"])
        accel.append(env.world.a[0].copy())
        states.append(env.state())
    return np.array(rewards), np.array(accel), np.array(states)


def test_episode_sum_equals_the_mvs_costs_and_the_hard_braking_metric():
    """Over an episode of S3 (every MV aggressive; this seed's AV makes one MV brake hard), the
    social reward minus the default one is the MVs' summed costs, with the hard-braking events
    counted independently by :func:`merge_marl.eval.braking.hard_braking_events`."""
    r_default, _, states_default = _s1_run("S3", 3, "default")
    r_social, accel, states = _s1_run("S3", 3, "social")
    np.testing.assert_array_equal(states, states_default)  # the reward changes no trajectory
    av, a = accel[:, 0], accel[:, 1:]
    jerk = np.diff(a, axis=0) / TS
    decel = np.minimum(a[1:], 0.0)
    events = int(hard_braking_events(a[1:]).sum())
    assert events >= 1  # the hard-braking term is exercised
    # the AV's own comfort: steps outside the acceleration bounds, and jerk samples beyond
    av_broken = (int(((av[1:] < road.COMFORT_A_MIN) | (av[1:] > road.COMFORT_A_MAX)).sum())
                 + int((np.abs(np.diff(av) / TS) >= road.COMFORT_JERK_MAX).sum()))
    assert av_broken >= 1  # its first step's jerk (0 -> 1 m/s^2 in 0.1 s) at least
    expected = -(0.1 * (decel ** 2).sum() * TS + 0.01 * (jerk ** 2).sum() * TS + 2.0 * events
                 + 0.1 * av_broken)
    assert (r_social - r_default).sum() == pytest.approx(expected, rel=1e-9)
    assert (r_social <= r_default + 1e-12).all()


def test_each_ramp_vehicle_pays_for_the_mvs_that_watch_it():
    """inflow-25 (several AVs and human ramp drivers): an AV's social term is the cost of the MVs
    whose observation's "AV" fields describe it (matched by position, computed in Python)."""
    kw = {"controlled": ("av",), "max_cycles": 400}
    e0 = merge_marl.parallel_env("inflow-25", **kw)
    e1 = merge_marl.parallel_env("inflow-25", reward="social", **kw)
    e0.reset(seed=5)
    e1.reset(seed=5)
    rng = np.random.default_rng(5)
    paid = 0
    while e1.agents:
        w = e1.world
        a_before = w.a[0].copy()
        act = {a: np.array([rng.uniform(-1.0, 1.5), 1.0], dtype=np.float32) for a in e1.agents}
        _, r0, *_ = e0.step(act)
        on = w.active[0].copy()
        _, r1, *_ = e1.step(act)
        if (w.active[0] & ~on).any():
            continue  # a vehicle entered after the physical step (the watched ones may change)
        obs = mv_observations(w)[0]
        slot = {a: e1._slot[a] for a in r1}
        cost = {}
        for agent, c in slot.items():  # its own comfort
            own_jerk = abs(w.a[0, c] - a_before[c]) / TS
            cost[agent] = 0.1 * ((not road.COMFORT_A_MIN <= w.a[0, c] <= road.COMFORT_A_MAX)
                                 + (own_jerk >= road.COMFORT_JERK_MAX)) if w.active[0, c] else 0.0
        for j in np.flatnonzero(w.active[0] & ~w.ramp[0]):
            if obs[j, MV_INDEX["av_signal"]] + obs[j, MV_INDEX["av_in_main"]] < 0.5:
                continue  # it watches nobody
            for agent, c in slot.items():
                if w.active[0, c] and obs[j, MV_INDEX["av_s"]] == w.s[0, c]:
                    jerk = (w.a[0, j] - a_before[j]) / TS
                    cost[agent] += (0.1 * min(w.a[0, j], 0.0) ** 2 * TS + 0.01 * jerk ** 2 * TS
                                    + 2.0 * (w.a[0, j] < -3.0 <= a_before[j]))
        for agent in r1:
            assert r1[agent] - r0[agent] == pytest.approx(-cost[agent], abs=1e-9), agent
            paid += cost[agent] > 0
    assert paid > 50  # AVs were watched and paid in many steps


def test_vector_env_social_reward_equals_the_single_env():
    counts = _run_both("S3", 4, seed=11, steps=300, until_first_end=False, reward="social")
    assert counts["ends"] >= 4


def test_pettingzoo_api_with_the_social_reward():
    parallel_api_test(merge_marl.parallel_env("S1", reward="social"), num_cycles=200)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"reward": "selfish"}, "unknown reward 'selfish'"),
    ({"reward": "social", "social_weights": {"brake": 1.0}},
     r"unknown social weight\(s\) \['brake'\]"),
    ({"reward": "social", "social_weights": {"decel": -1.0}},
     "'decel' must be a finite number >= 0"),
    ({"reward": "social", "social_weights": {"jerk": float("nan")}}, "'jerk'"),
    ({"reward": "social", "social_weights": [0.1]}, "social_weights must be a mapping"),
    ({"social_weights": {"decel": 1.0}}, "social_weights needs reward='social'"),
])
def test_bad_reward_options_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        merge_marl.parallel_env("S1", **kwargs)
    with pytest.raises(ValueError, match=match):
        merge_marl.vector_env(2, "S1", **kwargs)


def test_reward_vector_default_is_empty():
    assert reward_vector("default", None).shape == (0,)
    np.testing.assert_array_equal(reward_vector("social", {"hard_braking": 1.0}),
                                  [0.1, 0.01, 1.0, road.HARD_BRAKING, 0.1, 0.1,
                                   road.COMFORT_A_MIN, road.COMFORT_A_MAX,
                                   road.COMFORT_JERK_MAX, 0.0, road.V_FREE])
