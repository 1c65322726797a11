"""The mixed-autonomy sweep: every AV planner (the four and the learned ``dagger-egt``) on the
four inflow presets (AV share 10, 25, 33,
100% of the ramp arrivals), plus the same traffic with human ramp drivers only (AV share 0,
``benchmarks/scenarios/inflow-0.toml``), on the same seeds; 120 s episodes. ``--lanes 2``: the
two-lane presets (``inflow2-*``) and their
human-only demand (``benchmarks/scenarios/inflow2-0.toml``), with the lane columns
(throughput per lane, MV lane changes per vehicle-km, courtesy lane changes per merge).

    python benchmarks/mixed_autonomy.py                      # 5 policies x 4 shares x 20 seeds
    python benchmarks/mixed_autonomy.py --seeds 4 --out /tmp/ma   # a quick look
    python benchmarks/mixed_autonomy.py --mv-model v2 --out results/mixed_autonomy_v2

Writes ``<out>/mixed_autonomy.json`` (per planner and share: mean [95% CI] of throughput,
total delay, ramp merge rate and wait, AV merge rate, collision rate, MV jerk, TET; the sweep's
wall time and machine), prints the table as Markdown, and draws ``<out>/mixed_autonomy.png``:
throughput and total delay against AV share per planner (the human-only episodes at share 0,
the same for every planner). Seeds: ``--seed-start`` (default 10000, never used in
development) onward; ``--mv-model`` the human drivers' model (default: the default,
merge_v3's). Runs on the sweep runner (processes; ``--workers``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from merge_marl.eval.aggregate import rate, summarize
from merge_marl.eval.provenance import machine_info
from merge_marl.eval.runner import default_workers, make_tasks, run_sweep
from merge_marl.sim.human import MV_MODELS
from merge_marl.sim.scenario import get_scenario

PLANNERS = ("egt", "ne-mpc", "se-mpc", "pgame", "dagger-egt")
PRESETS = ("inflow-10", "inflow-25", "inflow-33", "inflow-100")
HUMANS = str(Path(__file__).with_name("scenarios") / "inflow-0.toml")
#: ``--lanes 2``: the two-lane presets (1,520 + 480 veh/h) and their human-only demand
PRESETS_2 = ("inflow2-10", "inflow2-25", "inflow2-33", "inflow2-100")
HUMANS_2 = str(Path(__file__).with_name("scenarios") / "inflow2-0.toml")
#: (metric, label, scale): the table's columns; a boolean metric becomes its rate
COLUMNS = (
    ("throughput_vph", "throughput (veh/h)", 1.0),
    ("total_delay_s", "total delay (s)", 1.0),
    ("ramp_merge_rate", "ramp merge rate (%)", 100.0),
    ("ramp_wait_s", "ramp wait (s)", 1.0),
    ("av_merge_rate", "AV merge rate (%)", 100.0),
    ("collision", "collisions (%)", 100.0),
    ("mean_jerk_mv", "mean MV jerk (m/s^3)", 1.0),
    ("max_jerk_mv", "max MV jerk (m/s^3)", 1.0),
    ("ttc_exposure", "TET (s)", 1.0),
    ("mv_hard_brakes", "MV hard brakes (events)", 1.0),
    ("merge_induced_hard_brakes", "merge-induced hard brakes (events)", 1.0),
)
#: the lane columns of the two-lane sweep
LANE_COLUMNS = (
    ("throughput_vph_lane0", "throughput lane 0 (veh/h)", 1.0),
    ("throughput_vph_lane1", "throughput lane 1 (veh/h)", 1.0),
    ("lane_changes_per_vkm", "MV lane changes per veh-km", 1.0),
    ("courtesy_per_merge", "courtesy changes per merge", 1.0),
)


def _stats(rows: Sequence[dict[str, Any]], metric: str) -> dict[str, Any]:
    values = [r[metric] for r in rows if not r.get("error")]
    if metric == "collision":
        return rate(values)
    return summarize(values)


def table(rows: Sequence[dict[str, Any]], planners: Sequence[str],
          scenarios: Sequence[str], columns: Sequence[tuple] = COLUMNS) -> list[dict[str, Any]]:
    """Per (planner, scenario): AV share, episodes, errors and the columns' statistics."""
    out = []
    for sc in scenarios:
        share = float(get_scenario(sc).av_share)
        for p in planners if share > 0 else planners[:1]:  # share 0: no AV, one row
            mine = [r for r in rows if r["scenario"] == sc and r["policy"] == p]
            out.append({"planner": p if share > 0 else "humans only", "scenario": sc,
                        "av_share": share, "episodes": len(mine),
                        "errors": sum(1 for r in mine if r.get("error")),
                        "metrics": {m: _stats(mine, m) for m, _, _ in columns}})
    return out


