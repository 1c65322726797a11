"""The paper's 2x2 merging game (Section III-C, with docs/spec.md section 7's sign conventions).

Strategies: AV {Yield (row 0, prob p), Merge (row 1)}; MV {Yield (column 0, prob q),
Accelerate (column 1)}. Payoffs are negated costs ``U = -J_av``, ``V = -J_mv`` with

    J_i = omega_i * J_eff,i + (1 - omega_i) * J_comf,i + omega_s * J_safe

* ``J_eff,i = t_i`` (s): going first (AV Merge / MV Accelerate) means arriving at least ``T`` s
  before the opponent, ``t_i = min(d_-i / v_-i - T, d_i / v_i)``; yielding, at least ``T`` s after
  it, ``t_i = max(d_-i / v_-i + T, d_i / v_i)``; ``t_i >= t_min``. (With the plain form
  ``t_i = d_-i / v_-i -+ T`` a vehicle already more than ``T`` ahead would have to *slow down* to
  merge, and one already far behind to speed up to yield. The ``min``/``max`` with its own
  arrival at current speed ``d_i / v_i`` keeps the terms' meaning there and changes nothing when
  the two arrive within ``T`` of each other, e.g. the worked example of docs/spec.md section 7.)
* The MV's main-lane leader (its projected arrival ``t_lead``, optional) bounds how early the
  MV can go first: accelerating cannot bring it closer than ``T`` behind its own leader
  (unless it already is), ``t_acc = max(min(d_av / v_av - T, d_mv / v_mv),
  min(t_lead + T, d_mv / v_mv))``. Without this the 2x2 reduction makes an MV whose leader is
  close always "yield" to an AV sitting ``T`` behind that leader, whatever its style, because
  going ``T`` before the AV would mean catching its own leader: the AV could then never merge
  behind a platoon of aggressive drivers (the paper's Scenario III).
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
from numba import njit

#: The game's safe time headway T (s), docs/spec.md section 7.
SAFE_HEADWAY = 1.5
#: Lower guard on the arrival times t_i (s).
T_MIN = 0.5
#: Lower guard on speeds used as divisors (m/s).
V_MIN = 0.1

AV_YIELD, AV_MERGE = 0, 1
MV_YIELD, MV_ACCELERATE = 0, 1


@njit(cache=True)
def conflict_point(s_av):
    """Position (m, main-road coordinate) where the AV's cut-in happens: the merge point
    (``s = 0``) while the AV is upstream of it, the AV's own position once it is in the
    convergence area. The one definition every model uses (the game, the MV driver, the
    planners' forward simulation, the figures); ``s_av`` a float or an array."""
    return np.maximum(s_av, 0.0)


def game_distances(s_av, v_av, s_mv, v_mv):
    """Distances and speeds of both players to the :func:`conflict_point`.

    Returns ``(d_av, v_av, d_mv, v_mv)`` in m and m/s with speeds floored at :data:`V_MIN`.
    """
    if all(isinstance(x, float | int) for x in (s_av, v_av, s_mv, v_mv)):  # one pair: floats
        conflict = float(conflict_point(float(s_av)))
        return conflict - s_av, max(float(v_av), V_MIN), conflict - s_mv, max(float(v_mv), V_MIN)
    s_av = np.asarray(s_av, dtype=float)
    conflict = conflict_point(s_av)
    return (conflict - s_av, np.maximum(v_av, V_MIN), conflict - np.asarray(s_mv, dtype=float),
            np.maximum(v_mv, V_MIN))


@njit(cache=True)
def mean_acceleration(d, v, t):
    """``a = 2 (d - v t) / t^2`` (m/s^2): constant acceleration covering ``d`` m in ``t`` s
    from ``v`` m/s (compiled: the game, the MV driver and the planners' rollout call it)."""
    return 2.0 * (d - v * t) / (t * t)


@njit(cache=True)
def _strategy_times(d_av, v_av, d_mv, v_mv, t_lead, T, t_min):
    """Arrival times (s) of AV Yield, AV Merge, MV Yield, MV Accelerate (module docstring)."""
    own_av = d_av / max(v_av, V_MIN)
    own_mv = d_mv / max(v_mv, V_MIN)
    behind_lead = t_lead + T
    return (max(max(own_mv + T, own_av), t_min),                    # AV Yield: >= T after
            max(min(own_mv - T, own_av), t_min),                    # AV Merge: >= T before
            max(max(own_av + T, own_mv), t_min),                    # MV Yield
            max(max(min(own_av - T, own_mv), min(behind_lead, own_mv)), t_min))  # MV Accel.


@njit(cache=True)
def mv_best_response_yields(d_av, v_av, d_mv, v_mv, omega_mv, t_lead, T, t_min):
    """The MV's best response to AV Merge (True = Yield): ``V[Merge, Yield] > V[Merge, Acc]``,
    i.e. ``J_mv(Yield) < J_mv(Accelerate) + J_safe``, from the cells of :func:`_game_row`
    without building the bimatrix (the MV driver model calls it every step). Ties go to
    Accelerate (the MV keeps its right of way). The one home of the MV's decision."""
    t = _strategy_times(d_av, v_av, d_mv, v_mv, t_lead, T, t_min)
    a_av_merge = mean_acceleration(d_av, v_av, t[1])
    a_y = mean_acceleration(d_mv, v_mv, t[2])
    a_a = mean_acceleration(d_mv, v_mv, t[3])
    cost_yield = omega_mv * t[2] + (1 - omega_mv) * (a_y * a_y)
    cost_accel = omega_mv * t[3] + (1 - omega_mv) * (a_a * a_a) + abs(a_av_merge + a_a)
    return cost_yield < cost_accel


@njit(cache=True)
def _best_response_kernel(d_av, v_av, d_mv, v_mv, omega_mv, t_lead, T, t_min, out):
    for i in range(d_av.shape[0]):
        out[i] = mv_best_response_yields(d_av[i], v_av[i], d_mv[i], v_mv[i], omega_mv[i],
                                         t_lead[i], T, t_min)


@njit(cache=True)
def _game_row(d_av, v_av, d_mv, v_mv, w_av, w_mv, t_lead, T, t_min, times, U, V, i):
    """One game into row ``i`` of ``times`` ``(., 4)`` = AV Yield, AV Merge, MV Yield, MV
    Accelerate arrival times (s) and ``U``, ``V`` ``(., 4)`` = cells (Y,Y), (Y,A), (M,Y), (M,A)
    of the AV's and the MV's payoffs."""
    t = _strategy_times(d_av, v_av, d_mv, v_mv, t_lead, T, t_min)
    a = (mean_acceleration(d_av, v_av, t[0]), mean_acceleration(d_av, v_av, t[1]),
         mean_acceleration(d_mv, v_mv, t[2]), mean_acceleration(d_mv, v_mv, t[3]))
    for k in range(4):
        times[i, k] = t[k]
    for av in range(2):          # 0 Yield, 1 Merge
        own = w_av * t[av] + (1 - w_av) * (a[av] * a[av])
        for mv in range(2):      # 0 Yield, 1 Accelerate
            own_m = w_mv * t[2 + mv] + (1 - w_mv) * (a[2 + mv] * a[2 + mv])
            conflict = 1.0 if av == mv else 0.0  # (Yield, Yield) and (Merge, Accelerate)
            safety = abs(a[av] + a[2 + mv])
            U[i, 2 * av + mv] = -(own + conflict * safety)
            V[i, 2 * av + mv] = -(own_m + conflict * safety)


@njit(cache=True)
def _game_kernel(d_av, v_av, d_mv, v_mv, w_av, w_mv, t_lead, T, t_min, times, U, V):
    """:func:`_game_row` for every row of the flat inputs: one loop for one game or a batch."""
    for i in range(d_av.shape[0]):
        _game_row(d_av[i], v_av[i], d_mv[i], v_mv[i], w_av[i], w_mv[i], t_lead[i], T, t_min,
                  times, U, V, i)


@njit(cache=True)
def _threshold_one(d_av, v_av, d_mv, v_mv, t_lead, T, t_min):
    """:func:`mv_yield_threshold` of one game (the same operations as its array path)."""
    times, U, V = np.empty((2, 4)), np.empty((2, 4)), np.empty((2, 4))
    _game_row(d_av, v_av, d_mv, v_mv, 0.5, 0.0, t_lead, T, t_min, times, U, V, 0)
    _game_row(d_av, v_av, d_mv, v_mv, 0.5, 1.0, t_lead, T, t_min, times, U, V, 1)
    c0 = V[0, 2] - V[0, 3]
    c1 = (V[1, 2] - V[1, 3]) - c0
    return -c0 / c1 if c1 != 0 else np.nan


def _solve_games(d_av, v_av, d_mv, v_mv, omega_av, omega_mv, T, t_min, t_lead):
    """Broadcast the inputs, run :func:`_game_kernel`, return ``(shape, times, U, V)``."""
    args = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in
                                 (d_av, v_av, d_mv, v_mv, omega_av, omega_mv, t_lead)))
    shape = args[0].shape
    flat = [np.ascontiguousarray(x).reshape(-1) for x in args]
    n = flat[0].shape[0]
    times, U, V = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4))
    _game_kernel(*flat, float(T), float(t_min), times, U, V)
    return shape, times, U, V


