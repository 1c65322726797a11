"""The end of the convergence area: what every AV planner does when its lane runs out."""

from __future__ import annotations

import math

#: The AV plans to stop this far (m) before the end of the convergence area.
END_MARGIN = 5.0


def end_of_lane_cap(v: float, conv_remaining: float, a_min: float,
                    reserve_decel: float | None = None, ts: float = 0.1) -> float:
    """The highest acceleration (m/s^2) that still stops the AV ``END_MARGIN`` before the end of
    the convergence area, ``-v^2 / (2 (remaining - margin))``: a blocked AV slows down and waits
    (a vehicle beside it draws ahead and opens a gap) instead of running out of lane; ``a_min``
    once closer than half a metre to that stopping point. ``v`` in m/s, ``conv_remaining`` in m.

    With ``reserve_decel`` (m/s^2; the baselines use 2) the cap is instead the highest
    acceleration after which braking at ``reserve_decel`` from the next step still stops the AV
    in time, ``v Ts + (v + a Ts)^2 / (2 reserve_decel) <= remaining - margin``, whenever that is
    higher: the AV may keep its speed, or speed up, while there is room. The plain cap is 0 at
    standstill and negative at any speed, so an AV in the convergence area could never speed
    up: it could not open the fraction of a metre a lane change needed in front of an MV that
    followed it, and a stopped AV could never move again.
    """
    room = conv_remaining - END_MARGIN
    cap = -v * v / (2.0 * room) if room > 0.5 else a_min
    if reserve_decel is not None:
        v = max(v, 0.0)
        reserve = room - v * ts
        if reserve > 0.0:
            cap = max(cap, (math.sqrt(2.0 * reserve_decel * reserve) - v) / ts)
    return cap
