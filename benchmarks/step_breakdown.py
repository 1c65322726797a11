"""Where one PettingZoo step goes (issue 23 item 5: "find where it goes").

Every vehicle an agent with fixed actions (``env_speed.AV_ACTION`` / ``MV_ACTION``), episode
after episode. First the plain step (no timers) and the caller's own work (building the action
dict), in microseconds per step; then the same run with a timer around each part of the step:

* ``actions``: ``_validated_actions`` (the key check, every agent's action into one vector);
* ``env_step``: the one compiled call that clips the actions, advances the world, computes
  every slot's reward and, when no arrival is due, both observation layouts
  (:mod:`merge_marl.envs.step_kernel`);
* ``observe``: one array view per observed vehicle into the observations dict, and on a step
  with arrivals the separate compiled observation call;
* ``infos``: the per-agent info dicts;
* ``rest``: the step's own bookkeeping (rewards, terminations and truncations dicts, arrivals and
  exits), the plain step less the parts.

The timers add about 0.1-0.2 us each; the parts are medians over ``--repeats`` runs.

    .venv/bin/python benchmarks/step_breakdown.py [--scenario S1] [--steps 20000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from env_speed import AV_ACTION, MV_ACTION

import merge_marl
import merge_marl.envs.parallel as parallel_module
from merge_marl.eval.files import write_atomic

PARTS = ("actions", "env_step", "observe", "infos")


def _episodes(env, steps: int) -> tuple[float, int, int]:
    """Run ``steps`` steps, resets included; return (seconds, steps, agent-steps)."""
    done = agent_steps = seed = 0
    t0 = time.perf_counter()
    while done < steps:
        env.reset(seed=seed)
        seed += 1
        while env.agents and done < steps:
            actions = {a: (MV_ACTION if a.startswith("mv_") else AV_ACTION) for a in env.agents}
            agent_steps += len(actions)
            env.step(actions)
            done += 1
    return time.perf_counter() - t0, done, agent_steps


def _caller_cost(env, steps: int) -> float:
    """Microseconds per step the caller spends building the action dict."""
    env.reset(seed=0)
    agents = list(env.agents)
    t0 = time.perf_counter()
    for _ in range(steps):
        {a: (MV_ACTION if a.startswith("mv_") else AV_ACTION) for a in agents}
    return (time.perf_counter() - t0) / steps * 1e6


def _timed_parts(env, steps: int) -> dict[str, float]:
    """Microseconds per step in each part, with a timer around each."""
    spent = dict.fromkeys(PARTS, 0.0)

    inside: set[str] = set()  # a part called from within itself is timed once

    def wrap(name, fn):
        def timed(*args, **kwargs):
            if name in inside:
                return fn(*args, **kwargs)
            inside.add(name)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t0
                inside.discard(name)
        return timed

    env._validated_actions = wrap("actions", env._validated_actions)
    env._observe = wrap("observe", env._observe)  # a step with arrivals: the call and views
    env._publish = wrap("observe", env._publish)  # the others: the views
    env._infos = wrap("infos", env._infos)
    original = parallel_module.env_step
    parallel_module.env_step = wrap("env_step", original)
    try:
        _, done, _ = _episodes(env, steps)
    finally:
        parallel_module.env_step = original
        for name in ("_validated_actions", "_observe", "_publish", "_infos"):
            delattr(env, name)
    return {k: v / done * 1e6 for k, v in spent.items()}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="S1")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    env = merge_marl.parallel_env(args.scenario)
    _episodes(env, 2000)  # warm-up
    plain, parts, agents = [], [], []
    for _ in range(args.repeats):
        seconds, done, agent_steps = _episodes(env, args.steps)
        plain.append(seconds / done * 1e6)
        agents.append(agent_steps / done)
        parts.append(_timed_parts(env, args.steps))
    step_us = statistics.median(plain)
    row = {p: statistics.median(r[p] for r in parts) for p in PARTS}
    row["rest"] = step_us - sum(row.values())
    caller = _caller_cost(env, args.steps)
    name = Path(args.scenario).name
    print(f"{name}: {statistics.median(agents):.1f} agents per step; medians of {args.repeats}")
    print(f"plain step (with the caller's dict and resets) {step_us:.1f} us = "
          f"{1e6 / step_us:,.0f} steps/s; the caller's dict alone {caller:.1f} us")
    for part, us in row.items():
        print(f"  {part:<9}{us:6.1f} us  {100 * us / step_us:5.1f}%")
    result = {"benchmark": "step_breakdown", "scenario": args.scenario,
              "agents_per_step": statistics.median(agents), "step_us": step_us,
              "caller_dict_us": caller, "parts_us": row}
    if args.json:  # atomically: never a half-written result
        write_atomic(args.json, json.dumps(result, indent=2).encode())
    return result


if __name__ == "__main__":
    main()
