"""Forward simulation of the four joint actions of the 2x2 merging game and their costs.

docs/spec.md section 8, "Shared pieces" (forward simulation). Cells in the order of
:mod:`merge_marl.games` (rows AV {0: Yield, 1: Merge}, columns MV {0: Yield, 1: Accelerate}); the
four cells are simulated together (one compiled loop over time and cells,
:func:`_rollout`; its results are the cell arrays of shape ``(..., 2, 2)``), with the
simulator's forward Euler at ``Ts = 0.1`` s.

Behaviours (the IDM formula of :mod:`merge_marl.sim.idm`, gaps measured in the projected
longitudinal coordinate, ``L = 5`` m centre to centre), evaluated by the one IDM,
:func:`merge_marl.sim.idm.idm_acceleration` (AV rows with the AV's parameters, MV rows with the
MV's), for the four cells at once:

* AV Merge: IDM toward the main-road ``leader`` with the desired speed raised by ``boost``
  (3 m/s), ignoring the MV: accelerate to pass the merge point first.
* AV Yield: ``min(IDM to the leader, IDM behind the MV)``: the MV projected onto the ramp is a
  virtual leader.
* MV Yield: ``min(IDM to its leader, IDM behind the projected AV)``.
* MV Accelerate: IDM to its leader with the desired speed raised by ``boost`` (free road
  otherwise), ignoring the AV.

The leader (the main-road vehicle ahead of the opponent) moves at constant speed. The AV uses
IDM with its ``v_des`` and a 1 s headway; the MV the nominal IDM (``IDMParams()``, 12 m/s, 1.5 s
headway). Accelerations are clipped to the MPC's input bounds ``[-4, 2.5]`` (AV) and the
simulator's ``[-6, 3]`` (MV).

Costs per vehicle (means over the ``steps`` of the horizon; chosen numbers in :class:`CostWeights`):

* ``speed``: ``mean (v - v_des)^2`` (m^2/s^2),
* ``comfort``: ``mean a^2 + w_jerk mean jerk^2`` (jerk from successive accelerations),
* ``headway``: ``mean max(0, T_min - gap / v)^2`` for the vehicle that is *behind* (of the AV/MV
  pair; only while both are in the conflict zone, ``s >= -zone``),
* ``unsafe``: 1 when the arrival-time gap at the conflict point is below ``t_safe`` or the two
  overlap (``|s_av - s_mv| < L``) in the conflict zone, else 0.

``C_AV = w_speed speed + w_comfort comfort + w_headway headway + penalty unsafe``;
``C_MV(beta) = beta speed + (1 - beta) w_headway headway + w_comfort comfort + penalty unsafe``,
with ``beta`` the MV's aggressiveness (weight of speed against headway; SE-MPC's MV payoff).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from merge_marl.games import conflict_point, mean_acceleration
from merge_marl.sim import road
from merge_marl.sim.idm import IDMParams, _idm, param_vector

#: The MV's nominal IDM (NE-MPC scores MVs with it, not with their true style).
NOMINAL_MV = IDMParams()
#: MPC input bounds (m/s^2), also used for the AV here.
AV_A_MIN, AV_A_MAX = -4.0, 2.5


@dataclass(frozen=True)
class CostWeights:
    """Weights and thresholds of the cell costs (chosen; the formulation gives the terms only).

    ``w_speed`` (1/(m/s)^2), ``w_comfort`` (1/(m/s^2)^2), ``w_jerk`` (relative weight of jerk^2
    inside comfort), ``w_headway``, ``penalty`` (added when unsafe), ``t_min`` (s, headway
    threshold), ``t_safe`` (s, arrival-time gap), ``zone`` (m before the merge point).
    """

    w_speed: float = 1.0
    w_comfort: float = 1.0
    w_jerk: float = 0.1
    w_headway: float = 10.0
    penalty: float = 100.0
    t_min: float = 1.0
    t_safe: float = 1.0
    zone: float = 10.0


@dataclass(frozen=True)
class JointRollout:
    """Trajectories ``(..., 2, 2, steps + 1)`` of the AV and the MV per cell, and the cost
    terms ``(..., 2, 2)``: ``speed_*``, ``comfort_*``, ``headway_*`` and ``unsafe``."""

    av_s: np.ndarray
    av_v: np.ndarray
    av_a: np.ndarray
    mv_s: np.ndarray
    mv_v: np.ndarray
    mv_a: np.ndarray
    speed_av: np.ndarray
    speed_mv: np.ndarray
    comfort_av: np.ndarray
    comfort_mv: np.ndarray
    headway_av: np.ndarray
    headway_mv: np.ndarray
    unsafe: np.ndarray

    def c_av(self, w: CostWeights = CostWeights()) -> np.ndarray:
        """The AV's cost matrix ``(..., 2, 2)``."""
        return (w.w_speed * self.speed_av + w.w_comfort * self.comfort_av
                + w.w_headway * self.headway_av + w.penalty * self.unsafe)

    def c_mv(self, beta=0.5, w: CostWeights = CostWeights()) -> np.ndarray:
        """The MV's cost matrix ``(..., 2, 2)`` for aggressiveness ``beta`` in [0, 1]."""
        beta = np.asarray(beta, dtype=float)[..., None, None]
        if np.any((beta < 0) | (beta > 1)):
            raise ValueError(f"beta must be in [0, 1], got {beta.ravel()}")
        return (beta * self.speed_mv + (1 - beta) * w.w_headway * self.headway_mv
                + w.w_comfort * self.comfort_mv + w.penalty * self.unsafe)


