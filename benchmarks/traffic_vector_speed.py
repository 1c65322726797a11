"""Speed of the vector env on inflow traffic (issue 23 item 4), side by side in one run.

Rows (median of ``--repeats`` runs of ``--seconds`` each, one warm-up first; autoresets
included):

* ``vector_env SCENARIO B=...``: :class:`merge_marl.envs.traffic_vector.MergeTrafficVectorEnv`,
  every AV keeping its speed and steering in at 1.2 m/s, the MVs (and human ramp drivers) built
  in; its vehicles are those on the road, averaged over the run's steps (most of an inflow
  world's slots are vehicles not yet arrived or gone);
* ``numpy IDM``: a bare NumPy IDM step over as many vehicles as the largest vector row had on
  the road (``multilane_speed.bench_numpy_idm``: fixed leaders on a ring, no lanes, no
  observation, no reactive decision, no delay).

Ratio: vehicle-steps per second against the bare NumPy step (target >= 0.2).

    .venv/bin/python benchmarks/traffic_vector_speed.py [--scenarios inflow-100,inflow-25]
        [--sizes 64,1024] [--seconds 2 --repeats 5] [--json P]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from env_speed import _timed
from multilane_speed import bench_numpy_idm

import merge_marl
from merge_marl.eval.files import write_atomic


def bench_traffic_vector(scenario: str, num_envs: int, seconds: float, repeats: int) -> dict:
    env = merge_marl.vector_env(num_envs, scenario)
    env.reset(seed=0)
    actions = np.zeros((num_envs, env.n_av, 2), np.float32)
    actions[..., 1] = 1.2
    on_road = []

    def run(budget: float) -> int:
        steps, t_end = 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.step(actions)
            if steps % 10 == 0:
                on_road.append(int(env.world.active.sum()))
            steps += 1
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": float(np.mean(on_road)), "slots": num_envs * env.n_slots}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", default="inflow-100,inflow-25")
    ap.add_argument("--sizes", default="64,1024")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows: dict[str, dict] = {}
    for sc in [s for s in args.scenarios.split(",") if s]:
        for b in [int(x) for x in args.sizes.split(",") if x]:
            rows[f"vector_env {sc} B={b}"] = bench_traffic_vector(sc, b, args.seconds,
                                                                  args.repeats)
    biggest = max(r["vehicles"] for r in rows.values())
    rows["numpy IDM"] = bench_numpy_idm(round(biggest), args.seconds, args.repeats)
    bare = rows["numpy IDM"]
    bare_rate = bare["steps_per_s"] * bare["vehicles"]
    print(f"median of {args.repeats} x {args.seconds:g} s runs")
    head = f"{'env':<32}{'steps/s':>10}{'vehicles':>10}{'veh-steps/s':>14}{'x numpy IDM':>13}"
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        r["vehicle_steps_per_s"] = r["steps_per_s"] * r["vehicles"]
        r["x_numpy_idm"] = r["vehicle_steps_per_s"] / bare_rate
        print(f"{name:<32}{r['steps_per_s']:>10,.0f}{r['vehicles']:>10.1f}"
              f"{r['vehicle_steps_per_s']:>14,.0f}{r['x_numpy_idm']:>13.2f}")
    result = {"benchmark": "traffic_vector_speed", "version": merge_marl.__version__,
              "seconds": args.seconds, "repeats": args.repeats, "rows": rows}
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
