"""The rliable aggregates of a leaderboard (Agarwal et al., "Deep RL at the Edge of the Statistical
Precipice", NeurIPS 2021, and its library ``rliable``), in NumPy.

A policy's *scores* on one metric are the rliable "runs x tasks" matrix: runs are the seeds,
tasks the scenarios. Each task keeps only its finite values (a NaN, a metric undefined in an
episode, and an episode that raised are left out of that scenario's column only), so a task is a
1-D array and the tasks may differ in length (``Tasks``); with no NaN this is exactly rliable's
matrix, and every function here equals rliable's on it (tests/test_leaderboard_rliable.py).

* **IQM** (:func:`iqm`): the interquartile mean, ``scipy.stats.trim_mean(scores, 0.25,
  axis=None)`` as ``rliable.metrics.aggregate_iqm``: the pooled ``N`` scores of every run and
  task sorted, ``N // 4`` cut from each end, the mean of the rest (the middle 50% when ``N`` is a
  multiple of 4). In the metric's unit; it has no direction.
* **Probability of improvement** (:func:`probability_of_improvement`), as
  ``rliable.metrics.probability_of_improvement``: per task, the Mann-Whitney U statistic of X's
  runs over Y's divided by ``n_x * n_y``, i.e. ``P(X > Y) + P(X = Y) / 2`` for a run of each drawn
  at random, averaged over the tasks where both have a score. "Better" follows the metric's
  direction: for a lower-is-better metric it is ``P(X < Y) + P(X = Y) / 2`` (rliable's function of
  the negated scores). A number in [0, 1]; 0.5 is a tie.
* **Performance profile** (:func:`performance_profile`), as
  ``rliable.library.create_performance_profile`` (its score distribution): the fraction of the
  pooled runs x tasks scores better than ``tau``, on a grid of ``tau``: ``score > tau`` for a
  higher-is-better metric, ``score < tau`` for a lower-is-better one (rliable's profile of the
  negated scores at ``-tau``).
* **CIs** (:func:`iqm_interval`, :func:`poi_interval`, :func:`profile_interval`): percentile
  bootstraps of rliable's StratifiedBootstrap: every resample redraws each task's runs with
  replacement within that task (``n_m`` draws from its ``n_m`` scores), the tasks independently
  and, for a probability of improvement, X's and Y's runs independently
  (``StratifiedIndependentBootstrap``); the interval is ``numpy.percentile`` of the ``n_boot``
  replicates at ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` (linear interpolation, as
  ``arch``'s ``conf_int(method="percentile")``). The draws come from
  ``numpy.random.default_rng(seed)``, afresh for every statistic, so the same scores and seed
  give the same interval on every run, whatever else is computed. A CI is ``None`` when no task
  has two scores (one seed: every resample is the data itself).

``scipy.stats.bootstrap`` resamples several samples independently too, but refuses a sample of
one value (a one-seed leaderboard) and draws its own indices; here the replicates are functions
of explicit draws (:func:`stratified_draws`), so the tests feed rliable's own draws through them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from merge_marl.eval.aggregate import CONFIDENCE, N_BOOT, json_number, percentile_interval

#: The seed of every rliable CI; resamples and confidence are the leaderboard's own
#: (merge_marl.eval.aggregate.N_BOOT, CONFIDENCE; rliable's defaults are 50000 resamples for
#: intervals, 2000 for profiles).
SEED = 0
#: Points of a performance profile's tau grid.
N_TAU = 51
BETTER = ("lower", "higher")

#: A policy's scores on one metric: one 1-D float array of finite values per task (scenario).
Tasks = tuple[np.ndarray, ...]


# ---------------------------------------------------------------------------- scores
def as_tasks(scores: Any) -> Tasks:
    """``scores`` as :data:`Tasks`: a 2-D ``(runs, tasks)`` array (rliable's layout) becomes its
    columns, a 1-D array one task, a sequence of 1-D arrays one task each; NaN and infinite
    values are left out."""
    if isinstance(scores, np.ndarray) and scores.ndim > 2:
        raise ValueError(f"scores must be a (runs, tasks) matrix, got shape {scores.shape}")
    if isinstance(scores, np.ndarray) and scores.ndim == 2:
        cols: Sequence[Any] = [scores[:, m] for m in range(scores.shape[1])]
    elif isinstance(scores, np.ndarray):
        cols = [scores]  # 1-D: the runs of one task
    else:
        cols = list(scores)
    out = []
    for c in cols:
        x = np.asarray(c, dtype=float).reshape(-1)
        out.append(x[np.isfinite(x)])
    return tuple(out)


def check_better(better: str) -> str:
    """``better`` itself if it is ``"lower"`` or ``"higher"``; else a ``ValueError``."""
    if better not in BETTER:
        raise ValueError(f"better must be one of {BETTER}, got {better!r}")
    return better


def task_scores(rows: Sequence[Mapping[str, Any]], policy: str, metric: str,
                scenarios: Sequence[str]) -> Tasks:
    """The scores of ``policy`` on the aggregated ``metric`` (``collision`` -> ``collision_rate``,
    :func:`merge_marl.eval.aggregate.episode_values`), one task per scenario in ``scenarios``
    order, each in seed order: the completed episodes' finite values."""
    from merge_marl.eval.aggregate import episode_values

    values = episode_values([r for r in rows if r.get("policy") == policy]).get(metric, {})
    tasks = []
    for sc in scenarios:
        mine = {k[1]: v for k, v in values.items() if k[0] == sc}
        try:
            seeds = sorted(mine)
        except TypeError:  # seeds of mixed types: any fixed order will do
            seeds = sorted(mine, key=repr)
        tasks.append(np.asarray([mine[s] for s in seeds], dtype=float))
    return as_tasks(tasks)


# ---------------------------------------------------------------------------- point estimates
def _trimmed_mean(sorted_rows: np.ndarray) -> np.ndarray:
    """Mean of each row of a row-sorted ``(k, N)`` array without its ``N // 4`` lowest and
    highest values (``scipy.stats.trim_mean(..., 0.25)``: it cuts ``int(0.25 * N)``)."""
    n = sorted_rows.shape[1]
    cut = n // 4
    return sorted_rows[:, cut:n - cut].mean(axis=1)


def iqm(scores: Any) -> float:
    """Interquartile mean of the pooled runs x tasks ``scores`` (any layout :func:`as_tasks`
    takes), in their unit; NaN when there is no score."""
    pooled = np.concatenate([np.empty(0), *as_tasks(scores)])
    if pooled.size == 0:
        return float("nan")
    return float(_trimmed_mean(np.sort(pooled)[None, :])[0])


def _improvement_kernel(x: np.ndarray, y: np.ndarray, better: str) -> np.ndarray:
    """``K[i, j]`` = 1 when run ``x[i]`` is better than run ``y[j]``, 0.5 on a tie, else 0."""
    wins = x[:, None] > y[None, :] if better == "higher" else x[:, None] < y[None, :]
    return wins + 0.5 * (x[:, None] == y[None, :])


def _common_tasks(x: Tasks, y: Tasks) -> list[int]:
    if len(x) != len(y):
        raise ValueError(f"the two policies have scores on {len(x)} and {len(y)} tasks")
    return [m for m in range(len(x)) if x[m].size and y[m].size]


def probability_of_improvement(x: Any, y: Any, better: str = "higher") -> float:
    """P(X better than Y): per task, the Mann-Whitney U of X's runs over Y's (ties count a half)
    over ``n_x * n_y``, averaged over the tasks where both have a score; ``better`` is the
    metric's direction. NaN when no task has scores of both."""
    check_better(better)
    tx, ty = as_tasks(x), as_tasks(y)
    common = _common_tasks(tx, ty)
    if not common:
        return float("nan")
    return float(np.mean([_improvement_kernel(tx[m], ty[m], better).mean() for m in common]))


def _beats(x: np.ndarray, taus: np.ndarray, better: str) -> np.ndarray:
    """``(len(x), len(taus))`` indicator: score ``x[i]`` better than ``taus[t]``."""
    return (x[:, None] > taus[None, :]) if better == "higher" else (x[:, None] < taus[None, :])


def performance_profile(scores: Any, taus: Any, better: str = "higher") -> np.ndarray:
    """Fraction of the pooled runs x tasks scores better than each ``tau`` (``> tau`` for a
    higher-is-better metric, ``< tau`` for a lower-is-better one); NaN without scores."""
    check_better(better)
    tasks, grid = as_tasks(scores), np.asarray(taus, dtype=float).reshape(-1)
    n = sum(t.size for t in tasks)
    if n == 0:
        return np.full(grid.shape, np.nan)
    return sum(_beats(t, grid, better).sum(axis=0) for t in tasks) / n


def tau_grid(values: Any, n: int = N_TAU) -> np.ndarray:
    """``n`` thresholds from 5% of the range below the smallest finite value to 5% above the
    largest (range 1 when all are equal), so a profile runs from 0 to 1; empty without values."""
    x = np.concatenate([np.empty(0), *as_tasks([np.asarray(values, dtype=float).reshape(-1)])])
    if x.size == 0:
        return np.empty(0)
    lo, hi = float(x.min()), float(x.max())
    pad = 0.05 * ((hi - lo) or 1.0)
    return np.linspace(lo - pad, hi + pad, n)


# ---------------------------------------------------------------------------- the bootstrap
def stratified_draws(sizes: Sequence[int], n_boot: int,
                     rng: np.random.Generator) -> list[np.ndarray]:
    """Per task of ``sizes[m]`` runs, an ``(n_boot, sizes[m])`` array of run indices drawn with
    replacement (``rng.integers``), the tasks in order: the stratified bootstrap's resamples."""
    return [rng.integers(0, n, (n_boot, n)) if n else np.zeros((n_boot, 0), dtype=np.intp)
            for n in sizes]


def _counts(draws: np.ndarray, n: int) -> np.ndarray:
    """``(n_boot, n)``: how often each run is in each resample."""
    k = draws.shape[0]
    flat = (draws + n * np.arange(k)[:, None]).ravel()
    return np.bincount(flat, minlength=k * n).reshape(k, n).astype(float)


def iqm_replicates(tasks: Tasks, draws: Sequence[np.ndarray]) -> np.ndarray:
    """The IQM of every resample (``draws`` as :func:`stratified_draws` gives them)."""
    pooled = np.concatenate([t[d] for t, d in zip(tasks, draws, strict=True)], axis=1)
    return _trimmed_mean(np.sort(pooled, axis=1))


def poi_replicates(x: Tasks, y: Tasks, draws_x: Sequence[np.ndarray],
                   draws_y: Sequence[np.ndarray], better: str = "higher") -> np.ndarray:
    """The probability of improvement of X over Y in every resample, X's and Y's runs redrawn
    independently (``draws_x``, ``draws_y``), over the tasks where both have scores."""
    common = _common_tasks(x, y)
    per_task = []
    for m in common:
        k = _improvement_kernel(x[m], y[m], better)
        cx, cy = _counts(draws_x[m], x[m].size), _counts(draws_y[m], y[m].size)
        per_task.append(((cx @ k) * cy).sum(axis=1) / (x[m].size * y[m].size))
    return np.mean(per_task, axis=0)


def profile_replicates(tasks: Tasks, taus: np.ndarray, draws: Sequence[np.ndarray],
                       better: str = "higher") -> np.ndarray:
    """``(n_boot, len(taus))``: the performance profile of every resample."""
    n = sum(t.size for t in tasks)
    total = sum(_counts(d, t.size) @ _beats(t, taus, better)
                for t, d in zip(tasks, draws, strict=True) if t.size)
    return total / n


#: The percentile interval of the replicates (its home: :mod:`merge_marl.eval.aggregate`).
percentile_ci = percentile_interval


def _resamplable(*tasks: Tasks) -> bool:
    """Whether a bootstrap can vary: some task has two scores or more."""
    return any(t.size >= 2 for ts in tasks for t in ts)


def iqm_interval(scores: Any, n_boot: int = N_BOOT, seed: int = SEED,
                 confidence: float = CONFIDENCE) -> dict[str, Any]:
    """``{"iqm", "ci95": (lo, hi), "runs", "tasks"}``: :func:`iqm` with its stratified bootstrap
    CI (``None`` without a task of two scores), the pooled scores and the tasks that have any."""
    tasks = as_tasks(scores)
    out = {"iqm": iqm(tasks), "ci95": None, "runs": sum(t.size for t in tasks),
           "tasks": sum(1 for t in tasks if t.size)}
    if _resamplable(tasks):
        draws = stratified_draws([t.size for t in tasks], n_boot, np.random.default_rng(seed))
        lo, hi = percentile_ci(iqm_replicates(tasks, draws), confidence)
        out["ci95"] = (float(lo), float(hi))
    return out


def poi_interval(x: Any, y: Any, better: str = "higher", n_boot: int = N_BOOT,
                 seed: int = SEED, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """``{"probability", "ci95": (lo, hi), "tasks"}``: :func:`probability_of_improvement` of X
    over Y with its stratified bootstrap CI (X's draws first, then Y's, from one generator)."""
    check_better(better)
    tx, ty = as_tasks(x), as_tasks(y)
    common = _common_tasks(tx, ty)
    out = {"probability": probability_of_improvement(tx, ty, better), "ci95": None,
           "tasks": len(common)}
    if common and _resamplable(tuple(tx[m] for m in common), tuple(ty[m] for m in common)):
        rng = np.random.default_rng(seed)
        dx = stratified_draws([t.size for t in tx], n_boot, rng)
        dy = stratified_draws([t.size for t in ty], n_boot, rng)
        lo, hi = percentile_ci(poi_replicates(tx, ty, dx, dy, better), confidence)
        out["ci95"] = (float(lo), float(hi))
    return out


def profile_interval(scores: Any, taus: Any, better: str = "higher", n_boot: int = N_BOOT,
                     seed: int = SEED, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """``{"fraction", "ci95_lower", "ci95_upper", "runs"}``: :func:`performance_profile` on
    ``taus`` with its pointwise stratified bootstrap CI (lists; ``None`` bounds without a task
    of two scores)."""
    check_better(better)
    tasks, grid = as_tasks(scores), np.asarray(taus, dtype=float).reshape(-1)
    out: dict[str, Any] = {"fraction": performance_profile(tasks, grid, better),
                           "ci95_lower": None, "ci95_upper": None,
                           "runs": sum(t.size for t in tasks)}
    if _resamplable(tasks):
        draws = stratified_draws([t.size for t in tasks], n_boot, np.random.default_rng(seed))
        out["ci95_lower"], out["ci95_upper"] = percentile_ci(
            profile_replicates(tasks, grid, draws, better), confidence)
    return out


# ---------------------------------------------------------------------------- leaderboard
_num = json_number


def _pair(ci: Any) -> list[float | None]:
    return [None, None] if ci is None else [_num(ci[0]), _num(ci[1])]


def _floats(x: Any) -> list[float | None] | None:
    return None if x is None else [_num(v) for v in np.asarray(x, dtype=float)]


def leaderboard_aggregates(rows: Sequence[Mapping[str, Any]], policies: Sequence[str],
                           scenarios: Sequence[str], metrics: Sequence[Mapping[str, Any]],
                           n_boot: int = N_BOOT, seed: int = SEED,
                           confidence: float = CONFIDENCE) -> dict[str, Any]:
    """The ``"rliable"`` section of ``leaderboard.json`` (strict JSON; layout in
    docs/leaderboard.md) for the per-episode ``rows``: per metric (``{"name", "label",
    "better"}``) the IQM of every policy, the probability of improvement of every policy over
    every other, and every policy's performance profile on one tau grid (:func:`tau_grid` of
    all the policies' scores)."""
    for m in metrics:
        check_better(m["better"])
    scores = {(p, m["name"]): task_scores(rows, p, m["name"], scenarios)
              for p in policies for m in metrics}
    kw = {"n_boot": n_boot, "seed": seed, "confidence": confidence}
    iqms, pois, profiles = [], [], []
    for m in metrics:
        name, better = m["name"], m["better"]
        for p in policies:
            st = iqm_interval(scores[p, name], **kw)
            iqms.append({"policy": p, "metric": name, "iqm": _num(st["iqm"]),
                         "ci95": _pair(st["ci95"]), "runs": st["runs"], "tasks": st["tasks"]})
        for i, p in enumerate(policies):
            for q in policies[i + 1:]:
                st = poi_interval(scores[p, name], scores[q, name], better, **kw)
                prob, ci = st["probability"], st["ci95"]
                # P(q better than p) is 1 - P(p better than q), resample by resample
                flip = None if ci is None else (1.0 - ci[1], 1.0 - ci[0])
                pois.append({"metric": name, "x": p, "y": q, "probability": _num(prob),
                             "ci95": _pair(ci), "tasks": st["tasks"]})
                pois.append({"metric": name, "x": q, "y": p, "probability": _num(1.0 - prob),
                             "ci95": _pair(flip), "tasks": st["tasks"]})
        taus = tau_grid(np.concatenate([np.empty(0), *(t for p in policies
                                                       for t in scores[p, name])]))
        entries = []
        for p in policies:
            st = profile_interval(scores[p, name], taus, better, **kw)
            entries.append({"policy": p, "fraction": _floats(st["fraction"]),
                            "ci95_lower": _floats(st["ci95_lower"]),
                            "ci95_upper": _floats(st["ci95_upper"]), "runs": st["runs"]})
        profiles.append({"metric": name, "better": better, "tau": _floats(taus),
                         "policies": entries})
    return {"method": {"runs": "seeds", "tasks": "scenarios",
                       "bootstrap": "stratified percentile", "n_boot": n_boot, "seed": seed,
                       "confidence": confidence},
            "policies": list(policies), "scenarios": list(scenarios),
            "metrics": [{"name": m["name"], "label": m.get("label", m["name"]),
                         "better": m["better"]} for m in metrics],
            "iqm": iqms, "probability_of_improvement": pois, "performance_profiles": profiles}


__all__ = ["CONFIDENCE", "N_BOOT", "N_TAU", "SEED", "Tasks", "as_tasks", "iqm", "iqm_interval",
           "iqm_replicates", "leaderboard_aggregates", "percentile_ci", "performance_profile",
           "poi_interval", "poi_replicates", "probability_of_improvement", "profile_interval",
           "profile_replicates", "stratified_draws", "task_scores", "tau_grid"]