def _arrival_time(s: np.ndarray, v: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Time (s) at which trajectories ``s`` ``(..., K+1)`` reach ``point`` (linear
    interpolation; negative if already past at t = 0, extrapolated beyond the horizon)."""
    ts = road.TS
    K = s.shape[-1] - 1
    p = point[..., None]
    after = s >= p
    v0 = np.maximum(v[..., 0], 0.1)
    past = (s[..., 0] - point) / v0
    first = np.argmax(after, axis=-1)
    reached = after.any(axis=-1)
    k = np.maximum(first, 1)
    s_hi = np.take_along_axis(s, k[..., None], -1)[..., 0]
    s_lo = np.take_along_axis(s, (k - 1)[..., None], -1)[..., 0]
    frac = (point - s_lo) / np.maximum(s_hi - s_lo, 1e-9)
    t_cross = (k - 1 + frac) * ts
    t_late = K * ts + (point - s[..., -1]) / np.maximum(v[..., -1], 0.1)
    return np.where(after[..., 0], -past, np.where(reached, t_cross, t_late))


def simulate_joint(av_s: float, av_v: float, av_a: float, mv_s: float, mv_v: float,
                   mv_a: float, leader_s: float | None = None, leader_v: float | None = None,
                   v_des: float = 12.0, steps: int = 30, boost: float = 3.0,
                   av_headway: float = 1.0, mv_params: IDMParams = NOMINAL_MV,
                   mv_headway: float = 1.5, yield_margin: float = 1.5,
                   weights: CostWeights = CostWeights()) -> JointRollout:
    """Roll the four joint actions forward ``steps`` steps (default 30 = 3 s, the MPC horizon)
    from the given states (m, m/s, m/s^2) and score them. ``leader_*``: the main-road vehicle
    ahead of the MV (None: free road). ``v_des``: the AV's desired speed (m/s).

    A yielding vehicle whose opponent is still *behind* it (negative projected gap, where IDM
    would brake fully) instead brakes with the constant deceleration that brings it to the
    conflict point ``yield_margin`` s after the opponent (the paper's control law
    ``a = 2 (d - v t) / t^2``), never harder than IDM's full braking.
    """
    for name, val in (("av_s", av_s), ("av_v", av_v), ("av_a", av_a), ("mv_s", mv_s),
                      ("mv_v", mv_v), ("mv_a", mv_a), ("v_des", v_des)):
        if not np.isfinite(val):
            raise ValueError(f"{name} must be finite, got {val!r}")
    if (leader_s is None) != (leader_v is None):
        raise ValueError("give both leader_s and leader_v, or neither")
    if not isinstance(steps, int) or steps < 2:
        raise ValueError(f"steps must be an integer >= 2, got {steps!r}")
    mp = mv_params
    av_idm = IDMParams(v0=v_des, a_max=AV_A_MAX, b=2.0, s0=2.0)  # v0 per cell in _rollout
    traj_x = np.empty((steps + 1, 2, 2, 2))
    traj_v = np.empty((steps + 1, 2, 2, 2))
    has_leader = leader_s is not None
    _rollout(float(av_s), max(float(av_v), 0.0), float(mv_s), max(float(mv_v), 0.0),
             float(leader_s) if has_leader else 1.0e9, float(leader_v) if has_leader else 0.0,
             has_leader, float(v_des), float(boost), float(av_headway), float(mv_headway),
             float(yield_margin), float(mp.v0), float(conflict_point(float(av_s))),
             param_vector(av_idm), param_vector(mp), _ROLLOUT_CONSTANTS, traj_x, traj_v)
    S = np.moveaxis(traj_x, 0, -1)       # (2 vehicles, 2, 2, steps + 1)
    Vt = np.moveaxis(traj_v, 0, -1)
    A = np.empty_like(Vt)
    A[0, ..., 0], A[1, ..., 0] = av_a, mv_a
    A[..., 1:] = np.diff(Vt, axis=-1) / road.TS
    return _score(S[0], Vt[0], A[0], S[1], Vt[1], A[1], v_des, mp.v0, weights)


#: The rollout's constants (they travel as an argument: Numba's disk cache would not notice a
#: changed constant): the acceleration bounds (m/s^2) of the AV (the MPC's) and the MV (the
#: road's), the step (s), the vehicle length (m).
_ROLLOUT_CONSTANTS = np.array([AV_A_MIN, AV_A_MAX, road.A_MIN, road.A_MAX, road.TS,
                               road.VEHICLE_LENGTH])


@njit(cache=True)
def _yielding(x, v, x_opp, v_opp, point, yield_margin, behind_opp):
    """The acceleration (m/s^2) of a yielding vehicle at ``x`` (m) and ``v`` (m/s) against its
    opponent at ``x_opp``, ``v_opp``: ``behind_opp``, its IDM acceleration behind the opponent
    as a virtual leader; with the opponent still behind it, the mean acceleration that brings it
    to the conflict ``point`` ``yield_margin`` s after the opponent (at least 0.5 s ahead), kept
    between ``behind_opp`` and 0."""
    if x_opp >= x:
        return behind_opp
    t = max((point - x_opp) / max(v_opp, 0.1) + yield_margin, 0.5)
    return min(max(mean_acceleration(point - x, v, t), behind_opp), 0.0)


@njit(cache=True)
def _rollout(av_s, av_v, mv_s, mv_v, leader_s, leader_v, has_leader, v_des, boost, av_hw,
             mv_hw, yield_margin, mv_v0, point, av_prm, mv_prm, consts, traj_x, traj_v):
    """The four cells' forward Euler (module docstring) into ``traj_x``/``traj_v`` ``(steps +
    1, 2 vehicles (AV, MV), 2 AV actions, 2 MV actions)`` (m, m/s). Per step and cell, the four
    evaluations of the one IDM (:func:`merge_marl.sim.idm._idm`; ``av_prm``/``mv_prm`` from
    :func:`merge_marl.sim.idm.param_vector`): AV -> leader (v0 raised by ``boost`` when it
    merges), AV -> MV (virtual), MV -> leader (raised when it accelerates), MV -> AV (virtual);
    a yielding vehicle with its opponent still behind follows the arrival law instead. The
    leader (``has_leader`` false: none, free road) moves at constant speed."""
    ts, length = consts[4], consts[5]
    a_s0, a_amax, a_b, a_delta, a_min_gap = av_prm[0], av_prm[1], av_prm[2], int(av_prm[3]), \
        av_prm[6]
    m_s0, m_amax, m_b, m_delta, m_min_gap = mv_prm[0], mv_prm[1], mv_prm[2], int(mv_prm[3]), \
        mv_prm[6]
    for i in range(2):  # AV: 0 Yield, 1 Merge
        for j in range(2):  # MV: 0 Yield, 1 Accelerate
            xa, xm, xl, va, vm = av_s, mv_s, leader_s, av_v, mv_v
            traj_x[0, 0, i, j], traj_x[0, 1, i, j] = xa, xm
            traj_v[0, 0, i, j], traj_v[0, 1, i, j] = va, vm
            v0_av = v_des + boost if i == 1 else v_des
            v0_mv = mv_v0 + boost if j == 1 else mv_v0
            for k in range(traj_x.shape[0] - 1):
                if has_leader:
                    i0 = _idm(va, xl - xa - length, va - leader_v, True, av_hw, a_s0, a_amax,
                              a_b, a_delta, v0_av, a_min_gap)
                    i2 = _idm(vm, xl - xm - length, vm - leader_v, True, mv_hw, m_s0, m_amax,
                              m_b, m_delta, v0_mv, m_min_gap)
                else:
                    i0 = _idm(va, 1.0, 0.0, False, av_hw, a_s0, a_amax, a_b, a_delta, v0_av,
                              a_min_gap)
                    i2 = _idm(vm, 1.0, 0.0, False, mv_hw, m_s0, m_amax, m_b, m_delta, v0_mv,
                              m_min_gap)
                # a yielding vehicle follows its opponent as a virtual leader, or, with the
                # opponent still behind it, arrives yield_margin s after it
                ua = i0
                if i == 0:  # the AV yields
                    i1 = _idm(va, xm - xa - length, va - vm, True, av_hw, a_s0, a_amax, a_b,
                              a_delta, v_des, a_min_gap)
                    ua = min(i0, _yielding(xa, va, xm, vm, point, yield_margin, i1))
                ua = min(max(ua, consts[0]), consts[1])
                um = min(i2, m_amax)
                if j == 0:  # the MV yields
                    i3 = _idm(vm, xa - xm - length, vm - va, True, mv_hw, m_s0, m_amax, m_b,
                              m_delta, mv_v0, m_min_gap)
                    um = min(i2, _yielding(xm, vm, xa, va, point, yield_margin, i3))
                um = min(max(um, consts[2]), consts[3])
                xa, xm, xl = xa + va * ts, xm + vm * ts, xl + leader_v * ts
                va = max(va + ua * ts, 0.0)
                vm = max(vm + um * ts, 0.0)
                traj_x[k + 1, 0, i, j], traj_x[k + 1, 1, i, j] = xa, xm
                traj_v[k + 1, 0, i, j], traj_v[k + 1, 1, i, j] = va, vm


def _score(S_av, V_av, A_av, S_mv, V_mv, A_mv, v_des, v_des_mv, w: CostWeights) -> JointRollout:
    ts, L = road.TS, road.VEHICLE_LENGTH
    acc_av, acc_mv = A_av[..., 1:], A_mv[..., 1:]

    def comfort(a):
        jerk = np.diff(a, axis=-1) / ts
        return np.mean(a * a, axis=-1) + w.w_jerk * np.mean(jerk * jerk, axis=-1)

    sa, sm, va, vm = S_av[..., 1:], S_mv[..., 1:], V_av[..., 1:], V_mv[..., 1:]
    in_zone = (sa >= -w.zone) & (sm >= -w.zone)
    gap = np.abs(sa - sm) - L
    av_behind = sa < sm
    thw_av = np.maximum(0.0, w.t_min - gap / np.maximum(va, 0.1))
    thw_mv = np.maximum(0.0, w.t_min - gap / np.maximum(vm, 0.1))
    head_av = np.mean(np.where(in_zone & av_behind, thw_av, 0.0) ** 2, axis=-1)
    head_mv = np.mean(np.where(in_zone & ~av_behind, thw_mv, 0.0) ** 2, axis=-1)
    point = np.full(S_av.shape[:-1], float(conflict_point(float(S_av[0, 0, 0]))))
    dt = np.abs(_arrival_time(S_av, V_av, point) - _arrival_time(S_mv, V_mv, point))
    overlap = np.any(in_zone & (gap < 0.0), axis=-1)
    unsafe = ((dt < w.t_safe) | overlap).astype(float)
    return JointRollout(S_av, V_av, A_av, S_mv, V_mv, A_mv,
                        np.mean((va - v_des) ** 2, axis=-1), np.mean((vm - v_des_mv) ** 2, axis=-1),
                        comfort(acc_av), comfort(acc_mv), head_av, head_mv, unsafe)
