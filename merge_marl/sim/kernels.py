"""Compiled (Numba) loops behind :class:`merge_marl.sim.world.World` and the observation builders.

Why compiled: the PettingZoo env is the ``B = 1`` view of the batched core, where NumPy's
per-call overhead (about a microsecond per operation, ~100 operations per step) dominates; the
vector env is the large-``B`` view, where temporaries dominate. One set of explicit loops serves
both, row by row, so a row's result never depends on ``B`` (bit-identical across batch sizes).
``fastmath`` is off: plain IEEE-754 arithmetic, no contraction into fused multiply-adds.

Conventions are those of :mod:`merge_marl.sim.world` and :mod:`merge_marl.sim.observation`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from merge_marl import games
from merge_marl.sim import road

_TS = road.TS
_A_MIN, _A_MAX = road.A_MIN, road.A_MAX
_VY_MAX = road.VY_MAX
_MAIN_Y = road.MAIN_LANE_Y
_LANE = road.LANE_WIDTH
#: A vehicle occupies a main lane whose centre is nearer than this (m): a lane width, less a
#: micrometre, so that one at the neighbouring lane's centre is not in it.
_OCC = road.LANE_WIDTH - 1.0e-6
#: A changing vehicle this close to a lane centre (m) has arrived there (float rounding of the
#: lateral steps would otherwise leave it a hair off the centre, in two lanes for ever).
_SNAP = 1.0e-6
_L = road.VEHICLE_LENGTH
#: Observation id of a vehicle: ``kind * ID_STRIDE + number`` (``mv_7`` -> 7, ``av_2`` ->
#: 100002, ``hv_3`` -> 200003); exact in float32.
ID_STRIDE = 100000


@njit(cache=True)
def _sorted_indices(keys, mask, out_idx):
    """Write the indices ``i`` with ``mask[i]`` into ``out_idx`` sorted by ``(keys[i], i)``
    (a stable insertion sort: linear for the nearly sorted rows of a traffic stream, quadratic
    at worst, fine for the ~50 vehicles of an inflow episode); return how many there are."""
    m = 0
    for i in range(keys.shape[0]):
        if mask[i]:
            j = m
            while j > 0 and keys[out_idx[j - 1]] > keys[i]:  # equal keys keep index order
                out_idx[j] = out_idx[j - 1]
                j -= 1
            out_idx[j] = i
            m += 1
    return m


@njit(cache=True)
def _link(order, m, b, leader, follower):
    for k in range(m - 1):
        leader[b, order[k]] = order[k + 1]
        follower[b, order[k + 1]] = order[k]


@njit(cache=True, inline="always")
def occupies(y, k):
    """True when a main-road vehicle at lateral position ``y`` (m) occupies main lane ``k``:
    its centre is less than a lane width from the lane's centre ``(k + 1) LANE_WIDTH`` (a
    vehicle at a lane centre is in that lane only; one changing lanes is in both)."""
    return abs(y - (k + 1) * _LANE) < _OCC


@njit(cache=True)
def centre_lane(y, n_lanes):
    """The main lane (0 = rightmost) whose centre is nearest to ``y`` (m)."""
    k = math.floor(y / _LANE + 0.5) - 1
    return min(max(k, 0), n_lanes - 1)


@njit(cache=True)
def neighbours(s, y, active, ramp, merged, n_lanes, leader, follower, ramp_leader,
               ramp_follower, lane, lane_leader, lane_follower):
    """Fill every vehicle's neighbours ``(B, N)`` (-1 = none): ``leader``/``follower``, the
    nearest vehicle ahead/behind in any main lane it occupies (its car-following leader; order
    by ``(s, index)``); the ramp lane's ``ramp_leader``/``ramp_follower``; ``lane``, the main
    lane its centre is in (-1 for a ramp vehicle not merged, or not on the road); and
    ``lane_leader``/``lane_follower`` ``(B, N, MAX_LANES)``, the nearest vehicle ahead/behind
    occupying main lane ``k``, for every main-road vehicle whether it occupies ``k`` or not.
    The main lanes hold every active vehicle with ``merged`` (main-road vehicles always), the
    ramp lane every active unmerged ramp vehicle."""
    B, N = s.shape
    order = np.empty(N, dtype=np.int64)
    main = np.empty(N, dtype=np.bool_)
    side = np.empty(N, dtype=np.bool_)
    for b in range(B):
        n_side = 0
        L = n_lanes[b]
        for i in range(N):
            main[i] = active[b, i] and merged[b, i]
            side[i] = active[b, i] and ramp[b, i] and not merged[b, i]
            n_side += side[i]
            leader[b, i] = -1
            follower[b, i] = -1
            ramp_leader[b, i] = -1
            ramp_follower[b, i] = -1
            lane[b, i] = centre_lane(y[b, i], L) if main[i] else -1
            for k in range(lane_leader.shape[2]):
                lane_leader[b, i, k] = -1
                lane_follower[b, i, k] = -1
        m = _sorted_indices(s[b], main, order)
        if L == 1:  # one main lane: every main-lane vehicle is in it
            _link(order, m, b, leader, follower)
            for q in range(m):
                i = order[q]
                lane_leader[b, i, 0] = leader[b, i]
                lane_follower[b, i, 0] = follower[b, i]
        else:
            for k in range(L):
                last = -1
                for q in range(m):  # upstream to downstream: the last one seen in lane k
                    i = order[q]
                    lane_follower[b, i, k] = last
                    if occupies(y[b, i], k):
                        last = i
                last = -1
                for q in range(m - 1, -1, -1):
                    i = order[q]
                    lane_leader[b, i, k] = last
                    if occupies(y[b, i], k):
                        last = i
            for q in range(m):
                i = order[q]
                for k in range(L):
                    if not occupies(y[b, i], k):
                        continue
                    j = lane_leader[b, i, k]
                    if j >= 0 and (leader[b, i] < 0 or _before(s, b, j, leader[b, i])):
                        leader[b, i] = j
                    j = lane_follower[b, i, k]
                    if j >= 0 and (follower[b, i] < 0 or _before(s, b, follower[b, i], j)):
                        follower[b, i] = j
            if n_side > 0:
                _moving_ramp_neighbours(s, y, side, b, order, m, lane_leader, lane_follower)
        if n_side > 1:
            m = _sorted_indices(s[b], side, order)
            _link(order, m, b, ramp_leader, ramp_follower)


@njit(cache=True)
def _moving_ramp_neighbours(s, y, side, b, order, m, lane_leader, lane_follower):
    """On several lanes, a vehicle outside lane 0 also sees, as lane 0's leader or follower,
    a ramp vehicle that has begun its lateral move (``y > 0``): it is entering lane 0 and a
    driver looking to move right must not change onto it (development seed 21294 of
    ``inflow2-0``: a driver in lane 1 watching another, nearer signalling ramp vehicle changed
    right onto one mid-merge). Only these adjacent-lane fields change: a vehicle occupying lane
    0 follows and collides by the main-lane order, and the merge conflict stays the world's."""
    for q in range(m):
        i = order[q]
        if occupies(y[b, i], 0):
            continue
        for j in range(s.shape[1]):
            if not side[j] or y[b, j] <= 0.0:
                continue
            if _before(s, b, i, j):
                cur = lane_leader[b, i, 0]
                if cur < 0 or _before(s, b, j, cur):
                    lane_leader[b, i, 0] = j
            else:
                cur = lane_follower[b, i, 0]
                if cur < 0 or _before(s, b, cur, j):
                    lane_follower[b, i, 0] = j


