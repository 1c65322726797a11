"""The recorded episode: per-step arrays, events, the AV's decision records, and their file format.

Row ``k`` of every per-step array is the state after ``k`` env steps: row 0 is the initial state
(the scenario's Table II values, exactly), the last row the state the episode ended in. So an
episode of ``n`` steps has ``T = n + 1`` rows and ``t = k * dt``.

Arrays (``N = len(agents)``, ``av_0`` first, then ``mv_0 .. mv_{n-1}``):

* ``t`` ``(T,)`` s; ``s`` ``(T, N)`` m (longitudinal position, merge point at 0); ``v`` ``(T, N)``
  m/s; ``a`` ``(T, N)`` m/s^2, the acceleration applied in the step that led to row ``k`` (row 0:
  the initial state's, 0 in every scenario); ``y`` ``(T,)`` m, the AV's lateral offset;
  ``in_main`` ``(T, N)`` bool, lane occupancy (the vehicle occupies the main lane: MVs always, the
  AV from its merge on); ``lateral`` ``(T, N)`` m, every vehicle's lateral offset from the
  ramp-lane centre (ramp vehicles' ``y``; main-road vehicles sit at ``LANE_WIDTH`` = 3.5 m on
  one main lane, at lane ``k``'s centre ``(k + 1) LANE_WIDTH`` on several, in between while
  changing lanes).
* **Traffic form** (inflow episodes, :func:`merge_marl.eval.traffic_episode.run_traffic_episode`):
  the columns are the episode's vehicles in slot order (``mv_k``, then ``av_k``, then ``hv_k``),
  ``s``/``v``/``a``/``lateral`` are NaN outside a vehicle's lifetime (before it enters, after it
  leaves; :attr:`Trajectory.present`), ``in_main`` False there, and ``y`` is ``av_0``'s
  lateral offset (NaN without AVs). ``lateral`` and ``in_main`` must then be given.
* Decisions: the AV policy's ``last_decision`` after it acted on row ``k``'s observation,
  JSON-encoded, stored compactly as ``decision_table`` (the distinct texts, ``""`` first, then in
  order of first appearance) and ``decision_index`` ``(T,)`` int (row ``k``'s entry). ``""``
  means none: the policy offers no record, and always on the last row, where nobody acts.
  ``decisions`` gives the per-row texts, :meth:`Trajectory.decision_records` the decoded dicts.
* ``decision_ms`` ``(T,)`` float: wall-clock time of the AV policy's ``act`` on row ``k``'s
  observation, in ms (NaN on the last row). Timing is not physics: equality (``==``) ignores it.

Events (``events``): step index (row) of ``"collision"``, ``"merged"`` and ``"merge_failed"``,
``-1`` when it did not happen; ``crashed`` lists the agents involved in a collision.

Decision records (what planners put in ``last_decision``; every key optional, others kept):
``opponent`` (agent id of the MV the AV plays against, or None), ``p_star``/``q_star`` (the
ESS or equilibrium), ``ess`` (the ESS corner or ``"none"``), ``decision`` (``"merge"``/
``"yield"``), ``omega_hat`` (``{mv agent: estimate}``), ``omega_bounds`` (``{mv agent: [lower,
upper]}``), ``queue`` (agent ids in priority order, first to merge first; ``priority`` is read
too) and ``solver_failures`` (the policy's *cumulative* count in the episode). The metrics read
``opponent``, ``omega_hat`` and ``solver_failures``; the episode figure ``queue``,
``omega_hat`` and ``omega_bounds``.
NumPy scalars and arrays are converted to JSON numbers and lists.

File format (:meth:`Trajectory.save`): one uncompressed ``.npz`` (NumPy's zip of ``.npy``
arrays, readable with ``numpy.load(path)`` and no pickle): every array above under its own name,
``decision_table`` as a unicode array, ``decision_index`` as int32, ``omega_true``/``headway``
per MV, and ``meta.json``, a JSON
string with ``agents``, ``events``, ``crashed``, ``scenario``, ``seed``, ``dt``,
``conv_length``, ``av_policy``, ``mv_policy``, ``extra`` and ``format_version``. Floats are
stored in binary, so ``Trajectory.load(traj.save(p)) == traj`` exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from merge_marl.eval.files import atomic_path
from merge_marl.sim import road

FORMAT_VERSION = 1
EVENT_NAMES = ("collision", "merged", "merge_failed")
_ARRAYS = ("t", "s", "v", "a", "y", "lateral", "in_main", "omega_true", "headway")


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic | np.ndarray):
        return x.tolist()
    if isinstance(x, set | tuple):
        return list(x)
    raise TypeError(f"decision record value {x!r} of type {type(x).__name__} is not "
                    "JSON-serialisable")


def step_times(n_rows: int, dt: float = road.TS) -> np.ndarray:
    """``t = k * dt`` for ``k = 0 .. n_rows-1`` (s); with ``dt = 1 / m`` (``m`` whole) computed as
    ``k / m``, which is correctly rounded, so ``t[122] == 12.2`` exactly."""
    per_second = round(1.0 / dt)
    if abs(per_second * dt - 1.0) < 1e-12:
        return np.arange(n_rows) / per_second
    return np.arange(n_rows) * dt


def _new_entry_rows(index: np.ndarray) -> np.ndarray:
    """Rows where ``index`` first exceeds every earlier value (the previous maximum or 0)."""
    prev = np.empty_like(index)
    if index.size:
        prev[0] = 0
        np.maximum.accumulate(index[:-1], out=prev[1:])
    return np.flatnonzero(index > prev)


def _is_canonical(table: list[str], index: np.ndarray) -> bool:
    """``table[0] == ""``, entries distinct, each used and numbered in order of first
    appearance (entry ``i`` first appears after entry ``i - 1``)."""
    if not table or table[0] != "" or len(set(table)) != len(table):
        return False
    rows = _new_entry_rows(index)
    return index[rows].tolist() == list(range(1, len(table)))


def encode_decision(decision: dict | None) -> str:
    """JSON text of one decision record (``""`` for none or an empty dict)."""
    if not decision:
        return ""
    return json.dumps(decision, default=_json_default, separators=(",", ":"))


@dataclass(eq=False)
class Trajectory:
    """One recorded episode (see the module docstring for every field and its unit).

    Built by :class:`Recorder` (and :func:`merge_marl.run_episode`), or by hand: only ``agents``,
    ``t``, ``s``, ``v``, ``a`` and ``y`` are required; ``in_main`` defaults to the occupancy
    implied by ``events["merged"]``, the decisions to none, ``decision_ms`` to NaN. Decisions may
    be given per row (``decisions=[json text or "", ...]``) or as ``decision_table`` plus
    ``decision_index``; either way they are kept in the canonical compact form.
    """

    agents: list[str]
    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    y: np.ndarray
    in_main: np.ndarray | None = None
    events: dict[str, int] = field(default_factory=dict)
    crashed: list[str] = field(default_factory=list)
    decision_table: list[str] | None = None
    decision_index: np.ndarray | None = None
    decision_ms: np.ndarray | None = None
    scenario: str = ""
    seed: int | None = None
    omega_true: np.ndarray | None = None
    headway: np.ndarray | None = None
    conv_length: float = road.CONV_LENGTH
    dt: float = road.TS
    av_policy: str = ""
    mv_policy: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    lateral: np.ndarray | None = None
    decisions: InitVar[Sequence[str] | None] = None

    def __post_init__(self, decisions: Sequence[str] | None) -> None:
        self.agents = [str(a) for a in self.agents]
        if self.lateral is None and (not self.agents or self.agents[0] != "av_0"):
            raise ValueError(f"agents must start with 'av_0' (or give every vehicle's lateral "
                             f"offset, the traffic form), got {self.agents}")
        if len(set(self.agents)) != len(self.agents) or not all(
                a.split("_", 1)[0] in ("av", "mv", "hv") for a in self.agents):
            raise ValueError(f"agents must be distinct ids av_k, mv_k or hv_k, got "
                             f"{self.agents}")
        n = len(self.agents)
        self.t = np.asarray(self.t, dtype=float)
        T = self.t.shape[0]
        if self.t.shape != (T,) or T < 1:
            raise ValueError(f"t must be a non-empty 1-D array, got shape {self.t.shape}")
        for name in ("s", "v", "a"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (T, n):
                raise ValueError(f"{name} must have shape (T, N) = {(T, n)}, got {arr.shape}")
            setattr(self, name, arr)
        self.y = np.asarray(self.y, dtype=float)
        if self.y.shape != (T,):
            raise ValueError(f"y must have shape (T,) = {(T,)}, got {self.y.shape}")
        if self.lateral is None:  # the Table II form: the AV's y, the MVs in the main lane
            self.lateral = np.full((T, n), road.LANE_WIDTH)
            self.lateral[:, 0] = self.y
        self.lateral = np.asarray(self.lateral, dtype=float)
        if self.lateral.shape != (T, n):
            raise ValueError(f"lateral must have shape (T, N) = {(T, n)}, got "
                             f"{self.lateral.shape}")
        unknown = sorted(set(self.events) - set(EVENT_NAMES))
        if unknown:
            raise ValueError(f"unknown event(s) {unknown}; valid: {list(EVENT_NAMES)}")
        self.events = {e: int(self.events.get(e, -1)) for e in EVENT_NAMES}
        for e, k in self.events.items():
            if not -1 <= k < T:
                raise ValueError(f"event {e!r} at step {k} is outside the episode (T = {T})")
        if self.in_main is None:
            if self.agents[0] != "av_0":
                raise ValueError("in_main is required in the traffic form")
            in_main = np.ones((T, n), dtype=bool)
            m = self.events["merged"]
            in_main[:, 0] = False
            if m >= 0:
                in_main[m:, 0] = True
            self.in_main = in_main
        self.in_main = np.asarray(self.in_main, dtype=bool)
        if self.in_main.shape != (T, n):
            raise ValueError(f"in_main must have shape {(T, n)}, got {self.in_main.shape}")
        self._set_decisions(decisions, T)
        if self.decision_ms is None:
            self.decision_ms = np.full(T, np.nan)
        self.decision_ms = np.asarray(self.decision_ms, dtype=float)
        if self.decision_ms.shape != (T,):
            raise ValueError(f"decision_ms must have shape (T,) = {(T,)}, "
                             f"got {self.decision_ms.shape}")
        n_mv = len(self.mv_agents)
        for name in ("omega_true", "headway"):
            val = getattr(self, name)
            arr = np.full(n_mv, np.nan) if val is None else np.asarray(val, dtype=float)
            if arr.shape != (n_mv,):
                raise ValueError(f"{name} must hold one value per MV ({n_mv}), got {arr.shape}")
            setattr(self, name, arr)
        self.crashed = [str(a) for a in self.crashed]
        self.seed = None if self.seed is None else int(self.seed)
        self.conv_length = float(self.conv_length)
        self.dt = float(self.dt)
        self._records: list[dict] | None = None
        self._distinct: list[tuple[int, int, dict]] | None = None

    def _set_decisions(self, texts: Sequence[str] | None, T: int) -> None:
        """Store the decisions canonically: ``decision_table[0] == ""``, the other entries
        distinct and in order of first appearance, so equal decisions give equal tables."""
        if texts is not None:
            if self.decision_table is not None or self.decision_index is not None:
                raise ValueError("give decisions per row or as decision_table + decision_index, "
                                 "not both")
            texts = [str(x) for x in texts]
            if len(texts) != T:
                raise ValueError(f"decisions must hold one entry per row ({T}), "
                                 f"got {len(texts)}")
            table, index = [""], np.zeros(T, dtype=np.int32)
            where = {"": 0}
        else:
            table = [""] if self.decision_table is None else [str(x) for x in self.decision_table]
            index = (np.zeros(T, dtype=np.int32) if self.decision_index is None
                     else np.asarray(self.decision_index, dtype=np.int32))
            if index.shape != (T,):
                raise ValueError(f"decision_index must have shape (T,) = {(T,)}, "
                                 f"got {index.shape}")
            if index.size and (index.min() < 0 or index.max() >= len(table)):
                raise ValueError("decision_index points outside decision_table")
            if _is_canonical(table, index):
                self.decision_table, self.decision_index = table, index
                return
            texts = [table[i] for i in index.tolist()]
            table, index, where = [""], np.zeros(T, dtype=np.int32), {"": 0}
        for k, text in enumerate(texts):
            i = where.get(text)
            if i is None:
                i = where[text] = len(table)
                table.append(text)
            index[k] = i
        self.decision_table, self.decision_index = table, index

    # ------------------------------------------------------------------ views
    @property
    def n_steps(self) -> int:
        """Env steps taken (rows - 1)."""
        return self.t.shape[0] - 1

    @property
    def mv_agents(self) -> list[str]:
        """The main-road vehicles' agent ids, in column order."""
        return [a for a in self.agents if a.startswith("mv_")]

    @property
    def mv_columns(self) -> np.ndarray:
        """``(N,)`` bool: which columns are main-road vehicles (MVs)."""
        return np.array([a.startswith("mv_") for a in self.agents], dtype=bool)

    @property
    def ramp_columns(self) -> np.ndarray:
        """``(N,)`` bool: which columns are ramp vehicles (AVs and human ramp drivers)."""
        return ~self.mv_columns

    @property
    def present(self) -> np.ndarray:
        """``(T, N)`` bool: the vehicle is on the road at row ``k`` (traffic form: its ``s``
        is NaN before it enters and after it leaves; the Table II form: always)."""
        return np.isfinite(self.s)

    def index(self, agent: str) -> int:
        """Column of ``agent`` in the ``(T, N)`` arrays."""
        try:
            return self.agents.index(agent)
        except ValueError:
            raise KeyError(f"unknown agent {agent!r}; agents: {self.agents}") from None

    def event_step(self, name: str) -> int | None:
        """Row at which event ``name`` happened, or None."""
        k = self.events[name]
        return None if k < 0 else k

    @property
    def omega_by_agent(self) -> dict[str, float]:
        """True driving style per MV agent."""
        return {a: float(w) for a, w in zip(self.mv_agents, self.omega_true, strict=True)}

    def decision_records(self) -> list[dict]:
        """The decoded decision record of every row (``{}`` where there is none)."""
        if self._records is None:
            parsed = [json.loads(text) if text else {} for text in self.decision_table]
            self._records = [parsed[i] for i in self.decision_index.tolist()]
        return self._records

    def distinct_decisions(self) -> list[tuple[int, int, dict]]:
        """``(first row, last row, record)`` of every distinct non-empty decision record, in
        order of first appearance (what the metrics scan: far fewer entries than rows)."""
        if self._distinct is None:
            index = self.decision_index
            first = _new_entry_rows(index)  # canonical: entry i first appears at first[i - 1]
            last = np.zeros(len(self.decision_table), dtype=np.int64)
            np.maximum.at(last, index, np.arange(index.size))
            records = self.decision_records()
            self._distinct = [(int(f), int(last[i]), records[int(f)])
                              for i, f in enumerate(first.tolist(), start=1)]
        return self._distinct

    def to_frame(self):
        """Tidy ``pandas.DataFrame``, one row per (step, agent): ``step``, ``t`` (s), ``agent``,
        ``s`` (m), ``v`` (m/s), ``a`` (m/s^2), ``y`` (m, lateral offset from the vehicle's own
        lane centre: the AV's ``y``, 0 for MVs), ``in_main`` (bool). Scenario metadata goes to
        ``frame.attrs``."""
        import pandas as pd

        T, n = self.s.shape
        y = np.zeros((T, n))
        y[:, 0] = self.y
        frame = pd.DataFrame({
            "step": np.repeat(np.arange(T), n),
            "t": np.repeat(self.t, n),
            "agent": pd.Categorical(np.tile(self.agents, T), categories=self.agents),
            "s": self.s.reshape(-1),
            "v": self.v.reshape(-1),
            "a": self.a.reshape(-1),
            "y": y.reshape(-1),
            "in_main": self.in_main.reshape(-1),
        })
        frame.attrs.update(scenario=self.scenario, seed=self.seed, av_policy=self.av_policy,
                           mv_policy=self.mv_policy, events=dict(self.events))
        return frame

    # ------------------------------------------------------------------ equality
    def equals(self, other: object, *, timing: bool = False) -> bool:
        """Same physics, events, decisions and metadata; ``timing=True`` compares latency too."""
        if not isinstance(other, Trajectory):
            return False
        if self._meta() != other._meta():
            return False
        if self.decision_table != other.decision_table:
            return False
        names = [*_ARRAYS, "decision_index"] + (["decision_ms"] if timing else [])
        for name in names:
            x, y = getattr(self, name), getattr(other, name)
            if x.shape != y.shape or x.dtype.kind != y.dtype.kind:
                return False
            if x.dtype.kind == "f":
                if not np.array_equal(x, y, equal_nan=True):
                    return False
            elif not np.array_equal(x, y):
                return False
        return True

    def __eq__(self, other: object) -> bool:
        """Physics equality: everything except the wall-clock ``decision_ms``."""
        if not isinstance(other, Trajectory):
            return NotImplemented
        return self.equals(other)

    __hash__ = None  # type: ignore[assignment]  # mutable arrays

    # ------------------------------------------------------------------ files
    def _meta(self) -> dict[str, Any]:
        return {"format_version": FORMAT_VERSION, "agents": list(self.agents),
                "events": dict(self.events), "crashed": list(self.crashed),
                "scenario": self.scenario, "seed": self.seed, "dt": self.dt,
                "conv_length": self.conv_length, "av_policy": self.av_policy,
                "mv_policy": self.mv_policy, "extra": self.extra}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the ``.npz`` file (``.npz`` is appended when missing) atomically; return its
        path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays = {name: getattr(self, name) for name in (*_ARRAYS, "decision_ms",
                                                          "decision_index")}
        arrays["decision_table"] = np.array(self.decision_table, dtype=str)
        arrays["meta.json"] = np.array(json.dumps(self._meta(), default=_json_default))
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Trajectory:
        """Read a file written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta.json"]))
            if meta.get("format_version") != FORMAT_VERSION:
                raise ValueError(f"{path}: unsupported trajectory format version "
                                 f"{meta.get('format_version')!r} (expected {FORMAT_VERSION})")
            arrays: dict[str, Any] = {name: data[name]
                                      for name in (*_ARRAYS, "decision_ms", "decision_index")
                                      if name in data.files}  # lateral: since merge_v2
            arrays["decision_table"] = data["decision_table"].tolist()
        meta.pop("format_version")
        return cls(**meta, **arrays)


@dataclass
class Episode:
    """A finished episode: its :class:`Trajectory` and its metrics (Table II:
    :func:`merge_marl.eval.metrics.compute`; inflow:
    :func:`merge_marl.eval.traffic_episode.traffic_metrics`)."""

    trajectory: Trajectory
    metrics: dict[str, Any]


class Recorder:
    """Fills a :class:`Trajectory` from a running env's :class:`~merge_marl.sim.world.World` (a
    batch of one: the PettingZoo env's), for every family: the one recorder of
    :func:`merge_marl.run_episode` and the traffic runner.

    ``Recorder(agents, max_steps, world=world)`` records the initial state; after every env
    step call :meth:`record_step` with the world, the AV's decision record for the step and the
    seconds its ``act`` took; then :meth:`finish`. A step costs raw byte copies of the world's
    ``s``, ``v``, ``a`` rows (``ndarray.tobytes``, exact and the cheapest copy NumPy offers for
    a handful of floats), a float, and a dict comparison for the decision.

    Forms: **Table II** (the default; columns = ``agents`` = the world's first slots, ``av_0``
    first): with one AV the AV's ``y`` only (and every vehicle's on several lanes), the lane
    occupancy following from the AV's merge step; with several AVs every vehicle's ``y`` and
    merged flag (``lateral``, ``in_main``). **Traffic** (``traffic=True``; columns = every
    slot, ``agents`` the world's vehicles in slot order): also each vehicle's presence, NaN
    where it is not on the road (not yet arrived, or gone before the step that led to the row:
    a vehicle that left at the exit keeps its exit position in that row, which the throughput
    counts), ``in_main`` its merged flag where present.
    """

    def __init__(self, agents: list[str], max_steps: int, world=None,
                 traffic: bool = False) -> None:
        """``agents``: the episode's agents (``av_0`` first, Table II; padding slots of a wider
        world are dropped) or, ``traffic``, every vehicle in slot order; ``max_steps``: the
        most steps to accept; ``world``: record its current state as row 0 (or call
        :meth:`record_state`)."""
        self.agents = list(agents)
        self._traffic = bool(traffic)
        self._max_rows = max_steps + 1
        self._rows: list[bytes] = []
        self._flags: list[bytes] = []
        self._ys: list[float] = []
        self._ms: list[float] = []
        self._index: list[int] = []
        self._table: dict[str, int] = {"": 0}
        self._last_i = 0
        self._last_value: Any = None
        self._width = 0
        if world is not None:
            self.record_state(world)

    def record_state(self, world) -> None:
        """Append the current state of ``world`` as the next row. The AV's lane occupancy is not
        copied: it follows from the world's (sticky) merge step."""
        if not self._rows:
            shape = world.s.shape
            if len(shape) != 2 or shape[0] != 1 or shape[1] < len(self.agents):
                raise ValueError(f"the recorder takes a world of one row holding the "
                                 f"{len(self.agents)} agents, got arrays of shape {shape}")
            if not all(x.dtype == np.float64 for x in (world.s, world.v, world.a, world.y)):
                raise ValueError("the recorder expects float64 world arrays")
            self._width = shape[1]
            ramps = sum(not a.startswith("mv_") for a in self.agents)
            # every vehicle's merged flag: traffic, or several ramp vehicles in Table II
            self._merged = self._traffic or ramps > 1
            # every vehicle's y: several lanes, or the merged flags above
            self._lanes = int(world.n_lanes[0]) > 1 or self._merged
        elif len(self._rows) >= self._max_rows:
            raise RuntimeError("the recorder is full: more steps than max_steps")
        self._append(world)

    def _append(self, world) -> None:
        row = world.s.tobytes() + world.v.tobytes() + world.a.tobytes()
        self._rows.append(row + world.y.tobytes() if self._lanes else row)
        if self._merged:
            flags = world.merged.tobytes()
            self._flags.append(flags + world.active.tobytes() + world.exited.tobytes()
                               if self._traffic else flags)
        self._ys.append(world.y.item(0))

    def record_step(self, world, decision: dict | None, seconds: float) -> None:
        """One env step: the AV's decision record and ``act`` wall time (s) on the latest row's
        observation, then the new state of ``world``.

        A record equal (``==``) to the previous one is stored as the previous one's entry, so an
        unchanged decision costs a comparison, not an encoding."""
        if not decision:
            i = 0
        else:
            try:
                same = decision == self._last_value
            except (ValueError, TypeError):  # e.g. NumPy arrays inside
                same = False
            if same is True:
                i = self._last_i
            else:
                text = encode_decision(decision)
                i = self._table.setdefault(text, len(self._table))
                self._last_value = json.loads(text)
                self._last_i = i
        self._index.append(i)
        self._ms.append(seconds)
        if len(self._rows) >= self._max_rows:
            raise RuntimeError("the recorder is full: more steps than max_steps")
        self._append(world)

    def finish(self, world, **meta: Any) -> Trajectory:
        """The trajectory of the rows recorded so far; events come from ``world``'s flags."""
        k, n = len(self._rows), len(self.agents)
        last = k - 1
        fields = 4 if self._lanes else 3
        state = np.frombuffer(b"".join(self._rows), dtype=np.float64).reshape(k, fields,
                                                                              self._width)
        s, v, a = (state[:, f, :n].copy() for f in range(3))
        y = np.array(self._ys)
        col = self.agents.index("av_0") if "av_0" in self.agents else -1
        if self._lanes:  # every vehicle's lateral position (m)
            meta.setdefault("lateral", state[:, 3, :n].copy())
        if self._merged:
            flags = np.frombuffer(b"".join(self._flags), dtype=np.bool_).reshape(
                k, 3 if self._traffic else 1, self._width)[:, :, :n]
            in_main = flags[:, 0].copy()
            if self._traffic:  # on the road, or left at the exit in the step that led here
                exited = flags[:, 2]
                on = flags[:, 1] | (exited & ~np.vstack((np.zeros((1, n), bool), exited[:-1])))
                for x in (s, v, a, meta["lateral"]):
                    x[~on] = np.nan
                in_main &= on
            meta.setdefault("in_main", in_main)
            y = meta["lateral"][:, col].copy() if col >= 0 else np.full(k, np.nan)
        events = {
            "collision": last if bool(world.collided[0]) else -1,
            "merged": int(world.merge_step[0, col]) if col >= 0 else -1,
            "merge_failed": last if bool(world.merge_failed[0]) else -1,
        }
        crashed = [a for i, a in enumerate(self.agents) if world.crashed[0, i]]
        # decisions and latency belong to the rows acted on: every row but the last
        pad = k - len(self._index)
        index = np.array(self._index + [0] * pad, dtype=np.int32)
        ms = np.array(self._ms + [np.nan] * pad) * 1e3
        return Trajectory(agents=self.agents, t=step_times(k), s=s, v=v, a=a, y=y,
                          events=events, crashed=crashed, decision_table=list(self._table),
                          decision_index=index, decision_ms=ms, dt=road.TS, **meta)


def _decision_texts(self: Trajectory) -> np.ndarray:
    """``(T,)`` str: row ``k``'s decision record as JSON text (``""`` for none)."""
    return np.array(self.decision_table, dtype=str)[self.decision_index]


# per-row texts as a read-only view; ``decisions=`` stays the constructor's per-row input
Trajectory.decisions = property(_decision_texts)  # type: ignore[assignment, method-assign]
