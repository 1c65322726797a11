"""Train the shipped ``ppo`` AV policy, or ``ppo-social`` (the social reward, fine-tuned from
``dagger-egt-single``: docs/rl.md): Stable-Baselines3 PPO on the batched vector env.

    pip install -e ".[rl]"        # stable-baselines3 and torch (CPU is enough)
    python benchmarks/train_ppo.py --steps 6000000      # ppo (the env's default reward)
    python benchmarks/train_ppo.py --reward social \
        --social-weights '{"comfort": 1.0, "hard_braking": 5.0}' --squash --sde-sample-freq -1 \
        --init-from policies/imitation_egt_single_weights.npz --init-log-std -4 \
        --learning-rate 1e-5 --target-kl 0.02 --anchor 1.0 --critic-warmup 1000000 \
        --steps 5000000 --seed 977000                  # ppo-social
    python benchmarks/train_ppo.py --steps 50000 --out /tmp/ppo   # a quick try
    python benchmarks/train_ppo.py --compare-vec-envs 65536        # adapter vs DummyVecEnv

Setup (docs/rl.md): one :class:`merge_marl.envs.gym_env.MergeVectorEnv` per scenario (S1, S2,
S3, random; ``--envs`` sub-envs each, ``autoreset_mode="same_step"``) joined by
:class:`merge_marl.envs.sb3.SB3VecEnv` with the unit action box, then SB3's ``VecMonitor`` and
``VecNormalize`` (observations and rewards normalised; the observation statistics ship with the
policy). The reward is the env's AV reward, ``--reward default`` (``ppo``) or ``social``
(``ppo-social``: the default plus the social terms, docs/spec.md section 5). Training seeds: the
joined env is reset once with ``seed(--seed)`` (default 900000; ppo-social 920000), so sub-env
``i`` draws its episodes from generator ``seed + i`` and its autoresets; no evaluation uses
these generators (docs/seeds.md: 900000-999999 are training generators only).

Writes to ``--out`` (default: the package and the tests), ``NAME`` = ``ppo`` or ``ppo_social``:
* ``policies/NAME_weights.npz`` (installed in ``merge_marl.policies``): the policy MLP's
  weights, the observation mean and variance, clip and epsilon, and the training facts (steps,
  wall time, seed, scenarios, reward, library versions);
* ``tests/data/NAME_golden.npz``: observations from evaluation-style episodes and SB3's
  deterministic actions on them (the NumPy inference test compares to 1e-5 without torch);
* ``docs/figures/NAME_training.png`` and ``results/NAME_training.csv``: episode return, merge
  rate and collision rate against env steps.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from merge_marl.eval.provenance import library_versions

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("S1", "S2", "S3", "random")


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        """Per rollout: mean return, merge and collision rate of the episodes that ended."""

        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict] = []
            self._ret = None
            self._ended: list[tuple[float, bool, bool]] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self._ended.append((float(ep["r"]), info["merged"], info["collision"]))
            return True

        def _on_rollout_end(self) -> None:
            if self._ended:
                r = np.array(self._ended, dtype=float)
                self.rows.append({"steps": self.num_timesteps, "episodes": len(r),
                                  "return": float(r[:, 0].mean()),
                                  "merge_rate": float(r[:, 1].mean()),
                                  "collision_rate": float(r[:, 2].mean())})
                self._ended = []

    return Curve


def load_policy(model, vecnorm, path: Path, log_std: float) -> None:
    """Start ``model`` from the policy of an exported weights file (:func:`export`'s layout):
    the MLP and the action layer, the observation statistics (kept nearly fixed: a large
    count), and ``log_std``; the value network keeps its fresh initialisation."""
    import torch

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    pol = model.policy
    layers = [m for m in pol.mlp_extractor.policy_net if hasattr(m, "weight")]
    with torch.no_grad():
        for k, lin in enumerate([*layers, pol.action_net]):
            lin.weight.copy_(torch.as_tensor(arrays[f"W{k}"], dtype=lin.weight.dtype))
            lin.bias.copy_(torch.as_tensor(arrays[f"b{k}"], dtype=lin.bias.dtype))
        pol.log_std.fill_(log_std)
    vecnorm.obs_rms.mean = arrays["obs_mean"].copy()
    vecnorm.obs_rms.var = arrays["obs_var"].copy()
    vecnorm.obs_rms.count = 1e7


def _actor(policy) -> tuple:
    """An SB3 ``ActorCriticPolicy``'s actor: its policy MLP and action layer (not the value MLP
    and value head)."""
    return policy.mlp_extractor.policy_net, policy.action_net


def _actor_parameters(policy) -> list:
    """The parameters of the policy's action distribution: its :func:`_actor`'s and the log
    std."""
    return [p for module in _actor(policy) for p in module.parameters()] + [policy.log_std]


def _anchored_policy_class():
    """SB3's ``MlpPolicy`` with an anchor: :meth:`set_anchor` freezes a copy of its actor (the
    policy MLP and the action layer), and :meth:`evaluate_actions` then reports, in place of the
    entropy, minus the squared distance ``|mu(s) - mu_anchor(s)|^2`` between the two actors'
    means (pre-squash, summed over the action's components). SB3's PPO adds ``ent_coef`` times
    minus the mean "entropy" to its loss, so with ``ent_coef = c`` that term becomes the anchor
    penalty ``c * mean |mu - mu_anchor|^2``: a fine-tune kept near the policy it started from
    (``--anchor``; no entropy bonus is lost, since these runs train with ``ent_coef = 0``)."""
    import copy

    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    class AnchoredPolicy(ActorCriticPolicy):
        _anchor = None

        def set_anchor(self) -> None:
            anchor = torch.nn.Sequential(*(copy.deepcopy(m) for m in _actor(self)))
            for p in anchor.parameters():
                p.requires_grad_(False)
            object.__setattr__(self, "_anchor", anchor)  # not a submodule: never trained

        def evaluate_actions(self, obs, actions):
            values, log_prob, _ = super().evaluate_actions(obs, actions)
            features = self.extract_features(obs)
            mean = self.action_net(self.mlp_extractor.forward_actor(features))
            with torch.no_grad():
                ref = self._anchor(features)
            return values, log_prob, -((mean - ref) ** 2).sum(dim=-1)

    return AnchoredPolicy


def _pair(text: str) -> tuple[float, float]:
    try:
        accel, lateral = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected ACCEL,LATERAL (two numbers), got {text!r}") from None
    return accel, lateral


def start_at(model, action: tuple[float, float], log_std: float) -> None:
    """Start ``model``'s policy at ``action`` (m/s^2, m/s): the action layer's bias is the
    action's unit-box value (the inverse of :func:`merge_marl.sim.road.scale_action`), its
    weights keep SB3's initialisation (orthogonal, gain 0.01: the mean stays within about 1% of
    the bias for every observation), and the Gaussian's log std is ``log_std``."""
    import torch

    from merge_marl.sim.road import scale_action, unit_action

    unit = unit_action(action)
    if not np.all(np.abs(unit) <= 1.0):
        raise ValueError(f"--start-action {action} is outside the AV's action box "
                         f"[{scale_action([-1, -1]).tolist()}, {scale_action([1, 1]).tolist()}]")
    pol = model.policy
    with torch.no_grad():
        pol.action_net.bias.copy_(torch.as_tensor(unit, dtype=pol.action_net.bias.dtype))
        pol.log_std.fill_(log_std)


