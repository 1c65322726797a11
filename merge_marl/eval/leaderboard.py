"""Leaderboard outputs of a sweep: ``episodes.parquet``, ``leaderboard.md``, ``leaderboard.json``
and ``figures/`` (every file written atomically).

Aggregation, per ``(policy, scenario)`` over the episodes that completed (error rows are
counted, never averaged): numeric metrics by :func:`merge_marl.eval.aggregate.summarize` (mean, std,
95% bootstrap CI); a boolean metric ``x`` becomes the fraction ``x_rate`` (``collision`` ->
``collision_rate``, a fraction in [0, 1]; the Markdown shows it in %). NaN values (a metric
undefined in an episode, e.g. no closing pair for TTC) are left out and ``n`` says how many
remained; a metric undefined in every episode keeps its entry, ``{"mean": null, "std": null,
"ci95": [null, null], "n": 0}`` in ``leaderboard.json`` (``n/a`` in the Markdown), so a reader
finds every metric of every group. Paired differences ``policy - reference`` use the episodes
both completed on the same ``(scenario, seed)``, by
:func:`merge_marl.eval.aggregate.paired_difference`.

The Markdown table is the paper's Table III turned so that each policy is a row (it stays readable
for any number of policies): the five Table III metrics as columns, ``mean [95% CI]`` per cell,
the best mean per column in bold, then a table of paired differences versus the first policy. An
inflow scenario's table has the traffic columns instead (:data:`TRAFFIC_COLUMNS`: throughput,
total delay, ramp merge rate and wait, collision rate, MV jerk, TET).

Over every scenario and seed at once, the rliable aggregates of the headline metrics
(:data:`RLIABLE_METRICS`; :mod:`merge_marl.eval.rliable_stats`): the interquartile mean with its
stratified bootstrap CI, the probability of improvement of every policy over every other and the
performance profiles, under ``"rliable"`` in ``leaderboard.json``, in a last Markdown section and
in ``figures/performance_profiles.png``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from merge_marl.eval.aggregate import (
    episode_values,
    group_paired,
    group_summaries,
    json_number,
)
from merge_marl.eval.files import atomic_path, write_atomic
from merge_marl.eval.provenance import git_commit, machine_info
from merge_marl.eval.rliable_stats import leaderboard_aggregates
from merge_marl.eval.runner import TIMING_COLUMNS

#: The env module the episodes ran on (its metadata name) and the leaderboard format version.
ENV_NAME = "merge_v3"
BENCHMARK_ID = f"merge-marl-leaderboard/{ENV_NAME}/v2"


@dataclass(frozen=True)
class Column:
    """A leaderboard column: aggregated metric ``name``, header ``label``, ``better`` ("lower",
    "higher", or None for a descriptive column), ``scale`` applied for display (100 shows a
    fraction in %)."""

    name: str
    label: str
    better: str | None
    scale: float = 1.0


#: The paper's Table III metrics, in its order.
TABLE_III: tuple[Column, ...] = (
    Column("mean_jerk_mv", "Mean jerk (m/s^3)", "lower"),
    Column("max_jerk_mv", "Max jerk (m/s^3)", "lower"),
    Column("terminal_speed_tail", "Terminal speed (m/s)", "higher"),
    Column("collision_rate", "Collision rate (%)", "lower", 100.0),
    Column("mean_ttc", "Mean TTC (s)", "higher"),
    Column("ttc_exposure", "TET (s)", "lower"),
    Column("mv_hard_brakes", "MV hard brakes (events)", "lower"),
    Column("merge_induced_hard_brakes", "Merge-induced hard brakes (events)", "lower"),
)
#: The paper's Table III as its numbers read (docs/spec.md section 9): its "max jerk" is the max
#: over the tests of each test's mean MV |jerk|, not the max of instantaneous jerk.
TABLE_III_READING: tuple[Column, ...] = (
    TABLE_III[0],
    Column("mean_jerk_mv_max", "Max over episodes of mean jerk (m/s^3)", "lower"),
    *TABLE_III[2:5],
)


#: The columns of an inflow scenario (mixed-autonomy traffic).
TRAFFIC_COLUMNS: tuple[Column, ...] = (
    Column("throughput_vph", "Throughput (veh/h)", "higher"),
    Column("total_delay_s", "Total delay (s)", "lower"),
    Column("ramp_merge_rate", "Ramp merge rate (%)", "higher", 100.0),
    Column("ramp_wait_s", "Ramp wait (s)", "lower"),
    Column("collision_rate", "Collision rate (%)", "lower", 100.0),
    Column("mean_jerk_mv", "Mean MV jerk (m/s^3)", "lower"),
    Column("max_jerk_mv", "Max MV jerk (m/s^3)", "lower"),
    Column("ttc_exposure", "TET (s)", "lower"),
    Column("mv_hard_brakes", "MV hard brakes (events)", "lower"),
    Column("merge_induced_hard_brakes", "Merge-induced hard brakes (events)", "lower"),
)
#: The further columns of a scenario on several main lanes (``better`` None: no direction, no
#: bold: more lane changes or courtesy changes are neither better nor worse in themselves).
LANE_COLUMNS: tuple[Column, ...] = (
    Column("lane_changes_per_vkm", "MV lane changes per veh-km", None),
    Column("courtesy_per_merge", "Courtesy lane changes per merge", None),
)
#: ... and of an inflow scenario on two lanes
LANE_TRAFFIC_COLUMNS: tuple[Column, ...] = (
    Column("throughput_vph_lane0", "Throughput lane 0 (veh/h)", "higher"),
    Column("throughput_vph_lane1", "Throughput lane 1 (veh/h)", "higher"),
    *LANE_COLUMNS,
)


#: The headline metrics of the rliable aggregates, one each for comfort (the MVs' mean jerk),
#: safety (TET) and the merge's cost to the main road (merge-induced hard brakes): columns of
#: both the Table II and the inflow scenarios, all lower-is-better, defined in every episode
#: that completed (``merge_induced_hard_brakes`` needs the counterfactual the runner always runs).
RLIABLE_METRICS: tuple[str, ...] = ("mean_jerk_mv", "ttc_exposure", "merge_induced_hard_brakes")


def directed_columns() -> dict[str, Column]:
    """Every leaderboard column with a direction (``better`` set), by name: the metrics the
    rliable aggregates can take."""
    out: dict[str, Column] = {}
    for c in (*TABLE_III, *TRAFFIC_COLUMNS, *LANE_TRAFFIC_COLUMNS):
        if c.better is not None:
            out.setdefault(c.name, c)
    return out


def rliable_columns(names: Sequence[str]) -> tuple[Column, ...]:
    """The columns of the metric ``names``; a ``ValueError`` names any that is not a directed
    leaderboard column (:func:`directed_columns`)."""
    known = directed_columns()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown rliable metric(s) {unknown}: each must be a leaderboard "
                         f"column with a direction, one of {sorted(known)}")
    return tuple(known[n] for n in names)


def rliable_section(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
                    scenarios: Sequence[str],
                    metrics: Sequence[str] = RLIABLE_METRICS) -> dict[str, Any]:
    """The ``"rliable"`` entry of ``leaderboard.json``: IQM, probability of improvement and
    performance profiles of ``metrics`` over every scenario and seed
    (:func:`merge_marl.eval.rliable_stats.leaderboard_aggregates`; 2000 resamples, seed 0)."""
    cols = rliable_columns(metrics)
    return leaderboard_aggregates(rows, policies, scenarios,
                                  [{"name": c.name, "label": c.label, "better": c.better}
                                   for c in cols])


def columns_for(scenario: str, table_columns: Sequence[Column] = TABLE_III
                ) -> tuple[Column, ...]:
    """The leaderboard columns of ``scenario``: the traffic columns for an inflow scenario,
    ``table_columns`` otherwise, and the lane columns on several main lanes."""
    from merge_marl.sim.scenario import ScenarioError, get_scenario

    traffic = is_traffic_scenario(scenario)
    base = tuple(TRAFFIC_COLUMNS if traffic else table_columns)
    try:
        lanes = int(get_scenario(scenario).n_lanes)
    except ScenarioError:
        lanes = 1
    if lanes == 1:
        return base
    return base + (LANE_TRAFFIC_COLUMNS if traffic else LANE_COLUMNS)


def is_traffic_scenario(name: str) -> bool:
    """Whether the scenario ``name`` (a preset or a file) is of the inflow family."""
    from merge_marl.sim.scenario import ScenarioError, get_scenario, is_inflow

    try:
        return is_inflow(get_scenario(name))
    except ScenarioError:
        return False


_num = json_number  # strict JSON: None for NaN


def _json_stats(s: Mapping[str, Any], std: bool = True) -> dict[str, Any]:
    """A summary as strict JSON: ``{"mean", "std", "ci95": [lo, hi], "n"}``, ``None`` for every
    undefined statistic (all of them when ``n`` is 0); without ``std`` for paired
    differences."""
    out = {"mean": _num(s["mean"]), "std": _num(s["std"]),
           "ci95": [_num(s["ci95"][0]), _num(s["ci95"][1])], "n": int(s["n"])}
    if not std:
        del out["std"]
    return out


def summarize_rows(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
                   scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """One entry per ``(policy, scenario)``: ``episodes`` (completed), ``errors`` and
    ``metrics: {name: {mean, std, ci95, n}}`` (:func:`merge_marl.eval.aggregate.group_summaries`;
    a metric undefined in every episode has ``n`` 0 and ``None`` statistics)."""
    out = []
    for sc in scenarios:
        for p in policies:
            mine = [r for r in rows if r["policy"] == p and r["scenario"] == sc]
            errors = [r for r in mine if r.get("error")]
            stats = group_summaries(rows, p, sc, seed=0)
            out.append({"policy": p, "scenario": sc, "episodes": len(mine) - len(errors),
                        "errors": len(errors),
                        "first_error": errors[0]["error"] if errors else None,
                        "metrics": {m: _json_stats(s) for m, s in stats.items()}})
    return out


def paired_rows(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
                scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """``policy - policies[0]`` on the shared ``(scenario, seed)`` episodes, per metric
    (:func:`merge_marl.eval.aggregate.group_paired`; a metric with no pair where both are
    defined has ``n`` 0 and ``None`` statistics)."""
    if len(policies) < 2:
        return []
    ref = policies[0]
    out = []
    for sc in scenarios:
        for p in policies[1:]:
            d = group_paired(rows, p, ref, sc, seed=0)
            out.append({"policy": p, "reference": ref, "scenario": sc,
                        "metrics": {m: _json_stats(s, std=False) for m, s in d.items()}})
    return out


def table_iii_reading(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
                      scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """Per ``(policy, scenario)`` the paper's Table III as its numbers read: the means over
    episodes of ``mean_jerk_mv``, ``terminal_speed_tail``, ``collision_rate`` and ``mean_ttc``,
    and ``mean_jerk_mv_max``, the max over episodes of ``mean_jerk_mv``."""
    out = []
    for sc in scenarios:
        if is_traffic_scenario(sc):  # the paper's table is about its own scenarios
            continue
        for p in policies:
            mine = [r for r in rows if r["policy"] == p and r["scenario"] == sc]
            values = episode_values(mine)
            cells: dict[str, float | None] = {}
            for c in TABLE_III_READING:
                is_max = c.name == "mean_jerk_mv_max"
                x = [v for v in values.get("mean_jerk_mv" if is_max else c.name, {}).values()
                     if math.isfinite(v)]
                cells[c.name] = (max(x) if is_max else sum(x) / len(x)) if x else None
            out.append({"policy": p, "scenario": sc, "metrics": cells})
    return out


def scenario_fields(scenarios: Sequence[str], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Every field of every scenario the episodes ran with (overrides applied): the layout and
    the built-in drivers' ``reaction_delay``, ``mv_rule`` and ``response_lag``."""
    import dataclasses

    from merge_marl.sim.scenario import get_scenario

    return {sc: dataclasses.asdict(get_scenario(sc, **dict(overrides))) for sc in scenarios}


