"""The built-in main-road drivers' lane changes: MOBIL decisions, courtesy, and the manoeuvre.

Each step, for every MV of a ``(B, M)`` batch of perceived MV observations (the layout of
:mod:`merge_marl.sim.observation`; fields 17-36 carry its lane, its lateral position and the
leader and follower of the lanes beside it), :func:`lane_change_step`:

* **carries on a change in progress**: the lateral speed ``LANE_CHANGE_SPEED`` (1.2 m/s, a human
  lane change: 3.5 m in 2.9 s, docs/drivers.md) toward the target lane's centre, the last step
  shortened to land on it. The driver tracks its own lateral position (it knows what it
  steers; what it sees of others is delayed);
* otherwise, once ``LANE_CHANGE_COOLDOWN`` s have passed since its last change ended, **decides**
  with MOBIL (:func:`merge_marl.sim.mobil.mobil_advantage`, the one home of the rule) for each
  adjacent lane. The six accelerations are IDM's (:func:`merge_marl.sim.idm._idm`) with the
  deciding driver's own parameters and headway for every vehicle (it cannot know the others');
  its own present acceleration ``a_c`` is its actual command, the reactive one included (a
  driver yielding to a merging vehicle counts its own braking). A change needs MOBIL's safety,
  ``a_n_new >= -b_safe`` (``DRIVER_B_SAFE`` = 2 m/s^2 for the built-in drivers), now and once
  the new follower responds: ``SAFETY_REACTION_S`` (0.8 s) on, the follower at its speed and
  the driver at ``min(a_c, a_c_new)`` (stopping if it would; a driver braking to a stop beside
  a waiting ramp vehicle changed into lane 1 ahead of a fast follower, which rear-ended it:
  two-lane soak, NE-MPC, seeds 72359 and 73973), and gaps a human accepts: the ramp
  drivers' gap-acceptance rule (:func:`merge_marl.sim.gap_acceptance.gap_ok`) at their
  median critical gaps, 1.0 s lead and 1.5 s lag (MOBIL alone took a 0.4 s lag gap at 8 m/s,
  and the follower then braked at -3.3 m/s^2; development seed 1 of ``inflow2-25``). Among
  the adjacent lanes worth it, the larger advantage wins.
* **Courtesy** (Hidas 2005; SUMO's cooperative lane changing): a signalling ramp vehicle counts
  as a vehicle of lane 0 at its projected position. For a driver in lane 0 it is an affected
  follower when it is behind the driver: moving left frees its merge gap, and the driver's
  politeness weighs that, ``p (a_r_new - a_r)``, under either rule (the keep-right rule's
  leftward incentive leaves the old follower out, and courtesy is exactly about it). A driver
  it would cut in ahead of already counts its own yield in ``a_c``. For a driver moving into
  lane 0 it is a new leader or new follower: nobody moves into the gap a merging vehicle is
  heading for.

Politeness follows the style: ``p = 2 p_mean (1 - omega)`` clipped to [0, 1], so the mean
driver (omega = 0.5) has MOBIL's typical ``p_mean`` and an aggressive one (omega -> 1) is less
polite.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from merge_marl.sim import gap_acceptance as ga
from merge_marl.sim import road
from merge_marl.sim.idm import _idm
from merge_marl.sim.mobil import MobilParams, mobil_advantage

#: Least time (s) between the end of one lane change and the decision of the next (chosen;
#: highway-env decides at most once a second, LANE_CHANGE_DELAY = 1 s; docs/drivers.md).
LANE_CHANGE_COOLDOWN: float = 1.0
#: The most (m/s^2) a built-in driver's discretionary change may make the new follower brake,
#: MOBIL's ``b_safe`` for the ``idm`` drivers: highway-env's ``LANE_CHANGE_MAX_BRAKING_IMPOSED``
#: = 2 m/s^2, the drivers' own comfortable IDM deceleration ``b`` (docs/drivers.md). MOBIL's
#: typical 4 m/s^2 (:class:`MobilParams`' default) is a safety bound, not what a human imposes
#: by choice: with it the human-only two-lane traffic braked hard at lane changes several times
#: as often as on one lane (development seeds 21285-21296).
DRIVER_B_SAFE: float = 2.0
#: A car moves sideways only while it rolls: its lateral speed is at most ``LATERAL_SLOPE``
#: times its speed (a heading of 31 degrees, about the most a driver steers in a lane
#: change), so a change starts only at ``LANE_CHANGE_SPEED / LATERAL_SLOPE`` = 2 m/s or more
#: and one in progress slows with the car (chosen; a driver standing beside a waiting ramp
#: vehicle moved into lane 1 and straight back at 0 m/s, in front of the driver behind it:
#: two-lane soak, NE-MPC, seed 107195).
LATERAL_SLOPE: float = 0.6
#: A change has arrived when this close to the target centre (m).
_ARRIVED = 1.0e-6


def mobil_vector(p: MobilParams, cooldown: float = LANE_CHANGE_COOLDOWN) -> np.ndarray:
    """The MOBIL parameters as the kernel reads them: ``[p_mean, b_safe, threshold, bias,
    keep_right, cooldown steps, lane change speed (m/s), Ts (s), lane width (m), A_MIN,
    A_MAX (m/s^2)]`` then the gap acceptance's ``[lead and lag critical gaps (s), lead and lag
    space minimums (m), V_MIN (m/s), B_SAFE (m/s^2), reaction (s)]`` and the lateral slope."""
    return np.array([p.politeness, p.b_safe, p.threshold, p.bias,
                     1.0 if p.rule == "keep_right" else 0.0, round(cooldown / road.TS),
                     road.LANE_CHANGE_SPEED, road.TS, road.LANE_WIDTH, road.A_MIN, road.A_MAX,
                     ga.LEAD_MEDIAN_S, ga.LAG_MEDIAN_S, ga.MIN_SPACE_GAP, ga.MIN_LAG_SPACE_GAP,
                     ga.V_MIN, ga.B_SAFE, ga.SAFETY_REACTION_S, LATERAL_SLOPE])


@njit(cache=True)
def _accel(v, s, present, lead_s, lead_v, hw, prm):
    """IDM acceleration (m/s^2) of a vehicle at ``s`` (m), ``v`` (m/s) behind a leader at
    ``lead_s``, ``lead_v`` (free road when not ``present``), with headway ``hw`` (s), bounded
    to the physical ``[A_MIN, A_MAX]`` (IDM's value for a gap of centimetres is thousands of
    m/s^2, which would swamp every other term of the incentive)."""
    s0, a_max, b, delta, v0, min_gap, length = prm[0], prm[1], prm[2], int(prm[3]), prm[4], \
        prm[6], prm[8]
    gap = lead_s - s - length
    a = _idm(v, gap, v - lead_v, present, hw, s0, a_max, b, delta, v0, min_gap)
    return min(max(a, prm[12]), prm[13])


@njit(cache=True)
def _evaluate(o, base, to_left, in_lane0, into_lane0, a_c, hw, politeness, prm, mob):
    """MOBIL's advantage (m/s^2) of the change to the lane whose fields start at ``o[base]``
    (``-inf`` when it is impossible or unsafe), and whether a ramp vehicle counted in it."""
    length = prm[8]
    s, v = o[0], o[1]
    tl_p, tl_s, tl_v = o[base + 1] > 0.5, o[base + 2], o[base + 3]
    tf_p, tf_s, tf_v = o[base + 5] > 0.5, o[base + 6], o[base + 7]
    l_p, l_s, l_v = o[3] > 0.5, o[4], o[5]
    f_p, f_s, f_v = o[7] > 0.5, o[8], o[9]
    ramp = o[15] > 0.5  # a signalling ramp vehicle at its projected position
    r_s, r_v = o[11], o[12]
    counted = ramp and in_lane0 and r_s <= s  # it would merge behind the driver
    if ramp and into_lane0:
        if r_s > s and (not tl_p or r_s < tl_s):
            tl_p, tl_s, tl_v = True, r_s, r_v
        elif r_s <= s and (not tf_p or r_s > tf_s):
            tf_p, tf_s, tf_v = True, r_s, r_v
    # the gaps a human accepts (the ramp drivers' rule and median critical gaps)
    if not ga.gap_ok(s, v, tl_s if tl_p else math.inf, tl_v, tf_s if tf_p else -math.inf, tf_v,
                     mob[11], mob[12], length, mob[13], mob[14], mob[15], mob[16], mob[17]):
        return -math.inf, counted
    a_c_new = _accel(v, s, tl_p, tl_s, tl_v, hw, prm)
    a_n = a_n_new = 0.0
    if tf_p:
        a_n = _accel(tf_v, tf_s, tl_p, tl_s, tl_v, hw, prm)
        a_n_new = _accel(tf_v, tf_s, True, s, v, hw, prm)
        if a_n_new < -mob[1]:
            return -math.inf, counted  # unsafe for the new follower
        # ... and once it responds: it sees the change a reaction time late, holding its
        # speed meanwhile, while the driver keeps braking (or accelerating) as it does now
        a_p = min(a_c, a_c_new)
        tau = mob[17]
        v_p = v + a_p * tau
        if v_p < 0.0:
            ds, v_p = 0.5 * v * v / -a_p, 0.0
        else:
            ds = v * tau + 0.5 * a_p * tau * tau
        if _accel(tf_v, tf_s + tf_v * tau, True, s + ds, v_p, hw, prm) < -mob[1]:
            return -math.inf, counted
    a_o = a_o_new = 0.0
    if f_p:
        a_o = _accel(f_v, f_s, True, s, v, hw, prm)
        a_o_new = _accel(f_v, f_s, l_p, l_s, l_v, hw, prm)
    adv = mobil_advantage(a_c, a_c_new, a_n, a_n_new, a_o, a_o_new, politeness, mob[4] > 0.5,
                          to_left, mob[3])
    if counted:  # courtesy: the ramp vehicle, an affected follower under either rule
        a_r = _accel(r_v, r_s, True, s, v, hw, prm)
        a_r_new = _accel(r_v, r_s, l_p, l_s, l_v, hw, prm)
        adv += politeness * (a_r_new - a_r)
    return adv, counted


@njit(cache=True)
def lane_change_step(obs, headway, omega, prm, mob, command, reactive, direction, target,
                     own_y, wait, courtesy, lateral):
    """One step of every driver's lane-change logic (module docstring), in place.

    ``obs`` ``(B, M, MV_OBS_DIM)`` perceived observations; ``headway`` (s), ``omega``,
    ``command`` (its commanded acceleration this step, m/s^2), ``reactive`` (it is reacting to
    a merging vehicle) ``(B, M)``; ``prm``
    (:func:`merge_marl.sim.idm.param_vector`), ``mob`` (:func:`mobil_vector`). State ``(B, M)``:
    ``direction`` (int8: +1 changing left, -1 right, 0 not changing), ``target`` (its target
    centre, m), ``own_y`` (its lateral position, m; NaN: take the observed one), ``wait``
    (steps before it may decide again), ``courtesy`` (bool: the change in progress, or the last
    one, left lane 0 for a merging vehicle: counting it, or reacting to it). Writes ``lateral``
    (m/s, its lateral speed command)."""
    lc_speed, ts, cooldown, lane_w, slope = mob[6], mob[7], int(mob[5]), mob[8], mob[18]
    thr, p_mean = mob[2], mob[0]
    for i in range(obs.shape[0]):
        for k in range(obs.shape[1]):
            o = obs[i, k]
            if own_y[i, k] != own_y[i, k]:
                own_y[i, k] = o[18]
            lateral[i, k] = 0.0
            lc_now = min(lc_speed, slope * max(o[1], 0.0))  # it moves sideways as it rolls
            if direction[i, k] != 0:
                rest = target[i, k] - own_y[i, k]
                vy = min(lc_now, abs(rest) / ts)
                vy = vy if rest > 0.0 else -vy
                own_y[i, k] += vy * ts
                lateral[i, k] = vy
                if abs(target[i, k] - own_y[i, k]) < _ARRIVED:
                    own_y[i, k] = target[i, k]
                    direction[i, k] = 0
                    wait[i, k] = cooldown
                continue
            if wait[i, k] > 0:
                wait[i, k] -= 1
                continue
            if o[19] < 0.5 and o[28] < 0.5:  # one lane: nowhere to go
                continue
            if lc_now < lc_speed:  # too slow to start a change
                continue
            centre = math.floor(own_y[i, k] / lane_w + 0.5)  # its lane + 1
            if abs(o[17] + 1.0 - centre) > 0.5:
                continue  # what it sees is from before its last change: wait for it
            in_lane0 = o[17] < 0.5
            politeness = min(max(2.0 * p_mean * (1.0 - omega[i, k]), 0.0), 1.0)
            best, best_dir, best_counted = thr, 0, False
            for side in range(2):
                base = 19 if side == 0 else 28
                if o[base] < 0.5:
                    continue
                to_left = side == 0
                into_lane0 = (not to_left) and o[17] < 1.5
                adv, counted = _evaluate(o, base, to_left, in_lane0 and to_left, into_lane0,
                                         command[i, k], headway[i, k], politeness, prm, mob)
                if adv > best:
                    best, best_dir, best_counted = adv, 1 if to_left else -1, counted
            if best_dir != 0:
                direction[i, k] = best_dir
                target[i, k] = (centre + best_dir) * lane_w
                courtesy[i, k] = in_lane0 and best_dir > 0 and (best_counted or reactive[i, k])
                vy = min(lc_speed, lane_w / ts) * best_dir
                own_y[i, k] += vy * ts
                lateral[i, k] = vy
