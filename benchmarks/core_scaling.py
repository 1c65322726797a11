"""How the step cost grows with the number of vehicles per episode (issue: mixed autonomy).

    .venv/bin/python benchmarks/core_scaling.py                 # N = 1, 2, 5, 10, 15, 20 MVs
    .venv/bin/python benchmarks/core_scaling.py --quick         # smoke size

The inflow presets size the batched core at 43 slots, one per vehicle of the episode
(``merge_marl.sim.inflow.road_capacity``; 12 on the road at a time on average), while a
Table II scenario is capped at 20 MVs. This measures the core on a fixed platoon of ``N`` MVs
(30 m apart at 10 m/s, headway 1.5 s, the AV holding its speed on the ramp) for growing ``N``:

* the PettingZoo parallel env (``B = 1``; every MV an agent with its built-in IDM policy
  stepped by the caller, as in the first release), in microseconds per env step;
* the Gymnasium vector env at ``B = 256`` (MVs driven inside the env by the batched kernels),
  in microseconds per sub-env step and vehicle-steps per second.

Each row is the median over ``--repeats`` timed runs of about ``--seconds`` each, after a
warm-up; a least-squares line ``cost = a + b N`` over the rows gives the per-vehicle slope and
the extrapolation to ``--capacity`` slots (a straight line: the kernels loop over vehicles
and, for the neighbour search, sort them, so this is a lower bound beyond the measured range).
JSON goes to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import merge_marl
from merge_marl.policies.idm import IDMPolicy

AV_ACTION = np.array([0.0, 0.0], dtype=np.float32)  # hold speed on the ramp


def platoon(n: int) -> dict:
    """A fixed scenario with ``n`` MVs 30 m apart, the AV 80 m before the merge point."""
    return {"mv_distances": [60.0 + 30.0 * (n - 1 - k) for k in range(n)],
            "mv_speeds": [10.0] * n, "mv_headway_mean": [1.5] * n, "mv_headway_std": [0.0] * n,
            "av_distance": 80.0, "av_speed": 10.0, "duration_s": 30.0}


def _median_rate(run, seconds: float, repeats: int) -> float:
    """Median steps per second of ``run(seconds) -> steps`` over ``repeats`` runs."""
    run(min(seconds, 0.3))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = run(seconds)
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def parallel_rate(n: int, seconds: float, repeats: int) -> float:
    """PettingZoo env steps per second with ``n`` MV agents (their IDM policies included)."""
    env = merge_marl.parallel_env(platoon(n))

    def run(budget: float) -> int:
        steps, t_end, seed = 0, time.perf_counter() + budget, 0
        while time.perf_counter() < t_end:
            obs, _ = env.reset(seed=seed)
            pols = {a: IDMPolicy(headway=1.5) for a in env.agents[1:]}
            for a, p in pols.items():
                p.reset(a, seed)
            while env.agents:
                actions = {a: p.act(obs[a]) for a, p in pols.items()}
                actions["av_0"] = AV_ACTION
                obs, *_ = env.step(actions)
                steps += 1
            seed += 1
        return steps

    return _median_rate(run, seconds, repeats)


def vector_rate(n: int, batch: int, seconds: float, repeats: int) -> float:
    """Vector env batched steps per second with ``n`` MVs per sub-env."""
    env = merge_marl.vector_env(batch, platoon(n))
    env.reset(seed=0)
    actions = np.tile(AV_ACTION, (batch, 1))

    def run(budget: float) -> int:
        steps, t_end = 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.step(actions)
            steps += 1
        return steps

    return _median_rate(run, seconds, repeats)


def fit(ns: list[int], costs: list[float]) -> tuple[float, float]:
    """Least-squares ``cost = a + b n``: ``(a, b)``."""
    b, a = np.polyfit(np.asarray(ns, float), np.asarray(costs, float), 1)
    return float(a), float(b)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ns", type=int, nargs="+", default=[1, 2, 5, 10, 15, 20])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--capacity", type=int, default=43,
                        help="slots to extrapolate to (inflow presets' road_capacity)")
    parser.add_argument("--quick", action="store_true", help="N = 1, 5; 0.3 s, 1 repeat")
    parser.add_argument("--out", type=Path, default=Path("results/core_scaling.json"))
    args = parser.parse_args()
    if args.quick:
        args.ns, args.seconds, args.repeats, args.batch = [1, 5], 0.3, 1, 64
    rows = []
    print(f"| MVs | PettingZoo us/step | vector B={args.batch} us/sub-env step | "
          "vector vehicle-steps/s |")
    print("|---|---|---|---|")
    for n in args.ns:
        pz = 1e6 / parallel_rate(n, args.seconds, args.repeats)
        vec_rate = vector_rate(n, args.batch, args.seconds, args.repeats)
        vec = 1e6 / (vec_rate * args.batch)
        veh = vec_rate * args.batch * (1 + n)
        rows.append({"n_mv": n, "pz_us_per_step": pz, "vector_us_per_subenv_step": vec,
                     "vector_vehicle_steps_per_s": veh})
        print(f"| {n} | {pz:.0f} | {vec:.3f} | {veh:.3g} |", flush=True)
    ns = [r["n_mv"] for r in rows]
    summary = {}
    for key in ("pz_us_per_step", "vector_us_per_subenv_step"):
        a, b = fit(ns, [r[key] for r in rows])
        summary[key] = {"intercept_us": a, "per_vehicle_us": b,
                        f"at_{args.capacity}_slots_us": a + b * (args.capacity - 1)}
        print(f"{key}: {a:.3f} + {b:.4f} per MV; at {args.capacity} slots "
              f"~{a + b * (args.capacity - 1):.1f} us")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows, "fit": summary, "batch": args.batch,
                                    "seconds": args.seconds, "repeats": args.repeats},
                                   indent=2))


if __name__ == "__main__":
    main()