def export(model, vecnorm, path: Path, facts: dict) -> None:
    """The deterministic policy as plain arrays: ``W{k}``, ``b{k}`` of the MLP (tanh hidden
    layers, linear output = the Gaussian mean), ``obs_mean``, ``obs_var``, ``clip_obs``,
    ``epsilon``, ``squash`` (the action is ``tanh`` of the mean); ``facts`` as JSON text."""
    pol = model.policy
    layers = [m for m in pol.mlp_extractor.policy_net if hasattr(m, "weight")]
    arrays = {}
    for k, lin in enumerate([*layers, pol.action_net]):
        arrays[f"W{k}"] = lin.weight.detach().cpu().numpy().astype(np.float64)
        arrays[f"b{k}"] = lin.bias.detach().cpu().numpy().astype(np.float64)
    arrays["obs_mean"] = vecnorm.obs_rms.mean.astype(np.float64)
    arrays["obs_var"] = vecnorm.obs_rms.var.astype(np.float64)
    arrays["clip_obs"] = np.array(vecnorm.clip_obs, dtype=np.float64)
    arrays["epsilon"] = np.array(vecnorm.epsilon, dtype=np.float64)
    arrays["squash"] = np.array(bool(pol.squash_output))  # tanh on the mean (gSDE, --squash)
    arrays["facts"] = np.array(json.dumps(facts))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def golden(model, vecnorm, path: Path, episodes: int = 4) -> None:
    """Observations of a few evaluation-style episodes (driven by the trained policy) and SB3's
    deterministic actions (unit box) on them."""
    import merge_marl
    from merge_marl.sim.road import scale_action

    obs_all = []
    for k, sc in enumerate(SCENARIOS):
        env = merge_marl.av_env(sc)
        for e in range(episodes):
            obs, _ = env.reset(seed=50_000 + 10 * k + e)
            for _ in range(300):
                obs_all.append(obs.copy())
                act, _ = model.predict(vecnorm.normalize_obs(obs[None]), deterministic=True)
                obs, _, term, trunc, _ = env.step(scale_action(act[0]).astype(np.float32))
                if term or trunc:
                    break
    obs_all = np.array(obs_all[::5], dtype=np.float32)
    act, _ = model.predict(vecnorm.normalize_obs(obs_all), deterministic=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, obs=obs_all, actions=np.asarray(act, dtype=np.float64))


