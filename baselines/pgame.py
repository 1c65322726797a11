"""PGame: an exact potential game over sampled quartic trajectories (no MPC smoothing).

Source: M. Liu, I. Kolmanovsky, H. E. Tseng, S. Huang, D. Filev, A. Girard, "Potential
Game-Based Decision-Making for Autonomous Driving", IEEE T-ITS 24(8), 2023 (arXiv 2201.06157).
Formulation as in docs/spec.md section 8:

* players: the AV and its opponent (the MV right behind it in the priority queue); the queue's
  leader is a non-player moving at constant speed;
* actions: quartic position profiles over ``T = 4`` s (``s(t) = s0 + v0 t + a0 t^2 / 2 + c3 t^3
  + c4 t^4``, i.e. quartic in position, cubic in speed; Werling-style velocity keeping) with
  terminal speed on a grid of ``21`` values in 0..16 m/s and terminal acceleration 0, filtered
  by the acceleration bounds (AV ``[-4, 2.5]``, MV ``[-6, 3]`` m/s^2) and ``v >= 0``;
* self cost ``w_jerk mean(jerk^2) + w_eff mean((v - v_des)^2)``, AV ``{1, 1}``, MV ``{1, 10}``,
  ``v_des = 12`` m/s for both (the MV's nominal IDM speed); the AV's self cost also holds its
  pairwise cost to the leader (which depends on the AV's action only, so exactness is kept);
* pairwise cost ``5 mean(1 / (gap + 1e-4))`` over the samples where the MV is in the conflict
  zone (``s >= -10`` m) and the AV has reached the merge point (``gap = |s_av - s_mv| - L``,
  floored at 0), plus ``1000`` if they overlap there, *overlap* meaning a gap the lane change
  cannot use (the lateral check's margins, ``2 + 0.5 v_av`` m to an MV ahead, ``2 + 0.8 v_mv``
  m behind). Both choices are the second release's (docs/baselines.md): with overlap as a
  negative gap PGame kept the AV beside an MV closer than the lateral check accepts until the
  lane ran out, and with the AV's ramp samples in the zone an AV waiting before the merge point
  "overlapped" every MV that drove past, so every joint profile cost over 1000 and the brake
  rule held it still (random seeds 0-199: 196 -> 200 of 200 merged);
* potential = sum of self costs + pairwise cost, an exact potential game (each player's cost is
  its self cost plus the shared pairwise cost); the global argmin over all joint pairs,
  vectorised in NumPy, is a pure Nash equilibrium;
* control: the AV profile's acceleration at the next sample (``t = Ts``), no MPC smoothing;
  brake at -2 m/s^2 when every joint choice overlaps (the published "potential exceeds 1000",
  read by what its 1000 stands for; the second release's, docs/baselines.md: the potential's
  value also exceeds 1000 whenever the MV's best profile is slow, its efficiency cost
  ``10 (12 - v)^2``, and an overlap every pair shares is not counted, :func:`pairwise_terms`).

Chosen numbers: 21 terminal speeds, time samples every ``Ts`` (41 samples), re-plan every
``decision_every = 2`` steps (5 Hz; in between the profile's acceleration at the matching time is
applied). Decision "merge" when the AV's chosen profile reaches the conflict point before the
MV's. Shared merge-phase logic (lateral gate, end-of-lane cap, after-merge IDM): see
:class:`merge_marl.baselines.base.BasePlanner`. ``solver_failures`` counts planner exceptions
(PGame has no QP).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from merge_marl.baselines.base import BasePlanner, lateral_margin, queue_neighbours
from merge_marl.games import conflict_point
from merge_marl.planning.priority import Observed
from merge_marl.sim import road

HORIZON_S = 4.0
N_SPEEDS = 21
V_GRID_MAX = 16.0


def quartic_profiles(s0: float, v0: float, a0: float, v_terminal: np.ndarray,
                     horizon: float = HORIZON_S, dt: float = road.TS
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quartic profiles ``(s, v, a, jerk)``, each ``(len(v_terminal), K+1)``, starting at
    ``(s0, v0, a0)`` and ending at speed ``v_terminal`` with zero acceleration at ``horizon``.

    ``v(T) = v0 + a0 T + 3 c3 T^2 + 4 c4 T^3 = vT`` and ``a(T) = a0 + 6 c3 T + 12 c4 T^2 = 0``,
    a 2x2 linear system in ``(c3, c4)`` with determinant ``12 T^4``, solved in closed form.
    """
    T = horizon
    vT = np.asarray(v_terminal, dtype=float)[:, None]
    dv = vT - v0 - a0 * T
    # [3T^2 4T^3; 6T 12T^2] [c3 c4]' = [dv, -a0]  (determinant 12 T^4)
    c3 = (12 * T * T * dv + 4 * T ** 3 * a0) / (12 * T ** 4)
    c4 = (3 * T * T * (-a0) - 6 * T * dv) / (12 * T ** 4)
    t = np.arange(round(T / dt) + 1)[None, :] * dt
    s = s0 + v0 * t + 0.5 * a0 * t * t + c3 * t ** 3 + c4 * t ** 4
    v = v0 + a0 * t + 3 * c3 * t * t + 4 * c4 * t ** 3
    a = a0 + 6 * c3 * t + 12 * c4 * t * t
    j = 6 * c3 + 24 * c4 * t
    return s, v, a, j