def build_json(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
               scenarios: Sequence[str], config: Mapping[str, Any],
               rliable_metrics: Sequence[str] = RLIABLE_METRICS) -> dict[str, Any]:
    """The ``leaderboard.json`` document (docs/spec.md section 7b; layout in
    docs/leaderboard.md); ``"rliable"`` holds the aggregates of ``rliable_metrics``
    (:func:`rliable_section`)."""
    import merge_marl

    rliable = rliable_section(rows, policies, scenarios, rliable_metrics)  # checks the names
    return {
        "benchmark": BENCHMARK_ID,
        "env": ENV_NAME,
        "version": merge_marl.__version__,
        "git_commit": git_commit(),
        "created": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
        "machine": machine_info(),
        "config": dict(config),
        "scenario_fields": scenario_fields(scenarios, config.get("overrides") or {}),
        "rows": summarize_rows(rows, policies, scenarios),
        "paired_differences": paired_rows(rows, policies, scenarios),
        "table_iii_reading": table_iii_reading(rows, policies, scenarios),
        "rliable": rliable,
    }


# ---------------------------------------------------------------------------- markdown
def _fmt(x: float | None, scale: float = 1.0, signed: bool = False) -> str:
    if x is None:
        return "n/a"
    v = round(x * scale, 2) + 0.0  # + 0.0 turns -0.0 into 0.0: no "-0.00" in the table
    return f"{v:+.2f}" if signed else f"{v:.2f}"


