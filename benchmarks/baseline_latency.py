"""Planner latency: per-step ``act``, per-decision ``decide`` (the baselines) and MPC solve
times, p50/p95, the median of ``--repeats`` runs; and both MPC backends on the same problems.

    .venv/bin/python benchmarks/baseline_latency.py [--seeds 5] [--repeats 3] [--json PATH]

Each run drives every planner through S1, S2, S3 and ``random`` (seeds 0..seeds-1) and times
every ``act`` call, every ``decide`` call (NE-MPC, SE-MPC, PGame: game + QP solves) and every
``LongitudinalMPC.solve`` (EGT's lane-change MPC included). The solves' inputs are recorded and
re-solved with ``backend="clarabel"`` (the default: Clarabel's own data, one persistent solver)
and ``backend="cvxpy"`` (the reference: CVXPY parameters, DPP), each timed on the same list.
Also prints the problems built per planner instance (1: built once, re-solved).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import defaultdict

import numpy as np

import merge_marl
from merge_marl.planning import mpc as mpc_module
from merge_marl.registry import make_policy

PLANNERS = ("egt", "ne-mpc", "se-mpc", "pgame")
SCENARIOS = ("S1", "S2", "S3", "random")


def _pct(x: list[float]) -> dict[str, float]:
    return {"p50": float(np.percentile(x, 50)), "p95": float(np.percentile(x, 95)), "n": len(x)}


def one_run(seeds: int) -> tuple[dict, list[tuple]]:
    """Times of one pass over every planner, scenario and seed; and the recorded MPC inputs."""
    times: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    built: dict[str, set[int]] = defaultdict(set)
    inputs: list[tuple] = []
    current = {"name": ""}
    solve = mpc_module.LongitudinalMPC.solve

    def timed_solve(self, *a, **k):
        t0 = time.perf_counter()
        out = solve(self, *a, **k)
        times[current["name"]]["mpc_solve"].append((time.perf_counter() - t0) * 1e3)
        inputs.append((a, k))
        return out

    mpc_module.LongitudinalMPC.solve = timed_solve
    try:
        for name in PLANNERS:
            current["name"] = name
            for scenario in SCENARIOS:
                for seed in range(seeds):
                    p = make_policy(name)
                    for method in ("act", "decide"):
                        orig = getattr(p, method, None)
                        if orig is None:
                            continue

                        def wrapped(*a, _orig=orig, _m=method, _name=name, **k):
                            t0 = time.perf_counter()
                            out = _orig(*a, **k)
                            times[_name][_m].append((time.perf_counter() - t0) * 1e3)
                            return out
                        setattr(p, method, wrapped)
                    merge_marl.run_episode(scenario, p, seed)
                    m = getattr(p, "mpc", None) or getattr(p, "_mpc", None)
                    if m is not None:
                        built[name].add(m.problems_built)
    finally:
        mpc_module.LongitudinalMPC.solve = solve
    out = {name: {k: _pct(v) for k, v in d.items()} for name, d in times.items()}
    for name in out:
        out[name]["problems_built_per_instance"] = sorted(built[name])
    return out, inputs


def backend_times(inputs: list[tuple]) -> dict[str, dict[str, float]]:
    """Each recorded MPC solve re-run on a fresh instance of each backend, timed."""
    res = {}
    for backend in mpc_module.BACKENDS:
        m = mpc_module.LongitudinalMPC(backend=backend)
        ts = []
        for a, k in inputs:
            t0 = time.perf_counter()
            m.solve(*a, **k)
            ts.append((time.perf_counter() - t0) * 1e3)
        res[backend] = _pct(ts) | {"solver_failures": m.solver_failures}
    return res


def _median(runs: list[dict], *path: str) -> float:
    vals = []
    for r in runs:
        x = r
        for key in path:
            x = x.get(key, {}) if isinstance(x, dict) else {}
        if isinstance(x, float):
            vals.append(x)
    return statistics.median(vals) if vals else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds per scenario (default 5)")
    ap.add_argument("--repeats", type=int, default=3, help="runs; medians are quoted")
    ap.add_argument("--json", default=None, help="write every run's numbers here")
    args = ap.parse_args()
    runs, backends = [], []
    for _ in range(args.repeats):
        r, inputs = one_run(args.seeds)
        runs.append(r)
        backends.append(backend_times(inputs))
    print(f"median of {args.repeats} runs; S1, S2, S3, random x {args.seeds} seeds; ms")
    print("| planner | act p50 | act p95 | decide p50 | decide p95 | MPC solve p50 | "
          "MPC solve p95 | problems built |")
    print("|---|---|---|---|---|---|---|---|")
    for name in PLANNERS:
        cells = [f"{_median(runs, name, k, q):.3f}" for k in ("act", "decide", "mpc_solve")
                 for q in ("p50", "p95")]
        cells = [c.replace("nan", "-") for c in cells]
        built = runs[-1][name].get("problems_built_per_instance", [])
        print(f"| {name} | " + " | ".join(cells) + f" | {built} |")
    print("\n| MPC backend (same recorded problems) | p50 | p95 | solves | solver failures |")
    print("|---|---|---|---|---|")
    for b in mpc_module.BACKENDS:
        print(f"| {b} | {_median(backends, b, 'p50'):.3f} | {_median(backends, b, 'p95'):.3f} | "
              f"{backends[-1][b]['n']} | {backends[-1][b]['solver_failures']} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": runs, "backends": backends}, f, indent=1)


if __name__ == "__main__":
    main()
