"""Settings of the built-in human MV driver that scenarios carry (docs/spec.md section 6).

A scenario describes its traffic: besides positions, speeds and headways, how its built-in
human drivers (the ``idm`` policy, and the vector env's batched copy of it) perceive and
decide. These fields have their defaults and their validation here, once:

* ``reaction_delay`` (s): the driver acts on what it perceived that long ago; finite, >= 0 and
  a whole number of simulation steps (``Ts = 0.1 s``, within 1e-9 s);
* ``mv_rule``: the reactive decision, ``"game"`` (best response in the 2x2 merging game) or
  ``"gap"`` (plain gap acceptance);
* ``response_lag`` (s): after the reaction delay, the applied acceleration follows the
  commanded one through a first-order lag with this time constant (0: instant, the first
  release); 0 or >= ``Ts``, since for ``0 < tau < Ts`` the Euler recursion overshoots.

**The default lag, 0.3 s.** A human-driven car does not change its acceleration within one
0.1 s step: the driver's neuromuscular response (a first-order lag of about 0.1-0.2 s in
McRuer's quasi-linear driver models; McRuer & Jex, IEEE Trans. Human Factors in Electronics,
1967) is followed by the powertrain's and the brakes' own first-order response (modelled with
time constants of a few tenths of a second in longitudinal vehicle control; Rajamani, *Vehicle
Dynamics and Control*, 2nd ed., 2012, ch. 5). 0.3 s sits in that range; it was fixed before any
planner was measured with it and is never tuned to a planner's result (docs/spec.md section 6).

The PettingZoo env itself never filters an MV's action: an RL-controlled MV acts directly, and
these fields only reach the drivers that whoever builds them (``run_episode``, the runner,
``av_env``, ``vector_env``) constructs from the scenario, through :data:`SCENARIO_KWARGS`; an
explicit ``mv_kwargs`` entry wins over the scenario field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from merge_marl.sim import road

#: Default reaction delay (s) of a human driver.
REACTION_DELAY: float = 0.5
#: Default response lag (s): see the module docstring for the source of the value.
RESPONSE_LAG: float = 0.3
#: Commanded braking (m/s^2, as a positive number) beyond which the lag is bypassed.
EMERGENCY_DECEL: float = 3.0
#: Plausible ranges of the human-driver fields, the upper bounds a scenario may set; the
#: published figures they rest on are in docs/drivers.md ("Plausible ranges").
#: Reaction delay (s): perception-brake times of 0.70-1.5 s by expectancy (Green 2000), the
#: AASHTO design value 2.5 s (about the 90th percentile), the slowest individuals about 2.7 s.
REACTION_DELAY_MAX: float = 3.0
#: Response lag (s): neuromuscular 0.1-0.2 s (McRuer & Jex 1967) plus a few tenths of
#: actuation (Rajamani 2012); 1 s bounds the sum with room to spare.
RESPONSE_LAG_MAX: float = 1.0
#: The most an MV's easing off may brake (m/s^2): the road's physical limit (|road.A_MIN|);
#: a larger limit could never bind (none = no limit says that).
EASE_OFF_DECEL_MAX: float = -road.A_MIN
#: A Table II MV's sampled time headway (s): its mean at most 5 s (car-following time gaps
#: cluster around 1-2 s; above 5 s a driver is no longer following: chosen) and its standard
#: deviation at most 2.5 s, the width of the interval [0.5, 3.0] s the samples are clipped to
#: (a wider spread only piles the samples onto the clip ends: chosen).
HEADWAY_MEAN_MAX: float = 5.0
HEADWAY_STD_MAX: float = 2.5
#: The human driver models, the default first: ``"v3"`` (merge_v3's human-calibrated drivers,
#: docs/drivers.md) and ``"v2"`` (merge_v2's, bit for bit).
MV_MODELS: tuple[str, ...] = ("v3", "v2")
#: merge_v3: the most a yielding driver brakes for a ramp vehicle that is not yet a real
#: conflict (m/s^2): IDM's comfortable deceleration b (Treiber & Kesting; docs/drivers.md).
YIELD_DECEL: float = 2.0
#: merge_v3: how long (s) a yielding driver stands still behind a ramp vehicle that stands
#: still too before it gives up yielding to it and drives on (a standoff at the end of the
#: convergence area, each waiting for the other: two-lane soak, NE-MPC, seed 110176; chosen:
#: no human figure was found; SUMO ends such deadlocks by impatience growing with waiting time).
YIELD_PATIENCE: float = 2.0
#: A driver with a speed below this (m/s) stands still (chosen).
STANDSTILL_SPEED: float = 0.1
#: merge_v3: the TTC (s) below which a vehicle cutting in is a real conflict, braked for with
#: ACC: the TET/TIT threshold of Minderhoud & Bovy 2001 (chosen: no merging-specific figure).
CONFLICT_TTC: float = 3.0
#: merge_v3: the fastest a driver builds up braking (m/s^3): the UN R157 reference driver,
#: 0.774 g reached in 0.6 s (docs/drivers.md).
BRAKE_ONSET_JERK: float = 0.774 * 9.81 / 0.6
#: merge_v3: the fastest a driver changes its acceleration in normal (not urgent) driving
#: (m/s^3): a command between its comfortable deceleration ``b`` and full throttle is reached
#: at most at this rate, both ways. ISO 15622 (adaptive cruise control) bounds automatic
#: deceleration jerk at 2.5 m/s^3 at high speed; 2.0 sits below it (chosen: no naturalistic
#: percentile of car-following jerk was found; docs/drivers.md).
COMFORT_JERK: float = 2.0
#: merge_v3: a driver closer to its leader than its desired time headway, at the start of an
#: episode or after a cut-in, follows at the time gap it is in and relaxes to its own over this
#: time constant (s; the relaxation phenomenon, Laval & Leclercq 2008; the value is chosen).
START_RELAX_TIME: float = 10.0
#: The reactive decision rules; the first is the default.
DECISION_RULES: tuple[str, ...] = ("game", "gap")
#: Scenario field -> keyword argument of the built-in ``idm`` driver.
SCENARIO_KWARGS: dict[str, str] = {"reaction_delay": "reaction_delay", "mv_rule": "rule",
                                   "response_lag": "response_lag",
                                   "mv_ease_off_gap": "ease_off_gap",
                                   "mv_ease_off_decel": "ease_off_decel",
                                   "mv_anticipation": "anticipation",
                                   "mv_model": "model", "mv_lane_rule": "lane_rule"}


def check_reaction_delay(value: Any, name: str = "reaction_delay") -> float:
    """``value`` as a float if it is a valid delay (s), else a ``ValueError`` naming ``name``."""
    ok = (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
          and 0 <= value <= REACTION_DELAY_MAX)
    if not ok:
        raise ValueError(f"{name} must be a number of seconds in [0, {REACTION_DELAY_MAX}] (a "
                         f"human reaction time; docs/drivers.md), got {value!r}")
    steps = value / road.TS
    if abs(steps - round(steps)) * road.TS > 1e-9:
        raise ValueError(f"{name} must be a multiple of the step Ts = {road.TS} s, got "
                         f"{value!r} (the driver's delay is a whole number of steps)")
    return float(value)


def check_response_lag(value: Any, name: str = "response_lag") -> float:
    """``value`` as a float if it is a valid lag (s): 0 or >= ``Ts``, else a ``ValueError``."""
    ok = (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
          and 0 <= value <= RESPONSE_LAG_MAX)
    if not ok:
        raise ValueError(f"{name} must be a number of seconds in [0, {RESPONSE_LAG_MAX}] (a "
                         f"human response lag; docs/drivers.md), got {value!r}")
    if 0 < value < road.TS - 1e-12:
        raise ValueError(f"{name} must be 0 (instant response) or >= the step Ts = {road.TS} s, "
                         f"got {value!r} (for 0 < tau < Ts the first-order recursion overshoots)")
    return float(value)


def check_mv_model(value: Any, name: str = "mv_model") -> str:
    """``value`` if it is one of :data:`MV_MODELS`, else a ``ValueError`` naming ``name``."""
    if value not in MV_MODELS:
        raise ValueError(f"{name} must be one of {list(MV_MODELS)}, got {value!r}")
    return value


def check_rule(value: Any, name: str = "mv_rule") -> str:
    """``value`` if it is one of :data:`DECISION_RULES`, else a ``ValueError`` naming ``name``."""
    if value not in DECISION_RULES:
        raise ValueError(f"{name} must be one of {list(DECISION_RULES)}, got {value!r}")
    return value


def scenario_kwargs(source: Any, mapping: dict[str, str] = SCENARIO_KWARGS) -> dict[str, Any]:
    """The driver keyword arguments ``mapping`` names, read from ``source`` (a scenario or a
    scenario instance): ``{"reaction_delay": ..., "rule": ..., "response_lag": ...}``."""
    return {kw: getattr(source, field) for field, kw in mapping.items()}


def driver_kwargs(factory: Any, instance: Any, mv_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments for an MV driver built by ``factory`` in ``instance`` (a scenario
    instance): the scenario fields the factory declares in its ``scenario_kwargs`` mapping
    (the built-in ``idm`` policy declares :data:`SCENARIO_KWARGS`), then ``mv_kwargs`` on top."""
    mapping = getattr(factory, "scenario_kwargs", None) or {}
    return {**scenario_kwargs(instance, mapping), **mv_kwargs}


