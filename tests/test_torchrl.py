"""TorchRL's PettingZoo wrapper on the fixed roster (issue 23; the ``marl`` extra).

``PettingZooWrapper(use_mask=True)`` builds its specs from the reset infos of every possible
agent and turns info values into tensors: it needs the fixed roster (every possible agent from
reset to the end) and numeric infos. Each family passes TorchRL's ``check_env_specs`` and rolls
out up to 200 steps with a policy that holds every speed and steers the ramp vehicles in
(random actions crash MVs into each other on two lanes within a step, which ends the
episode)."""

from __future__ import annotations

import numpy as np
import pytest
from benchmark_scripts import load_benchmark

import merge_marl
from merge_marl.policies.imitation import WEIGHTS as IMITATION_WEIGHTS

pytestmark = pytest.mark.marl
torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402


def _zero_policy(env):
    groups = list(env.group_map)

    def policy(td):
        for g in groups:
            spec = env.full_action_spec[g, "action"]
            action = torch.zeros(spec.shape, dtype=spec.dtype)
            if g != "mv":
                action[..., 1] = 1.0  # ramp vehicles steer in at 1 m/s
            td.set((g, "action"), action)
        return td

    return policy


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")
@pytest.mark.parametrize("scenario", ["S1", "random", "inflow-25", "inflow2-25"])
def test_torchrl_wrapper_checks_specs_and_rolls_out(scenario):
    env = PettingZooWrapper(env=merge_marl.parallel_env(scenario, roster="fixed",
                                                        duration_s=30.0),
                            use_mask=True, seed=0)
    check_env_specs(env)
    td = env.rollout(200, policy=_zero_policy(env), break_when_any_done=True)
    steps = td.batch_size[0]  # 20 s of 30, or an episode end (MVs that do not react)
    assert steps == 200 or (steps >= 50 and td["next", "done"][-1].all())
    assert "mv" in env.group_map
    # the fixed roster: every possible agent in every step, the absent ones inactive
    first, ever = [], []
    for g, agents in env.group_map.items():
        active = td["next", g, "info", "active"].reshape(steps, len(agents))
        first.append(active[0])
        ever.append(active.any(0))
    first, ever = torch.cat(first), torch.cat(ever)
    assert ever.any()
    if scenario.startswith("inflow"):  # vehicles arrive later: their slots start inactive
        assert not first.all() and (ever & ~first.bool()).any()


@pytest.mark.parametrize("group", [[], ["--group", "mv", "--scenario", "inflow-25",
                                         "--av-policy", "ramp-idm"],
                                   ["--critic", "local", "--hold-speed-start",
                                    "--start-lateral", "1.0", "--last-gain", "0.01",
                                    "--init-scale", "0.3", "--relative-features"],
                                   ["--critic", "local", "--init-from",
                                    str(IMITATION_WEIGHTS), "--init-scale", "0.05",
                                    "--critic-warmup", "1", "--reward", "social"]])
def test_the_mappo_example_trains_and_evaluates_at_a_tiny_budget(tmp_path, group):
    """benchmarks/train_mappo_torchrl.py (docs/rl.md's training runs: the AVs, the MVs) end to
    end at two iterations of 200 steps: a curve point per iteration, the network moved by the
    updates, the evaluation of the trained and the untrained network on the same seed, the
    figure."""
    import json

    module = load_benchmark("train_mappo_torchrl")
    result = module.main(["--iterations", "2", "--frames-per-batch", "200", "--minibatch",
                          "100", "--duration-s", "20", "--eval-seeds", "21450",
                          "--out", str(tmp_path), *group])
    assert len(result["curve"]) == 2
    ev = result["eval"]
    assert ev["trained"]["seeds"] == ev["untrained"]["seeds"] == [21450]
    assert ev["trained"]["returns"] != ev["untrained"]["returns"]  # the updates moved it
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["versions"]["torchrl"] and saved["args"]["train_seed"] == 910000
    assert (tmp_path / "curve.png").stat().st_size > 0