def figure(rows: list[dict], path: Path, window: int = 20, name: str = "PPO",
           switch_at: int | None = None, scenarios: tuple[str, ...] = SCENARIOS) -> None:
    """Return, merge rate and collision rate per rollout (light) and their rolling mean over
    ``window`` rollouts (bold) against env steps; a dashed line where the reward switched
    (``switch_at`` env steps: the warm start's end)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["steps"] for r in rows]) / 1e3
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.2), constrained_layout=True)
    for a, key, title, colour in ((ax[0], "return", "episode return", "C0"),
                                  (ax[1], "merge_rate", "merge rate", "C0"),
                                  (ax[2], "collision_rate", "collision rate", "C3")):
        y = np.array([r[key] for r in rows])
        k = min(window, len(y))
        smooth = np.convolve(y, np.ones(k) / k, mode="valid")
        a.plot(steps, y, color=colour, alpha=0.25, lw=0.8)
        a.plot(steps[k - 1:], smooth, color=colour, lw=1.8)
        a.set(title=title, xlabel="env steps (thousands)")
        a.grid(alpha=0.3)
        if switch_at:
            a.axvline(switch_at / 1e3, color="0.4", ls="--", lw=1.0)
    ax[1].set_ylim(0, 1.02)
    ax[2].set_ylim(0, None)
    fig.suptitle(f"{name} ({', '.join(scenarios)}; training episodes; bold: mean of "
                 f"{window} rollouts)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def compare_vec_envs(steps: int, envs: int) -> None:
    """PPO's training rate (env steps per wall second, collection and updates) on the joined
    vector env against SB3's own ``DummyVecEnv`` of ``av_env``s, same sub-env count and
    settings; and the bare stepping rate of each through SB3's interface."""
    from gymnasium.wrappers import RescaleAction
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import merge_marl
    from merge_marl.envs.sb3 import SB3VecEnv

    def ours():
        return SB3VecEnv.for_scenarios(SCENARIOS, envs, normalize_actions=True)

    def dummy():
        return DummyVecEnv([lambda sc=sc: RescaleAction(merge_marl.av_env(sc), -1.0, 1.0)
                            for sc in SCENARIOS for _ in range(envs)])

    for name, make in (("SB3VecEnv over vector_env", ours), ("DummyVecEnv of av_env", dummy)):
        venv = make()
        venv.seed(1)
        venv.reset()
        act = np.zeros((venv.num_envs, 2), dtype=np.float32)
        t0 = time.perf_counter()
        n = 0
        while n < steps // 4:
            venv.step(act)
            n += venv.num_envs
        bare = n / (time.perf_counter() - t0)
        model = PPO("MlpPolicy", VecNormalize(venv), n_steps=256, batch_size=2048,
                    policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        rate = model.num_timesteps / (time.perf_counter() - t0)
        print(f"{name}: {venv.num_envs} sub-envs, stepping {bare:,.0f} steps/s, "
              f"PPO training {rate:,.0f} env steps/s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=800_000, help="env steps (all sub-envs)")
    ap.add_argument("--envs", type=int, default=8, help="sub-envs per scenario")
    ap.add_argument("--seed", type=int, default=None,
                    help="training generator seed (default 900000; 920000 with --reward social)")
    ap.add_argument("--reward", choices=("default", "social"), default="default",
                    help="the env's reward option: default (ppo) or social (ppo-social)")
    ap.add_argument("--social-weights", type=json.loads, default=None, metavar="JSON",
                    help='with --reward social: its weights, e.g. \'{"delay": 0.5}\' '
                         "(merge_marl.sim.rewards.SocialWeights; the others keep their "
                         "defaults)")
    ap.add_argument("--init-from", type=Path, default=None, metavar="NPZ",
                    help="start from a shipped policy's weights and observation statistics "
                         "(e.g. policies/ppo_weights.npz; the value network starts afresh)")
    ap.add_argument("--init-log-std", type=float, default=-1.0,
                    help="with --init-from or --start-action: the Gaussian's log std to start "
                         "from")
    ap.add_argument("--start-action", type=_pair, default=None, metavar="ACCEL,LATERAL",
                    help="from scratch, the policy's mean action starts at this action (m/s^2, "
                         "m/s) for every observation: the action layer's bias set to it in the "
                         "unit box (SB3 already scales that layer's initial weights by 0.01), "
                         "the log std at --init-log-std")
    ap.add_argument("--max-cycles", type=int, default=None,
                    help="the vector env's episode length in steps (default: its own, 300)")
    ap.add_argument("--learning-rate", type=float, default=3e-4)
    ap.add_argument("--squash", action="store_true",
                    help="a tanh-squashed Gaussian with state-dependent exploration (SB3's "
                         "gSDE, --sde-sample-freq): the action is tanh of the mean, inside the "
                         "unit box, so a penalty near its edge has a gradient")
    ap.add_argument("--sde-sample-freq", type=int, default=4, metavar="STEPS",
                    help="with --squash: draw gSDE's exploration matrix every this many steps "
                         "(-1: once a rollout, so that the exploration is a smooth function of "
                         "the state: noise drawn afresh every few steps costs jerk)")
    ap.add_argument("--critic-warmup", type=int, default=0, metavar="STEPS",
                    help="with --init-from: train only the fresh value network for this many "
                         "env steps first (the policy frozen), so that the first policy "
                         "updates see a value baseline fitted to it rather than a random one")
    ap.add_argument("--anchor", type=float, default=0.0, metavar="COEF",
                    help="with --init-from: add COEF times the mean squared distance between the "
                         "policy's mean action (pre-squash) and the inherited policy's to PPO's "
                         "loss, keeping the fine-tune near its start")
    ap.add_argument("--target-kl", type=float, default=None,
                    help="SB3's target_kl: stop an update's epochs early once the approximate "
                         "KL divergence from the rollout's policy exceeds 1.5 times this")
    ap.add_argument("--warm-start-steps", type=int, default=0, metavar="STEPS",
                    help="train this many env steps on the default reward first, then --steps "
                         "more on --reward (the same network; fresh reward statistics)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS),
                    help="training scenarios, comma-separated (an inflow preset trains one "
                         "policy for every AV of its episodes: one SB3 sub-env per AV)")
    ap.add_argument("--name", default=None,
                    help="the model's file name (default ppo, or ppo_social with --reward "
                         "social)")
    ap.add_argument("--out", type=Path, default=None,
                    help="write everything under this directory instead of the repository")
    ap.add_argument("--compare-vec-envs", type=int, default=0, metavar="STEPS",
                    help="only measure PPO on our SB3 adapter against SB3's DummyVecEnv")
    args = ap.parse_args(argv)
    if (args.critic_warmup or args.anchor) and args.init_from is None:
        ap.error("--critic-warmup and --anchor need --init-from (a fresh policy has nothing to "
                 "keep)")
    social = args.reward == "social"
    if args.seed is None:
        args.seed = 920_000 if social else 900_000
    name = args.name or ("ppo_social" if social else "ppo")
    scenarios = tuple(s for s in args.scenarios.split(",") if s)
    if args.compare_vec_envs:
        import torch

        torch.set_num_threads(1)
        compare_vec_envs(args.compare_vec_envs, args.envs)
        return 0

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from merge_marl.envs.sb3 import SB3VecEnv

    torch.set_num_threads(1)
    base = args.out or ROOT

    def training_env(reward: str, seed: int):
        weights = {"social_weights": args.social_weights} if reward == "social" else {}
        if args.max_cycles is not None:
            weights["max_cycles"] = args.max_cycles
        venv = SB3VecEnv.for_scenarios(scenarios, args.envs, normalize_actions=True,
                                       reward=reward, **weights)
        venv.seed(seed)
        return VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, clip_obs=10.0)

    # the warm start's episodes come from generators seed + i, the rest from seed + 5000 + i
    phases = ([("default", args.warm_start_steps, args.seed)] if args.warm_start_steps else [])
    phases.append((args.reward, args.steps, args.seed + 5000 if phases else args.seed))
    model, vecnorm, warm_steps = None, None, None
    curve = _callback_class()()
    t0 = time.perf_counter()
    for reward, steps, seed in phases:
        fresh = training_env(reward, seed)
        if model is None:
            squash = ({"use_sde": True, "sde_sample_freq": args.sde_sample_freq}
                      if args.squash else {})
            policy = _anchored_policy_class() if args.anchor else "MlpPolicy"
            model = PPO(policy, fresh, n_steps=256, batch_size=2048, n_epochs=10,
                        learning_rate=args.learning_rate, gamma=0.99, gae_lambda=0.95,
                        ent_coef=args.anchor, policy_kwargs={"net_arch": [64, 64],
                                                     "squash_output": args.squash},
                        target_kl=args.target_kl, seed=args.seed % 2**31, device="cpu",
                        verbose=0, **squash)
            if args.init_from:
                load_policy(model, fresh, args.init_from, args.init_log_std)
                if args.anchor:
                    model.policy.set_anchor()
            elif args.start_action is not None:
                start_at(model, args.start_action, args.init_log_std)
            if args.critic_warmup:
                actor = _actor_parameters(model.policy)
                for p in actor:
                    p.requires_grad_(False)  # Adam skips a parameter without a gradient
                model.learn(total_timesteps=args.critic_warmup, callback=curve)
                for p in actor:
                    p.requires_grad_(True)
                model.learn(total_timesteps=steps, callback=curve, reset_num_timesteps=False)
            else:
                model.learn(total_timesteps=steps, callback=curve)
        else:  # same network, observation statistics carried on, reward statistics afresh
            fresh.obs_rms = vecnorm.obs_rms
            warm_steps = model.num_timesteps
            model.set_env(fresh)
            model.learn(total_timesteps=steps, callback=curve, reset_num_timesteps=False)
        vecnorm = fresh
    wall = time.perf_counter() - t0
    vecnorm.training = False
    facts = {"env_steps": int(model.num_timesteps), "wall_s": round(wall, 1),
             "scenarios": list(scenarios), "envs_per_scenario": args.envs,
             "training_seed": args.seed,
             "init_from": (None if args.init_from is None else
                           {"weights": args.init_from.name, "log_std": args.init_log_std}),
             "start_action": (None if args.start_action is None else
                              {"action": list(args.start_action),
                               "log_std": args.init_log_std}),
             "max_cycles": args.max_cycles,
             "learning_rate": args.learning_rate,
             "critic_warmup_steps": args.critic_warmup or None,
             "target_kl": args.target_kl,
             "anchor": args.anchor or None,
             "sde_sample_freq": args.sde_sample_freq if args.squash else None,
             "warm_start": ({"reward": "default", "env_steps": warm_steps,
                             "then_seed": args.seed + 5000} if warm_steps else None),
             "reward": (f"the env's AV reward, reward={args.reward!r} "
                        "(merge_marl.sim.rewards)"),
             "social_weights": args.social_weights,
             "algorithm": "stable-baselines3 PPO, MlpPolicy [64, 64] tanh, VecNormalize"
                          + (", gSDE with a tanh-squashed output" if args.squash else ""),
             "action_box": "unit box, merge_marl.sim.road.scale_action",
             "versions": library_versions(("stable-baselines3", "torch", "numpy", "gymnasium",
                                           "numba"))}
    export(model, vecnorm, base / "policies" / f"{name}_weights.npz", facts)
    golden(model, vecnorm, base / "tests" / "data" / f"{name}_golden.npz")
    csv_path = base / "results" / f"{name}_training.csv"
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["steps", "episodes", "return", "merge_rate",
                                          "collision_rate"])
        w.writeheader()
        w.writerows(curve.rows)
    title = f"PPO, reward={args.reward!r}, on merge_v3"
    if args.warm_start_steps:
        title += f" (the default reward for the first {args.warm_start_steps:,} steps, dashed)"
    figure(curve.rows, base / "docs" / "figures" / f"{name}_training.png", name=title,
           switch_at=warm_steps, scenarios=scenarios)
    last = curve.rows[-5:]
    print(json.dumps(facts))
    print(f"last rollouts: merge rate {np.mean([r['merge_rate'] for r in last]):.3f}, "
          f"collision rate {np.mean([r['collision_rate'] for r in last]):.3f}, "
          f"return {np.mean([r['return'] for r in last]):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
