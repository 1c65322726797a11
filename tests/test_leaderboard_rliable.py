"""The leaderboard's rliable aggregates (issue 24, item 5): IQM, probability of improvement and
performance profiles with stratified bootstrap CIs (merge_marl.eval.rliable_stats), against
hand-computed values and against rliable's own functions on small tables; and their JSON,
Markdown and figure in the leaderboard, beside the old parts unchanged."""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import json
import sys
import types

import numpy as np
import pytest

from merge_marl.eval import leaderboard as lb
from merge_marl.eval import rliable_stats as rs


# ---------------------------------------------------------------------------- rliable itself
def _rliable_library():
    """``rliable.library`` (skip without rliable). rliable 1.2.0 pins ``arch<8``, and arch 7's
    package ``__init__`` (its ARCH models, not the bootstrap) fails to import under pandas 3
    (``deprecate_kwarg`` changed signature; statsmodels/statsmodels#9614 is the same break):
    then ``arch.bootstrap``, which rliable uses, is loaded without that ``__init__``."""
    pytest.importorskip("rliable")
    try:
        return importlib.import_module("rliable.library")
    except TypeError:
        pass
    for name in [m for m in sys.modules if m == "arch" or m.startswith(("arch.", "rliable."))]:
        del sys.modules[name]
    spec = importlib.util.find_spec("arch")
    stub = types.ModuleType("arch")
    stub.__path__ = list(spec.submodule_search_locations)
    sys.modules["arch"] = stub
    try:
        return importlib.import_module("rliable.library")
    except Exception as exc:  # pragma: no cover - depends on the installed arch
        pytest.skip(f"rliable.library does not import here: {type(exc).__name__}: {exc}")
    finally:
        if sys.modules.get("arch") is stub:
            del sys.modules["arch"]  # the loaded arch.bootstrap stays; `import arch` is as before


