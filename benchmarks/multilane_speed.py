"""Speed on several main lanes (issue 22), side by side in one run.

Rows (median of ``--repeats`` runs of ``--seconds`` each, one warm-up first; resets included):

* ``pettingzoo 2 lanes``: the PettingZoo env on the random family with ``n_lanes = 2``, the AV
  an agent (keeps its speed, steers in at 1 m/s), every MV the built-in ``idm`` driver inside
  the env (reactive IDM, MOBIL lane changes), as highway-env's ``merge-v0`` drives its traffic;
* ``pettingzoo 2 lanes, all agents``: every vehicle an agent with constant actions (no MOBIL);
* ``highway-env merge-v0``: its default configuration (IDLE action; its vehicles run IDM and
  MOBIL at 15 Hz, one env step is 1 s of simulation), when ``highway_env`` is importable
  (``pip install -e ".[compare]"``);
* ``vector_env 2 lanes B=...``: the vector env, every MV the batched built-in driver;
* ``numpy IDM``: a bare NumPy IDM step over the same number of vehicles as the largest vector
  row (fixed leaders, no lanes, no observation, no reactive decision, no delay): the floor any
  Python simulator of these vehicles pays.

Ratios: the PettingZoo rows to highway-env in simulated seconds per wall second (target >= 50);
the vector env to the bare NumPy step in vehicle-steps per second (target >= 0.25).

    .venv/bin/python benchmarks/multilane_speed.py [--seconds 2 --repeats 5] [--json P]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time
from pathlib import Path

import numpy as np
from env_speed import _timed, bench_highway, bench_pettingzoo_traffic, bench_vector

import merge_marl
from merge_marl.eval.files import write_atomic
from merge_marl.sim import road

#: the random family on two lanes (``--lanes`` other than 2 overrides its ``n_lanes``)
RANDOM_2LANE = str(Path(__file__).with_name("scenarios") / "random-2lane.toml")

AV_ACTION = np.array([0.0, 1.0], dtype=np.float32)
MV_ACTION = np.array([0.0, 0.0], dtype=np.float32)


def bench_builtin_mvs(n_lanes: int, seconds: float, repeats: int) -> dict:
    """The PettingZoo env with the AV the only agent and the MVs built in (MOBIL)."""
    env = merge_marl.parallel_env("random", n_lanes=n_lanes, controlled=("av",))
    vehicles = []

    def run(budget: float) -> int:
        steps, seed, t_end = 0, 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.reset(seed=seed)
            seed += 1
            vehicles.append(int(env.world.active[0].sum()))
            while env.agents:
                env.step({a: (AV_ACTION if a.startswith("av_") else MV_ACTION)
                          for a in env.agents})
                steps += 1
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": float(np.mean(vehicles)), "sim_s_per_step": road.TS}


def bench_numpy_idm(vehicles: int, seconds: float, repeats: int) -> dict:
    """IDM (section 6 parameters) on one long ring of ``vehicles``: gap, desired gap, IDM
    acceleration and the Euler update as whole-array NumPy operations."""
    a_max, b, s0, T, v0, L = 1.5, 2.0, 2.0, 1.5, 12.0, road.VEHICLE_LENGTH
    n = vehicles
    s0_pos = np.arange(n, dtype=np.float64) * 25.0
    leader = np.roll(np.arange(n), -1)
    ring = n * 25.0

    def run(budget: float) -> int:
        s, v = s0_pos.copy(), np.full(n, 10.0)
        steps, t_end = 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            gap = np.mod(s[leader] - s, ring) - L
            dv = v - v[leader]
            s_star = s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(a_max * b)))
            acc = a_max * (1.0 - (v / v0) ** 4 - (s_star / np.maximum(gap, 0.1)) ** 2)
            acc = np.clip(acc, road.A_MIN, road.A_MAX)
            s += v * road.TS
            v = np.maximum(v + acc * road.TS, 0.0)
            steps += 1
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": n, "sim_s_per_step": road.TS}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lanes", type=int, default=2)
    ap.add_argument("--sizes", default="64,1024")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    lanes = args.lanes
    scenario = RANDOM_2LANE if lanes == 2 else {"family": "random", "n_lanes": lanes}
    rows: dict[str, dict] = {
        f"pettingzoo {lanes} lanes": bench_builtin_mvs(lanes, args.seconds, args.repeats),
        f"pettingzoo {lanes} lanes, all agents": bench_pettingzoo_traffic(
            scenario, args.seconds, args.repeats),
    }
    sizes = [int(x) for x in args.sizes.split(",") if x]
    for b in sizes:
        rows[f"vector_env {lanes} lanes B={b}"] = bench_vector(scenario, b, args.seconds,
                                                               args.repeats)
    biggest = rows[f"vector_env {lanes} lanes B={max(sizes)}"]["vehicles"]
    rows["numpy IDM"] = bench_numpy_idm(biggest, args.seconds, args.repeats)
    if importlib.util.find_spec("highway_env") is not None:
        rows["highway-env merge-v0"] = bench_highway(args.seconds, args.repeats)
    for r in rows.values():
        r["vehicle_steps_per_s"] = r["steps_per_s"] * r["vehicles"]
        r["sim_s_per_wall_s"] = r["steps_per_s"] * r["sim_s_per_step"]
    hw = rows.get("highway-env merge-v0")
    bare = rows["numpy IDM"]
    print(f"median of {args.repeats} x {args.seconds:g} s runs, {lanes} main lanes")
    head = (f"{'env':<34}{'steps/s':>11}{'vehicles':>10}{'veh-steps/s':>14}"
            f"{'sim s/wall s':>14}{'x highway-env':>15}{'x numpy IDM':>13}")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        r["x_highway_env"] = r["sim_s_per_wall_s"] / hw["sim_s_per_wall_s"] if hw else None
        r["x_numpy_idm"] = r["vehicle_steps_per_s"] / bare["vehicle_steps_per_s"]
        xh = f"{r['x_highway_env']:.1f}" if r["x_highway_env"] is not None else "-"
        print(f"{name:<34}{r['steps_per_s']:>11,.0f}{r['vehicles']:>10.1f}"
              f"{r['vehicle_steps_per_s']:>14,.0f}{r['sim_s_per_wall_s']:>14,.1f}{xh:>15}"
              f"{r['x_numpy_idm']:>13.2f}")
    result = {"benchmark": "multilane_speed", "version": merge_marl.__version__,
              "lanes": lanes, "seconds": args.seconds, "repeats": args.repeats, "rows": rows}
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
