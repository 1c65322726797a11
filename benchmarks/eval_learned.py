"""Fresh-seed evaluation of learned AV policies beside EGT: issue 24's targets for a socially
trained one (docs/rl.md).

    python benchmarks/eval_learned.py --policies ppo egt \\
        --first-seed 131000 --seeds 100 --random-first-seed 130000 --random-seeds 1000 \\
        --workers 2 --json results/eval_learned.json

Per policy and scenario (S1, S2, S3 on ``--seeds`` seeds from ``--first-seed``; the random family
on ``--random-seeds`` from ``--random-first-seed``), from the benchmark's own metrics
(:mod:`merge_marl.eval.metrics`, every episode with its counterfactual):

* merged, collisions (counts of episodes);
* AV within the acceleration bounds: episodes with its applied acceleration in [-4.05, 2.40]
  m/s^2 throughout (``min_accel_av``, ``max_accel_av``: the issue's "within the comfort
  bounds", as ``benchmarks/credibility.py``'s column); ``av_comfortable``: the jerk bound too;
* MV hard braking: episodes with any MV hard-braking event (``mv_hard_brakes > 0``) and with
  any merge-induced one (``merge_induced_hard_brakes > 0``: beyond the same seed without the
  AV), and the mean events per episode.

The targets (issue 24): merged >= 98% on S1-S3 and >= 95% on random; 0 collisions in 1,000
random episodes; the AV comfortable in >= 90% of episodes; an MV hard-braking rate no higher
than EGT's. The seeds must be fresh (docs/seeds.md) and registered once read.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from merge_marl.eval.files import write_atomic
from merge_marl.eval.runner import make_tasks, run_sweep
from merge_marl.sim.road import COMFORT_A_MAX, COMFORT_A_MIN

TABLE_II = ("S1", "S2", "S3")


def summarize(rows: list[dict]) -> dict:
    """The counts and rates of one policy x scenario's rows (errors counted apart)."""
    ok = [r for r in rows if not r["error"]]
    n = len(ok)

    def count(key: str) -> int:
        return int(sum(bool(r[key]) for r in ok))

    def positive(key: str) -> int:
        return int(sum(float(r[key]) > 0 for r in ok if np.isfinite(float(r[key]))))

    return {"episodes": n, "errors": len(rows) - n, "merged": count("merged"),
            "collisions": count("collision"), "av_comfortable": count("av_comfortable"),
            "av_accel_within": int(sum(COMFORT_A_MIN <= float(r["min_accel_av"])
                                       and float(r["max_accel_av"]) <= COMFORT_A_MAX
                                       for r in ok)),
            "mv_hard_braking_episodes": positive("mv_hard_brakes"),
            "merge_induced_hard_braking_episodes": positive("merge_induced_hard_brakes"),
            "mv_hard_brakes_mean": float(np.mean([r["mv_hard_brakes"] for r in ok])) if n
            else float("nan"),
            "merge_induced_hard_brakes_mean": float(np.nanmean(
                [r["merge_induced_hard_brakes"] for r in ok])) if n else float("nan")}


def markdown(table: dict) -> str:
    lines = ["| policy | scenario | episodes | merged | collisions | AV accel. within bounds | "
             "AV comfortable (+ jerk) | MV hard braking (episodes) | merge-induced (episodes) "
             "| events / episode |", "|---|---|---|---|---|---|---|---|---|---|"]
    for policy, per in table.items():
        for sc, s in per.items():
            n = max(s["episodes"], 1)
            lines.append(f"| {policy} | {sc} | {s['episodes']} | {s['merged']} "
                         f"({100 * s['merged'] / n:.0f}%) | {s['collisions']} | "
                         f"{s['av_accel_within']} ({100 * s['av_accel_within'] / n:.0f}%) | "
                         f"{s['av_comfortable']} ({100 * s['av_comfortable'] / n:.0f}%) | "
                         f"{s['mv_hard_braking_episodes']} | "
                         f"{s['merge_induced_hard_braking_episodes']} | "
                         f"{s['mv_hard_brakes_mean']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", nargs="+", default=["ppo", "egt"])
    ap.add_argument("--first-seed", type=int, required=True)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--random-first-seed", type=int, required=True)
    ap.add_argument("--random-seeds", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    tasks = (make_tasks(args.policies, list(TABLE_II),
                        range(args.first_seed, args.first_seed + args.seeds))
             + make_tasks(args.policies, ["random"],
                          range(args.random_first_seed,
                                args.random_first_seed + args.random_seeds)))
    rows = run_sweep(tasks, workers=args.workers, progress=False).rows
    table = {p: {sc: summarize([r for r in rows if r["policy"] == p and r["scenario"] == sc])
                 for sc in (*TABLE_II, "random")} for p in args.policies}
    out = {"command": "benchmarks/eval_learned.py", "args": {k: (str(v) if isinstance(v, Path)
                                                                  else v)
                                                              for k, v in vars(args).items()},
           "wall_s": round(time.perf_counter() - t0, 1), "table": table}
    print(markdown(table))
    if args.json:
        write_atomic(args.json, (json.dumps(out, indent=2) + "\n").encode())
    return out


if __name__ == "__main__":
    main()