@contextlib.contextmanager
def _global_seed(seed: int):
    """rliable's bootstraps draw from NumPy's legacy global RNG (``np.random.choice``): seed
    it for the block, and put its state back after."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _rliable_draws(seed: int, reps: int, *shapes: tuple[int, int]) -> list[list[np.ndarray]]:
    """The run indices rliable's bootstraps draw after ``np.random.seed(seed)``: per
    replicate, for each score matrix in turn, ``np.random.choice(runs, (runs, tasks))``
    (StratifiedBootstrap and StratifiedIndependentBootstrap call the global RNG); returned
    per matrix as :func:`merge_marl.eval.rliable_stats.stratified_draws` lays them out, one
    ``(reps, runs)`` array per task."""
    rng = np.random.RandomState(seed)
    drawn: list[list[np.ndarray]] = [[] for _ in shapes]
    for _ in range(reps):
        for i, shape in enumerate(shapes):
            drawn[i].append(rng.choice(shape[0], shape, replace=True))
    stacked = [np.stack(d) for d in drawn]  # (reps, runs, tasks)
    return [[s[:, :, m] for m in range(s.shape[2])] for s in stacked]


#: A small table: 5 runs x 3 tasks and 4 runs x 3 tasks, with ties within and across policies.
X = np.array([[0.3, 1.0, 2.0], [0.5, 1.0, 2.5], [0.1, 1.5, 2.0], [0.9, 0.5, 3.0],
              [0.5, 1.2, 1.0]])
Y = np.array([[0.4, 1.0, 2.0], [0.5, 0.8, 2.2], [0.2, 1.5, 2.9], [0.6, 1.1, 2.0]])


# ---------------------------------------------------------------------------- by hand
def test_iqm_of_known_numbers():
    # 8 scores: 2 cut from each end, the mean of 3, 4, 5, 6 (the outlier 100 is trimmed)
    assert rs.iqm(np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 100.0]])) == 4.5
    # 6 scores (int(0.25 * 6) = 1 cut each end): mean of 2, 3, 4, 5; as ragged tasks too
    assert rs.iqm([[6.0, 1.0, 3.0], [2.0, 4.0, 5.0]]) == 3.5
    # NaN left out of its task only: 7 scores, 1 cut each end -> mean of 2..6
    assert rs.iqm([[1.0, 2.0, np.nan, 3.0], [4.0, 5.0, 6.0, 7.0]]) == 4.0
    assert np.isnan(rs.iqm([[np.nan], []]))


def test_probability_of_improvement_by_hand():
    x, y = np.array([[1.0], [2.0], [3.0]]), np.array([[2.0], [2.0], [0.0]])
    # pairs with x > y: 1 (from 1), 1 + two ties (from 2), 3 (from 3): (1 + 2 + 3) / 9
    assert rs.probability_of_improvement(x, y) == pytest.approx(6 / 9, abs=1e-15)
    # lower is better: x < y counts: 2 (from 1), two ties (from 2), 0 (from 3): 3 / 9
    assert rs.probability_of_improvement(x, y, "lower") == pytest.approx(3 / 9, abs=1e-15)
    assert rs.probability_of_improvement(x, x) == 0.5
    # two tasks are averaged; a task where one policy has no score is left out
    x2, y2 = [[1.0, 2.0, 3.0], [5.0]], [[2.0, 2.0, 0.0], [1.0]]
    assert rs.probability_of_improvement(x2, y2) == pytest.approx((6 / 9 + 1) / 2)
    assert rs.probability_of_improvement([[1.0, 2.0, 3.0], [5.0]],
                                         [[2.0, 2.0, 0.0], [np.nan]]) == pytest.approx(6 / 9)
    assert np.isnan(rs.probability_of_improvement([[1.0]], [[np.nan]]))


def test_performance_profile_by_hand():
    scores = np.array([[1.0, 3.0], [2.0, 4.0]])
    taus = [0.0, 2.0, 5.0]
    assert rs.performance_profile(scores, taus).tolist() == [1.0, 0.5, 0.0]  # > tau
    assert rs.performance_profile(scores, taus, "lower").tolist() == [0.0, 0.25, 1.0]  # < tau
    grid = rs.tau_grid(scores)
    assert grid[0] == pytest.approx(1.0 - 0.15) and grid[-1] == pytest.approx(4.0 + 0.15)
    assert len(grid) == rs.N_TAU and rs.tau_grid([[2.0, 2.0]])[[0, -1]] == pytest.approx(
        [1.95, 2.05])


def test_the_bootstrap_resamples_within_each_task_and_is_seeded():
    # one task all 0, one all 10: every stratified resample keeps two of each, IQM always 5
    # (a bootstrap pooling the tasks would draw e.g. four zeros)
    st = rs.iqm_interval([[0.0, 0.0], [10.0, 10.0]], n_boot=200)
    assert st["iqm"] == 5.0 and st["ci95"] == (5.0, 5.0)
    a = rs.iqm_interval(X, n_boot=300, seed=1)
    assert a == rs.iqm_interval(X, n_boot=300, seed=1)
    assert a["ci95"] != rs.iqm_interval(X, n_boot=300, seed=2)["ci95"]
    lo, hi = a["ci95"]
    assert lo < a["iqm"] < hi and (a["runs"], a["tasks"]) == (15, 3)
    # one seed per task: nothing to resample, no CI
    assert rs.iqm_interval([[1.0], [2.0]])["ci95"] is None
    assert rs.poi_interval([[1.0]], [[2.0]])["ci95"] is None
    assert rs.profile_interval([[1.0]], [0.0, 2.0])["ci95_lower"] is None


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="'sideways'"):
        rs.probability_of_improvement(X, Y, "sideways")
    with pytest.raises(ValueError, match="3 and 2 tasks"):
        rs.probability_of_improvement(X, Y[:, :2])
    with pytest.raises(ValueError, match="no_such_metric"):
        lb.build_json(ROWS, ["a", "b"], ["S1", "S2"], CONFIG,
                      rliable_metrics=("mean_jerk_mv", "no_such_metric"))
    with pytest.raises(ValueError, match="lane_changes_per_vkm"):  # a column without direction
        lb.rliable_section(ROWS, ["a"], ["S1"], ("lane_changes_per_vkm",))


# ---------------------------------------------------------------------------- against rliable
def test_point_estimates_equal_rliables():
    metrics = pytest.importorskip("rliable.metrics")
    assert rs.iqm(X) == pytest.approx(metrics.aggregate_iqm(X), abs=1e-12)
    assert rs.iqm(Y) == pytest.approx(metrics.aggregate_iqm(Y), abs=1e-12)
    for a, b in ((X, Y), (Y, X), (X, X)):
        assert rs.probability_of_improvement(a, b) == pytest.approx(
            metrics.probability_of_improvement(a, b), abs=1e-12)
        # lower is better: rliable's probability of the negated scores
        assert rs.probability_of_improvement(a, b, "lower") == pytest.approx(
            metrics.probability_of_improvement(-a, -b), abs=1e-12)


def test_cis_equal_rliables_on_its_own_draws():
    """Fed the very indices rliable's StratifiedBootstrap draws, the replicates and the
    percentile CIs are rliable's (get_interval_estimates, create_performance_profile)."""
    library = _rliable_library()
    from rliable import metrics

    reps = 200
    with _global_seed(7):
        point, ci = library.get_interval_estimates(
            {"x": X}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps)
    (draws,) = _rliable_draws(7, reps, X.shape)
    lo, hi = rs.percentile_ci(rs.iqm_replicates(rs.as_tasks(X), draws))
    assert (lo, hi) == pytest.approx(tuple(ci["x"][:, 0]), abs=1e-12)
    assert rs.iqm(X) == pytest.approx(point["x"][0], abs=1e-12)

    with _global_seed(11):
        point, ci = library.get_interval_estimates(
            {"xy": [X, Y]}, metrics.probability_of_improvement, reps=reps)
    dx, dy = _rliable_draws(11, reps, X.shape, Y.shape)
    lo, hi = rs.percentile_ci(rs.poi_replicates(rs.as_tasks(X), rs.as_tasks(Y), dx, dy))
    assert (lo, hi) == pytest.approx(tuple(ci["xy"].ravel()), abs=1e-12)

    # lower is better: rliable's profile of the negated scores at -tau
    taus = rs.tau_grid(np.concatenate([X.ravel(), Y.ravel()]), n=11)
    with _global_seed(5):
        profile, pci = library.create_performance_profile({"x": -X}, -taus, reps=reps)
    (draws,) = _rliable_draws(5, reps, X.shape)
    assert rs.performance_profile(X, taus, "lower") == pytest.approx(profile["x"], abs=1e-12)
    lo, hi = rs.percentile_ci(rs.profile_replicates(rs.as_tasks(X), taus, draws, "lower"))
    assert lo == pytest.approx(pci["x"][0], abs=1e-12)
    assert hi == pytest.approx(pci["x"][1], abs=1e-12)


