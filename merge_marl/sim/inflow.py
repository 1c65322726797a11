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
free-road term). 1,250 veh/h would be 90% of it. The presets carry **760 + 240 = 1,000 veh/h,
72.2%** of the capacity (:func:`demand_fraction`): downstream of the merge the one main lane
carries both streams. The split (the plan's was 4:1) gives 8 ramp arrivals in 120 s, so the
presets' AV shares 10/25/33/100% are 1, 2, 3 and 8 AVs; with 7 (a 4:1 split of the same total:
800 + 200) the 25% and 33% presets would both have 2.

**Exact counts.** An episode's arrival counts are fixed, ``round(flow * duration / 3600)`` per
entry (25 and 8 for the presets), at random times (sorted uniform draws: a Poisson process
conditioned on its count), and the initial main road holds a fixed number of vehicles
(:func:`initial_count`). So every episode of a scenario has the same vehicles by name, which is
what PettingZoo's ``possible_agents`` promises (fixed, and every one of them appears: the API
tests warn otherwise), nothing is ever dropped, and the flows are exact up to rounding.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from merge_marl.sim import road
from merge_marl.sim.errors import check_field as _check
from merge_marl.sim.errors import finite_number as _finite

if TYPE_CHECKING:  # idm imports Numba: loaded lazily, inside the functions that need it
    from merge_marl.sim.idm import IDMParams

#: Preset main-road and ramp demand (veh/h): total 72% of the mix's capacity (see above); 25 and
#: 8 arrivals in a 120 s episode, so the four AV shares give 1, 2, 3 and 8 AVs.
MAIN_FLOW: float = 760.0
RAMP_FLOW: float = 240.0
#: Default road extents (m): main-road entry upstream of the merge point, ramp entry upstream
#: of it, and the exit downstream of it (past the 100 m convergence area).
ENTRY_LENGTH: float = 300.0
RAMP_LENGTH: float = 150.0
EXIT_LENGTH: float = 250.0
#: Longest accepted road extent (m) and episode (s, as for the Table II scenarios).
MAX_LENGTH: float = 5000.0
MAX_DURATION: float = 600.0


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
    of N(1, 0.5^2) and N(2, 0.5^2) clipped to [0.5, 3] s. ``n_lanes``: the main road's lanes
    (1 to ``road.MAX_LANES``; the ramp joins lane 0); ``main_flow`` is the total over them,
    spread evenly: each lane starts at the equilibrium of ``main_flow / n_lanes`` and each
    main-road arrival picks a lane uniformly.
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
    n_lanes: int = 1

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
        _check(isinstance(self.n_lanes, int) and not isinstance(self.n_lanes, bool)
               and 1 <= self.n_lanes <= road.MAX_LANES, "n_lanes", self.n_lanes,
               f"must be an integer in [1, {road.MAX_LANES}] (main-road lanes)")
        clip = self.headway_clip
        _check(isinstance(clip, tuple) and len(clip) == 2 and all(_finite(c) for c in clip)
               and 0.1 <= clip[0] <= clip[1] <= 10, "headway_clip", clip,
               "must be (lo, hi) with 0.1 <= lo <= hi <= 10 s")


def _preset(av_share: float, n_lanes: int = 1) -> InflowDemand:
    return InflowDemand(n_lanes * MAIN_FLOW, n_lanes * RAMP_FLOW, av_share, n_lanes=n_lanes)


