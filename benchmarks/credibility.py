"""The credibility numbers: how every AV planner drives, and the EGT case study, on fresh seeds.

    python benchmarks/credibility.py                       # 40 seeds x 6 policies x 4 scenarios
    python benchmarks/credibility.py --seeds 10 --case-seeds 20 --out /tmp/cred.json

Seeds start at ``--first-seed`` (default 3000) for the planner table and ``--case-first-seed``
(4000) for the case study: no tuning ever ran on them (development used seeds 0-999; the tests
use 1000-1019). Per planner and scenario: median and p95 of the MV max jerk, the AV's lowest
acceleration and speed, the lateral-move duration, the mean TTC and TET (docs/metrics.md); merge
rate, collisions, merge failures and the share of episodes within the AV comfort bounds
(acceleration in [-4.05, 2.40] m/s^2). The case study (EGT, S1-S3): merges that agree with the
MVs' true styles (``merge_matches_styles``), and the fixed-gap counts beside it (S1 ahead of
MV2 = mv_1, S2 ahead of MV3 = mv_2, S3 last).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from merge_marl.eval.runner import default_workers, make_tasks, run_sweep

PLANNERS = ("egt", "ne-mpc", "se-mpc", "pgame", "ppo", "ramp-idm")
SCENARIOS = ("S1", "S2", "S3", "random")
FIXED_GAP = {"S1": "mv_1", "S2": "mv_2", "S3": ""}
QUANTILED = ("max_jerk_mv", "min_accel_av", "min_speed_av", "lane_change_s", "mean_ttc",
             "ttc_exposure")


def _q(values: list[float], q: float) -> float | None:
    x = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.quantile(x, q)) if x else None


def planner_table(rows: list[dict]) -> list[dict]:
    out = []
    for p in PLANNERS:
        for sc in SCENARIOS:
            mine = [r for r in rows if r["policy"] == p and r["scenario"] == sc and not r["error"]]
            entry = {"policy": p, "scenario": sc, "episodes": len(mine),
                     "merged": sum(r["merged"] for r in mine),
                     "collisions": sum(r["collision"] for r in mine),
                     "merge_failed": sum(r["merge_failed"] for r in mine),
                     "av_in_comfort_bounds": sum(-4.05 <= r["min_accel_av"]
                                                 and r["max_accel_av"] <= 2.40 for r in mine)}
            for m in QUANTILED:
                vals = [r[m] for r in mine]
                entry[m] = {"median": _q(vals, 0.5), "p95": _q(vals, 0.95)}
            out.append(entry)
    return out


def case_table(rows: list[dict]) -> list[dict]:
    out = []
    for sc, gap in FIXED_GAP.items():
        mine = [r for r in rows if r["scenario"] == sc and not r["error"]]
        out.append({"scenario": sc, "episodes": len(mine),
                    "style_agreement": sum(r["merge_matches_styles"] for r in mine),
                    "fixed_gap": sum(r["merged"] and r["merged_ahead_of"] == gap for r in mine),
                    "collisions": sum(r["collision"] for r in mine)})
    return out


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def markdown(doc: dict) -> str:
    lines = ["| planner | scenario | merged | coll. | AV in comfort | MV max jerk p50/p95 | "
             "AV min accel p50/p95 | AV min speed p50 | lateral s p50 | mean TTC p50 | "
             "TET p50/p95 |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in doc["planners"]:
        n = e["episodes"]
        mj, ma = e["max_jerk_mv"], e["min_accel_av"]
        lines.append(
            f"| {e['policy']} | {e['scenario']} | {e['merged']}/{n} | {e['collisions']} | "
            f"{e['av_in_comfort_bounds']}/{n} | {_fmt(mj['median'])} / {_fmt(mj['p95'])} | "
            f"{_fmt(ma['median'])} / {_fmt(ma['p95'])} | {_fmt(e['min_speed_av']['median'])} | "
            f"{_fmt(e['lane_change_s']['median'])} | {_fmt(e['mean_ttc']['median'])} | "
            f"{_fmt(e['ttc_exposure']['median'])} / {_fmt(e['ttc_exposure']['p95'])} |")
    lines += ["", "| EGT case study | style agreement | fixed gap | collisions |",
              "|---|---|---|---|"]
    for c in doc["case_study"]:
        n = c["episodes"]
        lines.append(f"| {c['scenario']} | {c['style_agreement']}/{n} | {c['fixed_gap']}/{n} | "
                     f"{c['collisions']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=3000)
    ap.add_argument("--case-seeds", type=int, default=60)
    ap.add_argument("--case-first-seed", type=int, default=4000)
    ap.add_argument("--workers", type=int, default=default_workers())
    ap.add_argument("--out", type=Path, default=Path("results/credibility.json"))
    args = ap.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    case_seeds = range(args.case_first_seed, args.case_first_seed + args.case_seeds)
    planners = run_sweep(make_tasks(PLANNERS, SCENARIOS, seeds), workers=args.workers).rows
    case = run_sweep(make_tasks(["egt"], list(FIXED_GAP), case_seeds), workers=args.workers).rows
    doc = {"seeds": [seeds.start, seeds.stop - 1],
           "case_seeds": [case_seeds.start, case_seeds.stop - 1],
           "planners": planner_table(planners), "case_study": case_table(case),
           "errors": sum(bool(r["error"]) for r in planners + case)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(markdown(doc))
    print(f"\nerrors: {doc['errors']}; wrote {args.out}")
    return 0 if doc["errors"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
