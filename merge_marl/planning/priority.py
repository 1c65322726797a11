"""The merging priority queue (paper Algorithm 1), shared by every AV planner.

Vehicles are ordered by projected arrival time at the conflict point (the merge point while the
AV is upstream of it, the AV's own position once it is in the convergence area; see
:func:`merge_marl.games.game_distances`), at current speeds. The AV plays against the MV
immediately behind it in that order. Yielding to an MV moves the AV behind it for good: the MVs
the AV has yielded to are ahead of it in the queue whatever their arrival times, and the next
game is with the next MV. Everything comes from the AV's own observation.

Several ramp vehicles (the inflow family, ``n_av > 1``): AVs play no game against each other
or against human ramp drivers. Between ramp vehicles the ramp lane's order decides: each
follows its ramp leader and merges after it (:func:`ramp_vehicle_cap`); a ramp vehicle that
has merged is a main-lane vehicle the AV keeps its gaps to, never an opponent (only main-road
MVs react to a cut-in as the game assumes); a merged AV lets the next ramp vehicle in.

The AV's own arrival is projected at its current speed (Algorithm 1, EGT's queue) or, with
``PriorityQueue(av_accel=a, v_des=v)``, at the earliest time it reaches the conflict point
accelerating at ``a`` up to ``v_des`` (:func:`reachable_arrival`; the baselines' queue). The
second keeps a slow or stopped AV from projecting itself behind every MV: at the current
speed a stopped AV "arrives" never, so every MV counts as ahead of it and it waits for the whole
platoon while gaps it could take pass by (docs/baselines.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from merge_marl import games
from merge_marl.sim.observation import AV_EGO_FIELDS, AV_SLOT_FIELDS, AV_SLOTS, ID_STRIDE


@dataclass(frozen=True)
class Observed:
    """The AV's observation unpacked: ego ``s, v, a, y`` and the present MVs' arrays."""

    s: float
    v: float
    a: float
    y: float
    conv_remaining: float
    merged: bool
    ids: np.ndarray  # observation ids (int): the MV number k of mv_k; merged ramp vehicles
    mv_s: np.ndarray  # 100000 + k (av_k), 200000 + k (hv_k)
    mv_v: np.ndarray
    mv_a: np.ndarray
    #: ``(s, v, a)`` of the ramp vehicle that concerns the AV (observation fields 6-9): before
    #: its merge its ramp leader, after it its challenger; None when there is none
    ramp_vehicle: tuple[float, float, float] | None = None

    @property
    def main_road(self) -> np.ndarray:
        """Which observed vehicles are main-road vehicles (MVs), the only ones an AV plays
        its merging game against (merged ramp vehicles do not react as MVs do)."""
        return self.ids < ID_STRIDE


def unpack_av_obs(obs: np.ndarray) -> Observed:
    """Split an AV observation into ego values and arrays over the present MV slots."""
    obs = np.asarray(obs, dtype=float)
    slots = obs[len(AV_EGO_FIELDS):].reshape(AV_SLOTS, len(AV_SLOT_FIELDS))
    present = slots[:, 0] > 0.5
    rows = slots[present]
    lead = (float(obs[7]), float(obs[8]), float(obs[9])) if obs[6] > 0.5 else None
    return Observed(s=float(obs[0]), v=float(obs[1]), a=float(obs[2]), y=float(obs[3]),
                    conv_remaining=float(obs[4]), merged=bool(obs[5] > 0.5),
                    ids=rows[:, 1].astype(int), mv_s=rows[:, 2], mv_v=rows[:, 3],
                    mv_a=rows[:, 4], ramp_vehicle=lead)


def reachable_arrival(d: float, v: float, accel: float, v_des: float) -> float:
    """Earliest arrival time (s) over ``d`` m from speed ``v`` (m/s), accelerating at ``accel``
    (m/s^2) up to ``v_des`` (m/s) and then cruising; at the current speed when ``v >= v_des``
    (no braking assumed). ``d <= 0`` (already there) gives 0."""
    if d <= 0.0:
        return 0.0
    v = max(v, 0.0)
    if v >= v_des:
        return d / max(v, games.V_MIN)
    t_up = (v_des - v) / accel
    d_up = v * t_up + 0.5 * accel * t_up * t_up
    if d <= d_up:
        return (math.sqrt(v * v + 2.0 * accel * d) - v) / accel
    return t_up + (d - d_up) / v_des


def arrival_times(o: Observed, av_accel: float | None = None,
                  v_des: float | None = None) -> tuple[float, np.ndarray]:
    """Projected arrival times (s) at the conflict point: the AV's and each observed MV's, at
    current speeds; with ``av_accel`` (m/s^2) and ``v_des`` (m/s) the AV's is
    :func:`reachable_arrival`."""
    d_av, v_av, d_mv, v_mv = games.game_distances(o.s, o.v, o.mv_s, o.mv_v)
    if av_accel is None:
        return float(d_av / v_av), d_mv / v_mv
    return reachable_arrival(float(d_av), o.v, av_accel, v_des), d_mv / v_mv


@dataclass
class PriorityQueue:
    """Algorithm 1's queue state across steps: the MVs the AV has yielded to."""

    yielded: set[int] = field(default_factory=set)
    av_accel: float | None = None
    v_des: float | None = None

    def __post_init__(self) -> None:
        if self.av_accel is not None and not (
                math.isfinite(self.av_accel) and self.av_accel > 0
                and self.v_des is not None and math.isfinite(self.v_des) and self.v_des > 0):
            raise ValueError("av_accel and v_des must be positive finite numbers (m/s^2, m/s), "
                             f"got {self.av_accel!r}, {self.v_des!r}")

    def arrivals(self, o: Observed) -> tuple[float, np.ndarray]:
        """The AV's and the MVs' projected arrival times (s) under this queue's AV model."""
        return arrival_times(o, self.av_accel, self.v_des)

    def reset(self) -> None:
        self.yielded.clear()

    def opponent(self, o: Observed) -> int | None:
        """MV index of the AV's current opponent, or None (the AV leads the queue)."""
        if o.merged or len(o.ids) == 0:
            return None
        t_av, t_mv = self.arrivals(o)
        not_yielded = np.array([i not in self.yielded for i in o.ids.tolist()], dtype=bool)
        candidates = (t_mv > t_av) & not_yielded & o.main_road
        if not candidates.any():
            return None
        return int(o.ids[candidates][np.argmin(t_mv[candidates])])

    def yield_to(self, mv_id: int) -> None:
        """The AV yields to ``mv_id``: it moves behind that MV in the queue."""
        self.yielded.add(int(mv_id))

    def order(self, o: Observed) -> list[str]:
        """The queue as agent ids, first to arrive first (``av_0`` included)."""
        t_av, t_mv = self.arrivals(o)
        keys = {f"mv_{i}": float(t) for i, t in zip(o.ids, t_mv, strict=True)}
        # yielded-to MVs rank ahead of the AV whatever their projected times
        ahead_t = [keys[f"mv_{i}"] for i in self.yielded if f"mv_{i}" in keys]
        keys["av_0"] = max([t_av, *[t + 1e-9 for t in ahead_t]])
        return sorted(keys, key=lambda a: (keys[a], a))


