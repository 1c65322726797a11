"""The default per-agent reward, one compiled function shared by the PettingZoo env and the
vector env (so the two cannot drift apart).

Per agent per step (RL convenience; benchmark scoring never uses rewards):

    r = W_PROGRESS * min(v, SPEED_CAP) * Ts - W_JERK * jerk^2 * Ts
        + R_COLLISION   if the vehicle is part of a collision this step
        + R_MERGED      (ramp vehicles only: AVs, human ramp drivers) on the step it merges
        + R_MERGE_FAILED (ramp vehicles only) on the step it reaches the end of the convergence
                         area unmerged (a merge failure; in the inflow family, a forced stop)

``v`` in m/s, ``jerk = (a - a_before) / Ts`` in m/s^3. Progress is capped at ``SPEED_CAP``:
without the cap, the reward paid for speed without limit and a trained AV merged at ~100 m/s.

**The social reward** (``reward="social"``, :class:`SocialWeights`) adds, to each ramp vehicle
``c`` (an AV, a human ramp driver), the cost it imposes on the main-road vehicles it affects:
the set ``A(c)`` of MVs on the road after the step whose watched ramp vehicle is ``c``
(:func:`merge_marl.sim.kernels.watched`: the vehicle their observation's "AV" fields describe
and their driver reacts to; with one AV, every MV on the road)::

    r_c -= sum over j in A(c) of  W_DECEL * min(a_j, 0)^2 * Ts  +  W_MV_JERK * jerk_j^2 * Ts
                                  + R_HARD * [a_j < HARD_BRAKING <= a_j_before]
    r_c -= W_COMFORT * ([a_c outside the comfort bounds] + [|jerk_c| >= COMFORT_JERK_MAX])
    r_c -= W_DELAY * max(0, 1 - v_c / V_FREE) * Ts

the MVs' deceleration (m/s^2) and jerk (m/s^3) and each hard-braking event they start
(:data:`merge_marl.sim.road.HARD_BRAKING`; summed over an episode, the events that
:func:`merge_marl.eval.braking.hard_braking_events` counts): the paper's social-acceptance
terms, made a reward. The last line is the ramp vehicle's own comfort, per step outside the
benchmark's comfort bounds (:data:`merge_marl.sim.road.COMFORT_A_MIN` ...: the metric
``comfortable``). The last, off by default (``W_DELAY = 0``), is the delay the ramp vehicle
accrues in the step against the free-flow speed :data:`merge_marl.sim.road.V_FREE` (the step's
share of the metric ``total_delay_s``): with it, waiting on the ramp costs (the inflow family
has no merge failure: a ramp vehicle waits at the end of the convergence area). The MVs' own
rewards are unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from merge_marl import games
from merge_marl.sim import kernels, road

W_PROGRESS = 0.1
W_JERK = 0.01
SPEED_CAP = 15.0
R_COLLISION = -10.0
R_MERGED = 5.0
R_MERGE_FAILED = -10.0

#: The env's reward options: the default reward, and the default plus the social terms.
REWARDS = ("default", "social")


@dataclass(frozen=True)
class SocialWeights:
    """The social reward's weights (module docstring), each >= 0 and finite: ``decel`` per
    (m/s^2)^2 s of an affected MV's deceleration, ``jerk`` per (m/s^3)^2 s of its jerk,
    ``hard_braking`` per hard-braking event it starts, ``comfort`` per comfort bound the ramp
    vehicle's own acceleration or jerk breaks in a step. Chosen (docs/spec.md section 5): the
    MV's jerk weighs as the AV's own (:data:`W_JERK`); a 2 m/s^2 brake held 1 s costs 0.4, as
    much as 4 s of progress at 10 m/s; a hard-braking event costs 2, two fifths of a merge; a
    step outside a comfort bound costs as much as a step of progress at 10 m/s; ``delay`` per
    second of the ramp vehicle's own delay, 0 by default (the social reward of the issue: the
    MVs' terms and the ramp vehicle's comfort)."""

    decel: float = 0.1
    jerk: float = W_JERK
    hard_braking: float = 2.0
    comfort: float = 0.1
    delay: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"social weight {f.name!r} must be a finite number >= 0, "
                                 f"got {value!r}")

    @classmethod
    def of(cls, weights: Mapping[str, float] | SocialWeights | None) -> SocialWeights:
        """The weights of a mapping (unknown keys: ``ValueError`` naming them; missing keys:
        the defaults), an instance, or ``None`` (the defaults)."""
        if weights is None or isinstance(weights, SocialWeights):
            return weights or cls()
        if not isinstance(weights, Mapping):
            raise ValueError(f"social_weights must be a mapping of {[f.name for f in fields(cls)]}"
                             f", got {weights!r}")
        unknown = sorted(set(weights) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"unknown social weight(s) {unknown}; valid: "
                             f"{[f.name for f in fields(cls)]}")
        return cls(**weights)

    def vector(self) -> np.ndarray:
        """The compiled kernels' argument: ``[decel, jerk, hard_braking, HARD_BRAKING, V_MIN,
        comfort, COMFORT_A_MIN, COMFORT_A_MAX, COMFORT_JERK_MAX, delay, V_FREE]`` (constants
        travel as arguments: Numba's disk cache would not see them change)."""
        return np.array([self.decel, self.jerk, self.hard_braking, road.HARD_BRAKING,
                         games.V_MIN, self.comfort, road.COMFORT_A_MIN, road.COMFORT_A_MAX,
                         road.COMFORT_JERK_MAX, self.delay, road.V_FREE])


def reward_vector(reward: str, social_weights: Mapping[str, float] | SocialWeights | None
                  ) -> np.ndarray:
    """The env's reward option as the compiled step's argument: empty for ``"default"``,
    :meth:`SocialWeights.vector` for ``"social"``; a clear ``ValueError`` otherwise."""
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; valid: {list(REWARDS)}")
    if reward == "default":
        if social_weights is not None:
            raise ValueError("social_weights needs reward='social'")
        return np.empty(0)
    return SocialWeights.of(social_weights).vector()


@njit(cache=True)
def vehicle_reward(v: float, a: float, a_before: float, crashed: bool, newly_merged: bool,
                   merge_failed: bool) -> float:
    """One vehicle's reward for one step (pass ``False`` for the AV-only flags of an MV)."""
    ts = road.TS
    jerk = (a - a_before) / ts
    r = W_PROGRESS * min(v, SPEED_CAP) * ts - W_JERK * (jerk * jerk) * ts
    if crashed:
        r += R_COLLISION
    if newly_merged:
        r += R_MERGED
    if merge_failed:
        r += R_MERGE_FAILED
    return r


@njit(cache=True)
def row_rewards(v, a, a_before, crashed, ramp, merged, merged_before, forced, forced_before, s,
                conv_length, new_failure, out):
    """The rewards of one row's slots after a step from the flags before and after it: a ramp
    vehicle's merge terms are ``newly merged`` and ``a merge failure`` (``new_failure``: the
    row's merge_failed flag was set in this step, and this vehicle is the unmerged one at the
    end of the convergence area) or ``a new forced stop``. The PettingZoo env's per-agent
    rewards, compiled (a dozen NumPy calls per step otherwise)."""
    for i in range(v.shape[0]):
        newly = ramp[i] and merged[i] and not merged_before[i]
        failed = ramp[i] and ((forced[i] and not forced_before[i]) or (
            new_failure and not merged[i] and s[i] >= conv_length))
        out[i] = vehicle_reward(v[i], a[i], a_before[i], crashed[i], newly, failed)



@njit(cache=True)
def add_social_terms(s, v, a, a_before, y, active, ramp, merged, n_lanes, b, social, cands,
                     out):
    """Subtract the social terms (module docstring) of row ``b`` after a step from ``out``
    ``(N,)``, slot by slot of the watched ramp vehicles. ``a_before`` ``(N,)``: the row's
    accelerations before the step; ``social``: :meth:`SocialWeights.vector`; ``cands`` ``(N,)``
    int64 scratch."""
    n = kernels.ramp_candidates(active, ramp, b, cands)
    if n == 0:
        return
    w_decel, w_jerk, r_hard, hard, v_min = social[0], social[1], social[2], social[3], social[4]
    w_comfort, a_lo, a_hi, jerk_hi = social[5], social[6], social[7], social[8]
    w_delay, v_free = social[9], social[10]
    ts = road.TS
    for q in range(n):  # each ramp vehicle's own comfort (and delay, when weighted)
        c = cands[q]
        acc = a[b, c]
        broken = (acc < a_lo or acc > a_hi) + (abs((acc - a_before[c]) / ts) >= jerk_hi)
        out[c] -= w_comfort * broken
        if w_delay > 0.0:
            out[c] -= w_delay * max(0.0, 1.0 - v[b, c] / v_free) * ts
    for j in range(s.shape[1]):
        if ramp[b, j] or not active[b, j]:
            continue
        c = kernels.watched(s, v, y, active, merged, n_lanes, b, j, cands, n, v_min)
        if c < 0:
            continue
        acc = a[b, j]
        jerk = (acc - a_before[j]) / ts
        dec = min(acc, 0.0)
        out[c] -= w_decel * (dec * dec) * ts + w_jerk * (jerk * jerk) * ts
        if acc < hard and not a_before[j] < hard:
            out[c] -= r_hard
