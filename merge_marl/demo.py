"""``make demo``: the default leaderboard, printed to the terminal.

S1, the paper's four AV planners (EGT, NE-MPC, SE-MPC, PGame) and the learned baseline (PPO)
on the same :data:`SEEDS` seeds,
run with ``merge-marl leaderboard`` (outputs in ``results/demo/``). A planner that fails to
import is not dropped: its episodes are error rows, the table shows it with its error, and the
exit code is non-zero.
"""

from __future__ import annotations

import sys

from merge_marl.cli import LEADERBOARD_ORDER
from merge_marl.cli import main as cli_main

SEEDS = 5
OUT = "results/demo"


def main(argv: list[str] | None = None) -> int:
    """Run the demo leaderboard; extra ``argv`` are passed on (e.g. ``--seeds 10``)."""
    args = ["leaderboard", "--policies", *LEADERBOARD_ORDER, "--scenarios", "S1",
            "--seeds", str(SEEDS), "--out", OUT, "--progress", *(argv or [])]
    return cli_main(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
