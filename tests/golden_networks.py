"""The checks every shipped network's policy shares (one home for them): the golden file (the
NumPy forward pass reproduces the training library's deterministic actions, and the registered
policy acts with them on the AV's action box) and the input checks of
:class:`merge_marl.policies.ppo.PPOPolicy`, which every one of them is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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


def check_input_checks(policy: str, cls: type) -> None:
    """``make_policy(policy)`` drives any AV (``av_0``, ``av_3``, ``av_5``), and names the
    problem for a non-finite observation, an MV agent and a missing weights file
    (``cls(path)``)."""
    p = make_policy(policy)
    assert isinstance(p, cls)
    for agent in ("av_0", "av_3", "av_5"):  # any AV of a multi-AV inflow
        p.reset(agent, 0)
    with pytest.raises(ValueError, match="non-finite"):
        p.act(np.full(AV_OBS_DIM, np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="av_k"):
        p.reset("mv_0")
    with pytest.raises(ValueError, match=f"{cls.__name__} weights not found"):
        cls("/no/such/weights.npz")
