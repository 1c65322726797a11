"""Traffic metrics of an inflow episode (docs/spec.md section 13): pure functions of plain arrays
for many vehicles that enter and leave during the episode.

Inputs, shared by every function:

* ``s`` ``(T, N)``: positions (m) at the vehicle centre along its own lane (merge point at
  ``s = 0``, as in :mod:`merge_marl.sim.road`; ramp and main lane share the coordinate, so a
  merged ramp vehicle's ``s`` runs on continuously), **NaN outside the vehicle's lifetime**. A
  vehicle is *present* at a row where its ``s`` is finite.
* ``v`` ``(T, N)``: speeds (m/s), NaN outside the lifetime; finite wherever ``s`` is.
* ``dt`` (s): time between rows (``road.TS`` = 0.1 s in the env). Rows are instants: ``T`` rows
  span ``(T - 1) dt`` of episode time, and a vehicle present from row ``k0`` to row ``k1`` was
  observed for ``(k1 - k0) dt``.
* ``is_ramp``, ``merged`` ``(N,)`` bool: the vehicle entered on the ramp; it merged into the main
  lane (for main-road vehicles ``merged`` is ignored).

Conventions as in :mod:`merge_marl.eval.metrics`: an undefined **mean** or **rate** (no vehicle
to average over, no time elapsed, no distance driven) is ``float("nan")``; a **sum** or count over
no vehicle is 0. Bad input (shapes, a NaN speed where the position is known, ``dt <= 0``) raises
``ValueError`` naming the problem. :data:`TRAFFIC_METRIC_INFO` gives each metric's unit, which
direction is better, and a description, in the shape of ``metrics.METRIC_INFO``.

The window is the episode: vehicles waiting upstream of the entry (not yet spawned) are not in
the arrays, so unserved demand shows as lower throughput, not as delay or waiting.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from merge_marl.sim.road import V_FREE  # the free-flow speed (m/s), its home

NAN = float("nan")
#: Speed (m/s) below which a ramp vehicle counts as waiting (:func:`ramp_wait_s`).
WAIT_SPEED: float = 2.0


# ---------------------------------------------------------------------- validation and helpers
def _positions(s: Any) -> np.ndarray:
    s = np.asarray(s, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"s must be a (T, N) array of positions (m), got shape {s.shape}")
    return s


def _speeds(s: np.ndarray, v: Any) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.shape != s.shape:
        raise ValueError(f"v must have the shape of s {s.shape}, got {v.shape}")
    if not np.isfinite(v[np.isfinite(s)]).all():
        raise ValueError("v must be finite wherever s is (a vehicle's speed is known while it "
                         "is present)")
    return v


def _step(dt: Any) -> float:
    if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite time step > 0 s, got {dt!r}")
    return float(dt)


def _flags(x: Any, n: int, name: str) -> np.ndarray:
    x = np.asarray(x)
    if x.shape != (n,) or x.dtype != np.bool_:
        raise ValueError(f"{name} must be a bool array of shape ({n},), got {x.dtype} {x.shape}")
    return x


def _positive(x: Any, name: str, unit: str) -> float:
    if not (isinstance(x, int | float | np.floating) and math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be finite and > 0 {unit}, got {x!r}")
    return float(x)


def _extent(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per vehicle: ``(seen, first row, last row, distance)``: whether it is present at all, the
    first and last rows where it is, and ``s[last] - s[first]`` (m; 0 where never seen)."""
    present = np.isfinite(s)
    T, n = s.shape
    if T == 0:
        none = np.zeros(n, dtype=np.int64)
        return np.zeros(n, dtype=bool), none, none, np.zeros(n)
    seen = present.any(axis=0)
    first = np.argmax(present, axis=0)  # 0 where never seen: masked by ``seen``
    last = T - 1 - np.argmax(present[::-1], axis=0)
    cols = np.arange(n)
    dist = np.where(seen, s[last, cols] - s[first, cols], 0.0)
    return seen, first, last, dist


# ---------------------------------------------------------------------- the metrics
def throughput_vph(s, dt: float, exit_s: float) -> float:
    """Throughput (veh/h): the number of vehicles whose position crosses ``exit_s`` (m) during
    the episode, per hour of episode time, ``count / ((T - 1) dt) * 3600``. A vehicle crosses
    when its first present position is ``< exit_s`` and its last is ``>= exit_s`` (so one
    recorded at the exit counts, one that started beyond it does not). NaN with fewer than two
    rows (no time elapsed)."""
    s = _positions(s)
    dt = _step(dt)
    T = s.shape[0]
    if T < 2:
        return NAN
    seen, first, last, _ = _extent(s)
    cols = np.arange(s.shape[1])
    crossed = seen & (s[first, cols] < exit_s) & (s[last, cols] >= exit_s)
    return float(np.count_nonzero(crossed) / ((T - 1) * dt) * 3600.0)


def mean_speed(s, v) -> float:
    """Mean speed (m/s) over every (row, vehicle) sample where the vehicle is present: all
    vehicles, all steps alike, so it equals total distance over total time at the sampling
    resolution (Edie's space-mean speed of the episode's space-time window). NaN if no vehicle
    is ever present."""
    s = _positions(s)
    v = _speeds(s, v)
    x = v[np.isfinite(s)]
    return float(x.mean()) if x.size else NAN


