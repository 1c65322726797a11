"""The baselines do their job: they merge, without collisions or solver failures, in the
random-family seeds where the first release failed to merge (regression cases) and in 100
further seeds no fix was developed on (docs/baselines.md, "Second release").

The fixes were developed on random-family seeds 0-599 and S1-S3 seeds 0-59; the fresh seeds
7100-7399 were run first by this test (see :data:`FRESH`; 7000-7099, the test's seeds before
the stopping rule's last change, are seen: docs/baselines.md).
"""

from __future__ import annotations

import pytest

from merge_marl.eval.runner import make_tasks, run_sweep

#: Random-family seeds where the first release (0.1.0, commit d7aa81e) did not merge: its
#: first 30 per baseline in seeds 0-999 (NE-MPC 42 and SE-MPC 108 of seeds 0-199, PGame 15 of
#: seeds 0-999, measured with that release's runner).
FIRST_RELEASE_UNMERGED = {
    "ne-mpc": [2, 4, 8, 13, 18, 29, 32, 33, 39, 45, 50, 52, 58, 59, 63, 66, 67, 73, 75, 76, 82,
               84, 87, 89, 91, 92, 99, 133, 134, 138],
    "se-mpc": [0, 2, 3, 4, 5, 7, 8, 10, 12, 13, 15, 17, 18, 19, 20, 22, 26, 28, 29, 31, 32, 33,
               39, 41, 43, 44, 45, 50, 52, 53],
    "pgame": [52, 70, 140, 172, 297, 350, 454, 580, 617, 639, 667, 834, 893, 895, 994],
}
#: Fresh seeds, each block run first by this test after the change named: 7100-7199 after the
#: last baseline fix of the first pass (its one failure, PGame 7122, an MV that stopped dead for
#: an AV level with it, was then fixed in the MV model); 7200-7299 after that fix (its two
#: failures, PGame 7209 and 7232, a deadlock at the merge point, were then fixed in PGame's
#: brake rule); 7300-7399 after that. The diagnosed seeds stay in, as regression cases.
FRESH = range(7100, 7400)


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    tasks = []
    for name, seeds in FIRST_RELEASE_UNMERGED.items():
        tasks += make_tasks([name], ["random"], sorted(set(seeds) | set(FRESH)))
    return run_sweep(tasks, workers=2, progress=False).rows


def _bad(rows: list[dict], name: str, seeds) -> dict[str, list[int]]:
    mine = [r for r in rows if r["policy"] == name and r["seed"] in set(seeds)]
    assert len(mine) == len(set(seeds))
    return {what: [r["seed"] for r in mine if test(r)] for what, test in (
        ("errors", lambda r: bool(r["error"])), ("unmerged", lambda r: not r["merged"]),
        ("collisions", lambda r: bool(r["collision"])),
        ("solver_failures", lambda r: bool(r["solver_failures"])))}


@pytest.mark.parametrize("name", sorted(FIRST_RELEASE_UNMERGED))
def test_merges_where_the_first_release_did_not(rows, name):
    bad = _bad(rows, name, FIRST_RELEASE_UNMERGED[name])
    assert bad == {"errors": [], "unmerged": [], "collisions": [], "solver_failures": []}


@pytest.mark.parametrize("name", sorted(FIRST_RELEASE_UNMERGED))
def test_merges_on_fresh_seeds(rows, name):
    bad = _bad(rows, name, FRESH)
    assert bad == {"errors": [], "unmerged": [], "collisions": [], "solver_failures": []}
