"""The ``merge-marl`` console script: ``leaderboard``, ``run``, ``render``, ``list``.

Exit codes: 0 success; 1 when any episode failed (unless ``--allow-errors``); 2 bad usage (an
unknown policy or scenario, a policy in the wrong role, a bad option or scenario file, a
``--scheduler`` that cannot be reached: reported in one line before any episode runs or any file
is written).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Default order: the paper's method first (the reference of the paired differences), then its
#: three baselines, then every other registered AV policy alphabetically.
PAPER_ORDER = ("egt", "ne-mpc", "se-mpc", "pgame")
#: The default leaderboard: the paper's planners and the learned baseline.
LEADERBOARD_ORDER = (*PAPER_ORDER, "ppo")


#: Seconds ``--scheduler`` waits for the Dask scheduler to answer (``--scheduler-timeout``).
SCHEDULER_TIMEOUT = 10.0


class UsageError(ValueError):
    """Bad command-line input; printed as ``merge-marl: error: ...`` with exit code 2."""


def version() -> str:
    """The installed distribution's version (``importlib.metadata``), else the package's."""
    from importlib import metadata

    try:
        return metadata.version("merge-marl")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        import merge_marl
        return merge_marl.__version__


# ---------------------------------------------------------------------------- helpers
def policy_table(role: str | None = None) -> list[dict[str, str]]:
    """Every registered policy as ``{name, role, description, source}``; a policy whose module
    fails to import is listed with role ``"?"`` and the error as its description."""
    from merge_marl.registry import list_policies, policy_info, policy_source

    out = []
    for name in list_policies():
        try:
            info = policy_info(name)
        except Exception as exc:  # listed, not hidden
            info = {"name": name, "role": "?", "source": policy_source(name),
                    "description": f"FAILED TO LOAD: {type(exc).__name__}: {exc}"}
        if role is None or info["role"] in (role, "?"):
            out.append(info)
    return out


def default_av_policies() -> list[str]:
    """All registered AV policies (and any that fail to load, so they show as errors)."""
    names = [p["name"] for p in policy_table("av")]
    first = [n for n in LEADERBOARD_ORDER if n in names]
    return first + sorted(n for n in names if n not in first)


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_overrides(items: Sequence[str] | None) -> dict[str, Any]:
    """``["duration_s=5", "headway_clip=[0.5,2]"]`` -> ``{"duration_s": 5, ...}`` (JSON values)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--set expects FIELD=VALUE (e.g. duration_s=10), got {item!r}")
        out[key.strip()] = _parse_value(value.strip())
    return out


def check_roles(policies: Sequence[str], mv_policy: str, option: str = "--policies") -> None:
    """Raise :class:`UsageError` when one of ``policies`` (given with ``option``) is not an AV
    planner or ``mv_policy`` is not an MV driver (:func:`merge_marl.registry.policy_role`),
    naming the policy, its role and the policies of the role wanted. A policy whose module fails
    to import is let through: its episodes become error rows, so it shows in the table."""
    from merge_marl.registry import role_mismatch

    wanted = [*((p, "av", option) for p in policies), (mv_policy, "mv", "--mv-policy")]
    for name, want, opt in wanted:
        problem = role_mismatch(name, want)
        if problem is not None:
            raise UsageError(f"{opt} {problem}" if problem.startswith("'") else
                             f"{opt}: {problem}")


def _check_sweep_args(policies: Sequence[str], scenarios: Sequence[str], overrides: dict,
                      mv_policy: str, seeds: int, workers: int | None,
                      option: str = "--policies") -> None:
    from merge_marl.eval.runner import validate

    if seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {seeds}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    try:
        validate(policies, scenarios, overrides, mv_policy, check_roles=False)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    check_roles(policies, mv_policy, option)  # the same check, naming the option


def connect_scheduler(address: str, timeout: float) -> Any:
    """A ``distributed.Client`` of the Dask scheduler at ``address``, or :class:`UsageError`
    (one line) when it does not answer within ``timeout`` seconds or cannot be used."""
    if not timeout > 0:
        raise UsageError(f"--scheduler-timeout must be > 0 seconds, got {timeout:g}")
    try:
        from distributed import Client
    except ImportError:
        raise UsageError("--scheduler needs the 'distributed' package "
                         "(pip install distributed)") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        detail = (str(exc).strip().splitlines() or [""])[0]
        raise UsageError(f"cannot reach the Dask scheduler {address} within {timeout:g} s "
                         f"(is it running? see 'dask scheduler'): {type(exc).__name__}: "
                         f"{detail}") from None


