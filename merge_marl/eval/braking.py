"""Hard braking of the main-road vehicles, counted as events, and what a merge causes of it.

Pure functions of plain arrays (no simulation here):

* ``a`` ``(T, N)``: each vehicle's applied longitudinal acceleration (m/s^2) per step, NaN where
  the vehicle is absent (the traffic form of a trajectory) or undefined.

A **hard-braking event** of one vehicle is a maximal run of consecutive steps with ``a <
threshold`` (:data:`HARD_BRAKING` = -3 m/s^2 by default: the 0.3 g, 2.94 m/s^2, and the 3.0
m/s^2 thresholds of naturalistic harsh-braking studies; docs/drivers.md). A brake held for two
seconds is one event, not twenty steps; a NaN (the vehicle absent) ends a run.

The **merge-induced** count compares an episode with the same seed simulated without the
merging vehicles (the *counterfactual*, :func:`merge_marl.eval.episode.run_counterfactual`): per
vehicle present in both, the events with the merge beyond those without it,
``sum_i max(0, events_i(with) - events_i(without))``. A planner is judged on what it causes,
not on the scenario's own transients (a platoon that brakes at its start does so in both).
"""

from __future__ import annotations

import numpy as np

from merge_marl.sim.road import HARD_BRAKING  # its one home, beside the other accelerations


def _check(a: np.ndarray, name: str = "a") -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a (T, N) array of accelerations, got shape {a.shape}")
    return a


def hard_braking_events(a: np.ndarray, threshold: float = HARD_BRAKING) -> np.ndarray:
    """``(N,)`` int: each vehicle's number of hard-braking events in ``a`` ``(T, N)`` (runs of
    consecutive steps with ``a < threshold``; NaN ends a run)."""
    a = _check(a)
    below = np.zeros(a.shape, dtype=bool)
    np.less(a, threshold, out=below, where=np.isfinite(a))
    starts = below.copy()
    starts[1:] &= ~below[:-1]
    return starts.sum(axis=0).astype(int)


def merge_induced_hard_braking(a_with: np.ndarray, a_without: np.ndarray,
                               threshold: float = HARD_BRAKING) -> np.ndarray:
    """``(N,)`` int: per vehicle, the hard-braking events of ``a_with`` beyond those of
    ``a_without`` (the same vehicles, columns matched, the same seed without the merging
    vehicles), ``max(0, events(with) - events(without))``."""
    a_with, a_without = _check(a_with, "a_with"), _check(a_without, "a_without")
    if a_with.shape[1] != a_without.shape[1]:
        raise ValueError(f"a_with and a_without must have the same vehicles (columns), got "
                         f"{a_with.shape[1]} and {a_without.shape[1]}")
    extra = hard_braking_events(a_with, threshold) - hard_braking_events(a_without, threshold)
    return np.maximum(extra, 0)
