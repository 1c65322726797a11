"""The imitation policy (``dagger-egt``): NumPy inference equals the training network's (golden
file, no torch needed), the policy is registered and checks its input, it drives every AV of an
inflow episode, and the training script runs end to end at a tiny budget (``rl`` marker: it
needs torch)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from benchmark_scripts import load_benchmark
from golden_networks import check_golden, check_input_checks

import merge_marl
from merge_marl.policies.imitation import (
    WEIGHTS,
    WEIGHTS_SINGLE,
    ImitationPolicy,
    SingleAVImitationPolicy,
    training_facts,
)
from merge_marl.policies.ppo import unit_actions
from merge_marl.registry import make_policy, policy_info
from merge_marl.sim.road import scale_action, unit_action

GOLDEN = Path(__file__).parent / "data" / "imitation_egt_golden.npz"
GOLDEN_SINGLE = Path(__file__).parent / "data" / "imitation_egt_single_golden.npz"


def test_numpy_inference_matches_the_training_network_golden_file():
    check_golden(GOLDEN, WEIGHTS, "dagger-egt", min_rows=100)


def test_the_single_av_network_matches_its_golden_file_and_is_registered():
    """``dagger-egt-single`` (S1-S3 and the random family): the same checks."""
    check_golden(GOLDEN_SINGLE, WEIGHTS_SINGLE, "dagger-egt-single", min_rows=100)
    info = policy_info("dagger-egt-single")
    assert info["role"] == "av" and "random" in info["description"]
    facts = training_facts(WEIGHTS_SINGLE)
    assert facts["scenarios"] == ["S1", "S2", "S3", "random"] and len(facts["curve"]) == 32
    assert isinstance(make_policy("dagger-egt-single"), SingleAVImitationPolicy)
    ep = merge_marl.run_episode("S1", "dagger-egt-single", 0)
    assert ep.metrics["merged"] and not ep.metrics["collision"]


def test_registered_documented_and_checks_its_input():
    info = policy_info("dagger-egt")
    assert info["role"] == "av" and "EGT" in info["description"]
    facts = training_facts()
    assert facts["samples"] > 0 and facts["training_seed"] >= 900000
    assert all(s.startswith("inflow") for s in facts["scenarios"])
    check_input_checks("dagger-egt", ImitationPolicy)


def test_it_drives_every_av_of_an_inflow_episode():
    """One network for every AV: a scored 30 s episode of the all-AV preset, each AV with an
    instance of its own."""
    ep = merge_marl.run_episode("inflow-100", "dagger-egt", 0, duration_s=30.0)
    m = ep.metrics
    assert m["av_merge_rate"] == m["av_merge_rate"]  # a number: AVs entered and were scored
    assert 0.0 <= m["av_merge_rate"] <= 1.0 and m["throughput_vph"] > 0


def test_the_unit_box_map_inverts_scale_action():
    assert np.allclose(unit_action([-6.0, -1.5]), [-1.0, -1.0])
    assert np.allclose(unit_action([3.0, 1.5]), [1.0, 1.0])
    assert np.allclose(unit_action([0.0, 1.0]), [1.0 / 3.0, 2.0 / 3.0])  # hold speed, steer in
    u = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    assert np.allclose(unit_action(scale_action(u)), u)


@pytest.mark.rl
def test_the_training_script_runs_at_a_tiny_budget(tmp_path):
    """benchmarks/train_imitation.py end to end: two rounds (the expert drives, then the
    network), the weights, the golden file (NumPy equal to torch), the curve and the facts."""
    pytest.importorskip("torch")
    module = load_benchmark("train_imitation")
    assert module.main(["--scenarios", "inflow-100", "--rounds", "2", "--rows", "2", "--steps",
                        "300", "--epochs", "2",
                        "--out", str(tmp_path)]) == 0
    weights = tmp_path / "policies" / "imitation_egt_weights.npz"
    with np.load(tmp_path / "tests" / "data" / "imitation_egt_golden.npz") as z:
        assert np.max(np.abs(unit_actions(z["obs"], weights) - z["actions"])) <= 1e-5
    saved = json.loads((tmp_path / "results" / "imitation_egt_training.json").read_text())
    assert [r["driver"] for r in saved["rounds"]] == ["expert", "network"]
    assert saved["rounds"][1]["samples"] > saved["rounds"][0]["samples"] > 0
    assert saved["facts"]["versions"]["torch"]
    assert (tmp_path / "docs" / "figures" / "imitation_egt_training.png").stat().st_size > 0