@contextmanager
def elapsed_indicator(desc: str, progress: bool | None) -> Iterator[None]:
    """A one-line indicator on stderr, ``<desc>: <elapsed> elapsed``, redrawn twice a second
    while the block runs (for work that reports no steps). ``progress``: ``None`` shows it only
    when stderr is a terminal, as the sweeps' progress bars do."""
    from tqdm import tqdm

    bar = tqdm(total=None, desc=desc, bar_format="{desc}: {elapsed} elapsed", file=sys.stderr,
               disable=(None if progress is None else not progress), dynamic_ncols=True)
    stop = threading.Event()

    def redraw() -> None:
        while not stop.wait(0.5):
            bar.refresh()

    ticker = None if bar.disable else threading.Thread(target=redraw, daemon=True)
    if ticker is not None:
        ticker.start()
    try:
        yield
    finally:
        stop.set()
        if ticker is not None:
            ticker.join()
        bar.close()


def _add_execution(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("execution")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (spawned); default: all cores; 1 = in this "
                        "process")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on an existing Dask distributed cluster instead of local processes "
                        "(its workers need merge-marl and any plug-in installed)")
    g.add_argument("--scheduler-timeout", type=float, default=SCHEDULER_TIMEOUT,
                   metavar="SECONDS",
                   help="how long to wait for the --scheduler to answer; exit code 2 if it "
                        "does not")
    g.add_argument("--allow-errors", action="store_true",
                   help="exit 0 even when some episodes raised (their rows hold the error)")
    _add_progress(g)
    p.add_argument("--set", dest="overrides", action="append", metavar="FIELD=VALUE",
                   help="override a scenario field for every episode, e.g. --set duration_s=10 "
                        "(value parsed as JSON; repeatable)")
    p.add_argument("--mv-policy", default="idm", metavar="NAME",
                   help="policy driving the main-road vehicles")
    p.add_argument("--seed-start", type=int, default=0, metavar="K",
                   help="first seed; the seeds are K, K+1, ...")


def _add_progress(g: argparse.ArgumentParser | argparse._ArgumentGroup,
                  what: str = "the progress bar") -> None:
    g.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help=f"always show {what} on stderr (default: when stderr is a terminal)")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help=f"never show {what}")


def _sweep(tasks: list, args: argparse.Namespace, out: Path, figure_seed: int | None = None):
    """Run the sweep; with ``figure_seed``, the workers also draw that seed's episode figures
    (:func:`merge_marl.eval.runner.run_task_drawing`)."""
    import functools

    from merge_marl.eval.runner import default_workers, run_sweep, run_task, run_task_drawing

    workers = args.workers if args.workers is not None else default_workers()
    client = (connect_scheduler(args.scheduler, args.scheduler_timeout) if args.scheduler
              else None)
    try:
        task_fn = (run_task if figure_seed is None
                   else functools.partial(run_task_drawing, figure_seed))
        res = run_sweep(tasks, workers=workers, scheduler=client,
                        checkpoint_dir=out / ".checkpoints", progress=args.progress,
                        task_fn=task_fn)
    finally:
        if client is not None:
            client.close()
    backend = (f"Dask scheduler {args.scheduler}" if args.scheduler
               else f"{workers} local process(es)" if workers > 1 else "this process")
    print(f"episodes: {len(tasks)} total, ran {res.ran}, resumed {res.resumed} from "
          f"{out / '.checkpoints'}, errors {res.errors} ({backend})", file=sys.stderr)
    return res