def _cell(st: dict[str, Any], scale: float) -> str:
    mean = st.get("mean", st.get("rate"))
    if mean is None or mean != mean:
        return "n/a"
    lo, hi = st["ci95"]
    return f"{mean * scale:.2f} [{lo * scale:.2f}, {hi * scale:.2f}]"


def markdown(entries: Sequence[dict[str, Any]], columns: Sequence[tuple] = COLUMNS) -> str:
    head = "| planner | AV share | " + " | ".join(label for _, label, _ in columns) + " |"
    lines = [head, "|---|---|" + "---|" * len(columns)]
    for e in entries:
        cells = [_cell(e["metrics"][m], scale) for m, _, scale in columns]
        lines.append(f"| {e['planner']} | {e['av_share']:.0%} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(entries: Sequence[dict[str, Any]], path: Path, title: str = "inflow presets "
           "(760 + 240 veh/h, 120 s)") -> Path:
    """Throughput and total delay (mean and 95% CI) against AV share, one line per planner."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    humans = [e for e in entries if e["av_share"] == 0]
    planners = list(dict.fromkeys(e["planner"] for e in entries if e["av_share"] > 0))
    for ax, (metric, label) in zip(axes, (("throughput_vph", "throughput (veh/h)"),
                                          ("total_delay_s", "total delay (s)")), strict=True):
        for p in planners:
            pts = humans + [e for e in entries if e["planner"] == p]
            x = [100 * e["av_share"] for e in pts]
            y = [e["metrics"][metric]["mean"] for e in pts]
            lo = [e["metrics"][metric]["mean"] - e["metrics"][metric]["ci95"][0] for e in pts]
            hi = [e["metrics"][metric]["ci95"][1] - e["metrics"][metric]["mean"] for e in pts]
            ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, label=p)
        ax.set_xlabel("AV share of ramp arrivals (%)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Mixed autonomy: {title}; share 0 = humans only", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-start", type=int, default=10000)
    ap.add_argument("--workers", type=int, default=default_workers())
    ap.add_argument("--out", default="results/mixed_autonomy")
    ap.add_argument("--checkpoint", default=None, help="per-episode results; a rerun resumes")
    ap.add_argument("--mv-model", choices=MV_MODELS, default=MV_MODELS[0],
                    help=f"the human drivers' model (default {MV_MODELS[0]})")
    ap.add_argument("--lanes", type=int, choices=(1, 2), default=1,
                    help="main lanes: 1, the inflow-* presets; 2, the inflow2-* presets")
    args = ap.parse_args(argv)
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    two = args.lanes == 2
    scenarios = [HUMANS_2, *PRESETS_2] if two else [HUMANS, *PRESETS]
    columns = (*COLUMNS, *LANE_COLUMNS) if two else COLUMNS
    overrides = {"mv_model": args.mv_model}
    tasks = [t for t in make_tasks(args.planners, scenarios, seeds, overrides)
             if t.scenario != scenarios[0] or t.policy == args.planners[0]]  # no AV: once
    t0 = time.perf_counter()
    res = run_sweep(tasks, workers=args.workers, checkpoint_dir=args.checkpoint)
    wall = time.perf_counter() - t0
    entries = table(res.rows, args.planners, scenarios, columns)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"wall_s": round(wall, 1), "episodes": len(tasks), "workers": args.workers,
           "mv_model": args.mv_model, "lanes": args.lanes,
           "seeds": [seeds.start, seeds.stop - 1], "machine": machine_info(), "rows": entries}
    stem = "mixed_autonomy_2lanes" if two else "mixed_autonomy"
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    fig = figure(entries, out / f"{stem}.png",
                 "two-lane inflow presets (1,520 + 480 veh/h, 120 s)" if two else
                 "inflow presets (760 + 240 veh/h, 120 s)")
    print(f"mixed-autonomy sweep, {args.mv_model} drivers: {len(tasks)} episodes of 120 s, "
          f"{args.workers} worker(s), "
          f"{wall:.1f} s wall; figure {fig}")
    print(markdown(entries, columns))
    return 1 if any(e["errors"] for e in entries) else 0


if __name__ == "__main__":
    sys.exit(main())
