"""How the leaderboard sweep scales with workers (issue 23 item 8): serial, local processes, Dask.

Each measurement is the wall time of the CLI, ``merge-marl leaderboard --policies egt ne-mpc
se-mpc pgame --scenarios S1 --seeds N`` with a fresh output folder (nothing resumed), as a
subprocess: interpreter start, imports, the sweep and the outputs (tables, figures) included.
The *fixed part* is the same command with one seed; the *episodes' part* of an N-seed sweep is
its time less the fixed part, and a backend's speed-up is the serial episodes' part over its own.

Backends: ``--workers 1`` (in the CLI's process), ``--workers W`` (spawned processes) and a Dask
``LocalCluster`` of W single-threaded worker processes on 127.0.0.1 started by this script
(``--scheduler``). Dask workers outlive one sweep, so they are warmed by a one-seed sweep first
(imports and compiled-code loading happen once per worker); the cold first sweep is reported too.
Medians of ``--repeats`` runs.

    .venv/bin/python benchmarks/sweep_scaling.py [--seeds 60 --workers 2 --repeats 3]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from merge_marl.eval.files import write_atomic

POLICIES = ["egt", "ne-mpc", "se-mpc", "pgame"]


def _cli(seeds: int, backend: list[str]) -> float:
    """Wall seconds of one fresh leaderboard run."""
    out = Path(tempfile.mkdtemp(prefix="sweep_scaling_"))
    cmd = [sys.executable, "-m", "merge_marl.cli", "leaderboard", "--policies", *POLICIES,
           "--scenarios", "S1", "--seeds", str(seeds), "--out", str(out), "--no-progress",
           *backend]
    try:
        t0 = time.perf_counter()
        done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if done.returncode:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr}")
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _median(seeds: int, backend: list[str], repeats: int) -> dict:
    runs = [_cli(seeds, backend) for _ in range(repeats)]
    return {"median_s": statistics.median(runs), "runs": [round(r, 2) for r in runs]}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    from distributed import LocalCluster

    rows: dict[str, dict] = {}
    backends = {"serial": ["--workers", "1"],
                f"{args.workers} processes": ["--workers", str(args.workers)]}
    for name, flags in backends.items():
        rows[name] = {"fixed": _median(1, flags, args.repeats),
                      "sweep": _median(args.seeds, flags, args.repeats)}
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        flags = ["--scheduler", cluster.scheduler_address]
        cold = _cli(1, flags)
        rows[f"dask {args.workers} workers"] = {
            "cold_first_fixed_s": round(cold, 2),
            "fixed": _median(1, flags, args.repeats),
            "sweep": _median(args.seeds, flags, args.repeats)}
    serial = rows["serial"]
    episodes_serial = serial["sweep"]["median_s"] - serial["fixed"]["median_s"]
    print(f"leaderboard, {len(POLICIES)} planners x S1; medians of {args.repeats} fresh runs (s)")
    print(f"{'backend':<18}{'1 seed':>9}{f'{args.seeds} seeds':>10}{'episodes':>10}"
          f"{'speed-up':>10}")
    for name, r in rows.items():
        episodes = r["sweep"]["median_s"] - r["fixed"]["median_s"]
        r["episodes_s"] = episodes
        r["speedup"] = episodes_serial / episodes
        print(f"{name:<18}{r['fixed']['median_s']:>9.1f}{r['sweep']['median_s']:>10.1f}"
              f"{episodes:>10.1f}{r['speedup']:>9.2f}x")
    result = {"benchmark": "sweep_scaling", "seeds": args.seeds, "workers": args.workers,
              "repeats": args.repeats, "rows": rows}
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
