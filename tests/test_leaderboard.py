"""Leaderboard aggregation and rendering against hand-computed values."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import merge_marl
from merge_marl.eval import leaderboard as lb


def _row(policy, seed, jerk, ttc, collision, scenario="S1", error=""):
    r = {"policy": policy, "scenario": scenario, "seed": seed, "error": error, "wall_s": 0.1}
    if not error:
        r.update(mean_jerk_mv=jerk, max_jerk_mv=2 * jerk, terminal_speed_tail=10.0 - jerk,
                 mean_ttc=ttc, collision=collision, merged_ahead_of="mv_2")
    return r


ROWS = [
    _row("a", 0, 0.2, 5.0, False), _row("a", 1, 0.4, 6.0, True), _row("a", 2, 0.6, 7.0, False),
    _row("b", 0, 0.3, float("nan"), False), _row("b", 1, 0.3, 4.0, False),
    _row("b", 2, None, None, None, error="RuntimeError: boom"),
]
CONFIG = {"policies": ["a", "b"], "scenarios": ["S1"], "seeds": [0, 1, 2], "overrides": {},
          "mv_policy": "idm"}


def test_summaries_match_hand_computed_values():
    a, b = lb.summarize_rows(ROWS, ["a", "b"], ["S1"])
    assert (a["episodes"], a["errors"], b["episodes"], b["errors"]) == (3, 0, 2, 1)
    assert b["first_error"] == "RuntimeError: boom"
    ma, mb = a["metrics"], b["metrics"]
    assert ma["mean_jerk_mv"]["mean"] == pytest.approx(0.4)
    assert ma["mean_jerk_mv"]["std"] == pytest.approx(0.2)  # sample std of 0.2, 0.4, 0.6
    assert ma["collision_rate"]["mean"] == pytest.approx(1 / 3)  # booleans become rates
    assert ma["mean_ttc"]["n"] == 3 and mb["mean_ttc"]["n"] == 1  # NaN left out, counted
    assert mb["mean_ttc"]["mean"] == 4.0 and mb["mean_ttc"]["std"] is None
    assert "merged_ahead_of" not in ma  # strings are not aggregated
    lo, hi = ma["mean_jerk_mv"]["ci95"]
    assert 0.2 <= lo < 0.4 < hi <= 0.6  # a bootstrap CI of the mean lies within the data


def test_paired_differences_use_only_shared_seeds():
    (d,) = lb.paired_rows(ROWS, ["a", "b"], ["S1"])
    assert (d["policy"], d["reference"]) == ("b", "a")
    # b completed seeds 0, 1: differences 0.3-0.2 and 0.3-0.4
    assert d["metrics"]["mean_jerk_mv"]["mean"] == pytest.approx(0.0)
    assert d["metrics"]["mean_jerk_mv"]["n"] == 2
    # TTC: only seed 1 has both defined: 4 - 6
    assert d["metrics"]["mean_ttc"]["mean"] == pytest.approx(-2.0)
    assert d["metrics"]["mean_ttc"]["n"] == 1
    assert d["metrics"]["collision_rate"]["mean"] == pytest.approx(-0.5)


def test_json_document_layout():
    doc = lb.build_json(ROWS, ["a", "b"], ["S1"], CONFIG)
    assert doc["benchmark"] == lb.BENCHMARK_ID and re.search(r"/v\d+$", doc["benchmark"])
    assert doc["env"] == "merge_v3" == merge_marl.parallel_env().metadata["name"]
    assert doc["env"] in doc["benchmark"]
    fields = doc["scenario_fields"]["S1"]
    assert (fields["reaction_delay"], fields["mv_rule"], fields["response_lag"]) == \
        (0.5, "game", 0.3)
    assert set(doc) >= {"benchmark", "version", "git_commit", "created", "machine", "config",
                        "rows", "paired_differences"}
    assert set(doc["machine"]) >= {"cpu", "cores", "python"}
    assert doc["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", doc["git_commit"])
    for row in doc["rows"]:
        assert set(row) >= {"policy", "scenario", "episodes", "metrics"}
        assert "collision_rate" in row["metrics"]
        for st in row["metrics"].values():
            assert set(st) >= {"mean", "ci95"} and len(st["ci95"]) == 2
    json.dumps(doc, allow_nan=False)  # strict JSON: no NaN anywhere


def _table_rows(md: str, header_start: str) -> list[list[str]]:
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    out = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        out.append([c.strip() for c in line.strip("|").split("|")])
    return out


def test_markdown_one_row_per_policy_best_in_bold_and_paired_table():
    doc = lb.build_json(ROWS, ["a", "b"], ["S1"], CONFIG)
    md = lb.render_markdown(doc)
    rows = _table_rows(md, "| Policy | Mean jerk")
    assert [r[0] for r in rows] == ["a", "b"]
    a, b = rows
    # columns: jerk (lower better), max jerk, terminal speed (higher), collision %, TTC (higher)
    assert a[1].startswith("0.40 [") and b[1].startswith("**0.30**")
    assert a[2].startswith("0.80 [") and b[2].startswith("**0.60**")
    assert a[3].startswith("9.60 [") and b[3].startswith("**9.70**")
    assert a[4].startswith("33.33 [") and b[4].startswith("**0.00**")  # shown in %
    assert a[5].startswith("**6.00**") and b[5].startswith("4.00 [")
    assert (a[-2], a[-1], b[-2], b[-1]) == ("3", "0", "2", "1")
    assert "RuntimeError: boom" in md
    paired = _table_rows(md, "| Policy | Mean jerk (m/s^3) | Max")
    assert [r[0] for r in paired] == ["b"] and paired[0][1].startswith("+0.00 [")
    assert paired[0][5].startswith("-2.00")


def test_write_outputs_without_figures(tmp_path):
    import pandas as pd

    res = lb.write_outputs(ROWS, tmp_path, ["a", "b"], ["S1"], CONFIG, figures=False)
    df = pd.read_parquet(tmp_path / "episodes.parquet")
    assert len(df) == 6 and list(df["error"]).count("") == 5
    assert np.isnan(df.loc[3, "mean_ttc"])
    assert json.loads((tmp_path / "leaderboard.json").read_text())["rows"] == res["doc"]["rows"]
    assert (tmp_path / "leaderboard.md").read_text() == res["markdown"]
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_bar_charts_are_written(tmp_path):
    doc = lb.build_json(ROWS, ["a", "b"], ["S1"], CONFIG)
    paths = lb.bar_charts(doc, tmp_path)
    assert [p.name for p in paths] == [f"{c.name}.png" for c in lb.TABLE_III]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_bar_charts_draw_the_means_and_cis_of_the_table():
    """The drawn bars are the table's numbers: heights = mean * scale, error bars to the CI."""
    doc = lb.build_json(ROWS, ["a", "b"], ["S1"], CONFIG)
    by_name = {c.name: c for c in lb.TABLE_III}
    collision = by_name["collision_rate"]
    ax = lb.draw_bar_chart(doc, collision).axes[0]
    heights = [bar.get_height() for bar in ax.patches]
    assert heights == pytest.approx([100 / 3, 0.0])  # a: 1 of 3 episodes, b: none (in %)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["a", "b"]
    stats = [e["metrics"]["collision_rate"] for e in doc["rows"]]
    from matplotlib.container import BarContainer

    bars = next(c for c in ax.containers if isinstance(c, BarContainer))
    caps = bars.errorbar.lines[2][0].get_segments()  # the vertical CI segments
    for seg, st in zip(caps, stats, strict=True):
        assert seg[:, 1] == pytest.approx([100 * st["ci95"][0], 100 * st["ci95"][1]])
    # a metric NaN in every episode of a policy draws no bar for it (b's TTC has one value)
    jerk = lb.draw_bar_chart(doc, by_name["mean_jerk_mv"]).axes[0]
    assert [bar.get_height() for bar in jerk.patches] == pytest.approx([0.4, 0.3])


