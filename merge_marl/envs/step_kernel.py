"""The PettingZoo env's step in one compiled call: check and clip the actions, advance the world,
reward every slot and (when no arrival is due) observe.

Why one call: the env is the ``B = 1`` view of the batched core, where calling a compiled
function from Python (about 50 ns per array argument, a quarter of a microsecond per call)
costs as much as the small kernels' work; the four steps here would be four calls.
"""

from __future__ import annotations

from numba import njit

from merge_marl.envs.actions import clip_actions
from merge_marl.sim import kernels
from merge_marl.sim.rewards import add_social_terms, row_rewards


@njit(cache=True)
def env_step(s, v, a, y, vy, active, ramp, merged, merge_step, forced_stop, exited, crashed,
             leader, follower, ramp_leader, ramp_follower, step_count, conv_length, exit_s,
             wait_at_end, collided, merge_failed, n_lanes, lane, lane_leader, lane_follower,
             values, low, high, clipped, out, accel, lateral_speed, a_before, merged_before,
             forced_before, rewards, social, cands, kind, number, egos, n_slots, v_min,
             mv_slots, mv_out, av_out, observe):  # pragma: no cover - compiled
    """One step of a one-row world with the flat action vector ``values`` ``(2N,)``
    (accelerations, then lateral speeds).

    1. :func:`merge_marl.envs.actions.clip_actions` into ``out`` (flags in ``clipped``);
       ``accel`` and ``lateral_speed`` are ``(1, N)`` views of ``out``'s halves.
    2. With every value finite, :func:`merge_marl.sim.kernels.step` on the world's arrays
       (:meth:`merge_marl.sim.world.World.step_arrays`) and
       :func:`merge_marl.sim.rewards.row_rewards` of its slots into ``rewards``
       (``a_before``, ``merged_before``, ``forced_before`` ``(N,)`` scratch for the state
       before the step), then, with a non-empty ``social``
       (:func:`merge_marl.sim.rewards.reward_vector`), the social terms
       (:func:`merge_marl.sim.rewards.add_social_terms`; ``cands`` ``(N,)`` int64 scratch).
       A non-finite value changes nothing.
    3. With ``observe``, the observations after the step
       (:func:`merge_marl.sim.kernels.observations` of ``egos`` and ``mv_slots`` into
       ``mv_out`` and ``av_out``; ``kind`` and ``number`` the world's arrays): the env's step
       when no arrival is due, whose observations no Python work comes between.

    Returns ``(first, n_clipped, any_exit, collided, merge_failed, step)``: the index of the
    first non-finite value (-1: none), the number of clipped values, whether a vehicle left the
    road at the exit, and the row's flags and step count after the step."""
    first, n_clipped = clip_actions(values, low, high, out, clipped)
    if first >= 0:
        return first, 0, False, collided[0], merge_failed[0], step_count[0]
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
                merge_failed[0] and not failed_before, rewards)
    if social.shape[0] > 0:
        add_social_terms(s, v, a, a_before, y, active, ramp, merged, n_lanes, 0, social, cands,
                         rewards)
    if observe:
        kernels.observations(s, v, a, y, active, ramp, merged, leader, follower, n_lanes, lane,
                             lane_leader, lane_follower, kind, number, ramp_leader, conv_length,
                             egos, n_slots, v_min, mv_slots, mv_out, av_out)
    return -1, n_clipped, any_exit, collided[0], merge_failed[0], step_count[0]
