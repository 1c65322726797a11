"""The PettingZoo step with its observations inside the compiled step call against the same
step observing in a call of its own (``MergeParallelEnv._fused_observation``), alternated in
one process so that both see the same machine (issue 23 item 5).

Every vehicle an agent with fixed actions (``env_speed.AV_ACTION`` / ``MV_ACTION``), episode
after episode, ``--rounds`` alternations of ``--steps`` steps each; prints the median
microseconds per step of each variant and of their per-round ratio.

    .venv/bin/python benchmarks/fused_observation.py [--scenario inflow-25] [--rounds 8]
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from step_breakdown import _episodes

import merge_marl
from merge_marl.eval.files import write_atomic


def _run(env, steps: int) -> float:
    """Microseconds per step over ``steps`` steps from episode 0 on, resets included."""
    seconds, done, _ = _episodes(env, steps)
    return seconds / done * 1e6


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="inflow-25")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    envs = {"fused": merge_marl.parallel_env(args.scenario),
            "separate": merge_marl.parallel_env(args.scenario)}
    envs["separate"]._fused_observation = False
    for env in envs.values():
        _run(env, 2000)  # warm-up
    us = {name: [] for name in envs}
    for _ in range(args.rounds):
        for name, env in envs.items():
            us[name].append(_run(env, args.steps))
    ratio = [s / f for f, s in zip(us["fused"], us["separate"], strict=True)]
    result = {"benchmark": "fused_observation", "scenario": args.scenario,
              "steps": args.steps, "rounds": args.rounds,
              "us_per_step": {k: statistics.median(v) for k, v in us.items()},
              "separate_over_fused": statistics.median(ratio),
              "runs": {k: [round(x, 2) for x in v] for k, v in us.items()}}
    print(f"{args.scenario}: fused {result['us_per_step']['fused']:.1f} us a step, separate "
          f"{result['us_per_step']['separate']:.1f} us; separate / fused (median of "
          f"{args.rounds} rounds) {result['separate_over_fused']:.3f}")
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
