"""Aggregation of per-episode metrics: mean, std, seeded 95% bootstrap CIs, rates, paired diffs.

Everything is NaN-aware: an undefined per-episode value (NaN, see :mod:`merge_marl.eval.metrics`) is
left out, and ``n`` counts the values that remain. Booleans count as 0/1, so the mean of
``collision`` is the collision rate (a fraction).

Confidence intervals are percentile bootstraps of the mean: ``n_boot`` resamples (default 2000)
with replacement, drawn from ``numpy.random.default_rng(seed)``, so the same values and seed give
the same interval on every machine. With one value the interval is that value; with none, NaN.
Policies are compared on the same seeds (:func:`paired_difference`): the bootstrap resamples the
per-seed differences, which removes the scenario-to-scenario variance the policies share.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

N_BOOT = 2000
CONFIDENCE = 0.95


def _finite(values: Iterable[Any]) -> np.ndarray:
    x = np.asarray([np.nan if v is None else v for v in values], dtype=float).reshape(-1)
    return x[np.isfinite(x)]


def bootstrap_ci(values: Iterable[Any], seed: int = 0, n_boot: int = N_BOOT,
                 confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean of the finite ``values``."""
    x = _finite(values)
    if x.size == 0:
        return (float("nan"), float("nan"))
    if x.size == 1 or np.all(x == x[0]):
        return (float(x[0]), float(x[0]))
    check_confidence(confidence)
    rng = np.random.default_rng(seed)
    means = np.empty(n_boot)
    chunk = max(1, 2_000_000 // x.size)  # bound the index matrix's memory
    for start in range(0, n_boot, chunk):
        stop = min(n_boot, start + chunk)
        means[start:stop] = x[rng.integers(0, x.size, (stop - start, x.size))].mean(axis=1)
    lo, hi = percentile_interval(means, confidence)
    return (float(lo), float(hi))


def check_confidence(confidence: float) -> None:
    """A ``ValueError`` unless ``0 < confidence < 1``."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def percentile_interval(replicates: np.ndarray, confidence: float = CONFIDENCE
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval of bootstrap ``replicates`` (resamples along axis 0): their
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles, ``numpy.percentile``'s
    linear interpolation (as ``arch``'s ``conf_int(method="percentile")``, which rliable calls).
    The one home of the interval: :func:`bootstrap_ci` and :mod:`merge_marl.eval.rliable_stats`."""
    check_confidence(confidence)
    tail = (1.0 - confidence) / 2.0 * 100.0
    lo, hi = np.percentile(replicates, [tail, 100.0 - tail], axis=0)
    return lo, hi


def json_number(x: Any) -> float | None:
    """A float, or ``None`` for NaN (strict JSON has no NaN; the std of one value, a statistic
    without values, are undefined)."""
    x = float(x)
    return None if np.isnan(x) else x


def summarize(values: Iterable[Any], seed: int = 0, n_boot: int = N_BOOT,
              confidence: float = CONFIDENCE) -> dict[str, Any]:
    """``{"mean", "std", "ci95": (lo, hi), "n", "n_nan"}`` of the finite ``values``.

    ``std`` is the sample standard deviation (``ddof=1``; NaN for fewer than two values);
    ``n_nan`` counts the values left out as undefined.
    """
    raw = list(values)
    x = _finite(raw)
    return {
        "mean": float(x.mean()) if x.size else float("nan"),
        "std": float(x.std(ddof=1)) if x.size >= 2 else float("nan"),
        "ci95": bootstrap_ci(x, seed=seed, n_boot=n_boot, confidence=confidence),
        "n": int(x.size),
        "n_nan": len(raw) - int(x.size),
    }


def rate(flags: Iterable[Any], seed: int = 0, n_boot: int = N_BOOT) -> dict[str, Any]:
    """:func:`summarize` of 0/1 flags: ``mean`` is the fraction of episodes with the flag."""
    return summarize([float(bool(f)) if f is not None else np.nan for f in flags], seed=seed,
                     n_boot=n_boot)


def collision_rate(episodes: Iterable[Mapping[str, Any] | bool], seed: int = 0,
                   n_boot: int = N_BOOT) -> dict[str, Any]:
    """Fraction of episodes ending in a collision (with its CI); ``episodes`` are metric dicts
    (their ``collision``) or booleans."""
    return rate([e["collision"] if isinstance(e, Mapping) else e for e in episodes], seed=seed,
                n_boot=n_boot)


def paired_difference(a: Sequence[Any], b: Sequence[Any], seed: int = 0,
                      n_boot: int = N_BOOT) -> dict[str, Any]:
    """Paired comparison of two policies on the same seeds: :func:`summarize` of ``a[i] -
    b[i]`` over the pairs where both are defined (``a`` and ``b`` in the same seed order)."""
    if len(a) != len(b):
        raise ValueError(f"paired samples must have the same length, got {len(a)} and {len(b)}")
    xa = np.asarray([np.nan if v is None else v for v in a], dtype=float)
    xb = np.asarray([np.nan if v is None else v for v in b], dtype=float)
    return summarize(xa - xb, seed=seed, n_boot=n_boot)


# ---------------------------------------------------------------------- per-episode rows
#: Keys of a per-episode row that are not metrics (the runner's task ids, its error and time).
NON_METRICS: tuple[str, ...] = ("policy", "scenario", "seed", "mv_policy", "error", "wall_s")


def aggregated_name(metric: str, value: Any) -> str:
    """Name of a metric's aggregate: a boolean ``x`` becomes the rate ``x_rate``."""
    return f"{metric}_rate" if isinstance(value, bool | np.bool_) else metric


def episode_values(rows: Iterable[Mapping[str, Any]]) -> dict[str, dict[tuple, float]]:
    """Per aggregated metric, ``{(scenario, seed): value}`` over the rows that completed
    (an empty or missing ``error``). Booleans become 0/1 under ``<name>_rate``; numbers floats
    (NaN kept: :func:`summarize` counts it in ``n_nan``); strings and other values are skipped."""
    out: dict[str, dict[tuple, float]] = {}
    for row in rows:
        if row.get("error"):
            continue
        key = (row.get("scenario"), row.get("seed"))
        for k, v in row.items():
            if k in NON_METRICS or isinstance(v, str) or v is None:
                continue
            if isinstance(v, bool | np.bool_ | int | float | np.integer | np.floating):
                out.setdefault(aggregated_name(k, v), {})[key] = float(v)
    return out


def group_summaries(rows: Sequence[Mapping[str, Any]], policy: str, scenario: str, seed: int = 0,
                    n_boot: int = N_BOOT) -> dict[str, dict[str, Any]]:
    """:func:`summarize` of every metric of one ``(policy, scenario)`` group of rows."""
    mine = [r for r in rows if r.get("policy") == policy and r.get("scenario") == scenario]
    return {m: summarize(list(v.values()), seed=seed, n_boot=n_boot)
            for m, v in episode_values(mine).items()}


def group_paired(rows: Sequence[Mapping[str, Any]], policy: str, reference: str, scenario: str,
                 seed: int = 0, n_boot: int = N_BOOT) -> dict[str, dict[str, Any]]:
    """:func:`paired_difference` ``policy - reference`` of every metric on one scenario, on the
    seeds both completed (pairs where either value is NaN are left out, as it does)."""
    def values(p: str) -> dict[str, dict[tuple, float]]:
        return episode_values([r for r in rows if r.get("policy") == p
                               and r.get("scenario") == scenario])

    mine, ref = values(policy), values(reference)
    out = {}
    for m, v in mine.items():
        keys = sorted(set(v) & set(ref.get(m, {})), key=repr)
        if keys:
            out[m] = paired_difference([v[k] for k in keys], [ref[m][k] for k in keys],
                                       seed=seed, n_boot=n_boot)
    return out


# ---------------------------------------------------------------------- data frames
def summarize_frame(frame, by: Sequence[str] = ("policy", "scenario"), seed: int = 0,
                    n_boot: int = N_BOOT):
    """Tidy summary of a per-episode metrics frame (one row per episode, columns as the runner
    writes them): one row per ``(policy, scenario, metric)`` with ``mean, std, ci_lo, ci_hi, n,
    n_nan`` (:func:`group_summaries`). Rows with a non-empty ``error`` are left out; boolean
    metrics are rates (``collision`` -> ``collision_rate``)."""
    import pandas as pd

    rows = frame.to_dict("records")
    out = []
    for policy, scenario in sorted({(r["policy"], r["scenario"]) for r in rows}):
        for metric, s in sorted(group_summaries(rows, policy, scenario, seed, n_boot).items()):
            out.append({"policy": policy, "scenario": scenario, "metric": metric,
                        "mean": s["mean"], "std": s["std"], "ci_lo": s["ci95"][0],
                        "ci_hi": s["ci95"][1], "n": s["n"], "n_nan": s["n_nan"]})
    columns = ["policy", "scenario", "metric", "mean", "std", "ci_lo", "ci_hi", "n", "n_nan"]
    return pd.DataFrame(out, columns=columns)


def paired_frame(frame, reference: str, seed: int = 0, n_boot: int = N_BOOT):
    """Paired differences ``policy - reference`` per scenario, matching episodes on their
    ``seed`` (:func:`group_paired`): one row per (policy, scenario, metric) with ``mean, std,
    ci_lo, ci_hi, n``."""
    import pandas as pd

    rows = frame.to_dict("records")
    done = [r for r in rows if not r.get("error")]
    if reference not in {r["policy"] for r in done}:
        raise ValueError(f"reference policy {reference!r} has no completed episodes; "
                         f"policies: {sorted({r['policy'] for r in rows})}")
    out = []
    for policy in sorted({r["policy"] for r in done} - {reference}):
        for scenario in sorted({r["scenario"] for r in done if r["policy"] == policy}):
            paired = group_paired(rows, policy, reference, scenario, seed, n_boot)
            for metric, d in sorted(paired.items()):
                out.append({"policy": policy, "reference": reference, "scenario": scenario,
                            "metric": metric, "mean": d["mean"], "std": d["std"],
                            "ci_lo": d["ci95"][0], "ci_hi": d["ci95"][1], "n": d["n"]})
    columns = ["policy", "reference", "scenario", "metric", "mean", "std", "ci_lo", "ci_hi", "n"]
    return pd.DataFrame(out, columns=columns)
