"""Batched IDM car-following with the reactive merge decision (DESIGN.md section 6).

Pure functions of MV observations (layout in :mod:`merge_marl.observation`), so the single-agent
policy (``merge_marl.policies.idm``) and the vector env run the same arithmetic on arrays of any
leading shape.

IDM (Treiber): ``a = a_max * [1 - (v / v0)^delta - (s* / gap)^2]``,
``s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))``, ``dv = v - v_leader``, ``gap`` the
bumper-to-bumper distance floored at :data:`MIN_GAP`; no leader means the free-road term only.

Reactive mode: an MV is *challenged* while the AV signals (has not merged) and, at current speeds,
the AV would reach the conflict point before the MV but not before the MV's real leader (the MV
is the one immediately behind the AV in arrival order). It then decides each step:

* ``rule="game"``: its best response to AV Merge in the paper's 2x2 game with its true omega
  (:func:`merge_marl.games.mv_yields_to_merge`);
* ``rule="gap"``: plain gap acceptance, Yield iff the AV is ahead by at least ``s0 + v T``
  (bumper to bumper).

Yield: the AV's projected position becomes a virtual leader, ``a = min(IDM(real), ACC(AV))``,
where ACC is IDM blended with the constant-acceleration heuristic (Treiber & Kesting's ACC model):
the AV is still on the ramp, so a yielding driver opens the gap progressively instead of braking
as if a car had materialised in front of it (plain IDM brakes at -6 m/s^2 for a projected gap of a
few metres at equal speeds).
Accelerate: the MV ignores the AV and closes up, IDM to its real leader with the desired speed
raised by ``boost_speed`` (the documented boost; keeping IDM's interaction term keeps it
collision-free with its real leader), capped at ``a_max``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from merge_marl import games, road
from merge_marl.observation import MV_INDEX as F

#: Floor on the gap (m) in IDM's interaction term; a smaller or negative gap brakes fully.
MIN_GAP = 0.1
DECISION_RULES = ("game", "gap")
#: The ACC model's coolness factor c (Treiber & Kesting, Traffic Flow Dynamics, sec. 11.3.7).
ACC_COOLNESS = 0.99


@dataclass(frozen=True)
class IDMParams:
    """IDM parameters: ``v0`` (m/s), ``a_max`` and ``b`` (m/s^2), ``s0`` (m), ``delta``,
    ``boost_speed`` (m/s added to v0 when accelerating against a cut-in), ``reaction_delay``
    (s; the MV acts on what it perceived that long ago)."""

    v0: float = 12.0
    a_max: float = 1.5
    b: float = 2.0
    s0: float = 2.0
    delta: int = 4
    boost_speed: float = 3.0
    reaction_delay: float = 0.5

    @property
    def delay_steps(self) -> int:
        return round(self.reaction_delay / road.TS)


class _ScalarOps:
    """Python-float backend: a single MV's step costs microseconds instead of NumPy overhead."""

    maximum = staticmethod(max)
    minimum = staticmethod(min)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def where(cond, x, y):
        return x if cond else y


class _ArrayOps:
    """NumPy backend for batches. Same operations in the same order as :class:`_ScalarOps`, so
    both give bit-identical IEEE-754 results (``+ - * /`` and ``sqrt`` are correctly rounded)."""

    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)
    sqrt = staticmethod(np.sqrt)
    where = staticmethod(np.where)


def _ipow(x, n: int):
    """Integer power by repeated multiplication (identical for floats and arrays)."""
    out = x
    for _ in range(n - 1):
        out = out * x
    return out


def _idm(ops, v, gap, dv, has_leader, T, p: IDMParams, v0: float):
    """IDM acceleration; ``has_leader`` false means the free-road term only."""
    s_star = p.s0 + ops.maximum(0.0, v * T + v * dv / (2.0 * math.sqrt(p.a_max * p.b)))
    g = ops.maximum(gap, MIN_GAP)
    ratio = s_star / g
    interaction = ops.where(has_leader, ratio * ratio, 0.0)
    return p.a_max * (1.0 - _ipow(v / v0, p.delta) - interaction)


def _acc_blend(ops, a_idm, v, v_lead, a_lead, gap, p: IDMParams):
    """Treiber & Kesting's ACC model: IDM blended with the constant-acceleration heuristic
    (CAH), which keeps IDM from over-braking when a vehicle appears in a small gap at a
    similar speed (a cut-in). ``tanh`` is replaced by the algebraic sigmoid ``x / sqrt(1 + x^2)``
    (same shape; exact arithmetic keeps the scalar and array paths bit-identical)."""
    a_l = ops.minimum(a_lead, p.a_max)
    g = ops.maximum(gap, MIN_GAP)
    dv = v - v_lead
    braking_leader = v_lead * dv <= -2.0 * g * a_l
    denom = ops.maximum(v_lead * v_lead - 2.0 * g * a_l, 1e-9)
    closing = ops.maximum(dv, 0.0)
    a_cah = ops.where(braking_leader, v * v * a_l / denom, a_l - closing * closing / (2.0 * g))
    x = (a_idm - a_cah) / p.b
    blended = (1.0 - ACC_COOLNESS) * a_idm + ACC_COOLNESS * (
        a_cah + p.b * x / ops.sqrt(1.0 + x * x))
    return ops.where(a_idm >= a_cah, a_idm, blended)


def idm_acceleration(v, gap, dv, T, p: IDMParams = IDMParams(), v0: float | None = None):
    """IDM acceleration (m/s^2) for arrays; ``gap = inf`` means no leader (free road)."""
    gap = np.asarray(gap, dtype=float)
    has_leader = np.isfinite(gap)
    return _idm(_ArrayOps, np.asarray(v, dtype=float), np.where(has_leader, gap, 1.0),
                np.where(has_leader, dv, 0.0), has_leader, T, p, p.v0 if v0 is None else v0)


