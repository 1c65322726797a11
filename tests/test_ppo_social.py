"""``ppo-social``: NumPy inference equals SB3's deterministic actions (golden file, no torch
needed), the policy is registered with its training facts, and it drives a seeded episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from golden_networks import check_golden, check_input_checks

import merge_marl
from merge_marl.policies.ppo import training_facts, unit_actions
from merge_marl.policies.ppo_social import WEIGHTS, PPOSocialPolicy
from merge_marl.registry import policy_info

GOLDEN = Path(__file__).parent / "data" / "ppo_social_golden.npz"


def test_numpy_inference_matches_sb3_golden_file():
    obs, _ = check_golden(GOLDEN, WEIGHTS, "ppo-social")
    assert np.abs(unit_actions(obs, WEIGHTS)).max() < 1.0  # squashed: tanh, inside the box


def test_registered_with_its_training_facts():
    info = policy_info("ppo-social")
    assert info["role"] == "av" and "social" in info["description"]
    facts = training_facts(WEIGHTS)
    assert facts["scenarios"] == ["S1", "S2", "S3", "random"]
    assert "social" in facts["reward"] and facts["training_seed"] >= 900000
    assert facts["init_from"]["weights"] == "imitation_egt_single_weights.npz"
    assert facts["anchor"] == 1.0 and facts["sde_sample_freq"] == -1
    check_input_checks("ppo-social", PPOSocialPolicy)
    ep = merge_marl.run_episode("S1", "ppo-social", 0)
    assert ep.metrics["merged"] and not ep.metrics["collision"]
