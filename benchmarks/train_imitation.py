"""Train a parameter-shared AV policy by imitating a planner (DAgger) on the vector env, of inflow
traffic (every AV) or of the single-AV families; export it as NumPy inference.

Every AV of every row of :class:`merge_marl.envs.traffic_vector.MergeTrafficVectorEnv` has a
shadow instance of the expert planner (default ``egt``), built and reset as the PettingZoo env
builds a built-in AV driver (:func:`merge_marl.envs.drivers.av_factory`, reset when the AV
enters the road) and fed the AV's observation every step; its action is the label. Round 0 the
expert drives (behaviour cloning); in every later round the network trained so far drives and
the expert only labels the states the network reaches (DAgger, Ross, Gordon & Bagnell 2011,
with beta = 0 after the first round; a Table II or random scenario, ``MergeVectorEnv``: its one
AV, on the road for the whole episode), and the network is fitted on all the rounds' data: a new
network every round, or with ``--warm-start`` the same one trained on (``--warm-epochs`` over
all the data a round, the observation statistics of round 0). A tenth of every round's samples
is held out of every fit; the held-out error is reported per round. One network serves every
AV (each on its own observation).

The network is the ``ppo`` layout (:mod:`merge_marl.policies.ppo`): observations normalised by
the data's mean and variance (clipped to +-10), two tanh layers of 64, a tanh output in the unit
box, mapped by :func:`merge_marl.sim.road.scale_action`; the loss is the mean squared error to
the expert's action in the unit box (Adam). Labels that lie on the box's edge are clipped to
+-0.999 first (tanh reaches them only at infinity).

    pip install -e ".[rl]"                   # torch (CPU is enough)
    python benchmarks/train_imitation.py     # the shipped dagger-egt (docs/rl.md), 15 min
    python benchmarks/train_imitation.py --scenarios inflow-100 --rounds 2 --steps 300 \
        --rows 2 --out /tmp/im                                            # a smoke run

Training episodes come from generators ``--seed + S_r r + S_k k + i`` (row ``i`` of scenario
``k`` of round ``r``; ``--round-stride`` ``S_r`` = 40, ``--scenario-stride`` ``S_k`` = 10;
docs/seeds.md: 900000-999999 are training generators only), disjoint from every evaluation
seed. Written to ``--out`` (default: the package and the tests), ``NAME`` = ``--name``:
``policies/NAME_weights.npz`` (the weights, the normalisation and the training facts: rounds,
samples, wall time, seed, library versions and the per-round curve),
``tests/data/NAME_golden.npz`` (observations and torch's actions on them: the NumPy inference
test compares without torch),
``docs/figures/NAME_training.png`` and ``results/NAME_training.json`` (per round: the
samples, the held-out loss, and the driving policy's collision and merge rates).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import merge_marl
from merge_marl.envs.drivers import av_factory
from merge_marl.envs.traffic_vector import MergeTrafficVectorEnv
from merge_marl.eval.provenance import library_versions
from merge_marl.policies.ppo import _forward, network, normalised
from merge_marl.sim.observation import AV_OBS_DIM
from merge_marl.sim.road import scale_action, unit_action

ROOT = Path(__file__).resolve().parents[1]
CLIP_OBS, EPSILON, EDGE = 10.0, 1e-8, 0.999


class _PerAV:
    """A vector env seen per AV: the inflow env as it is (observations ``(B, E, D)``, infos
    ``active`` and ``merged`` per AV); a Table II or random one (``MergeVectorEnv``, one AV
    always on the road) with an AV axis of 1 and ``active`` all true."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.single = not isinstance(env, MergeTrafficVectorEnv)
        self.n_av = 1 if self.single else env.n_av

    @property
    def instances(self) -> list[Any]:
        return self.env.instances

    def _view(self, obs: np.ndarray, info: dict) -> tuple[np.ndarray, dict]:
        if not self.single:
            return obs, info
        return obs[:, None], {**info, "active": np.ones((len(obs), 1), dtype=bool),
                              "merged": np.asarray(info["merged"], dtype=bool)[:, None]}

    def reset(self, seed: int) -> tuple[np.ndarray, dict]:
        return self._view(*self.env.reset(seed=seed))

    def step(self, action: np.ndarray):
        obs, reward, term, trunc, info = self.env.step(action[:, 0] if self.single else action)
        obs, info = self._view(obs, info)
        return obs, reward, term, trunc, info


