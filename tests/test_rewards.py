"""The default reward: hand-computed values, the speed cap, and one formula for both envs."""

from __future__ import annotations

import numpy as np
import pytest

import merge_marl
from merge_marl.sim.rewards import vehicle_reward


def test_hand_computed_rewards():
    # 10 m/s, accelerating 1 m/s^2 from 0: jerk 10 m/s^3 -> 0.1*10*0.1 - 0.01*100*0.1 = 0.0
    assert vehicle_reward(10.0, 1.0, 0.0, False, False, False) == pytest.approx(0.0, abs=1e-12)
    # above the 15 m/s cap progress stops growing
    assert vehicle_reward(20.0, 0.0, 0.0, False, False, False) == pytest.approx(0.15)
    assert vehicle_reward(40.0, 0.0, 0.0, False, False, False) == pytest.approx(0.15)
    assert vehicle_reward(10.0, 0.0, 0.0, True, False, False) == pytest.approx(0.1 - 10.0)
    assert vehicle_reward(10.0, 0.0, 0.0, False, True, False) == pytest.approx(0.1 + 5.0)
    assert vehicle_reward(10.0, 0.0, 0.0, False, False, True) == pytest.approx(0.1 - 10.0)


def test_env_pays_the_av_its_merge_bonus_once():
    env = merge_marl.parallel_env({"mv_distances": [300.0], "mv_speeds": [10.0],
                                   "mv_headway_mean": [1.5], "mv_headway_std": [0.0],
                                   "av_distance": 1.0, "av_speed": 10.0})
    env.reset(seed=0)
    bonus_steps = 0
    for _ in range(20):
        _, rew, *_ = env.step({"av_0": np.array([0.0, 1.5], np.float32),
                               "mv_0": np.zeros(1, np.float32)})
        bonus_steps += rew["av_0"] > 4.0
    assert bonus_steps == 1 and env.world.merged[0, 0]


def test_row_rewards_by_hand():
    """Slot 0 a ramp vehicle that merged this step, slot 1 a ramp vehicle newly stopped by the
    lane end, slot 2 an MV in a collision; at 10 m/s with no jerk each earns 0.1 (progress)."""
    from merge_marl.sim.rewards import R_COLLISION, R_MERGE_FAILED, R_MERGED, row_rewards

    n = 3
    v = np.full(n, 10.0)
    a = np.zeros(n)
    out = np.zeros(n)
    row_rewards(v, a, a.copy(), np.array([False, False, True]), np.array([True, True, False]),
                np.array([True, False, True]), np.array([False, False, True]),
                np.array([False, True, False]), np.zeros(n, dtype=bool),
                np.array([50.0, 100.0, 30.0]), 100.0, False, out)
    assert out.tolist() == pytest.approx([0.1 + R_MERGED, 0.1 + R_MERGE_FAILED,
                                          0.1 + R_COLLISION])
    # a Table II merge failure: the row's flag set this step, the unmerged AV at the end
    row_rewards(v, a, a.copy(), np.zeros(n, dtype=bool), np.array([True, False, False]),
                np.array([False, True, True]), np.array([False, True, True]),
                np.zeros(n, dtype=bool), np.zeros(n, dtype=bool),
                np.array([100.0, 30.0, 20.0]), 100.0, True, out)
    assert out.tolist() == pytest.approx([0.1 + R_MERGE_FAILED, 0.1, 0.1])



@pytest.mark.parametrize(("scenario", "reward"), [("S1", "default"), ("inflow2-25", "default"),
                                                ("inflow2-25", "social")])