def test_cis_on_our_seeded_draws_agree_with_rliables():
    """With independent draws (ours from default_rng(0), rliable's from its global RNG), 4000
    resamples each: the CI bounds agree to within a tenth of the CI's width (the Monte Carlo
    error of a 2.5% bound at 4000 resamples is about 1% of the width)."""
    library = _rliable_library()
    from rliable import metrics

    reps = 4000
    with _global_seed(3):
        _, ci = library.get_interval_estimates(
            {"x": X}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps)
    mine = rs.iqm_interval(X, n_boot=reps)["ci95"]
    width = mine[1] - mine[0]
    assert np.abs(np.asarray(mine) - ci["x"][:, 0]).max() < 0.1 * width
    taus = np.array([0.5, 1.0, 2.0])
    with _global_seed(4):
        _, pci = library.create_performance_profile({"y": Y}, taus, reps=reps)
    st = rs.profile_interval(Y, taus, n_boot=reps)
    assert np.abs(st["ci95_lower"] - pci["y"][0]).max() <= 0.1
    assert np.abs(st["ci95_upper"] - pci["y"][1]).max() <= 0.1


# ---------------------------------------------------------------------------- the leaderboard
def _row(policy, scenario, seed, jerk, tet, brakes, error=""):
    r = {"policy": policy, "scenario": scenario, "seed": seed, "error": error, "wall_s": 0.1}
    if not error:
        r.update(mean_jerk_mv=jerk, max_jerk_mv=2 * jerk, terminal_speed_tail=10.0 - jerk,
                 mean_ttc=5.0, collision=False, ttc_exposure=tet, mv_hard_brakes=brakes,
                 merge_induced_hard_brakes=brakes)
    return r


