"""Inflow traffic on one row of a :class:`merge_marl.sim.world.World`: the initial main road,
the arrival queues, and the insertion of the arrivals that are due.

The one implementation behind the PettingZoo env's inflow episodes (row 0 of its one-row world)
and the traffic vector env (every row). Slots follow the instance's vehicle order
(:mod:`merge_marl.sim.inflow_scenario`): the main-road vehicles first, ``mv_0`` the rearmost
on the initial road, then the ramp vehicles in arrival order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from merge_marl.sim import road
from merge_marl.sim.inflow import entry_side_window, insertion
from merge_marl.sim.kernels import occupies
from merge_marl.sim.world import KIND_MV, World


@dataclass
class Arrivals:
    """A row's vehicles still to enter: ``main`` and ``ramp`` queues of ``(time s, slot,
    headway s, main lane or -1 for the ramp)`` in arrival order, and the time of the next one
    (``inf``: none)."""

    main: list[tuple[float, int, float, int]]
    ramp: list[tuple[float, int, float, int]]
    main_entry: float
    ramp_entry: float
    next_due: float = math.inf

    def __post_init__(self) -> None:
        self.next_due = min((q[0][0] for q in (self.main, self.ramp) if q), default=math.inf)


def start_row(world: World, b: int, inst, scenario, ramp_slots: list[int]) -> Arrivals:
    """Put the initial main road of inflow instance ``inst`` into row ``b`` (emptied first:
    slots ``0..n_initial - 1``, the exit at ``scenario.exit_length``, ramp vehicles waiting at
    the end of the convergence area, ``scenario.n_lanes`` lanes) and return its arrivals;
    ``ramp_slots[k]`` is the slot of the ``k``-th ramp arrival (call
    :meth:`World.refresh_neighbours` afterwards)."""
    world.clear_row(b)
    world.exit_s[b] = scenario.exit_length
    world.wait_at_end[b] = True
    world.n_lanes[b] = scenario.n_lanes
    n0 = inst.n_initial
    lanes = inst.lanes.tolist()
    for k in range(n0):
        world.place(b, k, float(inst.initial_s[k]), float(inst.initial_v[k]), KIND_MV, k,
                    lanes[k])
    arr = inst.arrivals
    main = [(float(t), n0 + k, float(inst.headway[n0 + k]), lanes[n0 + k])
            for k, t in enumerate(arr.main_times)]
    ramp = [(float(t), ramp_slots[k], float(arr.ramp_headway[k]), -1)
            for k, t in enumerate(arr.ramp_times)]
    return Arrivals(main, ramp, -scenario.entry_length, -scenario.ramp_length)


def _rearmost(world: World, b: int, lane: np.ndarray) -> tuple[float | None, float]:
    if not lane.any():
        return None, 0.0
    idx = np.flatnonzero(lane)
    j = idx[np.argmin(world.s[b, idx])]
    return float(world.s[b, j]), float(world.v[b, j])


def _occupies(world: World, b: int, k: int) -> np.ndarray:
    """Which slots of row ``b`` occupy main lane ``k`` (:func:`merge_marl.sim.kernels.occupies`,
    the one home of the rule)."""
    if world.n_lanes[b] == 1:
        return np.ones(world.n_slots, dtype=bool)
    return np.array([occupies(y, k) for y in world.y[b].tolist()], dtype=bool)


def enter_due(world: World, b: int, arrivals: Arrivals, inst, kinds: np.ndarray,
              numbers: np.ndarray) -> list[int]:
    """Insert every arrival of row ``b`` due by the row's time (:func:`merge_marl.sim.inflow.
    insertion`: behind the rearmost vehicle of its lane, main road and ramp alike; on several
    lanes a vehicle of another lane beside the entry counts too) as vehicle ``kinds[i]``
    number ``numbers[i]`` of slot ``i``; return the slots that entered, in entry order (call
    :meth:`World.refresh_neighbours` afterwards when any did)."""
    t = int(world.step_count[b]) * road.TS + 1e-9
    if t < arrivals.next_due:
        return []
    entered = []
    for queue, entry_s, on_ramp in ((arrivals.main, arrivals.main_entry, False),
                                    (arrivals.ramp, arrivals.ramp_entry, True)):
        while queue and queue[0][0] <= t:
            _, i, T, k = queue.pop(0)
            if on_ramp:
                lane = world.active[b] & world.ramp[b] & ~world.merged[b]
            else:
                lane = world.active[b] & world.merged[b] & _occupies(world, b, k)
                if world.n_lanes[b] > 1:  # beside the entry in another lane
                    lane |= world.active[b] & world.merged[b] & (
                        world.s[b] < entry_s + entry_side_window(inst.entry_speed))
            s, v = insertion(entry_s, inst.entry_speed, *_rearmost(world, b, lane), T)
            world.place(b, i, s, v, int(kinds[i]), int(numbers[i]), max(k, 0))
            entered.append(i)
    arrivals.next_due = min((q[0][0] for q in (arrivals.main, arrivals.ramp) if q),
                            default=math.inf)
    return entered
