"""Inflow traffic demand for the ``inflow`` scenario family (docs/spec.md section 13).

Pure NumPy: arrival sampling, the steady-state initial main road, the agent-name pool and the
entry rule. Nothing here steps vehicles; the batched core does.

Coordinates as in :mod:`merge_marl.sim.road`: ``s`` (m) along a vehicle's own lane, at its
centre, merge point at ``s = 0``, upstream negative. Main-road vehicles enter at
``s = -entry_length``, ramp vehicles at ``s = -ramp_length`` (on the ramp), and every vehicle
leaves at ``s = exit_length`` (beyond the convergence area ``0 <= s <= CONV_LENGTH``).

**Demand of the presets.** The mixed-autonomy plan asked for 1,000 + 250 veh/h *and* a total
below about 75% of the IDM's single-lane capacity; the two are incompatible. The capacity
(:func:`mix_capacity`) is that of the headway mix, computed exactly: in a single-lane
equilibrium every vehicle drives at one speed ``v`` and keeps its own equilibrium gap
``s_e(v, T_i) = (s0 + v T_i) / sqrt(1 - (v / v0)^4)``, which is affine in ``T_i``; the mean
space per vehicle is therefore ``s_e(v, E[T]) + L`` and the lane's flow is
``equilibrium_flow(v, E[T])`` (the harmonic mean of the vehicles' own flows). With the mix's
``E[T] = 1.5188 s`` (the clip at 0.5 s lifts it above 1.5) and the section-6 IDM that is
**1,385 veh/h** at 7.9 m/s (``lane_capacity(1.5)`` is 1,396 veh/h; the plan's 1,730 drops the
free-road term). 1,250 veh/h would be 90% of it. The presets keep the plan's 4:1 main:ramp
ratio at **800 + 200 = 1,000 veh/h, 72.2%** of the capacity (:func:`demand_fraction`): downstream
of the merge the one main lane carries both streams.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from merge_marl.sim import road
from merge_marl.sim.scenario import ScenarioError

if TYPE_CHECKING:  # idm imports Numba: loaded lazily, inside the functions that need it
    from merge_marl.sim.idm import IDMParams

#: Preset main-road and ramp demand (veh/h): 4:1, total 72% of the mix's capacity (see above).
MAIN_FLOW: float = 800.0
RAMP_FLOW: float = 200.0
#: Default road extents (m): main-road entry upstream of the merge point, ramp entry upstream
#: of it, and the exit downstream of it (past the 100 m convergence area).
ENTRY_LENGTH: float = 300.0
RAMP_LENGTH: float = 150.0
EXIT_LENGTH: float = 250.0
#: Tail probability that a preset episode's arrivals exceed the agent pool (:func:`pool_size`).
POOL_TAIL: float = 1e-6
#: Longest accepted road extent (m) and episode (s, as for the Table II scenarios).
MAX_LENGTH: float = 5000.0
MAX_DURATION: float = 600.0


def _check(cond: bool, name: str, value: Any, requirement: str) -> None:
    if not cond:
        raise ScenarioError(f"scenario field '{name}' {requirement}, got {value!r}")


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class InflowDemand:
    """Traffic demand of an inflow episode.

    Fields (units): ``main_flow`` and ``ramp_flow`` (veh/h, >= 0), ``av_share`` (fraction of
    the ramp arrivals that are AVs, in [0, 1]), ``duration_s`` (s, in (0, 600]),
    ``entry_length`` (m of main road upstream of the merge point where main-road vehicles
    enter), ``ramp_length`` (m of ramp upstream of the merge point where ramp vehicles enter,
    at least a vehicle length), ``exit_length`` (m downstream of the merge point where vehicles
    leave, beyond the convergence area ``road.CONV_LENGTH``); each extent at most 5,000 m.
    Time headways (s): each vehicle picks one of ``headway_means`` with equal probability and
    draws ``N(mean, headway_std^2)`` clipped to ``headway_clip``; the default is the even mix
    of N(1, 0.5^2) and N(2, 0.5^2) clipped to [0.5, 3] s.
    """

    main_flow: float
    ramp_flow: float
    av_share: float
    duration_s: float = 120.0
    entry_length: float = ENTRY_LENGTH
    ramp_length: float = RAMP_LENGTH
    exit_length: float = EXIT_LENGTH
    headway_means: tuple[float, ...] = (1.0, 2.0)
    headway_std: float = 0.5
    headway_clip: tuple[float, float] = (0.5, 3.0)

    def __post_init__(self) -> None:
        for name in ("headway_means", "headway_clip"):  # files give lists
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ScenarioError` naming the first invalid field."""
        for name in ("main_flow", "ramp_flow"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, name, value, "must be a finite flow >= 0 veh/h")
        _check(_finite(self.av_share) and 0 <= self.av_share <= 1, "av_share", self.av_share,
               "must be a fraction in [0, 1]")
        _check(_finite(self.duration_s) and 0 < self.duration_s <= MAX_DURATION, "duration_s",
               self.duration_s, f"must be in (0, {MAX_DURATION:g}] s")
        _check(_finite(self.entry_length) and 0 < self.entry_length <= MAX_LENGTH,
               "entry_length", self.entry_length, f"must be in (0, {MAX_LENGTH:g}] m")
        _check(_finite(self.ramp_length)
               and road.VEHICLE_LENGTH <= self.ramp_length <= MAX_LENGTH, "ramp_length",
               self.ramp_length, f"must be in [{road.VEHICLE_LENGTH:g}, {MAX_LENGTH:g}] m")
        _check(_finite(self.exit_length) and road.CONV_LENGTH < self.exit_length <= MAX_LENGTH,
               "exit_length", self.exit_length, f"must be in ({road.CONV_LENGTH:g}, "
               f"{MAX_LENGTH:g}] m (the exit lies beyond the convergence area)")
        means = self.headway_means
        _check(isinstance(means, tuple) and len(means) >= 1
               and all(_finite(m) and m > 0 for m in means), "headway_means", means,
               "must be a non-empty tuple of headways > 0 s")
        _check(_finite(self.headway_std) and self.headway_std >= 0, "headway_std",
               self.headway_std, "must be >= 0 s")
        clip = self.headway_clip
        _check(isinstance(clip, tuple) and len(clip) == 2 and all(_finite(c) for c in clip)
               and 0.1 <= clip[0] <= clip[1] <= 10, "headway_clip", clip,
               "must be (lo, hi) with 0.1 <= lo <= hi <= 10 s")