def _cell(stat: Mapping[str, Any] | None, col: Column, bold: bool, signed: bool = False) -> str:
    if not stat or stat.get("mean") is None:
        return "n/a"
    lo, hi = stat["ci95"]
    mean = _fmt(stat["mean"], col.scale, signed)
    return (f"**{mean}**" if bold else mean) + f" [{_fmt(lo, col.scale, signed)}, " \
        f"{_fmt(hi, col.scale, signed)}]"


def _best(entries: Sequence[Mapping[str, Any]], col: Column) -> float | None:
    means = [e["metrics"][col.name]["mean"] for e in entries
             if col.name in e["metrics"] and e["metrics"][col.name]["mean"] is not None]
    if not means or col.better is None:
        return None
    return min(means) if col.better == "lower" else max(means)


def render_markdown(doc: Mapping[str, Any], columns: Sequence[Column] = TABLE_III) -> str:
    """The leaderboard as Markdown: per scenario one row per policy, then paired differences."""
    cfg = doc["config"]
    seeds = cfg.get("seeds", [])
    commit = (doc.get("git_commit") or "unknown")[:10]
    lines = ["# merge-marl leaderboard", "",
             f"`{doc['benchmark']}` · merge-marl {doc['version']} · commit {commit} · "
             f"{len(seeds)} paired seeds per policy · {doc['machine']['cpu']} "
             f"({doc['machine']['cores']} cores) · {doc['created']}", "",
             "Cells: mean [95% bootstrap CI] over the completed episodes; best mean per column "
             "in **bold** (jerks are the MVs', terminal speed is the rearmost MV's).", ""]
    arrows = {"lower": "↓", "higher": "↑"}
    table_columns = columns
    for sc in cfg["scenarios"]:
        columns = columns_for(sc, table_columns)
        header = "| Policy | " + " | ".join(f"{c.label} {arrows.get(c.better, '')}".rstrip()
                                             for c in columns) \
            + " | Episodes | Errors |"
        rule = "|---|" + "---|" * (len(columns) + 2)
        entries = [e for e in doc["rows"] if e["scenario"] == sc]
        lines += [f"## {sc}", "", header, rule]
        best = {c.name: _best(entries, c) for c in columns}
        for e in entries:
            cells = []
            for c in columns:
                st = e["metrics"].get(c.name)
                bold = (st is not None and st["mean"] is not None and best[c.name] is not None
                        and st["mean"] == best[c.name])
                cells.append(_cell(st, c, bold))
            lines.append(f"| {e['policy']} | " + " | ".join(cells) +
                         f" | {e['episodes']} | {e['errors']} |")
        failed = [e for e in entries if e["errors"]]
        if failed:
            lines.append("")
            for e in failed:
                msg = str(e["first_error"]).replace("|", "\\|").replace("\n", " ")[:300]
                lines.append(f"- **{e['policy']}**: {e['errors']} episode(s) failed; "
                             f"first error: `{msg}`")
        paired = [d for d in doc["paired_differences"] if d["scenario"] == sc]
        if paired:
            ref = paired[0]["reference"]
            lines += ["", f"Paired differences versus **{ref}** (policy - {ref} on the same "
                      "seeds; mean [95% CI]):", "",
                      "| Policy | " + " | ".join(c.label for c in columns) + " | Pairs |",
                      "|---|" + "---|" * (len(columns) + 1)]
            for d in paired:
                cells = [_cell(d["metrics"].get(c.name), c, False, signed=True) for c in columns]
                n = max((m["n"] for m in d["metrics"].values()), default=0)
                lines.append(f"| {d['policy']} | " + " | ".join(cells) + f" | {n} |")
        reading = [r for r in doc.get("table_iii_reading", []) if r["scenario"] == sc]
        if reading:
            lines += ["", "The paper's Table III as its numbers read (its max jerk is the max over "
                      "episodes of each episode's mean MV jerk; means over episodes otherwise):",
                      "", "| Policy | " + " | ".join(c.label for c in TABLE_III_READING) + " |",
                      "|---|" + "---|" * len(TABLE_III_READING)]
            for r in reading:
                cells = [_fmt(r["metrics"][c.name], c.scale) for c in TABLE_III_READING]
                lines.append(f"| {r['policy']} | " + " | ".join(cells) + " |")
        lines.append("")
    if doc.get("rliable"):
        lines += [*rliable_markdown(doc["rliable"]), ""]
    return "\n".join(lines)


