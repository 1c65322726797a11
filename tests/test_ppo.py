"""The learned baseline: NumPy inference equals SB3's (golden file, no torch needed), the shipped
policy merges on evaluation seeds, and the SB3 adapter equals the vector env (needs the ``rl``
extra; skipped without it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from benchmark_scripts import load_benchmark
from golden_networks import check_input_checks
from seed_registry import acceptance, max_failures, min_successes

import merge_marl
from merge_marl.envs.actions import AV_ACTION_HIGH, AV_ACTION_LOW
from merge_marl.envs.gym_env import MergeVectorEnv
from merge_marl.policies.ppo import PPOPolicy, training_facts, unit_actions
from merge_marl.registry import policy_info
from merge_marl.sim.road import scale_action

GOLDEN = Path(__file__).parent / "data" / "ppo_golden.npz"
#: Evaluation seeds: the acceptance range of docs/seeds.md (training drew from generators
#: 900000 + i, the model was chosen on seeds 100-139).
EVAL_SEEDS = acceptance("ppo_evaluation")
#: What the shipped model reaches on development seeds 100-199 (docs/rl.md): S1/S2/S3 merged
#: 100/100/97 with 0 collisions; random 40 merged, 9 collisions. Claimed: S1-S3 merged >= 0.95
#: (``min_successes(100, 0.95) = 89``) with none colliding; random merged >= 0.30 (20) and
#: colliding <= 0.15 (``max_failures(100, 0.15) = 24``): a weak policy there, pinned so that a
#: worse one fails.
TARGETS = {"S1": (0.95, 0.0), "S2": (0.95, 0.0), "S3": (0.95, 0.0), "random": (0.30, 0.15)}


def test_numpy_inference_matches_sb3_golden_file():
    with np.load(GOLDEN) as z:
        obs, want = z["obs"], z["actions"]
    assert len(obs) >= 50
    got = np.clip(unit_actions(obs), -1.0, 1.0)  # SB3's predict clips to the unit box
    assert np.max(np.abs(got - want)) <= 1e-5


def test_registered_and_documented():
    info = policy_info("ppo")
    assert info["role"] == "av" and "PPO" in info["description"]
    facts = training_facts()
    assert facts["env_steps"] > 0 and facts["scenarios"] == ["S1", "S2", "S3", "random"]
    check_input_checks("ppo", PPOPolicy)


def test_scale_action_maps_the_unit_box_onto_the_av_box():
    assert np.allclose(scale_action([-1, -1]), AV_ACTION_LOW)
    assert np.allclose(scale_action([1, 1]), AV_ACTION_HIGH)
    assert np.allclose(scale_action([0, 0]), [-1.5, 0.0])  # mid-box: (-6 + 3) / 2
    assert np.allclose(scale_action([5, -5]), [3.0, -1.5])  # clipped first


@pytest.fixture(scope="module")
def evaluation() -> dict[str, list[dict]]:
    from merge_marl.eval.runner import make_tasks, run_sweep, run_task_without_counterfactual

    rows = run_sweep(make_tasks(["ppo"], list(TARGETS), EVAL_SEEDS), workers=2,
                     progress=False, task_fn=run_task_without_counterfactual).rows
    assert not any(r["error"] for r in rows)
    return {sc: [r for r in rows if r["scenario"] == sc] for sc in TARGETS}


@pytest.mark.parametrize("scenario", list(TARGETS))
def test_shipped_policy_merges_on_evaluation_seeds(evaluation, scenario, acceptance_report):
    rows = evaluation[scenario]
    merge_rate, collision_rate = TARGETS[scenario]
    merged = sum(bool(r["merged"]) for r in rows)
    collided = sum(bool(r["collision"]) for r in rows)
    acceptance_report(f"ppo {scenario}", f"merged {merged}/{len(rows)} (need "
                      f"{min_successes(len(rows), merge_rate)}), collisions {collided} (at most "
                      f"{max_failures(len(rows), collision_rate)})")
    assert merged >= min_successes(len(rows), merge_rate), (scenario, merged)
    assert collided <= max_failures(len(rows), collision_rate), (scenario, collided)


def _sb3():
    return pytest.importorskip("stable_baselines3")


def test_same_step_autoreset_matches_single_envs():
    """``autoreset_mode="same_step"``: sub-env i equals ``av_env().reset(seed=k + i)`` followed
    by ``reset()`` at each episode end; the final observation is in ``info["final_obs"]``."""
    n, k = 3, 21
    venv = MergeVectorEnv(n, "S2", autoreset_mode="same_step")
    obs, _ = venv.reset(seed=k)
    singles = [merge_marl.av_env("S2") for _ in range(n)]
    assert np.array_equal(obs, np.stack([e.reset(seed=k + i)[0] for i, e in enumerate(singles)]))
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(700):
        act = np.stack([rng.uniform(-2, 2.5, n), np.full(n, 1.5)], 1).astype(np.float32)
        obs, rew, te, tr, info = venv.step(act)
        for i, e in enumerate(singles):
            o, r, t1, t2, _ = e.step(act[i])
            assert (r, t1, t2) == (rew[i], te[i], tr[i])
            if t1 or t2:
                assert info["_final_obs"][i] and np.array_equal(info["final_obs"][i], o)
                o, _ = e.reset()
                ends += 1
            assert np.array_equal(obs[i], o)
    assert ends >= 3
    with pytest.raises(ValueError, match="autoreset_mode"):
        MergeVectorEnv(1, "S1", autoreset_mode="disabled")


@pytest.mark.rl
def test_sb3_adapter_same_step_reset_matches_single_env():
    """Sub-env i of the adapter equals ``av_env().reset(seed=k + i)`` over two episodes:
    observations, rewards, dones and the terminal observation."""
    _sb3()
    from merge_marl.envs.sb3 import SB3VecEnv

    n, k = 2, 11
    sb3 = SB3VecEnv([MergeVectorEnv(n, "random", autoreset_mode="same_step")])
    sb3.seed(k)
    obs = sb3.reset()
    singles = [merge_marl.av_env("random") for _ in range(n)]
    s_obs = [e.reset(seed=k + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.stack(s_obs))
    episodes = np.zeros(n, dtype=int)
    action = np.array([0.8, 1.5], dtype=np.float32)
    while episodes.min() < 2:
        obs, rew, done, infos = sb3.step(np.tile(action, (n, 1)))
        for i, e in enumerate(singles):
            o, r, te, tr, _ = e.step(action)
            assert r == pytest.approx(rew[i], abs=1e-6)
            assert bool(te or tr) == bool(done[i])
            if done[i]:
                assert np.array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == bool(tr and not te)
                o, _ = e.reset()
                episodes[i] += 1
            assert np.array_equal(obs[i], o)


@pytest.mark.rl
def test_supersuit_parameter_shared_route_runs():
    """docs/rl.md's multi-agent example (needs supersuit and the rl extra; skipped without)."""
    ss = pytest.importorskip("supersuit")
    sb3 = _sb3()
    env = ss.pad_action_space_v0(ss.pad_observations_v0(merge_marl.parallel_env("S1")))
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0,
                                 base_class="stable_baselines3")
    assert venv.num_envs == 2 * 6  # 1 AV + 5 MVs per copy
    model = sb3.PPO("MlpPolicy", venv, n_steps=16, batch_size=32, device="cpu")
    model.learn(total_timesteps=192)
    assert model.num_timesteps >= 192