@njit(cache=True)
def _before(s, b, i, j):
    """Vehicle ``i`` comes before (upstream of) ``j`` in the ``(s, index)`` order."""
    return s[b, i] < s[b, j] or (s[b, i] == s[b, j] and i < j)


@njit(cache=True)
def _collide(s, b, leader, crashed):
    for i in range(s.shape[1]):
        j = leader[b, i]
        if j >= 0 and s[b, j] - s[b, i] - _L < 0.0:
            crashed[b, i] = True
            crashed[b, j] = True


@njit(cache=True)
def _collide_lanes(s, y, active, merged, b, n_lanes, lane_leader, crashed):
    """Rectangles overlapping in any main lane (a vehicle changing lanes is checked in both)."""
    for i in range(s.shape[1]):
        if not (active[b, i] and merged[b, i]):
            continue
        for k in range(n_lanes):
            if not occupies(y[b, i], k):
                continue
            j = lane_leader[b, i, k]
            if j >= 0 and s[b, j] - s[b, i] - _L < 0.0:
                crashed[b, i] = True
                crashed[b, j] = True


@njit(cache=True)
def step(s, v, a, y, vy, active, ramp, merged, merge_step, forced_stop, exited, crashed,
         leader, follower, ramp_leader, ramp_follower, step_count, conv_length, exit_s,
         wait_at_end, collided, merge_failed, n_lanes, lane, lane_leader, lane_follower,
         accel, lateral_speed):
    """Advance every row one step in place (see :meth:`merge_marl.sim.world.World.step`);
    return whether a vehicle left the road at the exit."""
    B, N = s.shape
    any_exit = False
    for b in range(B):
        for i in range(N):
            if active[b, i]:
                acc = min(max(accel[b, i], _A_MIN), _A_MAX)
                v_new = max(v[b, i] + acc * _TS, 0.0)
                a[b, i] = (v_new - v[b, i]) / _TS
                s[b, i] = s[b, i] + v[b, i] * _TS
                v[b, i] = v_new
            else:
                a[b, i] = 0.0
        step_count[b] += 1
        L = n_lanes[b]
        for i in range(N):
            if L > 1 and active[b, i] and not ramp[b, i]:  # a main-road vehicle's lane change
                lat = min(max(lateral_speed[b, i], -_VY_MAX), _VY_MAX)
                y_new = min(max(y[b, i] + lat * _TS, _LANE), L * _LANE)
                k = centre_lane(y_new, L)
                if abs(y_new - (k + 1) * _LANE) < _SNAP:  # arrived at a lane centre
                    y_new = (k + 1) * _LANE
                vy[b, i] = (y_new - y[b, i]) / _TS
                y[b, i] = y_new
            if not (active[b, i] and ramp[b, i]):
                continue
            lat = 0.0
            if s[b, i] >= 0.0:  # lateral motion only inside the convergence area
                lat = min(max(lateral_speed[b, i], -_VY_MAX), _VY_MAX)
            floor = _MAIN_Y if merged[b, i] else 0.0
            y[b, i] = min(max(y[b, i] + lat * _TS, floor), _LANE)
            vy[b, i] = lat
            if not merged[b, i] and y[b, i] >= _MAIN_Y:
                merged[b, i] = True
                merge_step[b, i] = step_count[b]
            if not merged[b, i] and s[b, i] >= conv_length[b]:
                if wait_at_end[b]:  # the end of the lane stops it where it is
                    a[b, i] -= v[b, i] / _TS
                    v[b, i] = 0.0
                    s[b, i] = conv_length[b]
                    forced_stop[b, i] = True
                else:
                    merge_failed[b] = True
        for i in range(N):
            if active[b, i] and s[b, i] >= exit_s[b]:
                any_exit = True
    neighbours(s, y, active, ramp, merged, n_lanes, leader, follower, ramp_leader,
               ramp_follower, lane, lane_leader, lane_follower)
    for b in range(B):
        if n_lanes[b] == 1:
            _collide(s, b, leader, crashed)
        else:
            _collide_lanes(s, y, active, merged, b, n_lanes[b], lane_leader, crashed)
        _collide(s, b, ramp_leader, crashed)
        for i in range(N):
            if crashed[b, i]:
                collided[b] = True
    if any_exit:  # vehicles past the exit leave the road after this step
        for b in range(B):
            for i in range(N):
                if active[b, i] and s[b, i] >= exit_s[b]:
                    active[b, i] = False
                    exited[b, i] = True
        neighbours(s, y, active, ramp, merged, n_lanes, leader, follower, ramp_leader,
                   ramp_follower, lane, lane_leader, lane_follower)
    return any_exit