def ramp_vehicle_cap(o: Observed, headway: float, v0: float) -> float:
    """The acceleration (m/s^2) every AV planner caps its command with because of another ramp
    vehicle, ``inf`` when none concerns it:

    * before its merge, IDM toward its **ramp leader** (the ramp vehicle directly ahead of it in
      the ramp lane): ramp vehicles follow each other;
    * after its merge, ACC (IDM blended with the constant-acceleration heuristic, the MV model's
      response to a cut-in, :func:`merge_marl.sim.idm.acc_acceleration`) toward its
      **challenger** (the signalling ramp vehicle that would cut in ahead of it) once that one
      is inside the convergence area and ahead of it: a merged AV lets the next ramp vehicle in
      as an MV would, instead of driving into it.

    IDM: ``a_max`` 1.5 m/s^2, ``b`` 2 m/s^2, ``s0`` 2 m, desired speed ``v0`` (m/s), time headway
    ``headway`` (s)."""
    if o.ramp_vehicle is None:
        return math.inf
    from merge_marl.sim.idm import IDMParams, acc_acceleration, idm_acceleration
    from merge_marl.sim.road import VEHICLE_LENGTH

    s, v, a = o.ramp_vehicle
    gap = s - o.s - VEHICLE_LENGTH
    p = IDMParams(v0=v0)
    if not o.merged:
        return float(idm_acceleration(o.v, gap, o.v - v, headway, p))
    if s < 0.0 or s <= o.s:
        return math.inf
    return acc_acceleration(o.v, gap, v, a, headway, p)