def collect(scenario: str, rows: int, steps: int, seed: int, expert: str,
            learner: dict[str, Any] | None, max_cycles: int) -> dict[str, Any]:
    """``steps`` steps of ``rows`` rows: every AV on the road labelled by its own shadow
    ``expert``; the AVs driven by the expert (``learner=None``) or by the network
    ``learner`` (its weights dict). Returns the observations, the unit-box labels and the
    driving policy's episode outcomes (the episodes that ended within the steps)."""
    env = _PerAV(merge_marl.vector_env(rows, scenario, max_cycles=max_cycles))  # NEXT_STEP
    new_expert = av_factory(expert, env.n_av)
    obs, info = env.reset(seed=seed)
    shadows: list[list[Any]] = [[None] * env.n_av for _ in range(rows)]
    resetting = np.zeros(rows, dtype=bool)  # rows whose episode ended: this step resets them
    ever_active = np.zeros((rows, env.n_av), dtype=bool)
    ever_merged = np.zeros((rows, env.n_av), dtype=bool)
    xs, ys = [], []
    episodes = collisions = merged = arrived = 0
    for _ in range(steps):
        active = info["active"] & ~resetting[:, None]
        action = np.zeros((rows, env.n_av, 2), dtype=np.float32)
        for b, e in zip(*np.nonzero(active), strict=True):
            if shadows[b][e] is None:  # entered the road: a shadow of its own, as built in
                shadows[b][e] = new_expert(env.instances[b])
                shadows[b][e].reset(f"av_{e}", None)
            label = np.asarray(shadows[b][e].act(obs[b, e]), dtype=np.float64)
            xs.append(obs[b, e].copy())
            ys.append(label)
            action[b, e] = label
        if learner is not None and active.any():
            u = np.clip(_forward(learner, obs[active]), -1.0, 1.0)
            action[active] = scale_action(u).astype(np.float32)
        obs, _, term, trunc, info = env.step(action)
        ever_active |= info["active"]
        ever_merged |= info["merged"]
        resetting = term | trunc
        for b in np.flatnonzero(resetting).tolist():
            episodes += 1
            collisions += int(bool(info["collision"][b]))
            arrived += int(ever_active[b].sum())
            merged += int(ever_merged[b].sum())
            ever_active[b] = ever_merged[b] = False
            shadows[b] = [None] * env.n_av
        for b, e in zip(*np.nonzero(active & ~info["active"]), strict=True):
            shadows[b][e] = None  # left at the exit
    labels = np.clip(unit_action(np.array(ys).reshape(-1, 2)), -EDGE, EDGE)
    return {"obs": np.array(xs, dtype=np.float32).reshape(-1, AV_OBS_DIM), "labels": labels,
            "episodes": episodes, "collisions": collisions, "merged": merged,
            "arrived": arrived}