@njit(cache=True, inline="always")
def _neighbour_values(s, v, a, b, j):
    """[present, s, v, a] of vehicle ``j`` of row ``b`` (-1: zeros), without a branch on ``j``:
    whether a neighbour exists is data the CPU cannot predict, and selects cost a third less
    than the mispredicted jumps."""
    present = j >= 0
    jj = j if present else 0
    sj, vj, aj = s[b, jj], v[b, jj], a[b, jj]
    return (1.0 if present else 0.0, sj if present else 0.0, vj if present else 0.0,
            aj if present else 0.0)


@njit(cache=True, inline="always")
def _neighbour_fields(out, k, s, v, a, b, j):
    """Write :func:`_neighbour_values` of vehicle ``j`` of row ``b`` at ``out[k:k+4]``."""
    out[k], out[k + 1], out[k + 2], out[k + 3] = _neighbour_values(s, v, a, b, j)


@njit(cache=True, inline="always")
def challenger(s, v, merged, b, i, cands, n_cands, v_min, ahead_only):
    """The ramp vehicle main-road vehicle ``i`` of row ``b`` reacts to (-1: none), by motion and
    signal only, among the row's active ramp vehicles ``cands[:n_cands]``
    (:func:`ramp_candidates`). Among the signalling (unmerged) ones, with arrival times at
    their conflict points at current speeds (floored at ``v_min``), as the MV model projects
    them: the latest one to arrive before the MV (directly ahead of it in arrival order); if
    none arrives before it, the first to arrive after it. With no signalling ramp vehicle, the
    merged ramp vehicle nearest to it (its signal off). With one ramp vehicle, that vehicle.
    ``ahead_only``: only the one arriving before it (-1 if none): a merged ramp vehicle's
    challenger, the one that would cut in ahead of it."""
    best_before, t_before = -1, -math.inf
    best_after, t_after = -1, math.inf
    nearest, d_near = -1, math.inf
    for q in range(n_cands):
        c = cands[q]
        if merged[b, c]:
            d = abs(s[b, c] - s[b, i])
            if d < d_near and c != i:
                nearest, d_near = c, d
            continue
        conflict = games.conflict_point(s[b, c])
        t_c = (conflict - s[b, c]) / max(v[b, c], v_min)
        t_i = (conflict - s[b, i]) / max(v[b, i], v_min)
        if t_c < t_i:
            if t_c > t_before:
                best_before, t_before = c, t_c
        elif t_c < t_after:
            best_after, t_after = c, t_c
    if best_before >= 0 or ahead_only:
        return best_before
    if best_after >= 0:
        return best_after
    return nearest


