"""The batched physics core: one implementation for the PettingZoo env (B = 1) and the vector env.

All state lives in NumPy arrays with a leading batch dimension ``B`` and one slot per vehicle
(``N`` slots). A slot is *active* while its vehicle is on the modelled road: inactive slots
(padding of a smaller layout, vehicles that have not entered yet or have left) never move,
collide or appear in anyone's neighbourhood.

Vehicles are of two lanes of origin. **Main-road vehicles** (MVs) drive on the main road. **Ramp
vehicles** (AVs and human ramp drivers, ``ramp == True``) start on the ramp, have a lateral
offset ``y`` (m, from the ramp-lane centre toward the main lane, whose centre is at
``LANE_WIDTH``) and merge. In the Table II scenarios the ramp vehicles are the AVs, slots
``0..n_av - 1`` (slot 0 the AV of the paper), and the MVs follow (``mv_k`` = slot ``n_av + k``).

Kinematics (the paper's Eq. "kinematics model", forward Euler, the same as the MPC's model):
``s += v * Ts`` then ``v = max(0, v + a * Ts)``, with ``a`` clipped to ``[A_MIN, A_MAX]``.
A ramp vehicle's ``y`` moves as ``y += vy * Ts`` with ``|vy| <= VY_MAX``, only inside the
convergence area (``0 <= s``; on the ramp there is no room to move sideways), clipped to
``[0, LANE_WIDTH]`` and, once merged, to ``[MAIN_LANE_Y, LANE_WIDTH]`` (no returning to the
ramp). A ramp vehicle stays in main lane 0 once merged.

Main lanes: ``n_lanes`` per row (1 to ``road.MAX_LANES``), numbered from the right, lane 0 the
one the ramp joins, lane ``k``'s centre at ``y = (k + 1) LANE_WIDTH``. With one main lane a
main-road vehicle sits at ``y = LANE_WIDTH`` (its lateral speed is ignored); with several it
changes lanes with its lateral speed (``|vy| <= VY_MAX``, ``y`` clipped to the outer lanes'
centres, snapped to a centre it reaches within a micrometre), anywhere on the road. A vehicle
*occupies* main lane ``k`` when its centre is less than a lane width from that lane's centre
(:func:`merge_marl.sim.kernels.occupies`): one at a centre is in that lane only, one changing
lanes is in both, from the first step of the change to the last.

Lanes hold every active vehicle with ``merged`` (main-road vehicles always; a ramp vehicle from
the step its ``y`` reaches ``MAIN_LANE_Y``): ``lane`` is the main lane its centre is nearest to,
``lane_leader``/``lane_follower`` ``(B, N, MAX_LANES)`` the nearest vehicle ahead/behind that
occupies lane ``k`` (order by ``(s, slot)``), and ``leader``/``follower`` the nearest ahead /
behind in any lane it occupies (its car-following leader); the **ramp lane** holds the active
unmerged ramp vehicles (``ramp_leader``/``ramp_follower``): ramp vehicles follow each other on
the ramp and in the convergence area until they merge.

Events, evaluated after each step: ``merged`` (per ramp vehicle), ``collision`` (two rectangles
in the same lane overlap: the centre distance of adjacent vehicles of any lane, a changing
vehicle's two lanes both checked, is below ``VEHICLE_LENGTH``), the end of the convergence
area (a ramp vehicle reaching ``conv_length``
unmerged: a ``merge_failed`` episode in the Table II scenarios; with ``wait_at_end`` (the inflow
family) the lane end stops it there, ``v = 0``, a ``forced_stop``), and the exit (a vehicle at or
past ``exit_s`` leaves the road after the step: ``active`` cleared, ``exited`` set).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from merge_marl.sim import kernels, road

#: A :class:`merge_marl.sim.scenario.ScenarioInstance` (not imported: the scenario module
#: sits above the core, which must not import it).
ScenarioInstance = Any

#: Position of inactive padding slots: far upstream, never in anyone's neighbourhood.
_PARK = -1.0e6
#: Vehicle kinds (``kind``): main-road vehicle, AV, human ramp driver; observation ids are
#: ``kind * ID_STRIDE + number``.
KIND_MV, KIND_AV, KIND_HV = 0, 1, 2
KIND_NAMES = ("mv", "av", "hv")
ID_STRIDE = kernels.ID_STRIDE


#: Every field's value in an empty row (inactive padding, counters reset).
_DEFAULTS = (
    ("s", _PARK), ("v", 0.0), ("a", 0.0), ("y", road.LANE_WIDTH), ("vy", 0.0),
    ("active", False), ("ramp", False), ("kind", KIND_MV), ("number", 0), ("merged", True),
    ("merge_step", -1), ("forced_stop", False), ("exited", False), ("crashed", False),
    ("leader", -1), ("follower", -1), ("ramp_leader", -1), ("ramp_follower", -1),
    ("step_count", 0), ("conv_length", road.CONV_LENGTH), ("exit_s", np.inf),
    ("wait_at_end", False), ("collided", False), ("merge_failed", False), ("n_lanes", 1),
    ("lane", -1), ("lane_leader", -1), ("lane_follower", -1),
)


@dataclass
class World:
    """Batched world state. Shapes: ``(B, N)`` per vehicle, ``(B,)`` per sub-environment.

    Per vehicle: ``s`` (m), ``v`` (m/s), ``a`` (m/s^2, the acceleration applied in the last
    step), ``y`` (m), ``vy`` (m/s), ``active``, ``ramp`` (a ramp vehicle), ``kind``
    (:data:`KIND_MV`, :data:`KIND_AV`, :data:`KIND_HV`), ``number`` (its agent number within its
    kind: ``av_2`` has 2), ``merged`` (in the main lane; main-road vehicles always),
    ``merge_step`` (step index at which a ramp vehicle merged, -1 if not), ``forced_stop``
    (stopped by the end of the convergence area, sticky), ``exited`` (left at the exit),
    ``crashed`` (part of a collision), ``leader``/``follower`` (main lane) and
    ``ramp_leader``/``ramp_follower`` (ramp lane): the index of the vehicle directly
    ahead/behind in the same lane, -1 if none, refreshed after every reset and step; ``lane``,
    ``lane_leader``, ``lane_follower`` (module docstring).
    Per row: ``step_count`` (steps taken), ``conv_length`` (m), ``exit_s`` (m, ``inf``: no exit),
    ``wait_at_end``, ``collided`` and ``merge_failed`` (sticky), ``n_lanes``.
    """

    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    y: np.ndarray
    vy: np.ndarray
    active: np.ndarray
    ramp: np.ndarray
    kind: np.ndarray
    number: np.ndarray
    merged: np.ndarray
    merge_step: np.ndarray
    forced_stop: np.ndarray
    exited: np.ndarray
    crashed: np.ndarray
    leader: np.ndarray
    follower: np.ndarray
    ramp_leader: np.ndarray
    ramp_follower: np.ndarray
    step_count: np.ndarray
    conv_length: np.ndarray
    exit_s: np.ndarray
    wait_at_end: np.ndarray
    collided: np.ndarray
    merge_failed: np.ndarray
    n_lanes: np.ndarray
    lane: np.ndarray
    lane_leader: np.ndarray
    lane_follower: np.ndarray

    @property
    def batch_size(self) -> int:
        return self.s.shape[0]

    @property
    def n_slots(self) -> int:
        """Array width N (vehicle slots per row)."""
        return self.s.shape[1]

    @classmethod
    def empty(cls, batch_size: int, n_slots: int) -> World:
        B, N = batch_size, n_slots
        per = lambda value, dtype=np.float64: np.full((B, N), value, dtype=dtype)  # noqa: E731
        return cls(
            s=per(_PARK), v=per(0.0), a=per(0.0), y=per(road.LANE_WIDTH), vy=per(0.0),
            active=per(False, bool), ramp=per(False, bool), kind=per(KIND_MV, np.int64),
            number=per(0, np.int64), merged=per(True, bool), merge_step=per(-1, np.int64),
            forced_stop=per(False, bool), exited=per(False, bool), crashed=per(False, bool),
            leader=per(-1, np.int64), follower=per(-1, np.int64),
            ramp_leader=per(-1, np.int64), ramp_follower=per(-1, np.int64),
            step_count=np.zeros(B, dtype=np.int64), conv_length=np.full(B, road.CONV_LENGTH),
            exit_s=np.full(B, np.inf), wait_at_end=np.zeros(B, dtype=bool),
            collided=np.zeros(B, dtype=bool), merge_failed=np.zeros(B, dtype=bool),
            n_lanes=np.ones(B, dtype=np.int64), lane=per(-1, np.int64),
            lane_leader=np.full((B, N, road.MAX_LANES), -1, dtype=np.int64),
            lane_follower=np.full((B, N, road.MAX_LANES), -1, dtype=np.int64),
        )

    @classmethod
    def from_instances(cls, instances: Sequence[ScenarioInstance],
                       n_slots: int | None = None) -> World:
        """A world whose row ``b`` starts in ``instances[b]``."""
        width = n_slots or max(inst.n_av + inst.n_mv for inst in instances)
        w = cls.empty(len(instances), width)
        for b, inst in enumerate(instances):
            w.load(b, inst)
        w.refresh_neighbours()
        return w

    def clear_row(self, b: int) -> None:
        """Empty row ``b`` (every slot inactive padding, counters reset)."""
        for name, value in _DEFAULTS:
            getattr(self, name)[b] = value

    def place(self, b: int, i: int, s: float, v: float, kind: int, number: int,
              lane: int = 0) -> None:
        """Put a vehicle of ``kind`` (agent number ``number``) into slot ``i`` of row ``b`` at
        ``s`` (m) with speed ``v`` (m/s): a ramp vehicle (AV, human ramp driver) on the ramp lane
        (``y = 0``, not merged), a main-road vehicle at the centre of main lane ``lane`` (call
        :meth:`refresh_neighbours` afterwards)."""
        ramp = kind != KIND_MV
        self.s[b, i], self.v[b, i], self.a[b, i] = s, v, 0.0
        self.y[b, i] = 0.0 if ramp else road.lane_centre(lane)
        self.vy[b, i] = 0.0
        self.active[b, i], self.ramp[b, i], self.merged[b, i] = True, ramp, not ramp
        self.kind[b, i], self.number[b, i] = kind, number
        self.merge_step[b, i] = -1
        self.forced_stop[b, i] = self.exited[b, i] = self.crashed[b, i] = False

    def load(self, b: int, inst: ScenarioInstance) -> None:
        """Reset row ``b`` to ``inst`` (call :meth:`refresh_neighbours` afterwards): its AVs in
        slots ``0..n_av - 1``, its MVs after them."""
        k, n = inst.n_av, inst.n_av + inst.n_mv
        if n > self.n_slots:
            raise ValueError(f"scenario has {inst.n_av} AVs and {inst.n_mv} MVs but the world "
                             f"holds {self.n_slots} vehicles")
        self.clear_row(b)
        self.s[b, :n] = inst.s
        self.v[b, :n] = inst.v
        self.active[b, :n] = True
        self.ramp[b, :k] = True
        self.merged[b, :k] = False
        self.y[b, :k] = 0.0
        self.kind[b, :k] = KIND_AV
        self.number[b, :k] = np.arange(k)
        self.number[b, k:n] = np.arange(n - k)
        self.conv_length[b] = inst.conv_length
        self.n_lanes[b] = getattr(inst, "n_lanes", 1)
        if self.n_lanes[b] > 1:
            self.y[b, k:n] = (inst.lanes + 1) * road.LANE_WIDTH

    # ------------------------------------------------------------------ queries
    def refresh_neighbours(self) -> None:
        """Recompute both lanes' orders (by ``s``, ties by slot index)."""
        kernels.neighbours(self.s, self.y, self.active, self.ramp, self.merged, self.n_lanes,
                           self.leader, self.follower, self.ramp_leader, self.ramp_follower,
                           self.lane, self.lane_leader, self.lane_follower)

    def done(self) -> np.ndarray:
        """``(B,)`` bool: the episode terminated (collision or merge failure)."""
        return self.collided | self.merge_failed

    # ------------------------------------------------------------------ dynamics
    def step(self, accel: np.ndarray, lateral_speed: np.ndarray, *, checked: bool = True) -> None:
        """Advance every row by one step ``TS``, updating the arrays in place.

        ``accel`` ``(B, N)`` longitudinal accelerations (m/s^2; entries for inactive slots are
        ignored), ``lateral_speed`` ``(B, N)`` lateral speeds (m/s; read for ramp vehicles,
        and for main-road vehicles on several lanes) or ``(B,)``, the lateral speed of slot 0
        (the Table II AV). Values are clipped to the physical bounds here; callers that must report
        clipping do so before calling.
        The loops are compiled (:mod:`merge_marl.sim.kernels`). ``checked=False`` skips the
        conversions and shape checks for a caller that passes C-contiguous float64 ``(B, N)``
        arrays (the PettingZoo env's hot path).
        """
        if not checked:
            self._kernel_step(accel, lateral_speed)
            return
        accel = np.ascontiguousarray(accel, dtype=np.float64)
        lateral_speed = np.asarray(lateral_speed, dtype=np.float64)
        if lateral_speed.shape == self.s.shape[:1]:
            lateral = np.zeros(self.s.shape)
            lateral[:, 0] = lateral_speed
            lateral_speed = lateral
        if accel.shape != self.s.shape or lateral_speed.shape != self.s.shape:
            raise ValueError(f"accel must have shape {self.s.shape} and lateral_speed "
                             f"{self.s.shape} or {self.s.shape[:1]}, got {accel.shape} and "
                             f"{lateral_speed.shape}")
        self._kernel_step(accel, np.ascontiguousarray(lateral_speed))

    def step_arrays(self) -> tuple[np.ndarray, ...]:
        """The state arrays :func:`merge_marl.sim.kernels.step` updates, in its argument order
        (before ``accel`` and ``lateral_speed``). The arrays are updated in place, never
        replaced, so a caller may keep the tuple for the life of the world."""
        return (self.s, self.v, self.a, self.y, self.vy, self.active, self.ramp, self.merged,
                self.merge_step, self.forced_stop, self.exited, self.crashed, self.leader,
                self.follower, self.ramp_leader, self.ramp_follower, self.step_count,
                self.conv_length, self.exit_s, self.wait_at_end, self.collided,
                self.merge_failed, self.n_lanes, self.lane, self.lane_leader,
                self.lane_follower)

    def _kernel_step(self, accel: np.ndarray, lateral_speed: np.ndarray) -> None:
        kernels.step(*self.step_arrays(), accel, lateral_speed)
