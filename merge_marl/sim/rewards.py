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
"""

from __future__ import annotations

from numba import njit

from merge_marl.sim import kernels, road

W_PROGRESS = 0.1
W_JERK = 0.01
SPEED_CAP = 15.0
R_COLLISION = -10.0
R_MERGED = 5.0
R_MERGE_FAILED = -10.0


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
def step_and_reward(s, v, a, y, vy, active, ramp, merged, merge_step, forced_stop, exited,
                    crashed, leader, follower, ramp_leader, ramp_follower, step_count,
                    conv_length, exit_s, wait_at_end, collided, merge_failed, n_lanes, lane,
                    lane_leader, lane_follower, accel, lateral_speed, a_before, merged_before,
                    forced_before, out):
    """One step of a one-row world (:func:`merge_marl.sim.kernels.step`, the arrays of
    :meth:`merge_marl.sim.world.World.step_arrays`) and its slots' rewards (:func:`row_rewards`)
    into ``out``, in one compiled call (the PettingZoo env's step: each call from Python costs
    about as much as the small kernels' work). ``a_before``, ``merged_before`` and
    ``forced_before`` ``(N,)`` are scratch for the state before the step. Returns whether a
    vehicle left the road at the exit."""
    for i in range(s.shape[1]):
        a_before[i] = a[0, i]
        merged_before[i] = merged[0, i]
        forced_before[i] = forced_stop[0, i]
    failed_before = merge_failed[0]
    any_exit = kernels.step(s, v, a, y, vy, active, ramp, merged, merge_step, forced_stop,
                            exited, crashed, leader, follower, ramp_leader, ramp_follower,
                            step_count, conv_length, exit_s, wait_at_end, collided,
                            merge_failed, n_lanes, lane, lane_leader, lane_follower, accel,
                            lateral_speed)
    row_rewards(v[0], a[0], a_before, crashed[0], ramp[0], merged[0], merged_before,
                forced_stop[0], forced_before, s[0], conv_length[0],
                merge_failed[0] and not failed_before, out)
    return any_exit