def _interval_cell(value: float | None, ci: Sequence[float | None], scale: float = 1.0) -> str:
    """``value [lo, hi]``; ``[not enough seeds]`` for a CI that is null though the value is
    not (no scenario has two seeds); ``n/a`` without a value."""
    if value is None:
        return "n/a"
    if ci[0] is None:
        return f"{_fmt(value, scale)} [not enough seeds]"
    return f"{_fmt(value, scale)} [{_fmt(ci[0], scale)}, {_fmt(ci[1], scale)}]"


def rliable_markdown(section: Mapping[str, Any]) -> list[str]:
    """The Markdown lines of the ``"rliable"`` section: the IQM table (one row per policy, one
    column per headline metric) and a probability-of-improvement matrix per metric."""
    arrows = {"lower": "↓", "higher": "↑"}
    metrics, policies = section["metrics"], section["policies"]
    method = section["method"]
    scale = {m["name"]: getattr(directed_columns().get(m["name"]), "scale", 1.0)
             for m in metrics}
    lines = ["## rliable aggregates over every scenario and seed", "",
             f"Pooled over the scenarios (tasks) and seeds (runs) of the completed episodes "
             f"(Agarwal et al. 2021, `rliable`; definitions in docs/leaderboard.md): the "
             f"interquartile mean (IQM, the mean of the middle 50% of the scores) [95% "
             f"stratified bootstrap CI: seeds resampled within each scenario, "
             f"{method['n_boot']} resamples, seed {method['seed']}]. Scores are in the "
             f"metric's unit, not normalized; NaN scores are left out (a cell's `n=` says how "
             f"many remained when fewer than the policy's).", ""]
    if not metrics:
        return [*lines, "No headline metric."]
    lines += ["| Policy | " + " | ".join(f"{m['label']} {arrows[m['better']]}" for m in metrics)
              + " | Scores |", "|---|" + "---|" * (len(metrics) + 1)]
    by_key = {(e["policy"], e["metric"]): e for e in section["iqm"]}
    for p in policies:
        entries = [by_key[p, m["name"]] for m in metrics]
        most = max(e["runs"] for e in entries)
        cells = [_interval_cell(e["iqm"], e["ci95"], scale[e["metric"]])
                 + (f" (n={e['runs']})" if e["runs"] < most else "") for e in entries]
        lines.append(f"| {p} | " + " | ".join(cells) + f" | {most} |")
    lines.append("")
    if len(policies) < 2:
        return [*lines, "Probability of improvement: needs two policies or more."]
    lines += ["Probability of improvement P(row better than column): per scenario the "
              "Mann-Whitney U statistic of the row's seeds over the column's (a tie counts a "
              "half) over the number of pairs, averaged over the scenarios; better is lower "
              "for ↓, higher for ↑; 0.5 is a tie [95% stratified bootstrap CI]. It compares "
              "the distributions of the two policies' scores, unpaired; the paired "
              "differences are above."]
    poi = {(e["metric"], e["x"], e["y"]): e for e in section["probability_of_improvement"]}
    for m in metrics:
        lines += ["", f"**{m['label']} {arrows[m['better']]}**", "",
                  "| P(row better than column) | " + " | ".join(policies) + " |",
                  "|---|" + "---|" * len(policies)]
        for x in policies:
            cells = ["–" if x == y else _interval_cell(poi[m["name"], x, y]["probability"],
                                                       poi[m["name"], x, y]["ci95"])
                     for y in policies]
            lines.append(f"| {x} | " + " | ".join(cells) + " |")
    lines += ["", "Performance profiles (the fraction of scores better than each threshold) "
              "are under `rliable` in `leaderboard.json` and, with the figures, in "
              "`figures/performance_profiles.png`."]
    return lines


