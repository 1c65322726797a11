"""Sweeps of seeded episodes: serially, on local processes, or on a Dask cluster; resumable.

A sweep is a list of :class:`Task` ``(policy, scenario, seed, overrides, mv_policy)``. The result
of a task depends only on the task (every random draw comes from its seed), so the table is the
same, bit for bit apart from :data:`TIMING_COLUMNS`, whatever the backend or worker count:

* ``workers=1`` and no scheduler: in this process, one task after another;
* ``workers=N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start
  method (fresh interpreters: no state inherited by ``fork`` from the parent, and safe with the
  threads that Dask, BLAS or tqdm may have started);
* ``scheduler="tcp://HOST:PORT"`` (or a ``distributed.Client``): ``client.map`` on an existing
  Dask distributed cluster; its workers need ``merge-marl`` (and any plug-in) installed.

Each task gives one row: the identifiers, every metric of
:func:`merge_marl.eval.metrics.compute`, an
``error`` column (``""`` when the episode completed; else ``"ExceptionType: message"``, with the
metrics missing) and ``wall_s`` (the episode's wall time). An exception in an episode never stops
the sweep.

**Checkpoints.** With ``checkpoint_dir``, each completed task (errors included) is written to
``<checkpoint_dir>/<key>.json`` through a temporary file and :func:`os.replace`, so a file is
either absent or complete. A later sweep of the same tasks by the same code (:func:`code_id`:
package version and git commit) loads those and runs only the missing ones; a task whose
checkpoint holds an error is run again (``retry_errors=False`` keeps it), so a transient failure
does not stick.

Policies registered at run time with ``register_policy`` exist only in the process that
registered them: use them with ``workers=1`` or ship them as a plug-in (entry point).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from merge_marl.eval.files import write_atomic

#: Columns naming the task; a sweep's table is sorted by them in task order.
ID_COLUMNS: tuple[str, ...] = ("policy", "scenario", "seed")
#: Wall-clock columns: excluded when comparing tables across backends.
TIMING_COLUMNS: tuple[str, ...] = ("wall_s", "decision_ms_median", "decision_ms_p95")
CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class Task:
    """One episode: AV ``policy`` (registered name) on ``scenario`` (preset name or file path)
    with ``seed``; ``overrides`` are scenario field overrides as sorted ``(name, value)`` pairs;
    ``mv_policy`` drives the MVs."""

    policy: str
    scenario: str
    seed: int
    overrides: tuple[tuple[str, Any], ...] = field(default=())
    mv_policy: str = "idm"

    @property
    def key(self) -> str:
        """Stable file-name-safe identifier (readable prefix + hash of the whole task)."""
        blob = json.dumps([self.policy, self.scenario, self.seed, list(self.overrides),
                           self.mv_policy], sort_keys=True, default=str)
        digest = hashlib.sha1(blob.encode()).hexdigest()[:12]
        readable = re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{self.policy}_{self.scenario}_{self.seed}")
        return f"{readable[:80]}_{digest}"


def make_tasks(policies: Sequence[str], scenarios: Sequence[str], seeds: Iterable[int],
               overrides: Mapping[str, Any] | None = None, mv_policy: str = "idm") -> list[Task]:
    """Every ``policy x scenario x seed``, policy-major; every policy sees the same seeds."""
    seeds = [int(s) for s in seeds]
    if not policies:
        raise ValueError("no policies given")
    if not scenarios:
        raise ValueError("no scenarios given")
    if not seeds:
        raise ValueError("no seeds given")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    _check_roles(policies, mv_policy)
    ov = tuple(sorted((overrides or {}).items()))
    return [Task(p, sc, s, ov, mv_policy) for p in policies for sc in scenarios for s in seeds]


def _check_roles(policies: Sequence[str], mv_policy: str) -> None:
    """``ValueError`` for a registered policy in the wrong role
    (:func:`merge_marl.registry.role_mismatch`); unknown names are :func:`validate`'s."""
    from merge_marl.registry import list_policies, role_mismatch

    registered = set(list_policies())
    for name, want in [*((p, "av") for p in policies), (mv_policy, "mv")]:
        problem = role_mismatch(name, want) if name in registered else None
        if problem is not None:
            raise ValueError(f"policy {problem}")