def _preset(av_share: float) -> InflowDemand:
    return InflowDemand(MAIN_FLOW, RAMP_FLOW, av_share)


INFLOW_PRESETS: dict[str, InflowDemand] = {
    "inflow-10": _preset(0.10),
    "inflow-25": _preset(0.25),
    "inflow-33": _preset(1.0 / 3.0),
    "inflow-100": _preset(1.0),
}


# --------------------------------------------------------------------------- headways
def sample_headways(demand: InflowDemand, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` time headways (s) from the demand's mix: a component per vehicle with equal
    probability, then ``N(mean, std^2)`` clipped to ``headway_clip``."""
    means = np.asarray(demand.headway_means, dtype=float)
    component = rng.integers(0, len(means), n)
    draws = rng.standard_normal(n)  # always drawn: one stream whatever the std
    return np.clip(means[component] + demand.headway_std * draws, *demand.headway_clip)


def _clipped_normal_mean(mu: float, sd: float, lo: float, hi: float) -> float:
    """``E[clip(X, lo, hi)]`` for ``X ~ N(mu, sd^2)``."""
    if sd == 0:
        return min(max(mu, lo), hi)
    a, b = (lo - mu) / sd, (hi - mu) / sd
    cdf = lambda z: 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))  # noqa: E731
    pdf = lambda z: math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)  # noqa: E731
    return lo * cdf(a) + hi * (1.0 - cdf(b)) + mu * (cdf(b) - cdf(a)) + sd * (pdf(a) - pdf(b))


def mean_headway(demand: InflowDemand) -> float:
    """The mix's exact mean time headway ``E[T]`` (s), clipping included (1.5188 s for the
    default mix: the clip at 0.5 s lifts the aggressive component's mean)."""
    lo, hi = demand.headway_clip
    parts = [_clipped_normal_mean(m, demand.headway_std, lo, hi) for m in demand.headway_means]
    return float(np.mean(parts))


# --------------------------------------------------------------------------- capacity
def _idm_params(params: IDMParams | None) -> IDMParams:
    from merge_marl.sim.idm import IDMParams

    return IDMParams() if params is None else params


@functools.lru_cache(maxsize=64)
def _capacity(demand: InflowDemand, params: IDMParams | None) -> tuple[float, float]:
    from merge_marl.sim.idm import lane_capacity

    return lane_capacity(mean_headway(demand), _idm_params(params))


def mix_capacity(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """Single-lane IDM capacity (veh/h) of the demand's headway mix:
    ``lane_capacity(E[T])``, exact for a mixed lane (module docstring). 1,385 veh/h for the
    default mix and the section-6 IDM (``params`` default :class:`IDMParams`)."""
    return _capacity(demand, params)[0]


def demand_fraction(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """Total demand over the mix's capacity, ``(main_flow + ramp_flow) / mix_capacity``:
    0.722 for the presets (1,000 of 1,385 veh/h)."""
    return (demand.main_flow + demand.ramp_flow) / mix_capacity(demand, params)


@functools.lru_cache(maxsize=64)
def equilibrium_speed(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """The main road's steady-state speed ``v_e`` (m/s): the root of
    ``equilibrium_flow(v, E[T]) = main_flow`` on the free-flow (uncongested) branch, between
    the capacity speed and ``v0`` (Brent's method). 11.44 m/s for 800 veh/h (51.5 m between fronts).
    ``ScenarioError`` if ``main_flow`` is not below :func:`mix_capacity`; ``v0`` for no flow."""
    from scipy.optimize import brentq

    from merge_marl.sim.idm import equilibrium_flow

    p = _idm_params(params)
    capacity, v_cap = _capacity(demand, params)
    _check(demand.main_flow < capacity, "main_flow", demand.main_flow,
           f"must be below the headway mix's single-lane capacity {capacity:.1f} veh/h")
    if demand.main_flow == 0:
        return float(p.v0)
    t_mean = mean_headway(demand)
    excess = lambda v: float(equilibrium_flow(v, t_mean, p)) - demand.main_flow  # noqa: E731
    v_hi = math.nextafter(p.v0, 0.0)  # the flow vanishes at v0 (infinite equilibrium gap)
    if excess(v_hi) >= 0:  # a flow below ~0.1 veh/h: the free road
        return v_hi
    return float(brentq(excess, v_cap, v_hi, xtol=1e-12, rtol=1e-14))


def _equilibrium_gap(v: float, T: np.ndarray | float, p: IDMParams) -> np.ndarray:
    from merge_marl.sim.idm import equilibrium_gap

    return equilibrium_gap(v, T, p)


# --------------------------------------------------------------------------- initial state
def _max_initial(demand: InflowDemand, p: IDMParams, v_e: float) -> int:
    """Most main-road vehicles :func:`steady_state` can place: every gap the shortest one
    (headway at the clip's low end) over ``entry_length + exit_length``."""
    if demand.main_flow == 0:
        return 0
    pitch = road.VEHICLE_LENGTH + float(_equilibrium_gap(v_e, demand.headway_clip[0], p))
    return math.floor((demand.entry_length + demand.exit_length) / pitch) + 1


def steady_state(demand: InflowDemand, rng: np.random.Generator,
                 params: IDMParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The main-road vehicles present at ``t = 0``: ``(s (m), v (m/s), headway (s))``, rearmost
    first (as ``mv_0`` in the Table II scenarios), every ``s`` in ``[-entry_length,
    exit_length)``.

    The road is at the demand's equilibrium: every vehicle drives at :func:`equilibrium_speed`
    ``v_e`` and sits exactly its own IDM equilibrium gap ``s_e(v_e, T_i)`` behind its leader,
    ``T_i`` drawn from the mix. The IDM's acceleration is then zero for every vehicle but the
    front one (which has the free road), so the state is a fixed point of the dynamics: steady
    state by construction, where Flow runs warm-up steps that are not part of the episode to
    get there. (One spacing for all would put every driver with ``T_i > E[T]`` closer than its
    equilibrium gap, braking at ``t = 0``.) The mean spacing between fronts is
    ``3600 v_e / main_flow`` m, so the placed road carries ``main_flow`` in expectation. Random
    phase: the front vehicle sits ``U(0, 1]`` mean spacings upstream of the exit.
    ``ScenarioError`` if ``main_flow`` is not below the mix's capacity; no vehicles without
    main-road flow."""
    p = _idm_params(params)
    v_e = equilibrium_speed(demand, params)
    n_max = _max_initial(demand, p, v_e)
    if n_max == 0:
        empty = np.zeros(0)
        return empty, empty.copy(), empty.copy()
    spacing = 3600.0 * v_e / demand.main_flow
    front = demand.exit_length - (1.0 - rng.random()) * spacing
    headway = sample_headways(demand, n_max, rng)  # front vehicle first
    pitch = road.VEHICLE_LENGTH + _equilibrium_gap(v_e, headway, p)
    s = front - np.concatenate(([0.0], np.cumsum(pitch[1:])))  # follower k behind k - 1
    keep = s >= -demand.entry_length
    s, headway = s[keep][::-1], headway[keep][::-1]
    return s, np.full(len(s), v_e), headway


# --------------------------------------------------------------------------- arrivals
@dataclass(frozen=True)
class Arrivals:
    """Vehicles arriving during an episode, in arrival order (read-only arrays).

    ``main_times`` / ``ramp_times``: arrival times (s, sorted, in ``[0, duration_s)``) at the
    main-road entry and the ramp entry; ``main_headway`` / ``ramp_headway``: each vehicle's
    IDM time headway (s) from the mix; ``ramp_is_av``: which ramp arrivals are AVs."""

    main_times: np.ndarray
    ramp_times: np.ndarray
    main_headway: np.ndarray
    ramp_headway: np.ndarray
    ramp_is_av: np.ndarray

    def __post_init__(self) -> None:
        for f in fields(self):
            getattr(self, f.name).setflags(write=False)

    @property
    def n_main(self) -> int:
        return len(self.main_times)

    @property
    def n_ramp(self) -> int:
        return len(self.ramp_times)


def av_count(av_share: float, n_ramp: int) -> int:
    """AVs among ``n_ramp`` ramp arrivals: ``round(av_share * n_ramp)`` (Python's rounding,
    halves to even), at least one when ``av_share > 0`` and ``n_ramp > 0`` (a share that
    rounds to no AV would make the episode pure traffic). Non-decreasing in ``n_ramp``, and so
    is ``n_ramp - av_count``."""
    if av_share <= 0 or n_ramp <= 0:
        return 0
    return max(1, round(av_share * n_ramp))


def _poisson_times(flow: float, duration: float, rng: np.random.Generator) -> np.ndarray:
    count = rng.poisson(flow * duration / 3600.0)
    return np.sort(rng.uniform(0.0, duration, count))


def sample_arrivals(demand: InflowDemand, rng: np.random.Generator) -> Arrivals:
    """The episode's arrivals, everything from ``rng`` (same seed, same arrays).

    Each entry is a Poisson process at its flow: the count is ``Poisson(flow * duration /
    3600)`` and, given the count, the times are sorted ``U(0, duration)`` draws, which is the
    same law as exponential inter-arrival times. Poisson arrivals are burstier than the lane's
    equilibrium; :func:`entry_is_clear` meters them (an arrival that finds the entry blocked
    waits in a queue). The AVs are the first :func:`av_count` ramp arrivals of a random
    permutation drawn last: for one seed, every AV share sees the same arrivals and headways,
    and a larger share's AVs include a smaller share's."""
    duration = float(demand.duration_s)
    main_times = _poisson_times(demand.main_flow, duration, rng)
    main_headway = sample_headways(demand, len(main_times), rng)
    ramp_times = _poisson_times(demand.ramp_flow, duration, rng)
    ramp_headway = sample_headways(demand, len(ramp_times), rng)
    order = rng.permutation(len(ramp_times))
    ramp_is_av = np.zeros(len(ramp_times), dtype=bool)
    ramp_is_av[order[:av_count(demand.av_share, len(ramp_times))]] = True
    return Arrivals(main_times, ramp_times, main_headway, ramp_headway, ramp_is_av)


# --------------------------------------------------------------------------- sizes
def _poisson_bound(flow: float, duration: float) -> int:
    """Smallest ``k`` with ``P(N > k) <= POOL_TAIL`` for ``N ~ Poisson(flow * duration /
    3600)``."""
    from scipy.stats import poisson

    mu = flow * duration / 3600.0
    return 0 if mu == 0 else int(poisson.ppf(1.0 - POOL_TAIL, mu))


def pool_size(demand: InflowDemand, params: IDMParams | None = None) -> tuple[int, int]:
    """Agent names an episode needs, ``(main road, ramp)``.

    Main road: the most vehicles :func:`steady_state` can place (every gap the shortest, the
    headway clip's low end) plus the Poisson quantile of the arrival count with tail
    :data:`POOL_TAIL` = 1e-6 (``scipy.stats.poisson.ppf``); ramp: that quantile alone (the ramp
    starts empty). An arrival beyond the pool is dropped, which happens in about one preset
    episode in a million. The ramp pool splits into ``av_count(av_share, ramp)`` AV names and
    the rest human ones: both counts are non-decreasing in the number of arrivals
    (:func:`av_count`), so neither can run out first. 79 and 22 for the presets."""
    p = _idm_params(params)
    duration = float(demand.duration_s)
    initial = _max_initial(demand, p, equilibrium_speed(demand, params))
    return (initial + _poisson_bound(demand.main_flow, duration),
            _poisson_bound(demand.ramp_flow, duration))


def road_capacity(demand: InflowDemand, params: IDMParams | None = None) -> int:
    """Most vehicles on the modelled road at once, to size a fixed-capacity batched core.

    At the jam spacing ``s0 + L`` (7 m: a stopped IDM queue keeps ``s0``) the main road from
    ``-entry_length`` to ``exit_length`` holds ``floor(length / 7) + 1`` vehicles and the ramp
    lane with its acceleration lane, ``-ramp_length`` to ``CONV_LENGTH``, likewise; never more
    than the pool (:func:`pool_size`), since arrivals beyond it are dropped. 101 for the
    presets (the pool binds; the jam bound is 115). Queued arrivals are not on the road."""
    p = _idm_params(params)
    jam = p.s0 + road.VEHICLE_LENGTH
    main = math.floor((demand.entry_length + demand.exit_length) / jam) + 1
    ramp = math.floor((demand.ramp_length + road.CONV_LENGTH) / jam) + 1
    return min(main + ramp, sum(pool_size(demand, params)))


# --------------------------------------------------------------------------- entry
def desired_gap(v: np.ndarray | float, v_leader: np.ndarray | float, T: np.ndarray | float,
                params: IDMParams | None = None) -> np.ndarray | float:
    """The IDM desired bumper gap (m), :func:`merge_marl.sim.idm.desired_gap`, with
    ``params`` default :class:`IDMParams`."""
    from merge_marl.sim import idm

    return idm.desired_gap(v, v_leader, T, _idm_params(params))


def entry_is_clear(gap_m: np.ndarray | float, v_entrant: np.ndarray | float,
                   v_leader: np.ndarray | float, T: np.ndarray | float,
                   params: IDMParams | None = None) -> np.ndarray | bool:
    """Whether a vehicle may enter: the bumper gap ``gap_m`` (m) from its front at the entry to
    the rear of the last vehicle ahead is at least its IDM desired gap :func:`desired_gap` at
    its speed ``v_entrant`` (m/s), that vehicle's ``v_leader`` and its own headway ``T`` (s);
    ``gap_m = inf`` for an empty lane. Then ``(s* / gap)^2 <= 1``, so the entrant's IDM
    acceleration is at least ``-a_max (v / v0)^4 >= -a_max`` (1.5 m/s^2): nobody brakes hard
    on entry. An arrival that finds the entry blocked waits (a queue, served in arrival
    order). Broadcasts."""
    ok = np.asarray(gap_m, dtype=float) >= desired_gap(v_entrant, v_leader, T, params)
    return bool(ok) if ok.ndim == 0 else ok


__all__ = [
    "INFLOW_PRESETS",
    "MAIN_FLOW",
    "RAMP_FLOW",
    "Arrivals",
    "InflowDemand",
    "av_count",
    "demand_fraction",
    "desired_gap",
    "entry_is_clear",
    "equilibrium_speed",
    "mean_headway",
    "mix_capacity",
    "pool_size",
    "road_capacity",
    "sample_arrivals",
    "sample_headways",
    "steady_state",
]