# ---------------------------------------------------------------------------- figures
def bar_charts(doc: Mapping[str, Any], out_dir: Path,
               columns: Sequence[Column] = TABLE_III) -> list[Path]:
    """One PNG per column (:func:`draw_bar_chart`), ``out_dir / f"{column.name}.png"``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in columns:
        fig = draw_bar_chart(doc, c)
        path = out_dir / f"{c.name}.png"
        with atomic_path(path, keep_suffix=True) as tmp:
            fig.savefig(tmp)
        paths.append(path)
    return paths


def draw_bar_chart(doc: Mapping[str, Any], column: Column):
    """A matplotlib ``Figure`` of one column: the mean per policy (bars grouped by scenario, in
    the column's display unit, ``mean * column.scale``) with 95% CI error bars; a policy whose
    value is null (NaN in every episode) gets no bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    c = column
    policies = list(dict.fromkeys(e["policy"] for e in doc["rows"]))
    scenarios = list(dict.fromkeys(e["scenario"] for e in doc["rows"]))
    width = 0.8 / max(1, len(scenarios))
    fig = Figure(figsize=(1.2 + 1.1 * len(policies), 3.2), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for j, sc in enumerate(scenarios):
        xs, means, err = [], [], [[], []]
        for i, p in enumerate(policies):
            e = next(e for e in doc["rows"] if e["policy"] == p and e["scenario"] == sc)
            st = e["metrics"].get(c.name)
            if not st or st["mean"] is None:
                continue
            m = st["mean"] * c.scale
            xs.append(i + (j - (len(scenarios) - 1) / 2) * width)
            means.append(m)
            err[0].append(max(0.0, m - st["ci95"][0] * c.scale))
            err[1].append(max(0.0, st["ci95"][1] * c.scale - m))
        ax.bar(xs, means, width=width * 0.9, yerr=err, capsize=3, label=sc)
    ax.set_xticks(range(len(policies)), policies)
    ax.set_ylabel(c.label)
    ax.set_title(f"{c.label} ({'lower' if c.better == 'lower' else 'higher'} is better; "
                 "95% CI)", fontsize=9)
    if len(scenarios) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


PROFILE_FIGURE = "performance_profiles.png"


def performance_profile_chart(doc: Mapping[str, Any], out_dir: Path) -> Path | None:
    """``out_dir / "performance_profiles.png"`` (:func:`draw_performance_profiles`); ``None``
    when the document has no rliable metric."""
    section = doc.get("rliable") or {}
    if not section.get("performance_profiles"):
        return None
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = draw_performance_profiles(section)
    path = out_dir / PROFILE_FIGURE
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp)
    return path


def draw_performance_profiles(section: Mapping[str, Any]):
    """A matplotlib ``Figure``, one panel per headline metric: each policy's performance
    profile (the fraction of its pooled scenario x seed scores better than tau; tau in the
    column's display unit, ``tau * column.scale``) with its 95% stratified bootstrap band when
    it has one."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    profiles = section["performance_profiles"]
    labels = {m["name"]: m["label"] for m in section["metrics"]}
    columns = directed_columns()
    fig = Figure(figsize=(0.4 + 3.8 * len(profiles), 3.2), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(profiles), squeeze=False)[0]
    for ax, prof in zip(axes, profiles, strict=True):
        scale = columns[prof["metric"]].scale if prof["metric"] in columns else 1.0
        taus = [t * scale for t in prof["tau"]]  # in the column's display unit
        for e in prof["policies"]:
            if not taus or e["runs"] == 0:
                continue
            (line,) = ax.plot(taus, e["fraction"], label=e["policy"])
            if e["ci95_lower"] is not None:
                ax.fill_between(taus, e["ci95_lower"], e["ci95_upper"], alpha=0.2,
                                color=line.get_color(), linewidth=0)
        if not taus:
            ax.text(0.5, 0.5, "no scores", ha="center", va="center", transform=ax.transAxes)
        op = "<" if prof["better"] == "lower" else ">"
        ax.set_xlabel(f"tau, {labels.get(prof['metric'], prof['metric'])}", fontsize=9)
        ax.set_ylabel(f"fraction of scores {op} tau")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{prof['metric']} ({prof['better']} is better)", fontsize=9)
        if any(e["runs"] for e in prof["policies"]):
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def episode_figures(policies: Sequence[str], scenarios: Sequence[str], seed: int,
                    out_dir: Path, overrides: Mapping[str, Any] | None = None,
                    mv_policy: str = "idm", drawn: Mapping[tuple[str, str], str] | None = None
                    ) -> tuple[list[Path], list[str]]:
    """The episode figure (:func:`merge_marl.eval.plotting.episode_figure`) of ``seed`` for
    each policy x scenario: the one the sweep's worker drew (``drawn[(policy, scenario)]``,
    base64 PNG, :func:`merge_marl.eval.runner.run_task_drawing`), else ``seed`` re-run here
    (deterministic; no counterfactual, the figure does not read it). Returns the paths and the
    failures' messages."""
    import base64

    from merge_marl.eval.plotting import episode_figure
    from merge_marl.eval.runner import episode_for

    out_dir.mkdir(parents=True, exist_ok=True)
    paths, failures = [], []
    drawn = drawn or {}
    for p in policies:
        for sc in scenarios:
            name = f"episode_{p}_{Path(sc).stem}_seed{seed}.png"
            try:
                if (p, sc) in drawn:
                    write_atomic(out_dir / name, base64.b64decode(drawn[(p, sc)]))
                else:
                    ep = episode_for(p, sc, seed, mv_policy, overrides, counterfactual=False)
                    episode_figure(ep.trajectory, out_dir / name)  # written atomically
                paths.append(out_dir / name)
            except Exception as exc:  # reported by the caller, never silent
                failures.append(f"{p} on {sc} seed {seed}: {type(exc).__name__}: {exc}")
    return paths, failures


