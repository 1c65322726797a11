"""Environment speed: PettingZoo env, av_env, vector_env (B = 1 ... 8192), highway-env merge-v0.

Run from the repo root (one core is what docs/spec.md section 11 targets)::

    taskset -c 0 .venv/bin/python benchmarks/env_speed.py            # full table, ~2 min
    .venv/bin/python benchmarks/env_speed.py --quick                  # CI smoke size

Every measurement is the median over ``--repeats`` runs of about ``--seconds`` each, after one
warm-up run; episode resets are included (each env runs episode after episode). Units:

* ``steps/s``: env steps per wall second (for the vector env: batched steps, all sub-envs);
* ``vehicle-steps/s``: steps x vehicles simulated per step (vector env: x B x (1 + MVs));
* ``veh-steps/CPU s``: the same per CPU second of the benchmark process (wall-clock rates
  drop when other processes share the core; CPU-time rates much less);
* ``sim s / wall s``: simulated seconds per wall second (a merge-marl step is 0.1 s; a
  highway-env ``merge-v0`` step is 1 s of simulation at its default policy frequency of 1 Hz).

``--highway`` (default on when ``highway_env`` is importable: ``pip install -e ".[compare]"``)
measures highway-env ``merge-v0`` in the same run, and the table gives each row's ratio to it in
simulated seconds per wall second. A table is printed and JSON written to ``--out``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import merge_marl
from merge_marl.sim import road

#: Fixed actions (PettingZoo env), each of its agent's action-space shape: the AV keeps its
#: speed and steers in at 1 m/s; MVs coast and keep their lane.
AV_ACTION = np.array([0.0, 1.0], dtype=np.float32)
MV_ACTION = np.array([0.0, 0.0], dtype=np.float32)


def _timed(run: Callable[[float], int], seconds: float, repeats: int) -> dict:
    """Median steps/s over ``repeats`` runs of ``run(seconds) -> steps`` (one warm-up first),
    per wall second and per CPU second of this process (the latter is less sensitive to other
    processes sharing the core)."""
    run(min(seconds, 0.3))
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        steps = run(seconds)
        wall.append(steps / (time.perf_counter() - t0))
        cpu.append(steps / max(time.process_time() - c0, 1e-9))
    return {"steps_per_s": statistics.median(wall), "steps_per_cpu_s": statistics.median(cpu),
            "runs": [round(r, 1) for r in wall]}


def bench_pettingzoo(scenario: str, seconds: float, repeats: int) -> dict:
    env = merge_marl.parallel_env(scenario)
    env.reset(seed=0)

    def run(budget: float) -> int:
        steps, seed, t_end = 0, 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.reset(seed=seed)
            seed += 1
            actions = {a: (AV_ACTION if a == "av_0" else MV_ACTION) for a in env.agents}
            while env.agents:
                env.step(actions)
                steps += 1
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": len(env.possible_agents), "sim_s_per_step": road.TS}


def bench_pettingzoo_traffic(scenario: str, seconds: float, repeats: int) -> dict:
    """The PettingZoo env on an inflow scenario, every vehicle an agent: agents join and leave,
    so the actions are built each step (for the agents present) and ``vehicles`` is the mean
    number on the road per step (vehicle-steps / steps). Constant actions (no lane change):
    MVs rear-end within tens of seconds, so the episodes are short; this is the step's cost,
    not a traffic run."""
    env = merge_marl.parallel_env(scenario)
    count = {"agent_steps": 0}

    def run(budget: float) -> int:
        steps, seed, t_end = 0, 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.reset(seed=seed)
            seed += 1
            while env.agents:
                count["agent_steps"] += len(env.agents)
                env.step({a: (MV_ACTION if a.startswith("mv_") else AV_ACTION)
                          for a in env.agents})
                steps += 1
        count["steps"] = count.get("steps", 0) + steps
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": count["agent_steps"] / max(count["steps"], 1),
            "sim_s_per_step": road.TS}


def _episodes_runner(env, action):
    """A ``run(budget)`` that steps a Gymnasium env through seeded episodes for ``budget`` s."""

    def run(budget: float) -> int:
        steps, seed, t_end = 0, 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.reset(seed=seed)
            seed += 1
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(action)
                done = term or trunc
                steps += 1
        return steps

    return run


def bench_av_env(scenario: str, seconds: float, repeats: int) -> dict:
    env = merge_marl.av_env(scenario)
    out = _timed(_episodes_runner(env, AV_ACTION), seconds, repeats)
    return {**out, "vehicles": env.parallel_env.n_slots, "sim_s_per_step": road.TS}


def bench_vector(scenario: str, num_envs: int, seconds: float, repeats: int) -> dict:
    env = merge_marl.vector_env(num_envs, scenario)
    env.reset(seed=0)
    actions = np.tile(AV_ACTION, (num_envs, 1))

    def run(budget: float) -> int:
        steps, t_end = 0, time.perf_counter() + budget
        while time.perf_counter() < t_end:
            env.step(actions)  # autoreset (NEXT_STEP) keeps every sub-env busy
            steps += 1
        return steps

    out = _timed(run, seconds, repeats)
    return {**out, "vehicles": num_envs * env.n_slots, "sim_s_per_step": road.TS * num_envs}


def bench_highway(seconds: float, repeats: int) -> dict:
    import warnings

    import gymnasium
    import highway_env  # noqa: F401  (registers merge-v0)

    with warnings.catch_warnings():  # "merge-v0 is out of date": v0 is the documented reference
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gymnasium.make("merge-v0")
    env.reset(seed=0)
    cfg = env.unwrapped.config
    idle = 1  # DiscreteMetaAction: 0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER
    out = _timed(_episodes_runner(env, idle), seconds, repeats)
    n_veh = len(env.unwrapped.road.vehicles)
    import highway_env as he
    return {**out, "vehicles": n_veh, "sim_s_per_step": 1.0 / cfg["policy_frequency"],
            "simulation_frequency": cfg["simulation_frequency"],
            "version": getattr(he, "__version__", "unknown")}


def profile_vector(scenario: str, num_envs: int, steps: int = 50, top: int = 15) -> None:
    """Print where one vector-env step spends its time (cProfile, sorted by own time)."""
    import cProfile
    import pstats

    env = merge_marl.vector_env(num_envs, scenario)
    env.reset(seed=0)
    actions = np.tile(AV_ACTION, (num_envs, 1))
    for _ in range(10):
        env.step(actions)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        env.step(actions)
    prof.disable()
    print(f"\nprofile: vector_env B={num_envs}, {steps} steps")
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def _machine() -> dict:
    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"python": sys.version.split()[0], "numpy": np.__version__,
            "platform": platform.platform(), "processor": platform.processor(),
            "cpu_count": os.cpu_count(), "affinity": affinity}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="S1")
    ap.add_argument("--traffic", default="inflow-25",
                    help="an inflow scenario for the PettingZoo env's traffic row ('' for none)")
    ap.add_argument("--sizes", default="1,64,1024,8192", help="vector env batch sizes")
    ap.add_argument("--seconds", type=float, default=2.0, help="wall seconds per run")
    ap.add_argument("--repeats", type=int, default=5, help="runs per measurement (median)")
    ap.add_argument("--quick", action="store_true", help="CI smoke: tiny runs, B <= 64")
    ap.add_argument("--highway", choices=("auto", "yes", "no"), default="auto")
    ap.add_argument("--out", default="results/env_speed.json")
    ap.add_argument("--profile", type=int, metavar="B", default=0,
                    help="also print a cProfile of vector_env steps at batch size B")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",") if x]
    if args.quick:
        args.seconds, args.repeats = 0.2, 1
        sizes = [b for b in sizes if b <= 64] or [1]
    if args.repeats < 1 or args.seconds <= 0:
        ap.error("--repeats must be >= 1 and --seconds > 0")
    use_hw = {"yes": True, "no": False}.get(args.highway,
                                             importlib.util.find_spec("highway_env") is not None)

    rows: dict[str, dict] = {}
    rows["pettingzoo"] = bench_pettingzoo(args.scenario, args.seconds, args.repeats)
    if args.traffic:
        rows[f"pettingzoo {args.traffic}"] = bench_pettingzoo_traffic(args.traffic, args.seconds,
                                                                       args.repeats)
    rows["av_env"] = bench_av_env(args.scenario, args.seconds, args.repeats)
    for b in sizes:
        rows[f"vector_env B={b}"] = bench_vector(args.scenario, b, args.seconds, args.repeats)
    if use_hw:
        rows["highway-env merge-v0"] = bench_highway(args.seconds, args.repeats)
    for r in rows.values():
        r["vehicle_steps_per_s"] = r["steps_per_s"] * r["vehicles"]
        r["vehicle_steps_per_cpu_s"] = r["steps_per_cpu_s"] * r["vehicles"]
        r["sim_s_per_wall_s"] = r["steps_per_s"] * r["sim_s_per_step"]
    ref = rows.get("highway-env merge-v0")
    for r in rows.values():
        r["x_highway_env"] = r["sim_s_per_wall_s"] / ref["sim_s_per_wall_s"] if ref else None

    print(f"scenario {args.scenario}; median of {args.repeats} x {args.seconds:g} s runs")
    head = (f"{'env':<22}{'steps/s':>12}{'vehicle-steps/s':>18}{'sim s/wall s':>15}"
            f"{'x highway-env':>15}{'veh-steps/CPU s':>18}")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        ratio = f"{r['x_highway_env']:.1f}" if r["x_highway_env"] is not None else "-"
        print(f"{name:<22}{r['steps_per_s']:>12,.0f}{r['vehicle_steps_per_s']:>18,.0f}"
              f"{r['sim_s_per_wall_s']:>15,.0f}{ratio:>15}{r['vehicle_steps_per_cpu_s']:>18,.0f}")
    result = {"benchmark": "env_speed", "version": merge_marl.__version__,
              "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "machine": _machine(),
              "scenario": args.scenario, "seconds": args.seconds, "repeats": args.repeats,
              "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out)
    print(f"wrote {out}")
    if args.profile:
        profile_vector(args.scenario, args.profile)
    return result


if __name__ == "__main__":
    main()