#: 3 policies x 2 scenarios x 4 seeds: the score matrices are X-like 4 x 2 tables; policy c
#: has a NaN jerk (S2, seed 3) and an error (S1, seed 2).
JERK = {"a": [[0.2, 0.4, 0.6, 0.3], [0.5, 0.5, 0.9, 0.1]],
        "b": [[0.3, 0.3, 0.2, 0.4], [0.6, 0.2, 0.4, 0.4]],
        "c": [[0.9, 0.8, 0.0, 0.7], [0.6, 0.7, 0.5, np.nan]]}
ROWS = [_row(p, sc, s, JERK[p][j][s], 0.1 * s + j, (s + j) % 3,
             error="RuntimeError: boom" if (p, sc, s) == ("c", "S1", 2) else "")
        for p in JERK for j, sc in enumerate(("S1", "S2")) for s in range(4)]
CONFIG = {"policies": ["a", "b", "c"], "scenarios": ["S1", "S2"], "seeds": [0, 1, 2, 3],
          "overrides": {}, "mv_policy": "idm"}


def _matrix(policy: str) -> np.ndarray:
    return np.array(JERK[policy]).T  # (seeds, scenarios)


def test_the_section_matches_rliable_on_the_score_matrices():
    metrics = pytest.importorskip("rliable.metrics")
    section = lb.rliable_section(ROWS, ["a", "b", "c"], ["S1", "S2"])
    assert [m["name"] for m in section["metrics"]] == list(lb.RLIABLE_METRICS)
    iqm = {(e["policy"], e["metric"]): e for e in section["iqm"]}
    for p in ("a", "b"):
        e = iqm[p, "mean_jerk_mv"]
        assert e["iqm"] == pytest.approx(metrics.aggregate_iqm(_matrix(p)), abs=1e-12)
        assert (e["runs"], e["tasks"]) == (8, 2)
    # c: the error row and the NaN leave 6 scores (0.9 0.8 0.7 | 0.6 0.7 0.5), 1 cut each end
    assert iqm["c", "mean_jerk_mv"]["iqm"] == pytest.approx((0.8 + 0.7 + 0.6 + 0.7) / 4)
    assert iqm["c", "mean_jerk_mv"]["runs"] == 6
    poi = {(e["metric"], e["x"], e["y"]): e for e in section["probability_of_improvement"]}
    ab = poi["mean_jerk_mv", "a", "b"]
    # lower jerk is better: rliable's P(-a > -b)
    assert ab["probability"] == pytest.approx(
        metrics.probability_of_improvement(-_matrix("a"), -_matrix("b")), abs=1e-12)
    ba = poi["mean_jerk_mv", "b", "a"]
    assert ba["probability"] == pytest.approx(1 - ab["probability"], abs=1e-12)
    assert ba["ci95"] == pytest.approx([1 - ab["ci95"][1], 1 - ab["ci95"][0]], abs=1e-12)
    assert len(section["probability_of_improvement"]) == 3 * 2 * len(lb.RLIABLE_METRICS)
    (prof,) = [p for p in section["performance_profiles"] if p["metric"] == "mean_jerk_mv"]
    assert prof["better"] == "lower" and len(prof["tau"]) == rs.N_TAU
    a = prof["policies"][0]
    assert a["fraction"] == pytest.approx(
        rs.performance_profile(_matrix("a"), prof["tau"], "lower").tolist())
    assert all(lo <= f <= hi for lo, f, hi in zip(a["ci95_lower"], a["fraction"],
                                                  a["ci95_upper"], strict=True))
    assert section == lb.rliable_section(ROWS, ["a", "b", "c"], ["S1", "S2"])  # seeded
    json.dumps(section, allow_nan=False)


