"""Inflow episodes: the traffic-form trajectory, its metrics against a hand-built episode, and
the runner (files, determinism, the leaderboard's traffic table)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import merge_marl
from merge_marl.eval.metrics import METRIC_INFO
from merge_marl.eval.traffic_episode import TRAFFIC_EPISODE_METRICS, traffic_metrics
from merge_marl.eval.trajectory import Trajectory

NAN = math.nan


def _hand_episode() -> Trajectory:
    """Four rows (dt = 1 s), exit at 100 m. mv_0 drives 40 -> 130 m at 30 m/s (crosses the exit
    between rows 2 and 3); av_0 enters at row 1 at -10 m, reaches 5 m, merges at row 3; av_1
    stays on the ramp at -50 m (never reaches the convergence area); hv_0 waits at 98 m,
    stopped, unmerged (a forced stop)."""
    s = np.array([[40.0, NAN, -50.0, 98.0],
                  [70.0, -10.0, -50.0, 98.0],
                  [100.0, -5.0, -50.0, 98.0],
                  [130.0, 5.0, -50.0, 98.0]])
    v = np.array([[30.0, NAN, 0.0, 0.0],
                  [30.0, 5.0, 0.0, 0.0],
                  [30.0, 5.0, 0.0, 0.0],
                  [30.0, 10.0, 0.0, 0.0]])
    in_main = np.zeros((4, 4), dtype=bool)
    in_main[:, 0] = True
    in_main[3, 1] = True
    lateral = np.array([[3.5, NAN, 0.0, 0.0], [3.5, 0.0, 0.0, 0.0], [3.5, 1.0, 0.0, 0.0],
                        [3.5, 2.0, 0.0, 0.0]])
    return Trajectory(
        agents=["mv_0", "av_0", "av_1", "hv_0"], t=np.arange(4.0), s=s, v=v,
        a=np.zeros((4, 4)), y=lateral[:, 1], lateral=lateral, in_main=in_main,
        events={"merged": 3}, dt=1.0, omega_true=np.array([0.25]), headway=np.array([2.0]),
        extra={"exit_s": 100.0, "av_opponents": {"av_0": ["mv_0"], "av_1": []},
               "av_omega_hat": {"av_0": {"mv_0": 0.40}, "av_1": {}},
               "forced_stops": ["hv_0"], "av_solver_failures": 2, "n_av": 2})


def test_traffic_metrics_by_hand():
    m = traffic_metrics(_hand_episode())
    assert set(m) == set(TRAFFIC_EPISODE_METRICS) and set(m) <= set(METRIC_INFO)
    # one vehicle (mv_0) crossed the exit in 3 s: 1200 veh/h
    assert m["throughput_vph"] == pytest.approx(1200.0)
    # ramp vehicles that reached the convergence area: av_0 (merged) and hv_0 (not): 1/2
    assert m["ramp_merge_rate"] == pytest.approx(0.5)
    # AVs that reached it: av_0 only, merged
    assert m["av_merge_rate"] == 1.0 and m["all_avs_merged"] is True and m["n_av"] == 2
    assert m["style_error"] == pytest.approx(0.15)  # |0.40 - 0.25| for av_0's one opponent
    assert m["forced_stops"] == 1 and m["solver_failures"] == 2 and m["steps"] == 3
    assert m["collision"] is False and m["collisions_per_vehicle_km"] == 0.0
    # mean speed over the 15 present samples (4 + 3 + 4 + 4): (4 * 30 + 5 + 5 + 10) / 15
    assert m["mean_speed"] == pytest.approx((120.0 + 20.0) / 15.0)


def test_traffic_trajectory_round_trips_its_file(tmp_path):
    tr = _hand_episode()
    back = Trajectory.load(tr.save(tmp_path / "ep"))
    assert back == tr and np.isnan(back.s[0, 1]) and back.present[1, 1]
    assert back.mv_agents == ["mv_0"] and back.ramp_columns.tolist() == [False, True, True, True]


def test_traffic_form_needs_lane_occupancy_and_valid_agents():
    tr = _hand_episode()
    with pytest.raises(ValueError, match="in_main is required"):
        Trajectory(agents=tr.agents, t=tr.t, s=tr.s, v=tr.v, a=tr.a, y=tr.y, lateral=tr.lateral)
    with pytest.raises(ValueError, match="distinct ids"):
        Trajectory(agents=["mv_0", "av_0", "bus_1", "hv_0"], t=tr.t, s=tr.s, v=tr.v, a=tr.a,
                   y=tr.y, lateral=tr.lateral, in_main=tr.in_main)


def test_run_episode_runs_an_inflow_scenario_deterministically():
    a = merge_marl.run_episode("inflow-33", "ne-mpc", 21)
    b = merge_marl.run_episode("inflow-33", "ne-mpc", 21)
    assert a.trajectory == b.trajectory
    assert {k: v for k, v in a.metrics.items() if not k.startswith("decision_ms")} == \
        pytest.approx({k: v for k, v in b.metrics.items() if not k.startswith("decision_ms")},
                      nan_ok=True)
    tr = a.trajectory
    assert tr.agents[0] == "mv_0" and {"av_0", "av_1", "av_2"} <= set(tr.agents)
    assert a.metrics["n_av"] == 3 and np.isnan(tr.s).any() and tr.present.any(axis=0).all()
    # every ramp vehicle's lateral offset is recorded; MVs sit at the main-lane centre
    mv = tr.mv_columns
    assert np.all(tr.lateral[:, mv][tr.present[:, mv]] == 3.5)
    assert tr.lateral[:, ~mv][tr.present[:, ~mv]].max() > 1.75


def test_leaderboard_prints_the_traffic_table(tmp_path):
    from merge_marl.cli import main

    out = tmp_path / "lb"
    assert main(["leaderboard", "--policies", "pgame", "egt", "--scenarios", "inflow-10",
                 "--seeds", "2", "--out", str(out), "--no-figures", "--workers", "1",
                 "--no-progress"]) == 0
    md = (out / "leaderboard.md").read_text()
    assert "Throughput (veh/h)" in md and "Ramp merge rate (%)" in md
    assert "Terminal speed" not in md


def test_run_episode_scores_several_table_ii_avs_as_the_env_drives_them():
    """run_episode("S1", "egt", seed, n_av=2): one EGT instance per AV, recorded through the
    one Recorder (every vehicle's lateral position and lane occupancy), scored; the trajectory
    is the PettingZoo env's with the same drivers built in."""
    import numpy as np

    ep = merge_marl.run_episode("S1", "egt", 1, n_av=2, duration_s=40.0)
    tr = ep.trajectory
    assert tr.agents[:2] == ["av_0", "av_1"] and len(tr.agents) == 7
    assert tr.in_main[-1].all() and not ep.metrics["collision"] and ep.metrics["merged"]
    assert not tr.in_main[0, :2].any() and tr.in_main[0, 2:].all()
    assert np.isfinite(ep.metrics["max_jerk_mv"]) and ep.metrics["decision_ms_median"] > 0
    env = merge_marl.parallel_env("S1", n_av=2, controlled=("av",), duration_s=40.0)
    pols = {a: merge_marl.make_policy("egt") for a in env.possible_agents}
    obs, _ = env.reset(seed=1)
    for a, p in pols.items():
        p.reset(a, 1)
    s = [env.world.s[0, :7].copy()]
    while env.agents:
        obs, *_ = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        s.append(env.world.s[0, :7].copy())
    np.testing.assert_array_equal(np.array(s), tr.s)


def test_two_avs_on_a_table_ii_scenario_follow_each_other_and_both_merge():
    """n_av = 2 through the PettingZoo env, each AV its own EGT: the second follows the first
    on the ramp (its ramp leader) and both merge without a collision (S1, seeds 0-4)."""
    for seed in range(5):
        env = merge_marl.parallel_env("S1", n_av=2, controlled=("av",), duration_s=40.0)
        pols = {a: merge_marl.make_policy("egt") for a in env.possible_agents}
        obs, _ = env.reset(seed=seed)
        for a, p in pols.items():
            p.reset(a, seed)
        gaps = []
        while env.agents:
            w = env.world
            if not w.merged[0, 1] and not w.merged[0, 0]:
                gaps.append(w.s[0, 0] - w.s[0, 1] - 5.0)
            obs, *_ = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        w = env.world
        assert not w.collided[0] and w.merged[0, :2].all(), seed
        assert min(gaps) > 0.0  # the second AV never ran into the first on the ramp
