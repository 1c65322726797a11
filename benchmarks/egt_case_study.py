"""The paper's case study for the EGT policy: where the AV merges in S1, S2 and S3.

    python benchmarks/egt_case_study.py --seeds 5000 5060

Prints, per scenario: how often the merge agrees with the MVs' true styles (docs/metrics.md,
``merge_matches_styles``) in both readings, the walk rearward from the first opponent with the
gaps ahead of it (the metric) and the literal rearward walk alone (``ahead=False``); the
fixed-gap count (S1 ahead of mv_1 = MV2, S2 ahead of mv_2 = MV3, S3 last); collisions; and the
distribution of outcomes. Development used seeds 0-999 and the tests 1000-1019: report on others.
"""

from __future__ import annotations

import argparse
import collections

import merge_marl
from merge_marl.eval import metrics

EXPECTED = {"S1": "mv_1", "S2": "mv_2", "S3": ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", nargs=2, type=int, default=(5000, 5060),
                        metavar=("FIRST", "END"),
                        help="seed range [FIRST, END) (default 5000 5060)")
    args = parser.parse_args()
    seeds = range(*args.seeds)
    print("| scenario | style agreement | rearward walk only | fixed gap | collisions | outcomes |")
    print("|---|---|---|---|---|---|")
    for scenario, want in EXPECTED.items():
        outcomes: collections.Counter[str] = collections.Counter()
        styles = rearward = fixed = collisions = 0
        for seed in seeds:
            traj = merge_marl.run_episode(scenario, "egt", seed).trajectory
            merged, ahead_of = metrics.merged(traj), metrics.merged_ahead_of(traj)
            outcomes[(ahead_of or "last") if merged else "not merged"] += 1
            styles += metrics.merge_matches_styles(traj)
            rearward += merged and ahead_of in metrics.style_consistent_gaps(traj, ahead=False)
            fixed += merged and ahead_of == want
            collisions += metrics.collision(traj)
        n = len(seeds)
        print(f"| {scenario} | {styles}/{n} | {rearward}/{n} | {fixed}/{n} (ahead of "
              f"{want or 'nobody: last'}) | {collisions} | {dict(outcomes)} |", flush=True)


if __name__ == "__main__":
    main()
