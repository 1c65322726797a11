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

from merge_marl.sim import road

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