@njit(cache=True, inline="always")
def _nearest_signalling(s, merged, b, i, cands, n_cands):
    """The ramp vehicle an MV outside lane 0 watches: the nearest signalling (unmerged) one by
    ``|s_c - s_i|``, the one whose merge a change into lane 0 must leave room for; with none
    signalling, the nearest merged one (as :func:`challenger`); -1 for no ramp vehicle."""
    best, d_best, near, d_near = -1, math.inf, -1, math.inf
    for q in range(n_cands):
        c = cands[q]
        d = abs(s[b, c] - s[b, i])
        if not merged[b, c]:
            if d < d_best:
                best, d_best = c, d
        elif d < d_near:
            near, d_near = c, d
    return best if best >= 0 else near


@njit(cache=True, inline="always")
def watched(s, v, y, active, merged, n_lanes, b, i, cands, n_cands, v_min):
    """The ramp vehicle main-road vehicle ``i`` of row ``b`` watches (-1: none, or not on the
    road): the one its observation's "AV" fields describe and its driver reacts to. In lane 0,
    or on one main lane: its :func:`challenger`; on several lanes, outside lane 0: the nearest
    signalling one (:func:`_nearest_signalling`). ``cands[:n_cands]``: the row's active ramp
    vehicles (:func:`ramp_candidates`)."""
    if not active[b, i]:
        return -1
    if n_lanes[b] > 1 and not occupies(y[b, i], 0):
        return _nearest_signalling(s, merged, b, i, cands, n_cands)
    return challenger(s, v, merged, b, i, cands, n_cands, v_min, False)


@njit(cache=True, inline="always")
def ramp_candidates(active, ramp, b, out):
    """Write row ``b``'s active ramp vehicles into ``out``; return how many."""
    n = 0
    for c in range(active.shape[1]):
        if active[b, c] and ramp[b, c]:
            out[n] = c
            n += 1
    return n