def test_the_envs_one_call_step_equals_its_parts(scenario, reward):
    """The PettingZoo env's one-call step (``env_step``) against its parts called separately
    (``clip_actions``, ``World.step``, then ``row_rewards`` and, for the social reward,
    ``add_social_terms``, from copies of the state before, and ``observations`` after), on random
    actions, some outside the box, along real episodes: every state array, clipped value, flag,
    reward and observation equal; a NaN action changes nothing."""
    import copy

    from merge_marl.envs.actions import clip_actions
    from merge_marl.envs.step_kernel import env_step
    from merge_marl.games import V_MIN
    from merge_marl.sim.observation import AV_OBS_DIM, AV_SLOTS, MV_OBS_DIM, observations
    from merge_marl.sim.rewards import add_social_terms, reward_vector, row_rewards

    social = reward_vector(reward, None)

    env = merge_marl.parallel_env(scenario)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    n = env.n_slots
    low, high = env._act_low, env._act_high
    scratch = (np.empty(n), np.empty(n, bool), np.empty(n, bool))
    # the observations it computes too: every ramp vehicle's and every MV slot's
    egos = np.flatnonzero(env.world.ramp[0])[None, :].astype(np.int64)
    mv_slots = np.flatnonzero(~env.world.ramp[0]).astype(np.int64)
    for t in range(150):
        w = env.world
        ref = copy.deepcopy(w)
        values = rng.uniform(-0.5, 0.5, 2 * n)
        values[n:][~w.ramp[0]] = 0.0  # MVs keep their lanes (beside another: a collision)
        values[rng.integers(n)] = rng.choice([-9.0, 9.0])  # outside the box: clipped
        ref_out, ref_flags = np.empty(2 * n), np.empty(2 * n, bool)
        first, n_clipped = clip_actions(values, low, high, ref_out, ref_flags)
        a0, m0, f0 = ref.a[0].copy(), ref.merged[0].copy(), ref.forced_stop[0].copy()
        failed0 = bool(ref.merge_failed[0])
        ref.step(ref_out[None, :n], ref_out[None, n:])
        expected = np.empty(n)
        row_rewards(ref.v[0], ref.a[0], a0, ref.crashed[0], ref.ramp[0], ref.merged[0], m0,
                    ref.forced_stop[0], f0, ref.s[0], float(ref.conv_length[0]),
                    bool(ref.merge_failed[0]) and not failed0, expected)
        cands = np.zeros(n, dtype=np.int64)
        if social.size:
            add_social_terms(ref.s, ref.v, ref.a, a0, ref.y, ref.active, ref.ramp, ref.merged,
                             ref.n_lanes, 0, social, cands, expected)
        out, flags, got = np.empty(2 * n), np.empty(2 * n, bool), np.empty(n)
        mv_out = np.empty((1, mv_slots.size, MV_OBS_DIM), np.float32)
        av_out = np.empty((1, egos.shape[1], AV_OBS_DIM), np.float32)
        observe = (w.kind, w.number, egos, AV_SLOTS, V_MIN, mv_slots, mv_out, av_out, True)
        status = env_step(*w.step_arrays(), values, low, high, flags, out, out[None, :n],
                          out[None, n:], *scratch, got, social, cands, *observe)
        assert status == (first, n_clipped, status[2], bool(ref.collided[0]),
                          bool(ref.merge_failed[0]), int(ref.step_count[0]))
        assert np.array_equal(out, ref_out) and np.array_equal(flags, ref_flags)
        assert np.array_equal(got, expected)
        for fast, slow in zip(w.step_arrays(), ref.step_arrays(), strict=True):
            assert np.array_equal(fast, slow)
        mv_ref, av_ref = observations(ref, egos, np.float32, mv_slots)
        assert np.array_equal(mv_out, mv_ref) and np.array_equal(av_out, av_ref)
        if t == 40:  # a NaN: reported by index, and the world does not move
            values[n + 1] = np.nan
            before = copy.deepcopy(w)
            assert env_step(*w.step_arrays(), values, low, high, flags, out, out[None, :n],
                            out[None, n:], *scratch, got, social, cands, *observe)[0] == n + 1
            for now, then in zip(w.step_arrays(), before.step_arrays(), strict=True):
                assert np.array_equal(now, then)
        if w.collided[0] or w.merge_failed[0]:
            break
    assert t > 20


def test_scatter_actions_by_hand():
    """Two agents in slots 3 and 1 of four: accelerations at their slots, lateral speeds four
    entries on; the other entries untouched (float32 values land exactly)."""
    from merge_marl.envs.actions import scatter_actions

    buf = np.full(8, -7.0)
    scatter_actions(buf, np.array([3, 1]), np.array([[0.5, -1.25], [2.0, 0.75]], np.float32))
    assert buf.tolist() == [-7.0, 2.0, -7.0, 0.5, -7.0, 0.75, -7.0, -1.25]