# ---------------------------------------------------------------------------- commands
def cmd_list(args: argparse.Namespace) -> int:
    from merge_marl.sim.scenario import list_scenarios, scenario_description

    role = None if args.role == "all" else args.role
    rows = policy_table(role)
    print("Policies:")
    w = max((len(r["name"]) for r in rows), default=4)
    for r in rows:
        src = "" if r["source"] in ("merge-marl", "merge_marl") else f"  [{r['source']}]"
        print(f"  {r['name']:<{w}}  {r['role']:<2}  {r['description']}{src}")
    print("Scenarios:")
    names = list_scenarios()
    w = max(len(n) for n in names)
    for n in names:
        print(f"  {n:<{w}}  {scenario_description(n)}")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from merge_marl.eval.leaderboard import write_outputs
    from merge_marl.eval.runner import make_tasks

    policies = args.policies or default_av_policies()
    if not policies:
        raise UsageError("no AV policies are registered")
    overrides = parse_overrides(args.overrides)
    _check_sweep_args(policies, args.scenarios, overrides, args.mv_policy, args.seeds,
                      args.workers)
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    tasks = make_tasks(policies, args.scenarios, seeds, overrides, args.mv_policy)
    out = Path(args.out)
    res = _sweep(tasks, args, out, None if args.no_figures else seeds[0])
    config = {"policies": list(policies), "scenarios": list(args.scenarios), "seeds": seeds,
              "overrides": overrides, "mv_policy": args.mv_policy}
    result = write_outputs(res.rows, out, policies, args.scenarios, config,
                           figures=not args.no_figures)
    print(result["markdown"])
    for msg in result["figure_failures"]:
        print(f"episode figure not drawn: {msg}", file=sys.stderr)
    print(f"wrote {out / 'episodes.parquet'}, {out / 'leaderboard.md'}, "
          f"{out / 'leaderboard.json'}" + (f", {out / 'figures'}/" if not args.no_figures
                                           else ""), file=sys.stderr)
    return _exit_code(res.errors, args.allow_errors)


def _exit_code(errors: int, allow: bool) -> int:
    if errors and not allow:
        print(f"merge-marl: {errors} episode(s) failed (see the 'error' column); "
              "--allow-errors exits 0", file=sys.stderr)
        return 1
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    import pandas as pd

    from merge_marl.eval.files import write_atomic
    from merge_marl.eval.leaderboard import episode_figures, write_episodes
    from merge_marl.eval.runner import make_tasks, rows_to_frame, take_figures

    overrides = parse_overrides(args.overrides)
    _check_sweep_args([args.policy], [args.scenario], overrides, args.mv_policy, args.seeds,
                      args.workers, option="--policy")
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    out = Path(args.out or f"results/run-{args.policy}-{Path(args.scenario).stem}")
    tasks = make_tasks([args.policy], [args.scenario], seeds, overrides, args.mv_policy)
    res = _sweep(tasks, args, out, None if args.no_figures else seeds[0])
    drawn, rows = take_figures(res.rows)
    df = rows_to_frame(rows)
    write_episodes(df, out / "episodes.parquet")
    write_atomic(out / "episodes.csv", df.to_csv(index=False).encode())
    shown = [c for c in ("seed", "collision", "merged", "merge_time", "mean_jerk_mv",
                         "max_jerk_mv", "terminal_speed_tail", "mean_ttc", "solver_failures",
                         "error") if c in df.columns]
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df[shown].to_string(index=False))
    if not args.no_figures:
        paths, failures = episode_figures([args.policy], [args.scenario], seeds[0], out,
                                          overrides, args.mv_policy, drawn)
        for msg in failures:
            print(f"episode figure not drawn: {msg}", file=sys.stderr)
        for p in paths:
            print(f"wrote {p}", file=sys.stderr)
    print(f"wrote {out / 'episodes.parquet'}, {out / 'episodes.csv'}", file=sys.stderr)
    return _exit_code(res.errors, args.allow_errors)