def _train_script():
    """``benchmarks/train_ppo.py`` as a module."""
    return load_benchmark("train_ppo")


@pytest.mark.rl
def test_training_is_reproducible_bit_for_bit(tmp_path):
    """benchmarks/train_ppo.py twice from the same seed (a small budget, the warm start and the
    switch to the social reward included): the same network, bit for bit (issue 24: a retrain
    from the same seed lands on the reported model)."""
    _sb3()
    train = _train_script()
    weights = []
    for run in ("a", "b"):
        train.main(["--reward", "social", "--warm-start-steps", "8192", "--steps", "8192",
                    "--envs", "2", "--out", str(tmp_path / run)])
        with np.load(tmp_path / run / "policies" / "ppo_social_weights.npz") as z:
            weights.append({k: z[k] for k in z.files if k != "facts"})
    assert weights[0].keys() == weights[1].keys() and len(weights[0]) >= 6
    for k in weights[0]:
        np.testing.assert_array_equal(weights[0][k], weights[1][k], err_msg=k)


@pytest.mark.rl
def test_a_squashed_policy_exports_and_matches_sb3_in_numpy(tmp_path):
    """``train_ppo.py --squash`` (gSDE, tanh-squashed): the exported weights say so, and the NumPy
    forward pass gives SB3's deterministic actions on the golden observations (1e-5)."""
    _sb3()
    from merge_marl.policies.ppo import unit_actions

    train = _train_script()
    train.main(["--reward", "social", "--squash", "--steps", "8192", "--envs", "2",
                "--out", str(tmp_path)])
    weights = tmp_path / "policies" / "ppo_social_weights.npz"
    with np.load(weights) as z:
        assert bool(z["squash"])
    with np.load(tmp_path / "tests" / "data" / "ppo_social_golden.npz") as g:
        got = unit_actions(g["obs"], weights)
        assert np.abs(got).max() < 1.0  # tanh: inside the box
        np.testing.assert_allclose(got, g["actions"], atol=1e-5)