def _mv_yields(ops, d_av, v_av, d_mv, v_mv, omega, t_lead):
    """The MV's best response to AV Merge in the 2x2 game (True = Yield), from the cells
    ``V[Merge, Yield] = -J_mv(Yield)`` and ``V[Merge, Accelerate] = -J_mv(Accelerate) - J_safe``
    of :func:`merge_marl.games.payoff_matrices` (with the MV's leader arrival ``t_lead``),
    evaluated without building the whole bimatrix.
    Ties go to Accelerate."""
    T, t_min = games.SAFE_HEADWAY, games.T_MIN
    own_av, own_mv = d_av / v_av, d_mv / v_mv
    t_av_merge = ops.maximum(ops.minimum(own_mv - T, own_av), t_min)
    a_av_merge = 2.0 * (d_av - v_av * t_av_merge) / (t_av_merge * t_av_merge)
    t_y = ops.maximum(ops.maximum(own_av + T, own_mv), t_min)
    t_a = ops.maximum(ops.maximum(ops.minimum(own_av - T, own_mv),
                                  ops.minimum(t_lead + T, own_mv)), t_min)
    a_y = 2.0 * (d_mv - v_mv * t_y) / (t_y * t_y)
    a_a = 2.0 * (d_mv - v_mv * t_a) / (t_a * t_a)
    cost_yield = omega * t_y + (1 - omega) * (a_y * a_y)
    cost_accel = omega * t_a + (1 - omega) * (a_a * a_a) + abs(a_av_merge + a_a)
    return cost_yield < cost_accel


def _mv_step(ops, o, headway, omega, p: IDMParams, rule: str):
    """One reactive-IDM evaluation; ``o`` indexes observation fields (list or column arrays)."""
    s, v = o[F["s"]], o[F["v"]]
    has_leader = o[F["leader_present"]] > 0.5
    gap = o[F["leader_s"]] - s - road.VEHICLE_LENGTH
    dv = v - o[F["leader_v"]]
    a_real = _idm(ops, v, gap, dv, has_leader, headway, p, p.v0)

    # challenged: the AV arrives first, the MV's real leader arrives before the AV
    av_s, av_v = o[F["av_s"]], o[F["av_v"]]
    conflict = ops.maximum(av_s, 0.0)
    d_av, d_mv = conflict - av_s, conflict - s
    va, vm = ops.maximum(av_v, games.V_MIN), ops.maximum(v, games.V_MIN)
    t_av = d_av / va
    t_lead = ops.where(has_leader, (conflict - o[F["leader_s"]])
                       / ops.maximum(o[F["leader_v"]], games.V_MIN), -math.inf)
    reactive = (o[F["av_signal"]] > 0.5) & (t_av < d_mv / vm) & (t_lead <= t_av)
    if ops is _ScalarOps and not reactive:
        return min(max(a_real, road.A_MIN), road.A_MAX), False, False

    av_gap = av_s - s - road.VEHICLE_LENGTH
    if rule == "game":
        yielding = _mv_yields(ops, d_av, va, d_mv, vm, omega, t_lead)
    else:
        yielding = av_gap >= p.s0 + v * headway
    a_virtual = _idm(ops, v, av_gap, v - av_v, True, headway, p, p.v0)
    a_virtual = _acc_blend(ops, a_virtual, v, av_v, o[F["av_a"]], av_gap, p)
    a_yield = ops.minimum(a_real, a_virtual)
    a_accel = ops.minimum(_idm(ops, v, gap, dv, has_leader, headway, p, p.v0 + p.boost_speed),
                          p.a_max)
    accel = ops.where(reactive, ops.where(yielding, a_yield, a_accel), a_real)
    accel = ops.minimum(ops.maximum(accel, road.A_MIN), road.A_MAX)
    return accel, reactive, yielding & reactive


def mv_acceleration(obs: np.ndarray, headway, omega, p: IDMParams = IDMParams(),
                    rule: str = "game"):
    """Acceleration (m/s^2) of MVs from their observations ``obs`` ``(..., MV_OBS_DIM)``.

    Returns ``(accel, reactive, yielding)``: the acceleration clipped to the bounds, whether the
    MV is challenged by the AV this step, and whether it yields (only true where reactive).
    ``headway`` (s) and ``omega`` broadcast against ``obs[..., 0]``. A single observation
    (1-D) returns Python floats/bools and takes a scalar path with bit-identical results.
    """
    if rule not in DECISION_RULES:
        raise ValueError(f"unknown MV decision rule {rule!r}; valid: {list(DECISION_RULES)}")
    obs = np.asarray(obs, dtype=float)
    if obs.ndim == 1:
        return _mv_step(_ScalarOps, obs.tolist(), float(headway), float(omega), p, rule)
    cols = [obs[..., k] for k in range(obs.shape[-1])]
    return _mv_step(_ArrayOps, cols, np.asarray(headway, dtype=float),
                    np.asarray(omega, dtype=float), p, rule)


class DelayLine:
    """A fixed delay of ``steps`` pushes: ``push(x)`` returns what was pushed ``steps`` calls
    ago (the oldest value while fewer have been pushed). Works for arrays of any shape."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self._buf: deque[np.ndarray] = deque(maxlen=steps + 1)

    def reset(self) -> None:
        self._buf.clear()

    def push(self, x: np.ndarray) -> np.ndarray:
        self._buf.append(np.array(x, dtype=float, copy=True))
        return self._buf[0]
