"""The end of the convergence area: what every AV planner does when its lane runs out."""

from __future__ import annotations

import math

#: The AV plans to stop this far (m) before the end of the convergence area.
END_MARGIN = 5.0
#: Braking (m/s^2) a creeping AV keeps in reserve to stop before the end (comfortable).
CREEP_RESERVE_DECEL = 2.0


def end_of_lane_cap(v: float, conv_remaining: float, a_min: float, creep_speed: float = 0.0,
                    ts: float = 0.1) -> float:
    """The highest acceleration (m/s^2) that still stops the AV ``END_MARGIN`` before the end of
    the convergence area, ``-v^2 / (2 (remaining - margin))``: a blocked AV slows down and waits
    (a vehicle beside it draws ahead and opens a gap) instead of running out of lane; ``a_min``
    once closer than half a metre to that stopping point. ``v`` in m/s, ``conv_remaining`` in m.

    ``creep_speed`` (m/s, > 0 for the baselines): below it the AV may also creep forward,
    ``a <= (creep_speed - v) / ts``, as long as braking at ``CREEP_RESERVE_DECEL`` from the next
    step still stops it before the margin. Without the creep, a stopped AV can never move
    forward again (the cap is 0 at v = 0), and an MV that stopped right behind it, too close for
    the lateral gap check, blocks it for the rest of the episode.
    """
    room = conv_remaining - END_MARGIN
    cap = -v * v / (2.0 * room) if room > 0.5 else a_min
    if creep_speed > 0.0 and v < creep_speed:
        reserve = room - max(v, 0.0) * ts
        if reserve > 0.0:
            can_stop = (math.sqrt(2.0 * CREEP_RESERVE_DECEL * reserve) - max(v, 0.0)) / ts
            cap = max(cap, min((creep_speed - v) / ts, can_stop))
    return cap