def action_set(s0: float, v0: float, a0: float, a_min: float, a_max: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The feasible profiles of a player (bounds on ``a``, ``v >= 0``); if none is feasible,
    the least violating one."""
    grid = np.linspace(0.0, V_GRID_MAX, N_SPEEDS)
    s, v, a, j = quartic_profiles(s0, v0, float(np.clip(a0, a_min, a_max)), grid)
    viol = (np.maximum(a - a_max, 0).max(1) + np.maximum(a_min - a, 0).max(1)
            + np.maximum(-v, 0).max(1))
    keep = viol <= 1e-9
    if not keep.any():
        keep = viol == viol.min()
    return s[keep], v[keep], a[keep], j[keep]


def self_cost(v: np.ndarray, jerk: np.ndarray, w_jerk: float, w_eff: float,
              v_des: float) -> np.ndarray:
    """``w_jerk mean(jerk^2) + w_eff mean((v - v_des)^2)`` per profile (rows)."""
    return w_jerk * np.mean(jerk * jerk, axis=-1) + w_eff * np.mean((v - v_des) ** 2, axis=-1)


def pairwise_terms(s_a: np.ndarray, s_b: np.ndarray, zone: float = 10.0,
                   v_a: np.ndarray | None = None, v_b: np.ndarray | None = None,
                   ramp_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The two parts of :func:`pairwise_cost`, each ``(n_a, n_b)`` over every pair of position
    profiles (rows of ``s_a``, ``s_b``): the gap term ``5 mean(1 / (gap + 1e-4))`` over in-zone
    samples and the *overlap* indicator (bool).

    Without speeds, overlap is a negative bumper gap. With the speed profiles ``v_a`` (the AV's)
    and ``v_b``, it is a gap the lane change cannot use: closer than the lateral gate's margin
    (:func:`merge_marl.baselines.base.lateral_margin`, ``s0 + 0.5 v_a`` with the MV ahead,
    ``s0 + 0.8 v_b`` with it behind). The overlap that *every* pair has in the first samples
    (the state now, and what no profile can change yet) is not counted unless it lasts the
    whole horizon: it decides nothing between the joint choices, and counted it put every pair
    over the brake rule's threshold (an AV stopped 1.9 m ahead of a stopped MV was held still
    for good).

    A sample counts where both are in the conflict zone (``s >= -zone``); with ``ramp_end``
    (m, the merge point 0 for the AV), only where the first player (the AV) has reached it: on
    the ramp it is not in the MV's lane, and an AV waiting just before the merge point would
    otherwise "overlap" every MV that drives past it."""
    if ramp_end is None:
        ramp_end = -zone
    sa, sb = s_a[:, None, :], s_b[None, :, :]
    in_zone = (sa >= ramp_end) & (sb >= -zone)
    raw = np.abs(sa - sb) - road.VEHICLE_LENGTH
    gap = np.maximum(raw, 0.0)
    inv = np.where(in_zone, 1.0 / (gap + 1e-4), 0.0)
    if v_a is None or v_b is None:
        blocked = raw < 0.0
    else:
        blocked = raw < lateral_margin(sb >= sa, v_a[:, None, :], v_b[None, :, :])
    conflict = in_zone & blocked
    # the leading run of samples at which every pair conflicts (none at all if that run is
    # the whole horizon: then no joint choice escapes the overlap, and it must count)
    shared = np.logical_and.accumulate(conflict.all(axis=(0, 1)))
    if shared.all():
        shared[:] = False
    return 5.0 * np.mean(inv, axis=-1), np.any(conflict & ~shared, axis=-1)


def pairwise_cost(s_a: np.ndarray, s_b: np.ndarray, zone: float = 10.0,
                  v_a: np.ndarray | None = None, v_b: np.ndarray | None = None,
                  ramp_end: float | None = None) -> np.ndarray:
    """``(n_a, n_b)`` pairwise cost of every pair of position profiles: the gap term plus
    ``1000`` on overlap (:func:`pairwise_terms`, which defines both)."""
    gap_term, overlap = pairwise_terms(s_a, s_b, zone, v_a, v_b, ramp_end)
    return gap_term + 1000.0 * overlap


def potential(J_av: np.ndarray, J_mv: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The exact potential ``Phi[i, j] = J_av[i] + J_mv[j] + P[i, j]``."""
    return J_av[:, None] + J_mv[None, :] + P


class PGamePolicy(BasePlanner):
    """PGame baseline: exact potential game over sampled quartic profiles, global argmin.

    See the module docstring for the formulation, source and every chosen number.
    """

    description = "exact potential game over sampled quartic speed profiles (vectorised argmin)"

    def __init__(self, decision_every: int = 2, v_des: float = 12.0) -> None:
        super().__init__(decision_every, v_des)

    def decide(self, o: Observed) -> tuple[np.ndarray, dict[str, Any]]:
        opp, leader = queue_neighbours(self.queue, o)
        s_av, v_av, a_av, j_av = action_set(o.s, o.v, o.a, -4.0, 2.5)
        J_av = self_cost(v_av, j_av, 1.0, 1.0, self.v_des)
        lead = self._mv_state(o, leader)
        lead_overlap = np.zeros(len(J_av), dtype=bool)
        if lead is not None:
            t = np.arange(s_av.shape[1]) * road.TS
            s_lead = lead[0] + lead[1] * t
            # the leader is not a player: only the AV's rows change, exactness is kept
            gap_term, overlap = pairwise_terms(s_av, s_lead[None, :], v_a=v_av,
                                               v_b=np.full((1, len(t)), lead[1]), ramp_end=0.0)
            J_av = J_av + gap_term[:, 0] + 1000.0 * overlap[:, 0]
            lead_overlap = overlap[:, 0]
        mv = self._mv_state(o, opp)
        if mv is None:
            i = int(np.argmin(J_av))
            free = ~lead_overlap
            decision = {"decision": "merge", "opponent": None}
        else:
            s_mv, v_mv, _, j_mv = action_set(*mv, road.A_MIN, road.A_MAX)
            J_mv = self_cost(v_mv, j_mv, 1.0, 10.0, 12.0)
            gap_term, overlap = pairwise_terms(s_av, s_mv, v_a=v_av, v_b=v_mv, ramp_end=0.0)
            Phi = potential(J_av, J_mv, gap_term + 1000.0 * overlap)
            i, j = np.unravel_index(int(np.argmin(Phi)), Phi.shape)
            phi = float(Phi[i, j])
            free = ~overlap & ~lead_overlap[:, None]
            point = float(conflict_point(o.s))
            first = bool(_arrival(s_av[i], point) <= _arrival(s_mv[j], point))
            decision = {"decision": "merge" if first else "yield", "opponent": f"mv_{opp}",
                        "potential": phi}
        # the brake rule ("the potential exceeds 1000") is read as its 1000 means: no joint
        # choice free of overlap. The potential's own value also exceeds 1000 when a slow MV's
        # efficiency cost does (10 (12 - v)^2 > 1000 below 2 m/s), which held a stopped AV
        # still beside stopped MVs for good
        if not free.any():
            decision["decision"] = "brake"
            return np.full(1, -2.0), decision
        return a_av[i, 1:1 + self.decision_every].copy(), decision


def _arrival(s: np.ndarray, point: float) -> float:
    """First sample index at which the profile reaches ``point`` (inf if never)."""
    hit = np.flatnonzero(s >= point)
    return float(hit[0]) if len(hit) else np.inf
