"""Hard-braking events and the merge-induced count (merge_marl.eval.braking, the metrics and
the counterfactual episode) against hand-built values."""

from __future__ import annotations

import numpy as np
import pytest
from benchmark_scripts import load_benchmark
from traj_builders import make_traj

import merge_marl
from merge_marl.eval import metrics
from merge_marl.eval.braking import hard_braking_events, merge_induced_hard_braking
from merge_marl.eval.episode import COUNTERFACTUAL_DISTANCE, run_counterfactual

nan = np.nan


def test_events_are_runs_below_the_threshold_by_hand():
    a = np.array([
        # v0     v1    v2
        [0.0, -3.5, -2.9],
        [-3.1, -3.5, -3.0],   # -3.0 is not below -3
        [-3.2, 0.0, -2.0],
        [0.0, -4.0, nan],     # v2 absent: a NaN ends a run
        [-6.0, -4.0, -3.5],
        [-6.0, 0.0, -3.5],
    ])
    # v0: rows 1-2 and 4-5 -> 2 events; v1: rows 0-1 and 3-4 -> 2; v2: rows 4-5 -> 1
    assert hard_braking_events(a).tolist() == [2, 2, 1]
    assert hard_braking_events(a, threshold=-5.0).tolist() == [1, 0, 0]
    assert hard_braking_events(np.zeros((0, 3))).tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match=r"\(T, N\)"):
        hard_braking_events(np.zeros(5))


def test_merge_induced_counts_only_what_the_merge_adds():
    without = np.array([[-3.5, 0.0, -3.5], [0.0, 0.0, 0.0], [-3.5, 0.0, 0.0]])  # 2, 0, 1 events
    with_ = np.array([[-3.5, -4.0, 0.0], [0.0, -4.0, 0.0], [0.0, 0.0, 0.0]])    # 1, 1, 0 events
    # per vehicle max(0, with - without): 0 (fewer with the merge), 1, 0 (its start transient)
    assert merge_induced_hard_braking(with_, without).tolist() == [0, 1, 0]
    with pytest.raises(ValueError, match="same vehicles"):
        merge_induced_hard_braking(with_, without[:, :2])


def test_metrics_of_a_hand_built_pair_of_trajectories():
    """mv_0 brakes at -4 m/s^2 for 1 s in both episodes (the scenario's own transient); with the
    merge, mv_1 also brakes twice at -3.5 m/s^2 (two separate runs): 3 events, 2 induced."""
    rows = 40
    a_without = np.zeros((rows, 3))
    a_without[5:15, 1] = -4.0
    a_with = a_without.copy()
    a_with[20:23, 2] = -3.5
    a_with[26:28, 2] = -3.5
    start = dict(s0=[-2000.0, -100.0, -60.0], v0=[0.0, 12.0, 12.0])
    with_merge = make_traj(a=a_with, **start)
    without = make_traj(a=a_without, **start)
    assert metrics.mv_hard_brakes(with_merge) == 3 and metrics.mv_hard_brakes(without) == 1
    assert metrics.merge_induced_hard_brakes(with_merge, without) == 2
    assert np.isnan(metrics.merge_induced_hard_brakes(with_merge, None))
    # an episode that ended early is compared over its own length: mv_1's second brake at rows
    # 26-27 is outside a 25-row episode
    short = make_traj(a=a_with[:25], **start)
    assert metrics.merge_induced_hard_brakes(short, without) == 1
    # the AV's own braking (column 0) never counts
    a_av = a_with.copy()
    a_av[:, 0] = -6.0
    assert metrics.mv_hard_brakes(make_traj(a=a_av, **start)) == 3


@pytest.mark.parametrize("scenario", ["S3", "random", "inflow-10"])
def test_the_counterfactual_keeps_the_main_road_and_removes_the_merge(scenario):
    ep = merge_marl.run_episode(scenario, "constant-speed", 4, counterfactual=True)
    cf = run_counterfactual(scenario, 4).trajectory
    tr = ep.trajectory
    shared = [a for a in tr.mv_agents if a in cf.agents]
    assert shared == cf.mv_agents == tr.mv_agents  # the same main-road vehicles
    for a in shared:  # the same arrival row, and the same state at t = 0
        mine, theirs = tr.s[:, tr.index(a)], cf.s[:, cf.index(a)]
        k = np.flatnonzero(np.isfinite(mine))[0]
        assert k == np.flatnonzero(np.isfinite(theirs))[0]
        if k == 0:  # an inflow arrival's entry point depends on the traffic it meets
            assert mine[0] == theirs[0] and tr.v[0, tr.index(a)] == cf.v[0, cf.index(a)]
    if scenario == "inflow-10":
        assert not cf.ramp_columns.any()  # no ramp arrivals
    else:  # the AV parked far up the ramp, stopped, never near the merge point
        assert cf.s[0, 0] == -COUNTERFACTUAL_DISTANCE and cf.v[-1, 0] == 0.0
        assert cf.s[:, 0].max() < -COUNTERFACTUAL_DISTANCE + 20.0
    assert ep.metrics["merge_induced_hard_brakes"] == metrics.merge_induced_hard_brakes(tr, cf)
    assert ep.metrics["mv_hard_brakes"] >= ep.metrics["merge_induced_hard_brakes"]