@njit(cache=True, inline="always")
def _put_neighbour(out, b, i, k, s, v, a, j):
    """Write [present, s, v, a] of vehicle ``j`` of row ``b`` (-1: zeros) at ``out[b, i, k:k+4]``
    (:func:`_neighbour_values`; indexing ``out`` directly: a view per vehicle costs more than
    the whole observation)."""
    out[b, i, k], out[b, i, k + 1], out[b, i, k + 2], out[b, i, k + 3] = \
        _neighbour_values(s, v, a, b, j)


@njit(cache=True, inline="always")
def _adjacent(out, b, r, i, base, k, n_lanes, s, v, a, lane_leader, lane_follower):
    """Write [lane exists, leader (4), follower (4)] of main lane ``k`` seen from vehicle ``i``
    at ``out[b, r, base:base + 9]`` (zeros for no such lane)."""
    if 0 <= k < n_lanes:
        out[b, r, base] = 1.0
        _put_neighbour(out, b, r, base + 1, s, v, a, lane_leader[b, i, k])
        _put_neighbour(out, b, r, base + 5, s, v, a, lane_follower[b, i, k])
    else:
        for q in range(9):
            out[b, r, base + q] = 0.0


@njit(cache=True, inline="always")
def _mv_observation(out, b, r, i, s, v, a, y, active, ramp, merged, leader, follower, n_lanes,
                    lane, lane_leader, lane_follower, v_min, cands, n):
    """Write the MV observation of slot ``i`` of row ``b`` at ``out[b, r]`` (a ramp slot:
    zeros; :func:`mv_observation_slots`); ``cands[:n]``: the row's active ramp vehicles."""
    D = out.shape[2]
    if ramp[b, i]:
        for q in range(D):
            out[b, r, q] = 0.0
        return
    out[b, r, 0] = s[b, i]
    out[b, r, 1] = v[b, i]
    out[b, r, 2] = a[b, i]
    if n_lanes[b] > 1 and active[b, i]:  # its lane's (one changing: the other
        k = lane[b, i]                     # lane's are in the adjacent fields)
        _put_neighbour(out, b, r, 3, s, v, a, lane_leader[b, i, k])
        _put_neighbour(out, b, r, 7, s, v, a, lane_follower[b, i, k])
    else:
        _put_neighbour(out, b, r, 3, s, v, a, leader[b, i])
        _put_neighbour(out, b, r, 7, s, v, a, follower[b, i])
    c = watched(s, v, y, active, merged, n_lanes, b, i, cands, n, v_min)
    if c >= 0:
        signal = 0.0 if merged[b, c] else 1.0
        out[b, r, 11] = s[b, c]
        out[b, r, 12] = v[b, c]
        out[b, r, 13] = a[b, c]
        out[b, r, 14] = y[b, c]
        out[b, r, 15] = signal
        out[b, r, 16] = 1.0 - signal
    else:
        for q in range(11, 17):
            out[b, r, q] = 0.0
    k = lane[b, i] if active[b, i] else -1
    out[b, r, 17] = max(k, 0)
    out[b, r, 18] = y[b, i]
    if k < 0:  # not on the road: no lanes beside it
        for q in range(19, 37):
            out[b, r, q] = 0.0
        return
    _adjacent(out, b, r, i, 19, k + 1, n_lanes[b], s, v, a, lane_leader, lane_follower)
    _adjacent(out, b, r, i, 28, k - 1, n_lanes[b], s, v, a, lane_leader, lane_follower)


