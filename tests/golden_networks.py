"""The golden-file check of a shipped network (one home for it): the NumPy forward pass
reproduces the training library's deterministic actions, and the registered policy acts with
them on the AV's action box."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from merge_marl.policies.ppo import unit_actions
from merge_marl.registry import make_policy
from merge_marl.sim.observation import AV_OBS_DIM
from merge_marl.sim.road import scale_action


def check_golden(golden: Path, weights: Path, policy: str, min_rows: int = 50
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Assert that :func:`unit_actions` of ``weights`` on the golden observations is within 1e-5
    of the stored actions, and that ``make_policy(policy)`` acts with the first of them scaled
    onto the AV's box; return ``(obs, actions)``."""
    with np.load(golden) as z:
        obs, want = z["obs"], z["actions"]
    assert len(obs) >= min_rows and obs.shape[1] == AV_OBS_DIM
    assert np.max(np.abs(unit_actions(obs, weights) - want)) <= 1e-5
    driver = make_policy(policy)
    driver.reset("av_0", 0)
    assert np.allclose(driver.act(obs[0]), scale_action(want[0]), atol=1e-4)
    return obs, want
