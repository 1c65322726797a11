"""Human-only hard braking on two main lanes against one (docs/drivers.md, issue 22).

Runs the ``inflow2-0`` and ``inflow-0`` scenario files (the two-lane and one-lane presets'
demand with human ramp drivers only, no AV) on the same seeds and prints, per road: the MV
hard-braking events per 120 s episode (:func:`merge_marl.eval.braking.hard_braking_events`,
below -3 m/s^2), per 100 MV vehicle-km, the lane changes and the collisions (with their seeds).

    python benchmarks/lane_braking.py --first-seed 21297 --seeds 24
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from merge_marl.eval.braking import hard_braking_events
from merge_marl.eval.traffic import vehicle_km
from merge_marl.eval.traffic_episode import run_traffic_episode

SCENARIOS = {"two lanes": "benchmarks/scenarios/inflow2-0.toml",
             "one lane": "benchmarks/scenarios/inflow-0.toml"}


def measure(scenario: str, seeds: Sequence[int]) -> dict:
    """Totals over ``seeds``: hard-braking events, MV vehicle-km, lane changes, collisions."""
    events, vkm, changes, collided = 0, 0.0, 0, []
    for seed in seeds:
        ep = run_traffic_episode(scenario, "egt", seed)  # no AV arrives: the name is unused
        t = ep.trajectory
        mv = [j for j, a in enumerate(t.agents) if a.startswith("mv_")]
        events += int(hard_braking_events(t.a[:, mv]).sum())
        vkm += vehicle_km(t.s[:, mv])
        changes += int(ep.metrics["mv_lane_changes"])
        if ep.metrics["collision"]:
            collided.append(seed)
    return {"episodes": len(seeds), "events": events, "vkm": vkm, "lane_changes": changes,
            "collisions": collided}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first-seed", type=int, required=True)
    ap.add_argument("--seeds", type=int, default=24)
    args = ap.parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    print(f"seeds {seeds[0]}-{seeds[-1]}")
    print("| road | hard brakes per episode | per 100 MV veh-km | MV veh-km per episode | "
          "lane changes per episode | collisions (seeds) |")
    print("|---|---|---|---|---|---|")
    for name, scenario in SCENARIOS.items():
        r = measure(scenario, seeds)
        n = r["episodes"]
        print(f"| {name} | {r['events'] / n:.2f} | {100 * r['events'] / r['vkm']:.1f} | "
              f"{r['vkm'] / n:.1f} | {r['lane_changes'] / n:.1f} | "
              f"{len(r['collisions'])} {r['collisions'] or ''} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
