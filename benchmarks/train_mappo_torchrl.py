"""Train parameter-shared AVs or MVs with MAPPO (TorchRL) on an inflow preset; evaluate on fresh
seeds.

Every vehicle of the trained kind (``--group av``: the AVs, the default; ``--group mv``: the
main-road drivers) is an agent of one TorchRL group through ``PettingZooWrapper(use_mask=True)``
on the fixed roster (``roster="fixed"``); the other vehicles are the built-in drivers (MVs: the
``idm`` drivers; human ramp drivers: ``ramp-idm``; AVs, when the MVs train: ``--av-policy``).
One actor network serves the whole group (each acts on its own observation,
``share_params=True``); the critic is centralised (MAPPO: it sees every agent's observation)
or, with ``--critic local``, each agent's own (IPPO; the loss then runs over the transitions of
the vehicles on the road only, the fixed roster's ``active`` flag). The reward is the env's
per-agent reward (docs/spec.md, "Rewards"; ``--reward social`` for the social terms); an
absent vehicle's observation is zeros and its reward 0. ``--init-from NPZ`` starts the IPPO
actor from a shipped policy's network (``dagger-egt``'s: its deterministic action is then that
policy's).

Run from the repo root with the ``marl`` extra (``pip install -e ".[marl]"``)::

    .venv/bin/python benchmarks/train_mappo_torchrl.py                 # the docs/rl.md run
    .venv/bin/python benchmarks/train_mappo_torchrl.py --iterations 2 --frames-per-batch 200 \
        --eval-seeds 21450 --out /tmp/mappo                            # a smoke run

Training episodes come from ``--train-seed``'s generator (the env's reset with that seed, the
next episodes continuing its stream); the evaluation resets each fresh seed of
``--eval-seeds`` (a registered range of docs/seeds.md) and runs the deterministic policy (the
mean action) and, on the same seeds, the untrained network it started from. Written to
``--out``: ``result.json`` (the arguments, the library versions, the mean episode return of
the AV slots per iteration and the evaluation), ``actor.pt`` (the trained actor's weights) and
``curve.png``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import merge_marl
from merge_marl.eval.provenance import library_versions

GROUPS = ("av", "mv")
OBS_SCALE = 1.0 / 50.0  # the env's observations, scaled for the networks
GROUP = "av"  # the trained kind: set by --group
REWARD: dict = {}  # the env's reward option: set by --reward and --social-weights


def make_env(scenario: str, duration_s: float, seed: int, av_policy: str | None = None):
    """The TorchRL env: the fixed roster's vehicles of kind ``GROUP`` as one group, observations
    scaled by 1/50 (positions and speeds to order one); ``av_policy`` drives the AVs when they
    are not the group."""
    from torchrl.envs import ObservationNorm, RewardSum, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        base = PettingZooWrapper(
            env=merge_marl.parallel_env(scenario, roster="fixed", duration_s=duration_s,
                                        controlled=(GROUP,),
                                        av_policy=None if GROUP == "av" else av_policy,
                                        **REWARD),
            use_mask=True, seed=seed)
    return TransformedEnv(base, ObservationNorm(loc=0.0, scale=OBS_SCALE,
                                                in_keys=[(GROUP, "observation")],
                                                standard_normal=False)).append_transform(
        RewardSum(in_keys=[(GROUP, "reward")], out_keys=[(GROUP, "episode_reward")]))


def _relative_module(group: str):
    """A fixed first layer (not trained): every neighbour's position becomes its distance to
    the vehicle (``x - s``, 0 for a neighbour that is absent) and the AV layout's vehicle ids
    0; the rest of the observation passes as it is. Absolute positions span hundreds of metres
    (tens after the 1/50 scaling) where the gaps that matter are a few metres: a first layer
    has to learn the difference of two large inputs, and its tanh saturates on them."""
    import torch

    from merge_marl.sim.observation import AV_EGO_FIELDS, AV_SLOT_FIELDS, AV_SLOTS, MV_INDEX

    if group == "mv":
        pairs = [(MV_INDEX[f"{n}_s"], [MV_INDEX[f"{n}_present"]]) for n in
                 ("leader", "follower", "left_leader", "left_follower", "right_leader",
                  "right_follower")]
        pairs.append((MV_INDEX["av_s"], [MV_INDEX["av_signal"], MV_INDEX["av_in_main"]]))
        ids: list[int] = []
    else:
        base, width = len(AV_EGO_FIELDS), len(AV_SLOT_FIELDS)
        pairs = [(AV_EGO_FIELDS.index("ramp_s"), [AV_EGO_FIELDS.index("ramp_present")])]
        pairs += [(base + width * k + 2, [base + width * k]) for k in range(AV_SLOTS)]
        ids = [base + width * k + 1 for k in range(AV_SLOTS)]

    class Relative(torch.nn.Module):
        def forward(self, x):
            out = x.clone()
            own = x[..., 0]  # the vehicle's own position: field 0 of both layouts
            for value, present in pairs:
                flag = sum(x[..., i] for i in present).clamp(max=1.0)
                out[..., value] = (x[..., value] - own) * flag
            for i in ids:
                out[..., i] = 0.0
            return out

    return Relative()


def _offset_module(offset):
    """A fixed offset added to the network's output (not trained)."""
    import torch

    class Offset(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("offset", torch.as_tensor(offset, dtype=torch.float32))

        def forward(self, x):
            return x + self.offset

    return Offset()


def _loaded_body(path: Path, n_act: int):
    """The actor's body from a shipped policy's weights file (the ``ppo`` layout with a tanh
    output, e.g. ``policies/imitation_egt_weights.npz``), trainable: the env's observation
    scaling undone, the file's normalisation (fixed), its MLP; the output is the file's
    pre-tanh action (the TanhNormal's location, so the deterministic action is the shipped
    policy's) and zeros for the scale part (set by ``init_scale``)."""
    import torch

    from merge_marl.policies.ppo import _load

    d = _load(str(path))
    if not d["squash"]:
        raise ValueError(f"{path}: --init-from needs a network with a tanh output")
    layers: list = []
    for k, (W, b) in enumerate(d["layers"]):
        lin = torch.nn.Linear(W.shape[1], W.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.as_tensor(W, dtype=torch.float32))
            lin.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
        layers += [lin, torch.nn.Tanh()] if k < len(d["layers"]) - 1 else [lin]
    if layers[-1].out_features != n_act:
        raise ValueError(f"{path}: its network has {layers[-1].out_features} outputs, the "
                         f"group's action {n_act}")

    class Loaded(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("mean", torch.as_tensor(d["obs_mean"], dtype=torch.float32))
            self.register_buffer("std", torch.as_tensor(
                np.sqrt(d["obs_var"] + float(d["epsilon"])), dtype=torch.float32))
            self.clip = float(d["clip_obs"])
            self.net = torch.nn.Sequential(*layers)

        def forward(self, x):
            z = ((x / OBS_SCALE - self.mean) / self.std).clamp(-self.clip, self.clip)
            u = self.net(z)
            return torch.cat([u, torch.zeros_like(u)], dim=-1)

    return Loaded()


def make_modules(env, hidden: int, hold_speed_start: bool = False, relative: bool = False,
                 critic: str = "central", start_lateral: float = 0.0,
                 last_gain: float = 1.0, init_scale: float | None = None,
                 init_from: Path | None = None):
    """The shared actor (TanhNormal inside the action box) and the critic: centralised (MAPPO:
    one value per agent from every agent's observation) or, ``critic="local"``, IPPO (one
    value per agent from its own observation, the same network for every agent; both networks
    are then plain MLPs over the last axis, so they also run on a flat batch of single-agent
    transitions); ``relative``: both start with :func:`_relative_module`; ``last_gain``: the
    actor's last layer's initial weights scaled by it and its bias zeroed (0.01: the mean
    action starts at the offset's for every observation, as CleanRL's PPO initialises it);
    ``init_scale``: the initial standard deviation of the pre-tanh Gaussian (None: 1, the
    ``NormalParamExtractor`` default); ``init_from``: the actor's body is that weights file's
    network (:func:`_loaded_body`; IPPO only, no relative layer in the actor)."""
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal

    n_agents = len(env.group_map[GROUP])
    n_obs = env.observation_spec[GROUP, "observation"].shape[-1]
    act_spec = env.full_action_spec[GROUP, "action"]
    n_act = act_spec.shape[-1]
    low, high = act_spec.space.low[0], act_spec.space.high[0]
    first = [_relative_module(GROUP)] if relative else []
    if init_from is not None:
        if critic != "local" or hold_speed_start or last_gain != 1.0:
            raise ValueError("--init-from goes with --critic local, without --hold-speed-start "
                             "and --last-gain")
        body = _loaded_body(init_from, n_act)
    elif critic == "local":
        body = MLP(in_features=n_obs, out_features=2 * n_act, depth=2, num_cells=hidden,
                   activation_class=torch.nn.Tanh)
    else:
        body = MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=2 * n_act,
                             n_agents=n_agents, centralised=False, share_params=True, depth=2,
                             num_cells=hidden, activation_class=torch.nn.Tanh)
    if last_gain != 1.0:
        last = [m for m in body.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(last_gain)
            last.bias.zero_()
    layers = [body] if init_from is not None else [*first, body]
    centre = torch.zeros(n_act)
    if hold_speed_start:  # the squashed mean starts at acceleration 0, lateral speed
        start = torch.zeros(n_act)  # start_lateral (m/s; MVs: 0)
        start[1:] = start_lateral if GROUP == "av" else 0.0
        centre = torch.atanh((2.0 * (start - low) / (high - low) - 1.0).float())
    # NormalParamExtractor's scale is softplus(x + inv_softplus(0.99)) + 0.01: 1 at x = 0
    spread = torch.zeros(n_act) if init_scale is None else torch.full(
        (n_act,), float(np.log(np.expm1(init_scale - 0.01)) - np.log(np.expm1(0.99))))
    if hold_speed_start or init_scale is not None:
        layers.append(_offset_module(torch.cat([centre, spread])))
    actor_net = torch.nn.Sequential(*layers, NormalParamExtractor())
    actor = ProbabilisticActor(
        module=TensorDictModule(actor_net, in_keys=[(GROUP, "observation")],
                                out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        spec=act_spec, in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")], distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high},
        return_log_prob=True, log_prob_key=(GROUP, "sample_log_prob"))
    if critic == "local":
        value_net = MLP(in_features=n_obs, out_features=1, depth=2, num_cells=hidden,
                        activation_class=torch.nn.Tanh)
    else:
        value_net = MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=1, n_agents=n_agents,
                                  centralised=True, share_params=True, depth=2,
                                  num_cells=hidden, activation_class=torch.nn.Tanh)
    critic = TensorDictModule(torch.nn.Sequential(*first, value_net) if first else value_net,
                              in_keys=[(GROUP, "observation")],
                              out_keys=[(GROUP, "state_value")])
    return actor, critic


def evaluate(actor, scenario: str, duration_s: float, seeds: list[int],
             av_policy: str | None = None) -> dict:
    """Deterministic rollouts (the mean action) on ``seeds``: per episode the group's mean return
    (over its vehicles that were on the road), whether anything collided, the share of those
    vehicles that merged (MVs: always; the info's ``merged`` is every ramp vehicle's)."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    returns, collisions, merged = [], [], []
    for seed in seeds:
        env = make_env(scenario, duration_s, seed, av_policy)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = env.rollout(100_000, policy=actor, break_when_any_done=True)
        info = td["next", GROUP, "info"]
        on = info["active"].bool().any(0).reshape(-1)  # the AVs that were on the road
        ret = td["next", GROUP, "reward"].sum(0).reshape(-1)
        returns.append(float(ret[on].mean()) if on.any() else 0.0)
        collisions.append(bool(info["collision"].bool().any()))
        ever_merged = info["merged"].bool().any(0).reshape(-1)
        merged.append(float(ever_merged[on].float().mean()) if on.any() else 1.0)
    return {"seeds": seeds, "mean_return": float(np.mean(returns)), "returns": returns,
            "collision_episodes": int(sum(collisions)), "merged_share": float(np.mean(merged))}


def _active_transitions(batch):
    """The batch as single-agent transitions (IPPO), only those of vehicles on the road: the
    fixed roster's absent vehicles (zero observation, reward 0, action ignored) would otherwise
    fill most of the batch with transitions no action can change. Advantages and value targets
    are computed before, over each agent's whole trajectory."""
    from tensordict import TensorDict

    group = batch[GROUP]
    keys = ("observation", "action", "sample_log_prob")
    flat = TensorDict({GROUP: group.select(*keys),
                       "advantage": batch["advantage"], "value_target": batch["value_target"]},
                      batch_size=group.batch_size)
    return flat[group["info", "active"].bool()]


def train(args: argparse.Namespace) -> dict:
    import torch
    from torchrl.collectors import Collector
    from torchrl.data.replay_buffers import ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.data.replay_buffers.storages import LazyTensorStorage
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(args.train_seed)
    torch.set_num_threads(1)
    env = make_env(args.scenario, args.duration_s, args.train_seed, args.av_policy)
    actor, critic = make_modules(env, args.hidden, args.hold_speed_start,
                                 args.relative_features, args.critic, args.start_lateral,
                                 args.last_gain, args.init_scale, args.init_from)
    initial = {k: v.clone() for k, v in actor.state_dict().items()}
    collector = Collector(env, actor, frames_per_batch=args.frames_per_batch,
                                  total_frames=args.frames_per_batch * args.iterations,
                                  device="cpu")
    buffer = ReplayBuffer(storage=LazyTensorStorage(args.frames_per_batch),
                          sampler=SamplerWithoutReplacement(), batch_size=args.minibatch)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2,
                       entropy_coeff=1e-3, normalize_advantage=False)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"),
                  sample_log_prob=(GROUP, "sample_log_prob"), value=(GROUP, "state_value"),
                  done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), args.lr)
    curve, t0 = [], time.perf_counter()
    for it, batch in enumerate(collector):
        # the group's done flags, shaped like its reward, for GAE
        batch.set(("next", GROUP, "done"), batch.get(("next", "done")).unsqueeze(-1)
                  .expand(batch.get(("next", GROUP, "reward")).shape))
        batch.set(("next", GROUP, "terminated"), batch.get(("next", "terminated"))
                  .unsqueeze(-1).expand(batch.get(("next", GROUP, "reward")).shape))
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        n_minibatches = args.frames_per_batch // args.minibatch
        if args.critic == "local":
            transitions = _active_transitions(batch)
        else:
            buffer.extend(batch.reshape(-1))
        for _ in range(args.epochs):
            order = (torch.randperm(transitions.shape[0]).chunk(n_minibatches)
                     if args.critic == "local" else [None] * n_minibatches)
            for rows in order:
                parts = loss(transitions[rows] if rows is not None else buffer.sample())
                total = parts["loss_critic"]
                if it >= args.critic_warmup:  # (before: the critic alone learns)
                    total = total + parts["loss_objective"] + parts["loss_entropy"]
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
                optim.zero_grad()
        done = batch.get(("next", "done")).squeeze(-1)
        ep = batch.get(("next", GROUP, "episode_reward"))[done]
        curve.append(float(ep.mean()) if ep.numel() else float("nan"))
        print(f"iteration {it + 1}/{args.iterations}: mean episode return {curve[-1]:.2f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    collector.shutdown()
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        torch.save(actor.state_dict(), args.out / "actor.pt")
    trained = evaluate(actor, args.scenario, args.duration_s, args.eval_seeds, args.av_policy)
    actor.load_state_dict(initial)
    untrained = evaluate(actor, args.scenario, args.duration_s, args.eval_seeds,
                         args.av_policy)
    return {"args": {k: v for k, v in vars(args).items() if k != "out"},
            "versions": library_versions(("torch", "torchrl", "tensordict")),
            "curve": curve, "train_seconds": time.perf_counter() - t0,
            "eval": {"trained": trained, "untrained": untrained}}


def plot(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    frames = result["args"]["frames_per_batch"] * np.arange(1, len(result["curve"]) + 1)
    ax.plot(frames, result["curve"], marker=".")
    ax.set_xlabel("environment steps")
    group = result["args"].get("group", "av").upper()
    ax.set_ylabel(f"mean {group} episode return")
    method = "IPPO" if result["args"].get("critic") == "local" else "MAPPO"
    ax.set_title(f"{method}, shared {group}s, {result['args']['scenario']}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--group", choices=GROUPS, default="av",
                    help="the vehicles that train (one shared policy): the AVs or the MVs")
    ap.add_argument("--av-policy", default="egt",
                    help="what drives the AVs when the MVs train (a registered AV policy)")
    ap.add_argument("--scenario", default="inflow-100")
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--frames-per-batch", type=int, default=1200)
    ap.add_argument("--minibatch", type=int, default=200)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--hold-speed-start", action="store_true",
                    help="offset the actor so that its mean action starts at acceleration 0 "
                         "(the box's centre brakes at -1.5 m/s^2)")
    ap.add_argument("--start-lateral", type=float, default=0.0, metavar="M_PER_S",
                    help="with --hold-speed-start and --group av: the lateral speed the mean "
                         "action starts at (1.0: hold speed and steer in at once)")
    ap.add_argument("--last-gain", type=float, default=1.0,
                    help="scale the actor's last layer's initial weights (0.01: CleanRL's)")
    ap.add_argument("--init-scale", type=float, default=None,
                    help="initial standard deviation of the actor's pre-tanh Gaussian "
                         "(default 1)")
    ap.add_argument("--init-from", type=Path, default=None, metavar="NPZ",
                    help="with --critic local: start the actor from a shipped policy's "
                         "network (e.g. policies/imitation_egt_weights.npz, dagger-egt)")
    ap.add_argument("--critic-warmup", type=int, default=0, metavar="ITERATIONS",
                    help="train only the critic for this many first iterations")
    ap.add_argument("--relative-features", action="store_true",
                    help="a fixed first layer: neighbours' positions relative to the vehicle, "
                         "the AV layout's ids zeroed")
    ap.add_argument("--critic", choices=("central", "local"), default="central",
                    help="central: MAPPO (every agent's observation); local: IPPO (its own), "
                         "the loss then over the transitions of vehicles on the road only")
    ap.add_argument("--reward", choices=("default", "social"), default="default",
                    help="the env's reward option (training and evaluation)")
    ap.add_argument("--social-weights", type=json.loads, default=None, metavar="JSON",
                    help='with --reward social: its weights, e.g. \'{"delay": 0.3}\'')
    ap.add_argument("--train-seed", type=int, default=910000)
    ap.add_argument("--eval-seeds", type=int, nargs="+", default=list(range(21450, 21470)))
    ap.add_argument("--out", type=Path, default=Path("results/mappo"))
    args = ap.parse_args(argv)
    global GROUP, REWARD
    GROUP = args.group
    REWARD = ({"reward": "social", "social_weights": args.social_weights}
              if args.reward == "social" else {})
    if args.frames_per_batch % args.minibatch:
        ap.error("--frames-per-batch must be a multiple of --minibatch")
    result = train(args)
    (args.out / "result.json").write_text(json.dumps(result, indent=1, default=str))
    plot(result, args.out / "curve.png")
    ev = result["eval"]
    print(f"fresh seeds {args.eval_seeds[0]}-{args.eval_seeds[-1]}: trained mean return "
          f"{ev['trained']['mean_return']:.2f} (untrained {ev['untrained']['mean_return']:.2f}),"
          f" merged {ev['trained']['merged_share']:.0%} "
          f"(untrained {ev['untrained']['merged_share']:.0%}), collision episodes "
          f"{ev['trained']['collision_episodes']} (untrained "
          f"{ev['untrained']['collision_episodes']})")
    return result


if __name__ == "__main__":
    main()