# ---------------------------------------------------------------------------- all outputs
def write_episodes(df: Any, path: Path) -> Path:
    """``df`` to Parquet, atomically."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return path


def write_outputs(rows: Sequence[Mapping[str, Any]], out_dir: str | Path,
                  policies: Sequence[str], scenarios: Sequence[str],
                  config: Mapping[str, Any], figures: bool = True) -> dict[str, Any]:
    """Write every output of a leaderboard sweep into ``out_dir``; returns the JSON document
    and ``"paths"``/``"figure_failures"`` for the caller to report."""
    from merge_marl.eval.runner import rows_to_frame, take_figures

    seed0 = min(config["seeds"])
    drawn, rows = take_figures(rows)  # drawn for seed0 only (run_task_drawing)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_episodes(rows_to_frame(rows), out / "episodes.parquet")
    doc = build_json(rows, policies, scenarios, config)
    write_atomic(out / "leaderboard.json",
                 (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())
    md = render_markdown(doc)
    write_atomic(out / "leaderboard.md", md.encode())
    paths = [out / "episodes.parquet", out / "leaderboard.json", out / "leaderboard.md"]
    failures: list[str] = []
    if figures:
        paths += bar_charts(doc, out / "figures")
        profile = performance_profile_chart(doc, out / "figures")
        paths += [profile] if profile else []
        figs, failures = episode_figures(policies, scenarios, seed0, out / "figures",
                                         config.get("overrides"), config.get("mv_policy", "idm"),
                                         drawn)
        paths += figs
    return {"doc": doc, "markdown": md, "paths": paths, "figure_failures": failures}


__all__ = ["BENCHMARK_ID", "RLIABLE_METRICS", "TABLE_III", "TIMING_COLUMNS", "TRAFFIC_COLUMNS",
           "Column", "build_json", "render_markdown", "rliable_section",
           "summarize_rows", "write_outputs"]