def arrival_times(d_av, v_av, d_mv, v_mv, T: float = SAFE_HEADWAY, t_min: float = T_MIN,
                  t_lead=-np.inf):
    """Arrival times (s) per strategy.

    Returns ``t_av[..., (Yield, Merge)]`` and ``t_mv[..., (Yield, Accelerate)]``. ``t_lead``
    (s) is the projected arrival of the MV's main-lane leader (``-inf``: none).
    """
    shape, times, _, _ = _solve_games(d_av, v_av, d_mv, v_mv, 0.5, 0.5, T, t_min, t_lead)
    return times[:, :2].reshape((*shape, 2)), times[:, 2:].reshape((*shape, 2))


def payoff_matrices(d_av, v_av, d_mv, v_mv, omega_av, omega_mv,
                    T: float = SAFE_HEADWAY, t_min: float = T_MIN, t_lead=-np.inf):
    """The bimatrix ``(U, V)``, each ``(..., 2, 2)``: rows AV Yield/Merge, columns MV Yield/Acc.

    ``d`` are distances to the conflict point (m), ``v`` speeds (m/s), ``omega`` the styles,
    ``t_lead`` (s) the projected arrival of the MV's leader (see :func:`arrival_times`).
    Every argument broadcasts; one compiled loop (:func:`_game_kernel`) evaluates the games.
    """
    shape, _, U, V = _solve_games(d_av, v_av, d_mv, v_mv, omega_av, omega_mv, T, t_min, t_lead)
    return U.reshape((*shape, 2, 2)), V.reshape((*shape, 2, 2))