def test_the_mappo_start_options_set_the_initial_mean_action_and_spread():
    """``--hold-speed-start --start-lateral 1 --last-gain 0.01 --init-scale 0.3``: before any
    update the actor's mean action is (0 m/s^2, 1 m/s) for every observation (to the
    last layer's residual, 1% of its initial weights) and its pre-tanh spread 0.3."""
    import torch

    module = load_benchmark("train_mappo_torchrl")
    module.GROUP = "av"
    env = module.make_env("inflow-100", 20.0, 0)
    actor, _ = module.make_modules(env, 64, hold_speed_start=True, relative=True,
                                   critic="local", start_lateral=1.0, last_gain=0.01,
                                   init_scale=0.3)
    td = env.rollout(5)  # a few observations, not only the reset's
    out = actor.module[0](td)
    low, high = (env.full_action_spec["av", "action"].space.low[0],
                 env.full_action_spec["av", "action"].space.high[0])
    mean = low + (torch.tanh(out["av", "loc"]) + 1.0) / 2.0 * (high - low)
    assert torch.allclose(mean[..., 0], torch.zeros(()), atol=0.05)
    assert torch.allclose(mean[..., 1], torch.ones(()), atol=0.05)
    assert torch.allclose(out["av", "scale"], torch.full((), 0.3), atol=0.02)


def test_the_ippo_loss_keeps_only_the_transitions_of_vehicles_on_the_road():
    """``--critic local``: the batch becomes single-agent transitions of the agents whose
    ``active`` flag is set at the step, with their advantages."""
    import torch
    from tensordict import TensorDict

    module = load_benchmark("train_mappo_torchrl")
    module.GROUP = "av"
    active = torch.tensor([[True, False, True], [False, False, True]])
    adv = torch.arange(6.0).reshape(2, 3, 1)
    batch = TensorDict({"av": TensorDict({
        "observation": torch.arange(12.0).reshape(2, 3, 2),
        "action": torch.zeros(2, 3, 2), "sample_log_prob": torch.zeros(2, 3),
        "info": TensorDict({"active": active}, batch_size=(2, 3))}, batch_size=(2, 3)),
        "advantage": adv, "value_target": adv + 10.0}, batch_size=(2,))
    flat = module._active_transitions(batch)
    assert flat.shape == (3,)
    assert flat["advantage"].reshape(-1).tolist() == [0.0, 2.0, 5.0]
    assert flat["av", "observation"][:, 0].tolist() == [0.0, 4.0, 10.0]


def test_the_actor_started_from_dagger_egt_acts_as_the_shipped_policy():
    """``--init-from policies/imitation_egt_weights.npz``: before any update the actor's
    deterministic action is ``dagger-egt``'s on the same (unscaled) observation."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from merge_marl.policies.imitation import WEIGHTS, ImitationPolicy

    module = load_benchmark("train_mappo_torchrl")
    module.GROUP = "av"
    env = module.make_env("inflow-100", 30.0, 0)
    actor, _ = module.make_modules(env, 64, critic="local", init_scale=0.05, init_from=WEIGHTS)
    td = env.rollout(300)  # the whole 30 s episode: AVs enter and merge
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        out = actor(td.clone())
    got = out["av", "action"].numpy().reshape(-1, 2)
    obs = (td["av", "observation"].numpy() / module.OBS_SCALE).reshape(got.shape[0], -1)
    policy = ImitationPolicy()
    policy.reset("av_0")
    want = np.array([policy.act(o) for o in obs])
    assert (np.abs(obs).sum(axis=1) > 0).sum() >= 20  # AVs on the road, not only zeros
    assert np.max(np.abs(got - want)) < 1e-5
    assert torch.allclose(out["av", "scale"], torch.full((), 0.05), atol=1e-6)
