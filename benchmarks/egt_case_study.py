"""The paper's case study for the EGT policy: where the AV merges in S1, S2 and S3.

    python benchmarks/egt_case_study.py --seeds 0 20

Prints, per scenario, how often the AV merged in the expected place (S1 ahead of mv_1 = MV2,
S2 ahead of mv_2 = MV3, S3 last), the collision count and the distribution of outcomes.
"""

from __future__ import annotations

import argparse
import collections

import merge_marl

EXPECTED = {"S1": "mv_1", "S2": "mv_2", "S3": ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", nargs=2, type=int, default=(0, 20), metavar=("FIRST", "END"),
                        help="seed range [FIRST, END) (default 0 20)")
    args = parser.parse_args()
    seeds = range(*args.seeds)
    for scenario, want in EXPECTED.items():
        outcomes: collections.Counter[str] = collections.Counter()
        hits = collisions = 0
        for seed in seeds:
            m = merge_marl.run_episode(scenario, "egt", seed).metrics
            where = (m["merged_ahead_of"] or "last") if m["merged"] else "not merged"
            outcomes[where] += 1
            hits += bool(m["merged"]) and m["merged_ahead_of"] == want
            collisions += bool(m["collision"])
        print(f"{scenario}: expected {want or 'last'}: {hits}/{len(seeds)}  "
              f"collisions {collisions}  outcomes {dict(outcomes)}")


if __name__ == "__main__":
    main()