def omega_from_headway(T: np.ndarray | float) -> np.ndarray | float:
    """Driving style ``omega(T) = clip((2.5 - T) / 2, 0.05, 0.95)`` (weight on efficiency).

    ``T`` is the IDM time headway (s). T = 1 gives 0.75 (aggressive), T = 2 gives 0.25
    (conservative). This is the MV's ground truth for the style estimators.
    """
    return np.clip((2.5 - np.asarray(T, dtype=float)) / 2.0, 0.05, 0.95)


#: The scenario fields every family has for its built-in human drivers.
DRIVER_FIELDS = ("reaction_delay", "mv_rule", "response_lag", "mv_ease_off_gap",
                 "mv_ease_off_decel", "mv_anticipation", "mv_model", "mv_lane_rule")


def check_driver_fields(sc: Any) -> None:
    """Validate a scenario's human-driver fields (every family has them): ``reaction_delay``,
    ``mv_rule``, ``response_lag``, ``mv_ease_off_gap`` (m, in [0, 10]), ``mv_ease_off_decel``
    (m/s^2 in (0, 6], or None) and ``mv_anticipation`` (bool); a ``ScenarioError`` naming the
    field and the value."""
    from merge_marl.sim.errors import ScenarioError, check_field
    from merge_marl.sim.errors import finite_number as finite

    try:
        check_reaction_delay(sc.reaction_delay, "scenario field 'reaction_delay'")
        check_rule(sc.mv_rule, "scenario field 'mv_rule'")
        check_response_lag(sc.response_lag, "scenario field 'response_lag'")
        check_mv_model(sc.mv_model, "scenario field 'mv_model'")
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    problems = (
        ("mv_ease_off_gap", finite(sc.mv_ease_off_gap) and 0 <= sc.mv_ease_off_gap <= 10,
         "must be in [0, 10] m"),
        ("mv_ease_off_decel", sc.mv_ease_off_decel is None or (
            finite(sc.mv_ease_off_decel) and 0 < sc.mv_ease_off_decel <= EASE_OFF_DECEL_MAX),
         f"must be a deceleration in (0, {EASE_OFF_DECEL_MAX:g}] m/s^2 (the physical limit) "
         f"or none (no limit)"),
        ("mv_anticipation", isinstance(sc.mv_anticipation, bool), "must be true or false"),
        ("mv_lane_rule", sc.mv_lane_rule in ("keep_right", "symmetric"),
         "must be 'keep_right' or 'symmetric' (MOBIL's incentive rule)"),
    )
    for name, ok, requirement in problems:
        check_field(ok, name, getattr(sc, name), requirement)