def validate(policies: Sequence[str], scenarios: Sequence[str],
             overrides: Mapping[str, Any] | None = None, mv_policy: str = "idm",
             check_roles: bool = True) -> None:
    """Raise ``ValueError`` naming unknown policies (listing the registered ones), a policy in
    the wrong role (an MV driver as an AV planner or the reverse,
    :func:`merge_marl.registry.role_mismatch`), unknown scenarios or bad overrides, before any
    work starts. A registered policy whose module fails to import is *not* rejected here: its
    episodes become error rows, so it shows in the table."""
    from merge_marl.registry import list_policies
    from merge_marl.sim.scenario import get_scenario

    registered = list_policies()
    unknown = [p for p in [*policies, mv_policy] if p not in registered]
    if unknown:
        raise ValueError(f"unknown policy name(s) {unknown}; registered policies: {registered}")
    dupes = sorted({p for p in policies if list(policies).count(p) > 1})
    if dupes:
        raise ValueError(f"policy listed more than once: {dupes}")
    if check_roles:
        _check_roles(policies, mv_policy)
    for sc in scenarios:
        get_scenario(sc, **dict(overrides or {}))  # ScenarioError (a ValueError) names it


def _plain(value: Any) -> Any:
    """NumPy scalars/arrays -> Python values (exact: float64 -> float keeps every bit)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def episode_for(policy: str, scenario: str, seed: int, mv_policy: str = "idm",
                overrides: Mapping[str, Any] | None = None, counterfactual: bool = True) -> Any:
    """:func:`merge_marl.run_episode` of registered names, by default with the counterfactual
    of the seed (the merge-induced hard-braking count)."""
    from merge_marl.eval.episode import run_episode

    return run_episode(scenario, policy, seed, mv_policy=mv_policy,
                       counterfactual=counterfactual, **dict(overrides or {}))


def run_task(task: Task) -> dict[str, Any]:
    """Run one episode (with its counterfactual) and return its row; any exception is caught
    into ``row["error"]``."""
    return _row(task, counterfactual=True)


#: The row key that carries a leaderboard episode figure (PNG bytes, base64) from the worker
#: that ran the episode to the client; never a column (the client removes it).
FIGURE_KEY = "_figure_png"


def take_figures(rows: Sequence[dict[str, Any]]
                 ) -> tuple[dict[tuple[str, str], str], list[dict[str, Any]]]:
    """Split the worker-drawn episode figures off sweep rows: ``({(policy, scenario): base64
    PNG}, the rows without FIGURE_KEY)``."""
    drawn = {(r["policy"], r["scenario"]): r[FIGURE_KEY] for r in rows if r.get(FIGURE_KEY)}
    return drawn, [{k: v for k, v in r.items() if k != FIGURE_KEY} for r in rows]


def run_task_drawing(figure_seed: int, task: Task) -> dict[str, Any]:
    """:func:`run_task`; for the seed ``figure_seed``, also the episode figure
    (:func:`merge_marl.eval.plotting.episode_figure`) drawn where the episode ran, from its
    trajectory, into ``row[FIGURE_KEY]``: the leaderboard's figures cost no second run and are
    drawn on the workers, in parallel (use ``functools.partial(run_task_drawing, seed)``)."""
    return _row(task, counterfactual=True, figure=task.seed == figure_seed)


def run_task_without_counterfactual(task: Task) -> dict[str, Any]:
    """:func:`run_task` without the counterfactual (``merge_induced_hard_brakes`` is NaN): for
    sweeps that read other columns only (a ``task_fn`` of :func:`run_sweep`), at about half
    the cost for an inexpensive planner."""
    return _row(task, counterfactual=False)


def _figure_png(trajectory: Any) -> str:
    """The episode figure of ``trajectory`` as base64 PNG text."""
    import base64
    import tempfile

    from merge_marl.eval.plotting import episode_figure

    with tempfile.TemporaryDirectory() as tmp:
        path = episode_figure(trajectory, Path(tmp) / "episode.png")
        return base64.b64encode(path.read_bytes()).decode("ascii")


def _row(task: Task, counterfactual: bool, figure: bool = False) -> dict[str, Any]:
    row: dict[str, Any] = {"policy": task.policy, "scenario": task.scenario, "seed": task.seed}
    t0 = time.perf_counter()
    try:
        episode = episode_for(task.policy, task.scenario, task.seed, task.mv_policy,
                              task.overrides, counterfactual)
        metrics = {str(k): _plain(v) for k, v in episode.metrics.items()}
        clash = set(metrics) & {*ID_COLUMNS, "error", "wall_s"}
        if clash:
            raise RuntimeError(f"metrics use reserved column names {sorted(clash)}")
        row.update(metrics)
        row["error"] = ""
        if figure:
            row[FIGURE_KEY] = _figure_png(episode.trajectory)
    except Exception as exc:  # the sweep goes on; the row says what happened
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}"
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------- checkpoints
def code_id() -> str:
    """``<package version>+<git commit>`` (``+unknown`` outside a git checkout): checkpoints
    written by other code are not reused (resuming is for interruptions, not for upgrades)."""
    import merge_marl
    from merge_marl.eval.provenance import git_commit

    return f"{merge_marl.__version__}+{git_commit() or 'unknown'}"


def _checkpoint_payload(task: Task, row: dict[str, Any], code: str) -> bytes:
    # json float repr round-trips exactly; NaN/inf are written as NaN/Infinity (allow_nan)
    return json.dumps({"version": CHECKPOINT_VERSION, "code": code, "key": task.key,
                       "row": row}, default=str).encode()


def load_checkpoints(tasks: Sequence[Task], checkpoint_dir: Path, retry_errors: bool = True,
                     code: str | None = None) -> dict[Task, dict[str, Any]]:
    """Rows of the tasks already completed in ``checkpoint_dir`` by the same ``code``
    (:func:`code_id`; unreadable files ignored; with ``retry_errors``, rows holding an error
    count as missing: they are run again)."""
    code = code_id() if code is None else code
    done: dict[Task, dict[str, Any]] = {}
    checkpoint_dir = Path(checkpoint_dir)
    if not checkpoint_dir.is_dir():
        return done
    for task in tasks:
        path = checkpoint_dir / f"{task.key}.json"
        try:
            payload = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if payload.get("version") == CHECKPOINT_VERSION and payload.get("key") == task.key \
                and payload.get("code") == code \
                and not (retry_errors and payload["row"].get("error")):
            done[task] = payload["row"]
    return done


# ---------------------------------------------------------------------------- backends
def _iter_serial(tasks: Sequence[Task], fn: Callable[[Task], dict[str, Any]]):
    for task in tasks:
        yield task, fn(task)


def _iter_processes(tasks: Sequence[Task], workers: int, fn: Callable[[Task], dict[str, Any]]):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx) as pool:
        futures = {pool.submit(fn, t): t for t in tasks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _iter_dask(tasks: Sequence[Task], scheduler: Any, fn: Callable[[Task], dict[str, Any]]):
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler, set_as_default=False) if own else scheduler
    try:
        futures = client.map(fn, list(tasks), pure=False)
        index = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        with client.as_current():  # as_completed looks the client up; ours is not the default
            completed = as_completed(futures)
        for fut in completed:
            yield index[fut.key], fut.result()
    finally:
        if own:
            client.close()


# ---------------------------------------------------------------------------- sweep
@dataclass
class SweepResult:
    """``rows`` in task order; ``ran`` tasks executed now, ``resumed`` loaded from checkpoints;
    ``errors`` the number of rows with an error."""

    rows: list[dict[str, Any]]
    ran: int
    resumed: int

    @property
    def errors(self) -> int:
        return sum(1 for r in self.rows if r.get("error"))

    def frame(self):
        """The rows as a pandas DataFrame (columns: ids, metrics, ``error``, ``wall_s``)."""
        return rows_to_frame(self.rows)


def run_sweep(tasks: Sequence[Task], *, workers: int = 1, scheduler: Any = None,
              checkpoint_dir: str | Path | None = None, progress: bool | None = None,
              retry_errors: bool = True, task_fn: Callable[[Task], dict[str, Any]] = run_task,
              on_row: Callable[[Task, dict[str, Any]], None] | None = None) -> SweepResult:
    """Run ``tasks`` (see the module docstring for the backends and checkpoints).

    ``progress``: a tqdm bar with ETA on stderr (``None``: only when stderr is a terminal).
    ``task_fn``: what runs one task (default :func:`run_task`; must be picklable by reference,
    i.e. a module-level function, for the process and Dask backends, and catch its errors).
    """
    from tqdm import tqdm

    tasks = list(tasks)
    if len({t.key for t in tasks}) != len(tasks):
        raise ValueError("duplicate tasks in the sweep")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    code = code_id() if ckpt is not None else ""
    done = load_checkpoints(tasks, ckpt, retry_errors, code) if ckpt is not None else {}
    todo = [t for t in tasks if t not in done]
    resumed = len(done)
    if scheduler is not None:
        stream = _iter_dask(todo, scheduler, task_fn)
    elif workers > 1 and len(todo) > 1:
        stream = _iter_processes(todo, workers, task_fn)
    else:
        stream = _iter_serial(todo, task_fn)
    bar = tqdm(total=len(tasks), initial=resumed, unit="ep", desc="episodes", smoothing=0.1,
               disable=(None if progress is None else not progress), dynamic_ncols=True)
    try:
        for task, row in stream if todo else ():
            if ckpt is not None:
                write_atomic(ckpt / f"{task.key}.json", _checkpoint_payload(task, row, code))
            done[task] = row
            if on_row is not None:
                on_row(task, row)
            bar.update(1)
            if row.get("error"):
                bar.set_postfix(errors=sum(1 for r in done.values() if r.get("error")))
    finally:
        bar.close()
    rows = [json.loads(json.dumps(done[t], default=str)) if t in done else None for t in tasks]
    # rows just computed went through the same JSON round trip as checkpointed ones, so a
    # resumed sweep and an uninterrupted one hold identical Python values
    return SweepResult(rows=rows, ran=len(todo), resumed=resumed)


def rows_to_frame(rows: Sequence[dict[str, Any]]):
    """DataFrame of sweep rows, columns in a stable order: ids, metrics (first-seen order over
    the rows, which are in task order), ``error``, ``wall_s``."""
    import pandas as pd

    columns: list[str] = list(ID_COLUMNS)
    for row in rows:
        for k in row:
            if k not in columns and k not in ("error", "wall_s"):
                columns.append(k)
    columns += ["error", "wall_s"]
    records = [{c: row.get(c) for c in columns} for row in rows]
    df = pd.DataFrame.from_records(records, columns=columns)
    for c in df.columns:
        vals = [v for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if vals and all(isinstance(v, bool) for v in vals) and len(vals) < len(df):
            df[c] = df[c].astype("boolean")  # bools with missing values (error rows)
    df["error"] = df["error"].fillna("").astype(str)
    df["seed"] = df["seed"].astype("int64")
    return df


def comparable(df):
    """``df`` without the timing columns (what must match across backends)."""
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])


def default_workers() -> int:
    """All cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