def test_table_iii_reading_takes_the_max_over_episodes_of_the_mean_jerk():
    (a, b) = lb.table_iii_reading(ROWS, ["a", "b"], ["S1"])
    assert a["metrics"]["mean_jerk_mv"] == pytest.approx(0.4)      # mean of 0.2, 0.4, 0.6
    assert a["metrics"]["mean_jerk_mv_max"] == pytest.approx(0.6)  # max over the episodes
    assert a["metrics"]["collision_rate"] == pytest.approx(1 / 3)
    assert b["metrics"]["mean_ttc"] == pytest.approx(4.0)          # NaN episode left out
    md = lb.render_markdown(lb.build_json(ROWS, ["a", "b"], ["S1"], CONFIG))
    assert "Table III as its numbers read" in md and "| a | 0.40 | 0.60 | 9.60 | 33.33 |" in md


def test_columns_per_scenario_add_the_lane_columns_on_several_lanes():
    names = lambda sc: [c.name for c in lb.columns_for(sc)]  # noqa: E731
    assert names("S1") == [c.name for c in lb.TABLE_III]
    assert names("inflow-25") == [c.name for c in lb.TRAFFIC_COLUMNS]  # each column once
    assert len(set(names("inflow-25"))) == len(names("inflow-25"))
    two = names("inflow2-25")
    assert two[:len(lb.TRAFFIC_COLUMNS)] == names("inflow-25")
    assert {"throughput_vph_lane0", "throughput_vph_lane1", "courtesy_per_merge"} <= set(two)
    assert "lane_changes_per_vkm" in names("benchmarks/scenarios/random-2lane.toml")


def test_the_workers_draw_the_episode_figures_without_a_second_run(tmp_path, monkeypatch):
    """Issue 23: the leaderboard's episode figures (the first seed, per policy x scenario)
    are drawn where the episode ran, from its trajectory: no episode is run twice, and the
    figure is the one drawn from a fresh run of that seed."""
    from merge_marl.cli import main
    from merge_marl.eval import runner
    from merge_marl.eval.plotting import episode_figure

    calls = []
    real = runner.episode_for
    monkeypatch.setattr(runner, "episode_for", lambda *a, **k: calls.append(a) or real(*a, **k))
    out = tmp_path / "lb"
    assert main(["leaderboard", "--policies", "pgame", "--scenarios", "S1", "--seeds", "2",
                 "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    assert len(calls) == 2  # the two episodes, once each
    drawn = (out / "figures" / "episode_pgame_S1_seed0.png").read_bytes()
    again = episode_figure(merge_marl.run_episode("S1", "pgame", 0).trajectory,
                           tmp_path / "again.png").read_bytes()
    assert drawn == again
    frame = __import__("pandas").read_parquet(out / "episodes.parquet")
    assert runner.FIGURE_KEY not in frame.columns and len(frame) == 2
