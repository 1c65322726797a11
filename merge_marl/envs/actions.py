"""The action boxes and the one action check both envs apply (docs/spec.md section 5).

A value outside its box is clipped into it and counted; a NaN or infinite value raises
before anything is written (the caller names the agent or sub-environment from the index
:func:`clip_actions` returns).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from merge_marl.sim import road

#: AV action: [longitudinal acceleration (m/s^2), lateral speed (m/s)].
AV_ACTION_LOW = np.array([road.A_MIN, -road.VY_MAX], dtype=np.float32)
AV_ACTION_HIGH = np.array([road.A_MAX, road.VY_MAX], dtype=np.float32)
#: MV action: [longitudinal acceleration (m/s^2), lateral speed (m/s)], like the AV's; on one
#: main lane the lateral speed has nothing to move (the outer lanes' centres bound ``y``).
MV_ACTION_LOW = np.array([road.A_MIN, -road.VY_MAX], dtype=np.float32)
MV_ACTION_HIGH = np.array([road.A_MAX, road.VY_MAX], dtype=np.float32)


@njit(cache=True)
def clip_actions(values, low, high, out, clipped):  # pragma: no cover - compiled
    """Clip the flat ``values`` into ``[low, high]`` (same length) into ``out``, flagging in
    ``clipped`` the values that were outside.

    Returns ``(first, n_clipped)``: ``first`` the index of the first non-finite value (-1 if
    none; otherwise nothing is written) and the number of clipped values."""
    n = values.shape[0]
    for k in range(n):
        if not np.isfinite(values[k]):
            return k, 0
    count = 0
    for k in range(n):
        x = values[k]
        c = x < low[k] or x > high[k]
        clipped[k] = c
        if c:
            count += 1
        out[k] = min(max(x, low[k]), high[k])
    return -1, count



@njit(cache=True)
def scatter_actions(buf, slots, values):  # pragma: no cover - compiled
    """Write ``values`` ``(k, 2)`` (``[acceleration, lateral speed]`` per agent) into the flat
    vector ``buf`` ``(2N,)`` (accelerations per slot, then lateral speeds) at ``slots`` ``(k,)``:
    ``buf[i] = values[q, 0]``, ``buf[N + i] = values[q, 1]`` for ``i = slots[q]``."""
    n = buf.shape[0] // 2
    for q in range(slots.shape[0]):
        i = slots[q]
        buf[i] = values[q, 0]
        buf[n + i] = values[q, 1]