def mv_yields_to_merge(d_av, v_av, d_mv, v_mv, omega_mv,
                       T: float = SAFE_HEADWAY, t_min: float = T_MIN, t_lead=-np.inf):
    """The MV's best response to AV Merge, broadcasting: True = Yield
    (:func:`mv_best_response_yields` elementwise). Does not depend on the AV's style."""
    args = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in
                                 (d_av, v_av, d_mv, v_mv, omega_mv, t_lead)))
    flat = [np.ascontiguousarray(x).reshape(-1) for x in args]
    out = np.empty(flat[0].shape[0], dtype=np.bool_)
    _best_response_kernel(*flat, float(T), float(t_min), out)
    return out.reshape(args[0].shape) if args[0].ndim else bool(out[0])


def mv_yield_threshold(d_av, v_av, d_mv, v_mv, T: float = SAFE_HEADWAY, t_min: float = T_MIN,
                       t_lead=-np.inf):
    """The ``omega`` below which the MV's best response to AV Merge is Yield (closed form).

    ``V[M, Y] - V[M, A]`` is affine in ``omega``: ``c0 + c1 * omega``; the threshold is
    ``-c0 / c1`` (NaN when ``c1 == 0``).
    """
    if all(isinstance(x, float | int) for x in (d_av, v_av, d_mv, v_mv, t_lead)):
        return _threshold_one(float(d_av), float(v_av), float(d_mv), float(v_mv),
                              float(t_lead), float(T), float(t_min))  # one game: no arrays
    _, V0 = payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, 0.0, T, t_min, t_lead)
    _, V1 = payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, 1.0, T, t_min, t_lead)
    c0 = V0[..., AV_MERGE, MV_YIELD] - V0[..., AV_MERGE, MV_ACCELERATE]
    c1 = (V1[..., AV_MERGE, MV_YIELD] - V1[..., AV_MERGE, MV_ACCELERATE]) - c0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c1 != 0, -c0 / c1, np.nan)


# --------------------------------------------------------------------------- replicator dynamics
#: The four pure corners ``(p, q)``, in the order :func:`_ess_corners` evaluates them.
CORNERS: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (1, 0), (1, 1))


def _check_bimatrix(U, V) -> tuple[np.ndarray, np.ndarray]:
    U = np.asarray(U, dtype=float)
    V = np.asarray(V, dtype=float)
    if U.shape[-2:] != (2, 2) or V.shape[-2:] != (2, 2):
        raise ValueError(f"U and V must be (..., 2, 2) payoff matrices, got shapes "
                         f"{U.shape} and {V.shape}")
    if not (np.all(np.isfinite(U)) and np.all(np.isfinite(V))):
        raise ValueError("payoff matrices U and V must be finite")
    return U, V