@pytest.mark.rl
def test_critic_warmup_keeps_the_inherited_policy(tmp_path):
    """``train_ppo.py --init-from ... --critic-warmup N --steps 0``: only the value network
    trains, so the exported policy is the inherited one, bit for bit (its log std aside); and
    ``--critic-warmup`` without ``--init-from`` is refused by name."""
    _sb3()
    train = _train_script()
    start = Path(__file__).resolve().parents[1] / "policies" / "imitation_egt_single_weights.npz"
    train.main(["--reward", "social", "--squash", "--init-from", str(start),
                "--init-log-std", "-4", "--critic-warmup", "8192", "--steps", "0",
                "--envs", "2", "--out", str(tmp_path)])
    with np.load(start) as a, np.load(tmp_path / "policies" / "ppo_social_weights.npz") as b:
        for k in ("W0", "b0", "W1", "b1", "W2", "b2"):
            np.testing.assert_array_equal(np.asarray(a[k], dtype=b[k].dtype), b[k], err_msg=k)
        # the observation statistics move a little (their count starts at 1e7)
        np.testing.assert_allclose(b["obs_mean"], a["obs_mean"], rtol=1e-2, atol=1e-2)
    with pytest.raises(SystemExit):
        train.main(["--critic-warmup", "8192", "--steps", "0", "--out", str(tmp_path)])


@pytest.mark.rl
def test_anchor_penalty_is_the_squared_distance_to_the_inherited_actor():
    """``--anchor``'s policy reports minus ``|mu - mu_anchor|^2`` as its "entropy" (so SB3's
    ``ent_coef`` term is the anchor penalty): zero at the anchor, and after a known shift of
    the action layer's bias exactly minus the shift's squared norm, for every observation."""
    _sb3()
    import torch
    from stable_baselines3 import PPO

    from merge_marl.envs.sb3 import SB3VecEnv

    train = _train_script()
    venv = SB3VecEnv.for_scenarios(("S1",), 2, normalize_actions=True)
    model = PPO(train._anchored_policy_class(), venv, n_steps=16, batch_size=32,
                policy_kwargs={"net_arch": [64, 64], "squash_output": True}, use_sde=True,
                device="cpu", seed=0)
    model.policy.set_anchor()
    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(5, 60)), dtype=torch.float32)
    actions = torch.zeros((5, 2))
    _, _, start = model.policy.evaluate_actions(obs, actions)
    np.testing.assert_array_equal(start.detach().numpy(), np.zeros(5))
    with torch.no_grad():
        model.policy.action_net.bias += torch.tensor([0.3, -0.4])
    _, _, shifted = model.policy.evaluate_actions(obs, actions)
    np.testing.assert_allclose(shifted.detach().numpy(), np.full(5, -0.25), rtol=1e-5)
