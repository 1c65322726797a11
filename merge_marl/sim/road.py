"""Road geometry and vehicle constants shared by the simulator, the policies and the metrics.

Coordinates (docs/spec.md section 3): every vehicle has a longitudinal position ``s`` (m) along its
own lane, measured at the vehicle's centre, with the merge point (the intersection of the ramp
and main-road centre lines) at ``s = 0``; upstream is negative, so the distance to the merge
point is ``d = -s``. The AV's ``s`` is therefore also its projected position on the main road.

The convergence area (acceleration lane) runs from ``s = 0`` to ``s = conv_length``. The AV has a
lateral offset ``y`` (m) from the ramp-lane centre toward the main lane; the main-lane centre is at
``y = LANE_WIDTH``, and the AV occupies the main lane once ``y >= MAIN_LANE_Y``.
"""

from __future__ import annotations

#: Simulation step (s). Fixed: every planner and metric assumes it.
TS: float = 0.1
#: Lane width (m).
LANE_WIDTH: float = 3.5
#: Lateral offset (m) from which the AV occupies the main lane (half a lane).
MAIN_LANE_Y: float = LANE_WIDTH / 2.0
#: Most main-road lanes (``n_lanes``); lanes are numbered from the right, lane 0 the one the
#: ramp joins, with lane ``k``'s centre at ``y = (k + 1) LANE_WIDTH``.
MAX_LANES: int = 3
#: Vehicle length and width (m); every vehicle is a 5 m x 2 m rectangle.
VEHICLE_LENGTH: float = 5.0
VEHICLE_WIDTH: float = 2.0
#: Default length of the convergence area (m).
CONV_LENGTH: float = 100.0
#: Longitudinal acceleration bounds (m/s^2) and the AV's lateral speed bound (m/s).
A_MIN: float = -6.0
A_MAX: float = 3.0
VY_MAX: float = 1.5
#: Acceleration (m/s^2) below which a vehicle brakes hard: the 0.3 g (2.94 m/s^2) and 3.0
#: m/s^2 thresholds of naturalistic harsh-braking studies (docs/drivers.md). The hard-braking
#: metrics (:mod:`merge_marl.eval.braking`) and the social reward (:mod:`merge_marl.sim.rewards`)
#: count against it.
HARD_BRAKING: float = -3.0
#: nuPlan-style comfort bounds: longitudinal acceleration (m/s^2) and |jerk| (m/s^3); the
#: comfort metrics (:mod:`merge_marl.eval.metrics`) and the social reward's own-comfort term.
COMFORT_A_MIN: float = -4.05
COMFORT_A_MAX: float = 2.40
COMFORT_JERK_MAX: float = 4.13
#: Free-flow speed (m/s): the section-6 IDM desired speed ``IDMParams.v0``. The delay metrics
#: (:mod:`merge_marl.eval.traffic`) and the social reward's delay term count against it.
V_FREE: float = 12.0
#: A human-like lane change's lateral speed (m/s), not the 1.5 m/s action bound: exiD car
#: merges peak at 1.0-1.35 m/s and take 2.2-4.7 s; the full 3.5 m lane takes 2.9 s. EGT's and
#: the human ramp driver's.
LANE_CHANGE_SPEED: float = 1.2


def lane_centre(k: int) -> float:
    """Lateral position (m) of main lane ``k``'s centre (lane 0 the rightmost)."""
    return (k + 1) * LANE_WIDTH


def scale_action(u):
    """An AV action of the unit box ``[-1, 1]^2`` (clipped into it) mapped affinely onto the
    actuator box: ``low + (u + 1) (high - low) / 2`` with ``low = [A_MIN, -VY_MAX]``,
    ``high = [A_MAX, VY_MAX]``, i.e. ``[-6, 3]`` m/s^2 and ``[-1.5, 1.5]`` m/s (float64, any
    leading shape). The learned baseline's action map (its Gaussian policy lives in the unit
    box)."""
    import numpy as np

    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    low, high = _av_box()
    return low + (u + 1.0) * (high - low) / 2.0


def unit_action(action):
    """The inverse of :func:`scale_action`: an AV action ``[accel m/s^2, lateral speed m/s]``
    as its unit-box value ``2 (a - low) / (high - low) - 1`` (float64, any leading shape; not
    clipped: an action outside the actuator box lies outside ``[-1, 1]``)."""
    import numpy as np

    low, high = _av_box()
    return 2.0 * (np.asarray(action, dtype=np.float64) - low) / (high - low) - 1.0


def _av_box():
    """The AV's actuator box ``(low, high)``: ``[A_MIN, -VY_MAX]``, ``[A_MAX, VY_MAX]``."""
    import numpy as np

    return np.array([A_MIN, -VY_MAX]), np.array([A_MAX, VY_MAX])