def test_a_blind_merge_induces_hard_braking_that_the_platoon_alone_does_not():
    """S1, the constant-speed AV moving over blind: on development seeds 0-19 it makes MVs
    brake hard in some episodes, and the counterfactual of each is free of it (S1's start
    brakes nobody)."""
    induced = []
    for seed in range(20):
        ep = merge_marl.run_episode("S1", "constant-speed", seed, counterfactual=True)
        assert metrics.mv_hard_brakes(run_counterfactual("S1", seed).trajectory) == 0
        induced.append(ep.metrics["merge_induced_hard_brakes"])
    assert 0 < sum(n > 0 for n in induced) < 20, induced


def test_driver_card_tables_and_targets_from_hand_built_rows():
    card = load_benchmark("driver_card")

    def row(policy, family, induced_3=0, induced_limit=0, jerk=2.0, collision=False,
            start_limit=False):
        return {"policy": policy, "family": family, "seed": 0, "collision": collision,
                "induced_3": induced_3, "induced_limit": induced_limit, "max_jerk_mv": jerk,
                "start_limit": start_limit, "start_3": start_limit}

    rows = [row("ramp-idm", fam) for fam in card.FAMILIES for _ in range(49)]
    rows += [row("ramp-idm", "S1", induced_3=1, jerk=9.0)]            # 1 of 197 episodes
    rows += [row("ramp-idm", fam) for fam in ("S2", "S3", "random")]
    rows += [row("constant-speed", "S1", induced_3=2)] * 3 + [row("constant-speed", "S2")] * 17
    tab = {(e["policy"], e["family"]): e for e in card.table(rows)}
    assert tab["ramp-idm", "S1"]["episodes"] == 50
    assert tab["ramp-idm", "S1"]["induced_3"] == pytest.approx(1 / 50)
    assert tab["ramp-idm", "S1"]["jerk_over_5"] == pytest.approx(1 / 50)
    got = {t["target"]: t for t in card.targets(rows, humans=[4.0, 6.0, 4.5])}
    share = got["ramp-idm: merge-induced braking below -3 m/s^2 (share of episodes)"]
    assert share["value"] == pytest.approx(1 / 200) and share["pass"]
    rude = got["constant-speed: collisions or merge-induced hard braking (share)"]
    assert rude["value"] == pytest.approx(3 / 20) and rude["pass"]  # exactly the 15% bound
    assert got["human-only inflow: median MV max jerk (m/s^3)"]["value"] == 4.5
    assert got["ramp-idm S1: median MV max jerk (m/s^3)"]["pass"]
    rows[0] = row("ramp-idm", "S1", start_limit=True)
    got = {t["target"]: t for t in card.targets(rows, humans=[])}
    assert not got["S1 without a merging vehicle: an MV at the limit in its first second"]["pass"]


def test_driver_card_standstill_target_from_hand_built_rows():
    """The AV standing still in at most 1 of 15 Table II episodes: 1 of 15 passes, 2 of 15
    fail; random-family episodes do not count."""
    card = load_benchmark("driver_card")

    def row(family, stood):
        return {"policy": "ne-mpc", "family": family, "seed": 0, "collision": False,
                "induced_3": 0, "induced_limit": 0, "max_jerk_mv": 2.0, "start_limit": False,
                "start_3": False, "merged": not stood, "stood": stood}

    name = "ne-mpc: the AV stands still (< 0.5 m/s) in Table II (share)"
    rows = [row("S1", True)] + [row("S2", False)] * 14 + [row("random", True)] * 5
    got = {t["target"]: t for t in card.targets(rows, humans=[])}
    assert got[name]["value"] == pytest.approx(1 / 15) and got[name]["pass"]
    rows[1] = row("S2", True)
    got = {t["target"]: t for t in card.targets(rows, humans=[])}
    assert got[name]["value"] == pytest.approx(2 / 15) and not got[name]["pass"]
    assert {e["family"]: e["stood"] for e in card.table(rows)} == {"S1": 1, "S2": 1,
                                                                    "random": 5}
