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