#: ``inflow-*``: one main lane, 760 + 240 veh/h; ``inflow2-*``: two main lanes, 1,520 + 480
#: veh/h, the same 72.2% of the (two-lane) capacity.
INFLOW_PRESETS: dict[str, InflowDemand] = {
    "inflow-10": _preset(0.10),
    "inflow-25": _preset(0.25),
    "inflow-33": _preset(1.0 / 3.0),
    "inflow-100": _preset(1.0),
    "inflow2-10": _preset(0.10, 2),
    "inflow2-25": _preset(0.25, 2),
    "inflow2-33": _preset(1.0 / 3.0, 2),
    "inflow2-100": _preset(1.0, 2),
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
    return _default_idm_params() if params is None else params


@functools.cache
def _default_idm_params() -> IDMParams:
    """The default :class:`IDMParams` (frozen: one instance serves every call)."""
    from merge_marl.sim.idm import IDMParams

    return IDMParams()


@functools.lru_cache(maxsize=64)
def _capacity(demand: InflowDemand, params: IDMParams | None) -> tuple[float, float]:
    from merge_marl.sim.idm import lane_capacity

    return lane_capacity(mean_headway(demand), _idm_params(params))


def mix_capacity(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """Single-lane IDM capacity (veh/h) of the demand's headway mix:
    ``lane_capacity(E[T])``, exact for a mixed lane (module docstring). 1,385 veh/h for the
    default mix and the section-6 IDM (``params`` default :class:`IDMParams`)."""
    return _capacity(demand, params)[0]


def road_flow_capacity(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """The main road's IDM capacity (veh/h): ``n_lanes`` times :func:`mix_capacity` (the
    lanes' equilibria are independent; 2,770 veh/h on two lanes)."""
    return demand.n_lanes * mix_capacity(demand, params)


def lane_flow(demand: InflowDemand) -> float:
    """The main-road flow of each lane at the start (veh/h): ``main_flow / n_lanes``."""
    return demand.main_flow / demand.n_lanes


def demand_fraction(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """Total demand over the road's capacity, ``(main_flow + ramp_flow) /
    road_flow_capacity``: 0.722 for the presets (1,000 of 1,385 veh/h; 2,000 of 2,770 on two
    lanes)."""
    return (demand.main_flow + demand.ramp_flow) / road_flow_capacity(demand, params)


@functools.lru_cache(maxsize=64)
def equilibrium_speed(demand: InflowDemand, params: IDMParams | None = None) -> float:
    """The main road's steady-state speed ``v_e`` (m/s): the root of
    ``equilibrium_flow(v, E[T]) = main_flow / n_lanes`` on the free-flow (uncongested) branch,
    between the capacity speed and ``v0`` (Brent's method). 11.44 m/s for 800 veh/h (51.5 m
    between fronts). ``ScenarioError`` if ``main_flow`` is not below :func:`mix_capacity`; ``v0``
    for no flow."""
    from scipy.optimize import brentq

    from merge_marl.sim.idm import equilibrium_flow

    p = _idm_params(params)
    capacity, v_cap = _capacity(demand, params)
    flow = lane_flow(demand)
    _check(flow < capacity, "main_flow", demand.main_flow,
           f"must be below the headway mix's capacity {capacity:.1f} veh/h per lane "
           f"({demand.n_lanes} lane(s))")
    if flow == 0:
        return float(p.v0)
    t_mean = mean_headway(demand)
    excess = lambda v: float(equilibrium_flow(v, t_mean, p)) - flow  # noqa: E731
    v_hi = math.nextafter(p.v0, 0.0)  # the flow vanishes at v0 (infinite equilibrium gap)
    if excess(v_hi) >= 0:  # a flow below ~0.1 veh/h: the free road
        return v_hi
    return float(brentq(excess, v_cap, v_hi, xtol=1e-12, rtol=1e-14))


def _equilibrium_gap(v: float, T: np.ndarray | float, p: IDMParams) -> np.ndarray:
    from merge_marl.sim.idm import equilibrium_gap

    return equilibrium_gap(v, T, p)


# --------------------------------------------------------------------------- initial state
def initial_count(demand: InflowDemand, params: IDMParams | None = None) -> int:
    """Main-road vehicles on the road at ``t = 0``: per lane, the equilibrium density
    ``main_flow / (n_lanes 3600 v_e)`` times the main road's length ``entry_length +
    exit_length``, rounded, times ``n_lanes`` (10 for the presets: 0.0184 veh/m over 550 m;
    20 on two lanes)."""
    if demand.main_flow == 0:
        return 0
    density = lane_flow(demand) / (3600.0 * equilibrium_speed(demand, params))
    return demand.n_lanes * round(density * (demand.entry_length + demand.exit_length))


def steady_state(demand: InflowDemand, rng: np.random.Generator,
                 params: IDMParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The main-road vehicles present at ``t = 0``: ``(s (m), v (m/s), headway (s))``, rearmost
    first (as ``mv_0`` in the Table II scenarios), :func:`initial_count` of them.

    The road is at the demand's equilibrium: every vehicle drives at :func:`equilibrium_speed`
    ``v_e`` and sits exactly its own IDM equilibrium gap ``s_e(v_e, T_i)`` behind its leader,
    ``T_i`` drawn from the mix. The IDM's acceleration is then zero for every vehicle but the
    front one (which has the free road), so the state is a fixed point of the dynamics: steady
    state by construction, where Flow runs warm-up steps that are not part of the episode to
    get there. (One spacing for all would put every driver with ``T_i > E[T]`` closer than its
    equilibrium gap, braking at ``t = 0``.) The mean spacing between fronts is
    ``3600 v_e / main_flow`` m, so the road carries ``main_flow`` in expectation. Random
    phase: the rearmost vehicle sits ``U(0, 1]`` mean spacings downstream of the entry (the
    count is fixed, so the front's position varies with the headways: a front vehicle placed
    at or past the exit leaves after the first step; the stretch before the exit may be
    emptier; both are downstream of the convergence area). ``ScenarioError`` if
    ``main_flow`` is not below the mix's capacity; no vehicles without main-road flow."""
    p = _idm_params(params)
    n = initial_count(demand, params) // demand.n_lanes  # one lane's
    if n == 0:
        empty = np.zeros(0)
        return empty, empty.copy(), empty.copy()
    v_e = equilibrium_speed(demand, params)
    spacing = 3600.0 * v_e / lane_flow(demand)
    rear = -demand.entry_length + (1.0 - rng.random()) * spacing
    headway = sample_headways(demand, n, rng)  # rearmost vehicle first
    pitch = road.VEHICLE_LENGTH + _equilibrium_gap(v_e, headway[:-1], p)  # own gap to leader
    s = rear + np.concatenate(([0.0], np.cumsum(pitch)))  # vehicle k + 1 ahead of k
    return s, np.full(n, v_e), headway


def steady_state_lanes(demand: InflowDemand, rng: np.random.Generator,
                       params: IDMParams | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`steady_state` of every lane, ``(s, v, headway, lane)``, rearmost first: lane 0's
    draws first, then lane 1's; one lane gives :func:`steady_state`'s arrays (and lane 0)."""
    parts = [steady_state(demand, rng, params) for _ in range(demand.n_lanes)]
    lane = np.concatenate([np.full(len(p[0]), k, dtype=np.int64) for k, p in enumerate(parts)])
    s, v, h = (np.concatenate([p[f] for p in parts]) for f in range(3))
    order = np.argsort(s, kind="stable")
    return s[order], v[order], h[order], lane[order]


# --------------------------------------------------------------------------- arrivals
@dataclass(frozen=True)
class Arrivals:
    """Vehicles arriving during an episode, in arrival order (read-only arrays).

    ``main_times`` / ``ramp_times``: arrival times (s, sorted, in ``[0, duration_s)``) at the
    main-road entry and the ramp entry; ``main_headway`` / ``ramp_headway``: each vehicle's
    IDM time headway (s) from the mix; ``ramp_is_av``: which ramp arrivals are AVs;
    ``main_lane``: each main-road arrival's lane (0 on one lane)."""

    main_times: np.ndarray
    ramp_times: np.ndarray
    main_headway: np.ndarray
    ramp_headway: np.ndarray
    ramp_is_av: np.ndarray
    main_lane: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.main_lane is None:
            object.__setattr__(self, "main_lane", np.zeros(len(self.main_times), np.int64))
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


def arrival_count(flow: float, duration: float) -> int:
    """Arrivals at one entry in an episode: ``round(flow * duration / 3600)`` (``flow`` in
    veh/h, ``duration`` in s; Python's rounding)."""
    return round(flow * duration / 3600.0)


def _arrival_times(flow: float, duration: float, rng: np.random.Generator) -> np.ndarray:
    # within [0, duration - Ts]: an arrival enters at the first step boundary at or after its
    # time, so every one is on the road for at least the episode's last step
    last = max(duration - road.TS, 0.0)
    return np.sort(rng.uniform(0.0, last, arrival_count(flow, duration)))


def sample_arrivals(demand: InflowDemand, rng: np.random.Generator) -> Arrivals:
    """The episode's arrivals, everything from ``rng`` (same seed, same arrays).

    Each entry gets :func:`arrival_count` arrivals at sorted ``U(0, duration - Ts)`` times: a
    Poisson process conditioned on its count (module docstring), ending one step early so that
    every arrival is on the road for at least the last step. An arrival whose entry is
    occupied enters behind the last vehicle (:func:`insertion`). The AVs are the first
    :func:`av_count` ramp arrivals of a random permutation drawn last: for one seed, every AV
    share sees the same arrivals and headways, and a larger share's AVs include a smaller
    share's. On several lanes each main-road arrival's lane is uniform, drawn after that."""
    duration = float(demand.duration_s)
    main_times = _arrival_times(demand.main_flow, duration, rng)
    main_headway = sample_headways(demand, len(main_times), rng)
    ramp_times = _arrival_times(demand.ramp_flow, duration, rng)
    ramp_headway = sample_headways(demand, len(ramp_times), rng)
    order = rng.permutation(len(ramp_times))
    ramp_is_av = np.zeros(len(ramp_times), dtype=bool)
    ramp_is_av[order[:av_count(demand.av_share, len(ramp_times))]] = True
    lanes = (rng.integers(0, demand.n_lanes, len(main_times)) if demand.n_lanes > 1
             else None)  # drawn after the rest: one lane's stream is unchanged
    return Arrivals(main_times, ramp_times, main_headway, ramp_headway, ramp_is_av, lanes)


# --------------------------------------------------------------------------- sizes
def pool_size(demand: InflowDemand, params: IDMParams | None = None) -> tuple[int, int]:
    """Vehicles (agent names) of every episode of ``demand``, ``(main road, ramp)``: the
    initial main road (:func:`initial_count`) plus the main-road arrivals, and the ramp
    arrivals (:func:`arrival_count`); exact, since the counts are fixed. The ramp's split
    into AVs and human drivers is :func:`av_count`. 35 and 8 for the presets (120 s; 71 and 16
    on two lanes)."""
    duration = float(demand.duration_s)
    return (initial_count(demand, params) + arrival_count(demand.main_flow, duration),
            arrival_count(demand.ramp_flow, duration))


def road_capacity(demand: InflowDemand, params: IDMParams | None = None) -> int:
    """Vehicle slots of the batched core for ``demand``: one per vehicle of the episode
    (:func:`pool_size`), 43 for the presets (87 on two lanes). A slot is inactive before its
    vehicle enters and after it leaves; with no slot reuse a slot is a vehicle for the whole episode
    (the
    trajectory's column). The jam bound of the modelled road, ``s0 + L`` = 7 m per vehicle on
    both lanes (115 vehicles for the default extents), is larger; the step's cost grows
    linearly with the slots (``benchmarks/core_scaling.py``)."""
    return sum(pool_size(demand, params))


MAX_VEHICLES = 2000
"""Most vehicles an inflow episode may have (:func:`road_capacity`); a larger demand is a
``ScenarioError`` (flows times duration)."""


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


def insertion(entry_s: float, v_entry: float, last_s: float | None, last_v: float,
              T: float, params: IDMParams | None = None) -> tuple[float, float]:
    """Where and how fast an arriving vehicle enters its lane, ``(s (m), v (m/s))``.

    ``entry_s`` the entry's position (m), ``v_entry`` the lane's entry speed (m/s), ``last_s`` /
    ``last_v`` the centre position and speed of the rearmost vehicle already in the lane (None:
    an empty lane), ``T`` the entrant's time headway (s). If the entry is clear at ``v_entry``
    (:func:`entry_is_clear`) the vehicle enters there at that speed. Otherwise it enters at
    ``v = min(v_entry, last_v)`` exactly its IDM desired gap behind the last vehicle (or at the
    entry, if that is further back): the road continues upstream, so an arrival never waits off
    the road, and its IDM acceleration at entry is ``-a_max (v / v0)^4 >= -1.5 m/s^2`` (the
    interaction term is exactly 1): nobody brakes hard on entry."""
    if last_s is None:
        return float(entry_s), float(v_entry)
    gap = last_s - entry_s - road.VEHICLE_LENGTH
    if entry_is_clear(gap, v_entry, last_v, T, params):
        return float(entry_s), float(v_entry)
    v = min(float(v_entry), float(last_v))
    behind = last_s - road.VEHICLE_LENGTH - float(desired_gap(v, last_v, T, params))
    return float(min(entry_s, behind)), v


def entry_side_window(v_entry: float) -> float:
    """Length (m) past the main-road entry within which a vehicle of *another* lane counts, for
    an arrival's placement (:func:`insertion`), as a vehicle of the arrival's own lane.

    On several lanes a driver there may start a lane change into the arrival's lane before it
    can see the arrival (what it perceives is ``REACTION_DELAY`` s old, and the arrival came
    from nowhere): placed beside it, the arrival was hit (development seed 21294 of
    ``inflow2-0``). The road continues upstream, so the arrival then enters behind that vehicle
    at its desired gap instead. The window is a vehicle length plus the distance an arrival at
    ``v_entry`` (m/s) covers in the reaction delay and one step."""
    from merge_marl.sim.human import REACTION_DELAY

    return road.VEHICLE_LENGTH + float(v_entry) * (REACTION_DELAY + road.TS)


__all__ = [
    "INFLOW_PRESETS",
    "MAIN_FLOW",
    "RAMP_FLOW",
    "Arrivals",
    "InflowDemand",
    "arrival_count",
    "av_count",
    "demand_fraction",
    "desired_gap",
    "entry_is_clear",
    "entry_side_window",
    "equilibrium_speed",
    "initial_count",
    "insertion",
    "mean_headway",
    "mix_capacity",
    "pool_size",
    "road_capacity",
    "sample_arrivals",
    "sample_headways",
    "steady_state",
]