@njit(cache=True)
def mv_observation_slots(s, v, a, y, active, ramp, merged, leader, follower, n_lanes, lane,
                         lane_leader, lane_follower, slots, v_min, out):
    """Fill ``out`` ``(B, K, MV_OBS_DIM)`` with the MV observations of slots ``slots`` ``(K,)``
    of every row, ``out[b, q]`` that of slot ``slots[q]`` (every slot: ``slots = arange(N)``;
    the PettingZoo env asks for the MVs it reports only: an inflow episode has a slot for every
    vehicle of the episode, most of them not on the road).

    A ramp slot's observation is zeros. A main-road vehicle's "AV" fields are those of the ramp
    vehicle it :func:`watched`: its :func:`challenger` (on several lanes, of a vehicle outside
    lane 0: the nearest signalling ramp vehicle, :func:`_nearest_signalling`; zeros for a
    vehicle not on the road: one that has left keeps its own last state, with no neighbours);
    then its lane, its lateral position and the leader and follower of the lanes to its left
    and right (relative to its centre lane)."""
    B, N = s.shape
    cands = np.empty(N, dtype=np.int64)
    for b in range(B):
        n = ramp_candidates(active, ramp, b, cands)
        for q in range(slots.shape[0]):
            _mv_observation(out, b, q, slots[q], s, v, a, y, active, ramp, merged, leader,
                            follower, n_lanes, lane, lane_leader, lane_follower, v_min, cands,
                            n)


@njit(cache=True)
def av_observations(s, v, a, y, active, ramp, merged, kind, number, ramp_leader, conv_length,
                    egos, n_slots, v_min, out):
    """Fill ``out`` ``(B, E, 10 + 5 n_slots)`` with the AV observation of vehicle ``egos[b, e]``
    (-1: zeros): ego fields, its ramp vehicle (unmerged: its ramp leader; merged: its
    :func:`challenger` ahead), then the ``n_slots`` nearest other vehicles occupying main lane 0
    (the lane it merges into) by ``|s_j - s_ego|`` (ties by index), nearest first, as
    [1, id, s, v, a] with ``id = kind * ID_STRIDE + number``; zeros pad."""
    B, N = s.shape
    order = np.empty(N, dtype=np.int64)
    dist = np.empty(N, dtype=np.float64)
    lane = np.empty(N, dtype=np.bool_)
    cands = np.empty(N, dtype=np.int64)
    for b in range(B):
        for e in range(egos.shape[1]):
            o = out[b, e]
            o[:] = 0.0
            g = egos[b, e]
            if g < 0:
                continue
            o[0] = s[b, g]
            o[1] = v[b, g]
            o[2] = a[b, g]
            o[3] = y[b, g]
            o[4] = conv_length[b] - s[b, g]
            o[5] = 1.0 if merged[b, g] else 0.0
            if merged[b, g]:  # its challenger: the signalling ramp vehicle cutting in ahead
                n_c = ramp_candidates(active, ramp, b, cands)
                _neighbour_fields(o, 6, s, v, a, b,
                                  challenger(s, v, merged, b, g, cands, n_c, v_min, True))
            else:
                _neighbour_fields(o, 6, s, v, a, b, ramp_leader[b, g])
            for i in range(N):
                # the lane it merges into: the vehicles occupying main lane 0
                lane[i] = i != g and active[b, i] and merged[b, i] and occupies(y[b, i], 0)
                dist[i] = abs(s[b, i] - s[b, g])
            m = _sorted_indices(dist, lane, order)
            for k in range(min(m, n_slots)):
                i = order[k]
                base = 10 + 5 * k
                o[base] = 1.0
                o[base + 1] = kind[b, i] * ID_STRIDE + number[b, i]
                o[base + 2] = s[b, i]
                o[base + 3] = v[b, i]
                o[base + 4] = a[b, i]


@njit(cache=True)
def observations(s, v, a, y, active, ramp, merged, leader, follower, n_lanes, lane,
                 lane_leader, lane_follower, kind, number, ramp_leader, conv_length, egos,
                 n_slots, v_min, mv_slots, mv_out, av_out):
    """:func:`mv_observation_slots` of ``mv_slots`` ``(K,)`` into ``mv_out`` ``(B, K, D)``
    (nothing for ``K = 0``) and :func:`av_observations` of ``egos`` into ``av_out``, in one call
    (the PettingZoo env's: a call from Python costs about as much as one row's work)."""
    if mv_slots.shape[0] > 0:
        mv_observation_slots(s, v, a, y, active, ramp, merged, leader, follower, n_lanes, lane,
                             lane_leader, lane_follower, mv_slots, v_min, mv_out)
    av_observations(s, v, a, y, active, ramp, merged, kind, number, ramp_leader, conv_length,
                    egos, n_slots, v_min, av_out)