def cmd_render(args: argparse.Namespace) -> int:
    overrides = parse_overrides(args.overrides)
    _check_sweep_args([args.policy], [args.scenario], overrides, args.mv_policy, 1, None,
                      option="--policy")
    if args.every < 1:
        raise UsageError(f"--every must be >= 1, got {args.every}")
    if args.fps <= 0:
        raise UsageError(f"--fps must be > 0, got {args.fps}")
    out = Path(args.out)
    if out.suffix and out.suffix.lower() != ".gif":
        raise UsageError(f"--out must end in .gif or name a directory for PNG frames, got {out}")
    from merge_marl.eval.render import render_episode

    what = "the GIF" if out.suffix else "the PNG frames"
    with elapsed_indicator(f"rendering {args.policy} on {args.scenario} seed {args.seed} (the "
                           f"episode, then {what})", args.progress):
        written = render_episode(args.scenario, args.policy, args.seed, out, every=args.every,
                                 fps=args.fps, mv_policy=args.mv_policy, **overrides)
    print(f"wrote {written}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------- parser
class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends ``(default: X)`` to an option's help once: not when the help already says its
    default, not for a ``None`` default (the help says what happens then), not for flags
    (``--no-figures``, ``--no-progress``: their stored value is not a default anyone sets).
    A list default is shown as it is typed (``S1 S2``)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("(default" in text or "default:" in text or default is None
                or default is argparse.SUPPRESS or action.nargs == 0):
            return text
        if isinstance(default, list | tuple):
            shown = " ".join(str(d) for d in default).replace("%", "%%")
            return f"{text} (default: {shown})"
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (every option documented in ``--help``)."""
    fmt = HelpFormatter
    parser = argparse.ArgumentParser(
        prog="merge-marl", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Highway on-ramp merge benchmark: compare AV planners on identical seeded "
                    "scenarios (paired), locally or on a Dask cluster.",
        epilog="Examples:\n  merge-marl list\n  merge-marl leaderboard --seeds 20 --out results\n"
               "  merge-marl run --policy egt --scenario S3 --seeds 10\n"
               "  merge-marl render --policy egt --seed 0 --out egt.gif")
    parser.add_argument("--version", action="version", version=f"merge-marl {version()}",
                        help="print 'merge-marl <version>' and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("list", formatter_class=fmt, help="registered policies and scenarios",
                       description="List the registered policies (built-in and plug-ins from "
                                   "the 'merge_marl.policies' entry-point group) and the "
                                   "scenarios, with one-line descriptions.")
    p.add_argument("--role", choices=["av", "mv", "all"], default="all",
                   help="only policies of this role")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser(
        "leaderboard", formatter_class=fmt, help="policies x scenarios x seeds -> tables",
        description="Run every policy on every scenario with the same seeds and write "
                    "DIR/episodes.parquet (one row per episode, every metric, an 'error' "
                    "column), DIR/leaderboard.md (Table III layout: mean [95% CI], best in "
                    "bold, paired differences vs the first policy; last, the rliable "
                    "aggregates: IQM, probability of improvement, performance profiles), "
                    "DIR/leaderboard.json and DIR/figures/. Completed episodes are "
                    "checkpointed in DIR/.checkpoints: "
                    "re-running the same command after an interruption runs only the missing "
                    "ones (delete that folder to start over).")
    p.add_argument("--policies", nargs="+", metavar="NAME", default=None,
                   help="AV policies; the first is the reference of the paired differences "
                        "(default: all registered AV policies, egt first)")
    p.add_argument("--scenarios", nargs="+", metavar="NAME", default=["S1"],
                   help="scenario presets (S1 S2 S3 random inflow-10 inflow-25 inflow-33 "
                        "inflow-100) or .toml/.json files")
    p.add_argument("--seeds", type=int, default=20, metavar="N", help="seeds per policy")
    p.add_argument("--out", default="results", metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip DIR/figures/")
    _add_execution(p)
    p.set_defaults(func=cmd_leaderboard)

    p = sub.add_parser(
        "run", formatter_class=fmt, help="one policy, one scenario, N seeds",
        description="Run one AV policy on one scenario for N seeds; print the per-episode "
                    "table and write DIR/episodes.parquet, DIR/episodes.csv and the episode "
                    "figure of the first seed. Checkpointed like 'leaderboard'.")
    p.add_argument("--policy", required=True, metavar="NAME", help="AV policy")
    p.add_argument("--scenario", default="S1", metavar="NAME", help="scenario or file")
    p.add_argument("--seeds", type=int, default=10, metavar="N", help="number of seeds")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: results/run-POLICY-SCENARIO)")
    p.add_argument("--no-figures", action="store_true", help="skip the episode figure")
    _add_execution(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "render", formatter_class=fmt, help="one episode to a GIF or PNG frames",
        description="Render one episode (render_mode='rgb_array') to an animated GIF (OUT ends "
                    "in .gif) or to PNG frames (OUT is a directory: frame_0000.png, ...).")
    p.add_argument("--policy", required=True, metavar="NAME", help="AV policy")
    p.add_argument("--scenario", default="S1", metavar="NAME", help="scenario or file")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--out", required=True, metavar="OUT", help="GIF path or frame directory")
    p.add_argument("--every", type=int, default=2, metavar="K",
                   help="keep every K-th simulation step (0.1 s each)")
    p.add_argument("--fps", type=float, default=5.0, help="GIF frames per second")
    p.add_argument("--set", dest="overrides", action="append", metavar="FIELD=VALUE",
                   help="override a scenario field (JSON value; repeatable)")
    p.add_argument("--mv-policy", default="idm", metavar="NAME", help="MV policy")
    _add_progress(p, "the elapsed-time indicator")
    p.set_defaults(func=cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``merge-marl`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        parser.exit(2, f"merge-marl: error: {exc}\n")
    except KeyboardInterrupt:
        print("\ninterrupted; completed episodes are checkpointed: re-run the same command "
              "to resume", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
