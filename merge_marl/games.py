"""The paper's 2x2 merging game (Section III-C, with DESIGN.md section 7's sign conventions).

Strategies: AV {Yield (row 0, prob p), Merge (row 1)}; MV {Yield (column 0, prob q),
Accelerate (column 1)}. Payoffs are negated costs ``U = -J_av``, ``V = -J_mv`` with

    J_i = omega_i * J_eff,i + (1 - omega_i) * J_comf,i + omega_s * J_safe

* ``J_eff,i = t_i`` (s): going first (AV Merge / MV Accelerate) means arriving ``T`` s before the
  opponent, ``t_i = d_-i / v_-i - T``; yielding, ``t_i = d_-i / v_-i + T``; ``t_i >= t_min``.
* ``J_comf,i = a_i^2`` (m^2/s^4), ``a_i = 2 (d_i - v_i t_i) / t_i^2``, the mean acceleration that
  brings vehicle ``i`` to the conflict point at ``t_i``.
* ``J_safe = |a_i + a_-i|`` with ``omega_s = 1`` in the conflicting cells (Merge, Accelerate) and
  (Yield, Yield), 0 otherwise.

``T`` is the game's safe time headway, one constant for everyone (:data:`SAFE_HEADWAY`); an MV's
driving style enters the game only through ``omega``. All functions broadcast over leading
dimensions, so the same code serves one game or a batch of them.
"""

from __future__ import annotations

import numpy as np

#: The game's safe time headway T (s), DESIGN.md section 7.
SAFE_HEADWAY = 1.5
#: Lower guard on the arrival times t_i (s).
T_MIN = 0.5
#: Lower guard on speeds used as divisors (m/s).
V_MIN = 0.1

AV_YIELD, AV_MERGE = 0, 1
MV_YIELD, MV_ACCELERATE = 0, 1


def game_distances(s_av, v_av, s_mv, v_mv):
    """Distances and speeds of both players to the conflict point.

    The conflict point is the merge point (``s = 0``) while the AV is upstream of it, and the
    AV's own position once it is in the convergence area (there the AV's cut-in happens where it
    is). Returns ``(d_av, v_av, d_mv, v_mv)`` in m and m/s with speeds floored at :data:`V_MIN`.
    """
    s_av = np.asarray(s_av, dtype=float)
    conflict = np.maximum(s_av, 0.0)
    return (conflict - s_av, np.maximum(v_av, V_MIN), conflict - np.asarray(s_mv, dtype=float),
            np.maximum(v_mv, V_MIN))


def mean_acceleration(d, v, t):
    """``a = 2 (d - v t) / t^2`` (m/s^2): constant acceleration covering ``d`` m in ``t`` s."""
    return 2.0 * (d - v * t) / (t * t)


def arrival_times(d_av, v_av, d_mv, v_mv, T: float = SAFE_HEADWAY, t_min: float = T_MIN):
    """Arrival times (s) per strategy.

    Returns ``t_av[..., (Yield, Merge)]`` and ``t_mv[..., (Yield, Accelerate)]``.
    """
    base_av = np.asarray(d_mv, dtype=float) / np.maximum(v_mv, V_MIN)
    base_mv = np.asarray(d_av, dtype=float) / np.maximum(v_av, V_MIN)
    t_av = np.stack([base_av + T, base_av - T], axis=-1)
    t_mv = np.stack([base_mv + T, base_mv - T], axis=-1)
    return np.maximum(t_av, t_min), np.maximum(t_mv, t_min)


def payoff_matrices(d_av, v_av, d_mv, v_mv, omega_av, omega_mv,
                    T: float = SAFE_HEADWAY, t_min: float = T_MIN):
    """The bimatrix ``(U, V)``, each ``(..., 2, 2)``: rows AV Yield/Merge, columns MV Yield/Acc.

    ``d`` are distances to the conflict point (m), ``v`` speeds (m/s), ``omega`` the styles.
    """
    t_av, t_mv = arrival_times(d_av, v_av, d_mv, v_mv, T, t_min)
    a_av = mean_acceleration(np.asarray(d_av, float)[..., None], np.asarray(v_av, float)[..., None],
                             t_av)
    a_mv = mean_acceleration(np.asarray(d_mv, float)[..., None], np.asarray(v_mv, float)[..., None],
                             t_mv)
    w_av = np.asarray(omega_av, dtype=float)[..., None, None]
    w_mv = np.asarray(omega_mv, dtype=float)[..., None, None]
    # cell (i, j): AV plays i, MV plays j
    own_av = w_av * t_av[..., :, None] + (1 - w_av) * (a_av ** 2)[..., :, None]
    own_mv = w_mv * t_mv[..., None, :] + (1 - w_mv) * (a_mv ** 2)[..., None, :]
    safety = np.abs(a_av[..., :, None] + a_mv[..., None, :])
    conflict = np.array([[1.0, 0.0], [0.0, 1.0]])  # (Yield, Yield) and (Merge, Accelerate)
    U = -(own_av + conflict * safety)
    V = -(own_mv + conflict * safety)
    return U, V


def mv_yields_to_merge(d_av, v_av, d_mv, v_mv, omega_mv,
                       T: float = SAFE_HEADWAY, t_min: float = T_MIN):
    """The MV's best response to AV Merge: True = Yield (``V[Merge, Yield] > V[Merge, Acc]``).

    Does not depend on the AV's style. Ties go to Accelerate (the MV keeps its right of way).
    """
    _, V = payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, omega_mv, T, t_min)
    return V[..., AV_MERGE, MV_YIELD] > V[..., AV_MERGE, MV_ACCELERATE]


def mv_yield_threshold(d_av, v_av, d_mv, v_mv, T: float = SAFE_HEADWAY, t_min: float = T_MIN):
    """The ``omega`` below which the MV's best response to AV Merge is Yield (closed form).

    ``V[M, Y] - V[M, A]`` is affine in ``omega``: ``c0 + c1 * omega``; the threshold is
    ``-c0 / c1`` (NaN when ``c1 == 0``).
    """
    _, V0 = payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, 0.0, T, t_min)
    _, V1 = payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, 1.0, T, t_min)
    c0 = V0[..., AV_MERGE, MV_YIELD] - V0[..., AV_MERGE, MV_ACCELERATE]
    c1 = (V1[..., AV_MERGE, MV_YIELD] - V1[..., AV_MERGE, MV_ACCELERATE]) - c0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c1 != 0, -c0 / c1, np.nan)