def test_json_and_markdown_add_the_section_and_keep_the_old_parts():
    doc = lb.build_json(ROWS, ["a", "b", "c"], ["S1", "S2"], CONFIG)
    old = {k: v for k, v in doc.items() if k != "rliable"}
    assert list(doc)[-1] == "rliable" and list(old) == list(doc)[:-1]
    policies, scenarios = ["a", "b", "c"], ["S1", "S2"]
    assert old["rows"] == lb.summarize_rows(ROWS, policies, scenarios)
    assert old["paired_differences"] == lb.paired_rows(ROWS, policies, scenarios)
    assert old["table_iii_reading"] == lb.table_iii_reading(ROWS, policies, scenarios)
    md, md_old = lb.render_markdown(doc), lb.render_markdown(old)
    assert md.startswith(md_old)  # every old line as it was; only lines after it are new
    new = md[len(md_old):]
    assert "## rliable aggregates over every scenario and seed" in new
    lines = new.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| Policy | Mean jerk"))
    assert lines[start] == ("| Policy | Mean jerk (m/s^3) ↓ | TET (s) ↓ | Merge-induced hard "
                            "brakes (events) ↓ | Scores |")
    body = lines[start + 2:start + 5]
    assert [r.split("|")[1].strip() for r in body] == policies
    iqm_a = next(e for e in doc["rliable"]["iqm"]
                 if (e["policy"], e["metric"]) == ("a", "mean_jerk_mv"))
    assert body[0].split("|")[2].strip() == (f"{iqm_a['iqm']:.2f} [{iqm_a['ci95'][0]:.2f}, "
                                             f"{iqm_a['ci95'][1]:.2f}]")
    assert "(n=6)" in body[2] and body[2].endswith("| 7 |")  # c: one error, one NaN
    assert "| P(row better than column) | a | b | c |" in new and new.count("| a | – |") == 3
    json.dumps(doc, allow_nan=False)


def test_one_policy_and_one_seed_still_render(tmp_path):
    rows = [r for r in ROWS if r["policy"] == "a" and r["seed"] == 0]
    doc = lb.build_json(rows, ["a"], ["S1", "S2"], {**CONFIG, "policies": ["a"], "seeds": [0]})
    section = doc["rliable"]
    assert all(e["ci95"] == [None, None] for e in section["iqm"])
    assert section["probability_of_improvement"] == []
    md = lb.render_markdown(doc)
    assert "[not enough seeds]" in md and "needs two policies or more" in md
    path = lb.performance_profile_chart(doc, tmp_path)
    assert path is not None and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_profile_figure_draws_the_json_profiles(tmp_path):
    doc = lb.build_json(ROWS, ["a", "b", "c"], ["S1", "S2"], CONFIG)
    path = lb.performance_profile_chart(doc, tmp_path)
    assert path == tmp_path / "performance_profiles.png" and path.read_bytes()[:4] == b"\x89PNG"
    fig = lb.draw_performance_profiles(doc["rliable"])
    assert len(fig.axes) == len(lb.RLIABLE_METRICS)
    for ax, prof in zip(fig.axes, doc["rliable"]["performance_profiles"], strict=True):
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == ["a", "b", "c"]
        for ln, e in zip(lines, prof["policies"], strict=True):
            assert ln.get_xdata() == pytest.approx(prof["tau"])
            assert ln.get_ydata() == pytest.approx(e["fraction"])
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())