def _pooled(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The episode outcomes of several collections together: episodes, collision rate (per
    episode), AV merge rate (per AV that entered the road)."""
    episodes = sum(p["episodes"] for p in parts)
    return {"episodes": episodes,
            "collision_rate": sum(p["collisions"] for p in parts) / max(episodes, 1),
            "merge_rate": sum(p["merged"] for p in parts) / max(
                sum(p["arrived"] for p in parts), 1)}


def fit(obs: np.ndarray, labels: np.ndarray, held: np.ndarray, epochs: int, seed: int,
        lr: float = 1e-3, hidden: int = 64, batch: int = 512, net: Any = None,
        stats: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[Any, dict[str, Any], float]:
    """The torch network fitted to ``labels`` on the samples not ``held`` out, its NumPy weights
    dict (the ``ppo`` layout) and the mean squared error on the held-out samples. ``net``: go on
    training that network (a warm start) instead of a new one; ``stats``: the observation mean
    and variance to normalise with (default: the data's)."""
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if stats is None:
        stats = (obs.astype(np.float64).mean(0), obs.astype(np.float64).var(0))
    mean, var = stats
    norm = {"obs_mean": mean, "obs_var": var, "clip_obs": np.array(CLIP_OBS),
            "epsilon": np.array(EPSILON)}
    x = normalised(norm, obs)
    train = np.flatnonzero(~held)
    held = np.flatnonzero(held)
    if net is None:
        net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.Tanh(),
                                  torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
                                  torch.nn.Linear(hidden, 2))
    opt = torch.optim.Adam(net.parameters(), lr)
    xt, yt = torch.as_tensor(x), torch.as_tensor(labels, dtype=torch.float32)
    for _ in range(epochs):
        for chunk in np.array_split(rng.permutation(train), max(1, len(train) // batch)):
            idx = torch.as_tensor(chunk)
            loss = torch.mean((torch.tanh(net(xt[idx])) - yt[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        held_loss = float(torch.mean((torch.tanh(net(xt[held])) - yt[held]) ** 2))
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    weights = {f"W{k}": m.weight.detach().numpy().astype(np.float64) for k, m in
               enumerate(linears)}
    weights.update({f"b{k}": m.bias.detach().numpy().astype(np.float64) for k, m in
                    enumerate(linears)})
    weights.update({**norm, "squash": np.array(True)})
    return net, weights, held_loss


def torch_actions(net: Any, weights: dict[str, Any], obs: np.ndarray) -> np.ndarray:
    """The torch network's unit-box action on raw observations (the golden file's reference)."""
    import torch

    with torch.no_grad():
        x = torch.as_tensor(normalised(weights, obs))
        return torch.tanh(net(x)).numpy().astype(np.float64)


def figure(rounds: list[dict], path: Path, name: str, scenarios: list[str]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9, 3.2))
    r = [x["round"] for x in rounds]
    ax0.plot(r, [x["held_out_mse"] for x in rounds], marker="o")
    ax0.set_xlabel("DAgger round")
    ax0.set_ylabel("held-out MSE (unit box)")
    ax1.plot(r, [x["collision_rate"] for x in rounds], marker="o", label="collision rate")
    ax1.plot(r, [x["merge_rate"] for x in rounds], marker="s", label="AV merge rate")
    ax1.set_xlabel("DAgger round (0: the expert drives)")
    ax1.set_ylabel("rate, the round's driving policy")
    ax1.legend(fontsize=8)
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: DAgger imitation of the planner on the vector env "
                 f"({', '.join(scenarios)})", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="inflow-100,inflow-33,inflow-25,inflow-10",
                    help="comma-separated inflow presets; every round collects --rows rows of "
                         "each")
    ap.add_argument("--expert", default="egt", help="the planner imitated (a registered AV "
                                                    "policy)")
    ap.add_argument("--rounds", type=int, default=32, help="round 0 (the expert drives) and "
                                                          "rounds-1 DAgger rounds")
    ap.add_argument("--rows", type=int, default=8, help="vector env rows per scenario and round")
    ap.add_argument("--steps", type=int, default=1200, help="vector env steps per round")
    ap.add_argument("--max-cycles", type=int, default=1200, help="episode length in steps")
    ap.add_argument("--epochs", type=int, default=20, help="epochs of round 0's fit (of every "
                                                          "round's with --no-warm-start)")
    ap.add_argument("--hidden", type=int, default=64, help="units of each of the two layers")
    ap.add_argument("--warm-start", action=argparse.BooleanOptionalAction, default=True,
                    help="after round 0, go on training the same network (--warm-epochs over "
                         "all the data each round, the observation statistics of round 0) "
                         "instead of fitting a new one (--epochs) every round")
    ap.add_argument("--warm-epochs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=996000)
    ap.add_argument("--round-stride", type=int, default=40,
                    help="row i of scenario k of round r draws from generator seed + "
                         "round_stride r + scenario_stride k + i")
    ap.add_argument("--scenario-stride", type=int, default=10)
    ap.add_argument("--name", default="imitation_egt")
    ap.add_argument("--out", type=Path, default=None,
                    help="write everything under this directory instead of the repository")
    args = ap.parse_args(argv)
    scenarios = [s for s in args.scenarios.split(",") if s]
    if args.scenario_stride < args.rows or args.round_stride < args.scenario_stride * len(
            scenarios):
        ap.error("the strides must keep every row's generator distinct: --scenario-stride >= "
                 "--rows and --round-stride >= --scenario-stride x scenarios")
    import torch

    torch.set_num_threads(1)
    base = args.out or ROOT
    t0 = time.perf_counter()
    data_x, data_y, data_held, rounds = [], [], [], []
    learner, net, weights = None, None, None
    for r in range(args.rounds):
        parts = [collect(sc, args.rows, args.steps,
                         args.seed + args.round_stride * r + args.scenario_stride * k,
                         args.expert, learner, args.max_cycles)
                 for k, sc in enumerate(scenarios)]
        data_x.append(np.concatenate([p["obs"] for p in parts]))
        data_y.append(np.concatenate([p["labels"] for p in parts]))
        # a tenth of every round's samples is held out from every fit
        data_held.append(np.random.default_rng(args.seed + r).random(len(data_x[-1])) < 0.1)
        if r == 0 and not len(data_x[0]):
            raise SystemExit("round 0 collected no AV step (no AV entered the road in "
                             f"{args.steps} steps): give more --steps or --rows")
        part = _pooled(parts)
        warm = args.warm_start and net is not None
        net, weights, held = fit(np.concatenate(data_x), np.concatenate(data_y),
                                 np.concatenate(data_held),
                                 args.warm_epochs if warm else args.epochs, args.seed + r,
                                 hidden=args.hidden, net=net if warm else None,
                                 stats=(weights["obs_mean"], weights["obs_var"]) if warm
                                 else None)
        learner = network(weights)
        rounds.append({"round": r, "driver": "expert" if r == 0 else "network",
                       "samples": int(sum(len(x) for x in data_x)), "held_out_mse": held,
                       "episodes": part["episodes"], "collision_rate": part["collision_rate"],
                       "merge_rate": part["merge_rate"],
                       "seconds": round(time.perf_counter() - t0, 1)})
        print(json.dumps(rounds[-1]), flush=True)
    wall = time.perf_counter() - t0
    facts = {"method": f"DAgger (beta 1 in round 0, then 0) imitating {args.expert!r}",
             "scenarios": scenarios, "rounds": args.rounds, "rows": args.rows,
             "steps_per_round": args.steps, "max_cycles": args.max_cycles,
             "samples": rounds[-1]["samples"], "epochs": args.epochs,
             "warm_start": ({"epochs_per_round": args.warm_epochs} if args.warm_start
                            else None),
             "training_seed": args.seed,
             "generators": f"seed + {args.round_stride} round + {args.scenario_stride} "
                           "scenario + row",
             "wall_s": round(wall, 1),
             "network": f"obs normalised (data mean/var, clip 10), tanh {args.hidden}-"
                        f"{args.hidden}, tanh output in the unit box "
                        "(merge_marl.sim.road.scale_action)",
             "versions": library_versions(("torch", "numpy", "numba")), "curve": rounds}
    weights_path = base / "policies" / f"{args.name}_weights.npz"
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(weights_path, **weights, facts=np.array(json.dumps(facts)))
    golden_obs = np.concatenate(data_x)[:: max(1, len(data_x[-1]) // 200)][:400]
    golden_path = base / "tests" / "data" / f"{args.name}_golden.npz"
    golden_path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(golden_path, obs=golden_obs,
                        actions=torch_actions(net, weights, golden_obs))
    results = base / "results" / f"{args.name}_training.json"
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text(json.dumps({"facts": facts, "rounds": rounds}, indent=2) + "\n")
    figure(rounds, base / "docs" / "figures" / f"{args.name}_training.png", args.name,
           scenarios)
    print(json.dumps(facts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
