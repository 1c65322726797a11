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

Yield: the AV's projected position becomes a virtual leader, ``a = min(IDM(real), IDM(AV))``.
Accelerate: the MV ignores the AV and closes up, IDM to its real leader with the desired speed
raised by ``boost_speed`` (the documented boost; keeping IDM's interaction term keeps it
collision-free with its real leader), capped at ``a_max``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from merge_marl import games, road
from merge_marl.observation import MV_INDEX as F

#: Floor on the gap (m) in IDM's interaction term; a smaller or negative gap brakes fully.
MIN_GAP = 0.1
DECISION_RULES = ("game", "gap")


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


def idm_acceleration(v, gap, dv, T, p: IDMParams, v0=None):
    """IDM acceleration (m/s^2). ``gap`` may be ``inf`` (free road); arrays broadcast."""
    v0 = p.v0 if v0 is None else v0
    ratio = np.asarray(v, dtype=float) / v0
    free = ratio ** p.delta if isinstance(p.delta, float) else _ipow(ratio, p.delta)
    s_star = p.s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(p.a_max * p.b)))
    g = np.maximum(gap, MIN_GAP)
    interaction = np.where(np.isfinite(g), (s_star / g) ** 2, 0.0)
    return p.a_max * (1.0 - free - interaction)


def _ipow(x: np.ndarray, n: int) -> np.ndarray:
    """Integer power by repeated multiplication (exact and shape-independent)."""
    out = np.ones_like(x)
    for _ in range(n):
        out = out * x
    return out


def challenged(obs: np.ndarray) -> np.ndarray:
    """True where the MV is the one immediately behind the signalling AV in arrival order."""
    d_av, v_av, d_mv, v_mv = games.game_distances(obs[..., F["av_s"]], obs[..., F["av_v"]],
                                                  obs[..., F["s"]], obs[..., F["v"]])
    t_av = d_av / v_av
    t_mv = d_mv / v_mv
    _, _, d_lead, v_lead = games.game_distances(obs[..., F["av_s"]], obs[..., F["av_v"]],
                                                obs[..., F["leader_s"]], obs[..., F["leader_v"]])
    t_lead = np.where(obs[..., F["leader_present"]] > 0.5, d_lead / v_lead, -np.inf)
    return (obs[..., F["av_signal"]] > 0.5) & (t_av < t_mv) & (t_lead <= t_av)


def mv_acceleration(obs: np.ndarray, headway, omega, p: IDMParams = IDMParams(),
                    rule: str = "game"):
    """Acceleration (m/s^2) of MVs from their observations ``obs`` ``(..., MV_OBS_DIM)``.

    Returns ``(accel, reactive, yielding)``: the acceleration clipped to the bounds, whether the
    MV is challenged by the AV this step, and whether it yields (only meaningful where reactive).
    """
    if rule not in DECISION_RULES:
        raise ValueError(f"unknown MV decision rule {rule!r}; valid: {list(DECISION_RULES)}")
    s, v = obs[..., F["s"]], obs[..., F["v"]]
    has_leader = obs[..., F["leader_present"]] > 0.5
    gap = np.where(has_leader, obs[..., F["leader_s"]] - s - road.VEHICLE_LENGTH, np.inf)
    dv = np.where(has_leader, v - obs[..., F["leader_v"]], 0.0)
    a_real = idm_acceleration(v, gap, dv, headway, p)

    reactive = challenged(obs)
    av_s, av_v = obs[..., F["av_s"]], obs[..., F["av_v"]]
    av_gap = av_s - s - road.VEHICLE_LENGTH
    if rule == "game":
        d_av, va, d_mv, vm = games.game_distances(av_s, av_v, s, v)
        yielding = games.mv_yields_to_merge(d_av, va, d_mv, vm, omega)
    else:
        yielding = av_gap >= p.s0 + v * headway
    a_yield = np.minimum(a_real, idm_acceleration(v, av_gap, v - av_v, headway, p))
    a_accel = np.minimum(idm_acceleration(v, gap, dv, headway, p, v0=p.v0 + p.boost_speed),
                         p.a_max)
    accel = np.where(reactive, np.where(yielding, a_yield, a_accel), a_real)
    return np.clip(accel, road.A_MIN, road.A_MAX), reactive, yielding & reactive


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