def _ess_corners(U: np.ndarray, V: np.ndarray) -> list[tuple[int, int]]:
    """The ESS corners of one validated 2x2 game: at a pure corner the replicator Jacobian is
    diagonal, ``lambda_1 = (1 - 2p)(E_AV1 - E_AV2)``, ``lambda_2 = (1 - 2q)(E_MV1 - E_MV2)``
    (in Python floats: the planner calls this at 5 Hz)."""
    (u00, u01), (u10, u11) = U.tolist()
    (v00, v01), (v10, v11) = V.tolist()
    du0, du1, dv0, dv1 = u01 - u11, u00 - u10, v10 - v11, v00 - v01
    lam = ((du0, dv0), (du1, -dv0), (-du0, dv1), (-du1, -dv1))  # CORNERS order
    return [c for c, (l1, l2) in zip(CORNERS, lam, strict=True) if l1 < 0 and l2 < 0]


def ess(U, V) -> list[tuple[int, int]]:
    """The ESS corners ``(p*, q*)`` of one 2x2 bimatrix game (docs/spec.md section 7b).

    ``U[i][j]``, ``V[i][j]``: AV's and MV's payoffs, ``i`` in {0: AV Yield, 1: AV Merge},
    ``j`` in {0: MV Yield, 1: MV Accelerate}; ``p`` = P(AV Yield), ``q`` = P(MV Yield).
    A corner is an ESS when both Jacobian eigenvalues are strictly negative, which for a
    bimatrix game is the same as being a strict Nash equilibrium. Empty list: no ESS.
    """
    U, V = _check_bimatrix(U, V)
    if U.shape != (2, 2) or V.shape != (2, 2):
        raise ValueError(f"ess() takes one game (2x2 matrices), got shapes {U.shape}, {V.shape}; "
                         "use ess_mask() for batches")
    return _ess_corners(U, V)


def interior_rest_point(U, V) -> tuple[float, float] | None:
    """The interior rest point ``(p0, q0)`` of the replicator dynamics, or None.

    ``q0`` makes the AV indifferent (``E_AV1 = E_AV2``), ``p0`` the MV. None when either
    indifference has no solution in the open unit square (or the payoffs are degenerate).
    """
    U, V = _check_bimatrix(U, V)
    a0 = U[0, 1] - U[1, 1]               # AV advantage of Yield when q = 0
    a1 = (U[0, 0] - U[1, 0]) - a0        # its slope in q
    b0 = V[1, 0] - V[1, 1]               # MV advantage of Yield when p = 0
    b1 = (V[0, 0] - V[0, 1]) - b0        # its slope in p
    if a1 == 0 or b1 == 0:
        return None
    q0, p0 = -a0 / a1, -b0 / b1
    if 0 < p0 < 1 and 0 < q0 < 1:
        return float(p0), float(q0)
    return None


def solve_game(U, V) -> tuple[float, float, str]:
    """The strategy pair the AV decides by: ``(p*, q*, label)``.

    * One ESS: that corner, label ``"(p, q)"``.
    * Several ESS (a coordination game): the one with the larger AV payoff, ties to the first
      in :data:`CORNERS` order (AV Yield first, the cautious choice).
    * No ESS: the time average of the replicator orbit, i.e. the interior rest point
      (label ``"none"``); in a degenerate game without one, ``(0.5, 0.5)``, which the decision
      rule ``p* < q*`` reads as Yield (the cautious choice).
    """
    U, V = _check_bimatrix(U, V)
    corners = _ess_corners(U, V) if U.shape == V.shape == (2, 2) else ess(U, V)
    if corners:
        p, q = max(corners, key=lambda c: (_corner_payoff(U, c), -CORNERS.index(c)))
        return float(p), float(q), f"({p}, {q})"
    rest = interior_rest_point(U, V)
    if rest is None:
        return 0.5, 0.5, "none"
    return rest[0], rest[1], "none"


def _corner_payoff(U: np.ndarray, corner: tuple[int, int]) -> float:
    """AV payoff at a pure corner ``(p, q)``: AV plays Yield iff p = 1, MV Yield iff q = 1."""
    p, q = corner
    return float(U[0 if p == 1 else 1, 0 if q == 1 else 1])