def total_delay_s(s, dt: float, v_free: float = V_FREE) -> float:
    """Total delay (s): the sum over vehicles of the time it was observed minus the time the
    same distance takes at the free-flow speed ``v_free`` (m/s), ``(k1 - k0) dt - (s[k1] -
    s[k0]) / v_free`` from its first present row ``k0`` to its last ``k1``, **clipped at 0 per
    vehicle**: a vehicle faster than ``v_free`` (an IDM driver on its boost speed) lost no
    time, and its gain does not offset another vehicle's loss. A stopped vehicle's delay is its
    whole observed time; one present at a single row contributes 0. 0 with no vehicles."""
    s = _positions(s)
    dt = _step(dt)
    v_free = _positive(v_free, "v_free", "m/s")
    seen, first, last, dist = _extent(s)
    delay = (last - first) * dt - dist / v_free
    return float(np.maximum(delay[seen], 0.0).sum())


def ramp_merge_rate(s, is_ramp, merged, conv_start: float = 0.0) -> float:
    """Fraction of the ramp vehicles that reached the convergence area (some present position
    ``>= conv_start``, the merge point ``s = 0`` by default) which merged. A ramp vehicle still
    in the convergence area unmerged at the episode's end (waiting for a gap) counts as not
    merged; one that never reached it is left out. NaN without such ramp vehicles."""
    s = _positions(s)
    n = s.shape[1]
    is_ramp = _flags(is_ramp, n, "is_ramp")
    merged = _flags(merged, n, "merged")
    reached = is_ramp & (np.where(np.isfinite(s), s, -np.inf) >= conv_start).any(axis=0)
    if not reached.any():
        return NAN
    return float(np.count_nonzero(reached & merged) / np.count_nonzero(reached))


def ramp_wait_s(s, v, dt: float, is_ramp, v_wait: float = WAIT_SPEED) -> float:
    """Mean over the ramp vehicles present at some row of the time (s) each spent below
    ``v_wait`` (m/s, 2 m/s by default), on the ramp, in the convergence area or after merging:
    ``dt`` times the number of steps ``k -> k+1`` over which it is present at both rows and
    ``v[k] < v_wait`` (the speed held over the step, as the env's Euler update; so a vehicle's
    waiting time never exceeds its observed time). NaN without ramp vehicles."""
    s = _positions(s)
    v = _speeds(s, v)
    dt = _step(dt)
    is_ramp = _flags(is_ramp, s.shape[1], "is_ramp")
    present = np.isfinite(s)
    vehicles = is_ramp & present.any(axis=0)
    if not vehicles.any():
        return NAN
    both = present[:-1] & present[1:]  # steps k -> k+1 the vehicle was present for
    slow = both & (np.where(present, v, np.inf)[:-1] < v_wait)
    return float((slow.sum(axis=0) * dt)[vehicles].mean())


def vehicle_km(s) -> float:
    """Vehicle-kilometres travelled: the sum over vehicles of ``s[last] - s[first]`` (first to
    last present position), in km."""
    _, _, _, dist = _extent(_positions(s))
    return float(dist.sum() / 1000.0)


def collisions_per_vehicle_km(s, collisions: int) -> float:
    """Collisions per vehicle-kilometre travelled (1/(veh km)): ``collisions`` (a count, >= 0)
    over :func:`vehicle_km`. NaN when no distance was driven (zero travel)."""
    if isinstance(collisions, bool) or not (isinstance(collisions, int | np.integer)
                                            and collisions >= 0):
        raise ValueError(f"collisions must be a whole count >= 0, got {collisions!r}")
    vkm = vehicle_km(s)
    return float(collisions / vkm) if vkm > 0 else NAN


# ---------------------------------------------------------------------- everything
TRAFFIC_METRIC_INFO: dict[str, dict[str, Any]] = {
    "throughput_vph": {"unit": "veh/h", "better": "higher",
                       "description": "vehicles past the exit per hour of episode time"},
    "mean_speed": {"unit": "m/s", "better": "higher",
                   "description": "mean speed over all vehicles and steps present"},
    "total_delay_s": {"unit": "s", "better": "lower",
                      "description": "sum over vehicles of observed time minus free-flow time "
                                     "over the same distance, each clipped at 0"},
    "ramp_merge_rate": {"unit": "fraction", "better": "higher",
                        "description": "ramp vehicles that merged, of those that reached the "
                                       "convergence area"},
    "ramp_wait_s": {"unit": "s", "better": "lower",
                    "description": "mean time a ramp vehicle spent below 2 m/s"},
    "collisions_per_vehicle_km": {"unit": "1/(veh km)", "better": "lower",
                                  "description": "collisions per vehicle-kilometre travelled"},
}


def compute_traffic(s, v, dt: float, is_ramp, merged, exit_s: float, collisions: int = 0,
                    v_free: float = V_FREE) -> dict[str, float]:
    """Every traffic metric of one episode (keys: :data:`TRAFFIC_METRIC_INFO`), each by its
    function above."""
    return {
        "throughput_vph": throughput_vph(s, dt, exit_s),
        "mean_speed": mean_speed(s, v),
        "total_delay_s": total_delay_s(s, dt, v_free),
        "ramp_merge_rate": ramp_merge_rate(s, is_ramp, merged),
        "ramp_wait_s": ramp_wait_s(s, v, dt, is_ramp),
        "collisions_per_vehicle_km": collisions_per_vehicle_km(s, collisions),
    }
