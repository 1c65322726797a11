"""Every ```python block of docs/*.md runs, each as a script of its own.

A block is written to ``example.py`` in a fresh directory and run there by this interpreter in
a subprocess (``python example.py``): what a reader who saves the block and runs it gets. So a
block that starts worker processes with ``spawn`` (``run_sweep(..., workers=2)``) fails here
without its ``if __name__ == "__main__":`` guard, as it does for the reader. A block passes when
the script exits with 0 and, where :data:`CHECKS` has an entry for it, what it printed and wrote
is what the docs say.

**Blocks that are not meant to run** (fragments, pseudo-code) are marked in the Markdown in one
way: the line right before the opening fence is ``<!-- not-run: the reason -->`` (the reason is
required). Those, and only those, are skipped; a marker that is not directly followed by a python
block fails the suite. (A block fenced as ``text``, ``bash``, ... is not python and not run.)

A block that imports an optional dependency (:data:`OPTIONAL`: the ``rl`` extra, SuperSuit) is
skipped when that dependency is not installed, naming it; any other failing import fails.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: Fence info strings that mean Python: every one of them is run.
PYTHON = ("python", "py", "python3")
#: Optional dependencies a docs example may import: module -> how to install it.
OPTIONAL = {
    "stable_baselines3": 'the rl extra: pip install -e ".[rl]"',
    "torch": 'the rl extra: pip install -e ".[rl]"',
    "supersuit": "pip install supersuit",
    "torchrl": 'the marl extra: pip install -e ".[marl]"',
}
TIMEOUT_S = 300

NOT_RUN = re.compile(r"^\s*<!--\s*not-run:\s*(?P<reason>\S.*?)\s*-->\s*$")
ANY_NOT_RUN = re.compile(r"<!--\s*not-run", re.I)
FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})\s*(?P<info>[^\s`]*)[^`]*$")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # of the opening fence, 1-based
    lang: str
    code: str
    not_run: str | None  # the marker's reason

    @property
    def id(self) -> str:
        return f"{self.path.name}:{self.line}"

    @property
    def is_python(self) -> bool:
        return self.lang in PYTHON


def parse_blocks(text: str, path: Path) -> list[Block]:
    """Every fenced code block of a Markdown text (indented fences too, dedented)."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = len(m["indent"]), m["fence"]
        close = re.compile(rf"^ *{re.escape(fence[0])}{{{len(fence)},}}\s*$")
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            j += 1
        if j == len(lines):
            raise ValueError(f"{path.name}:{i + 1}: code fence never closed")
        body = [ln[indent:] if not ln[:indent].strip() else ln for ln in lines[i + 1:j]]
        marker = NOT_RUN.match(lines[i - 1]) if i else None
        blocks.append(Block(path, i + 1, m["info"].lower(), "\n".join(body) + "\n",
                            marker["reason"] if marker else None))
        i = j + 1
    return blocks


def doc_files() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


def python_blocks() -> list[Block]:
    return [b for p in doc_files() for b in parse_blocks(p.read_text(), p) if b.is_python]


BLOCKS = python_blocks()


def run_script(code: str, cwd: Path) -> subprocess.CompletedProcess:
    """``code`` saved as ``cwd/example.py`` and run as a script there."""
    script = cwd / "example.py"
    script.write_text(code)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, script.name], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S)


def missing_optional(code: str) -> list[str]:
    """The :data:`OPTIONAL` modules the code imports that are not installed."""
    tops = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            tops |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops.add(node.module.split(".")[0])
    return sorted(m for m in tops if m in OPTIONAL and importlib.util.find_spec(m) is None)


# --------------------------------------------------------------------------- per-block checks
FLOAT = r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


def check_python_api(out: str, cwd: Path) -> None:
    """docs/leaderboard.md, Python API: 2 policies x 1 scenario x 2 seeds, every output file."""
    import pandas as pd

    results = cwd / "results"
    df = pd.read_parquet(results / "episodes.parquet")
    assert len(df) == 4 and set(df["policy"]) == {"egt", "ne-mpc"}
    assert sorted(df["seed"]) == [0, 0, 1, 1] and set(df["scenario"]) == {"S1"}
    assert (df["error"] == "").all()
    assert len(list((results / ".checkpoints").glob("*.json"))) == 4
    doc = json.loads((results / "leaderboard.json").read_text())
    assert json.dumps(doc).count('"ne-mpc"') >= 1 and doc["config"]["seeds"] == [0, 1]
    table = (results / "leaderboard.md").read_text().strip()
    assert table and table in out, "the example prints the Markdown leaderboard it wrote"
    rows = [ln.split() for ln in out.splitlines() if re.match(r"^\d+\s+(egt|ne-mpc)\s+S1\s", ln)]
    assert [(r[1], r[3]) for r in rows] == [("egt", "0"), ("egt", "1"), ("ne-mpc", "0"),
                                            ("ne-mpc", "1")], out


def check_recorded_episode(out: str, cwd: Path) -> None:
    """docs/metrics.md: metrics printed, the trajectory saved, reloaded equal, its frame, Fig. 3."""
    import merge_marl

    lines = out.splitlines()
    assert re.fullmatch(rf"(mv_\d+|) {FLOAT}", lines[0]), lines[0]
    traj = merge_marl.Trajectory.load(cwd / "results" / "s1_egt_0.npz")
    jerk = lines[0].split(" ")[1]
    assert jerk == repr(float(jerk)) and float(jerk) >= 0.0
    assert lines[1] == f"True ({len(traj.t) * len(traj.agents)}, 8)", lines[1]
    png = (cwd / "results" / "s1_egt_0.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def check_cross_entropy(out: str, cwd: Path) -> None:
    """docs/rl.md, cross-entropy search: one line per iteration, the best at least the mean."""
    lines = out.splitlines()
    assert len(lines) == 10, out
    for k, ln in enumerate(lines):
        m = re.fullmatch(rf"iteration {k}: mean return +({FLOAT}), best +({FLOAT})", ln)
        assert m, ln
        assert float(m[2]) >= float(m[1])


#: ``(docs file name, snippet of the block's code) -> check(stdout, working directory)``;
#: a block without an entry is checked by its exit code alone.
CHECKS: dict[tuple[str, str], Callable[[str, Path], None]] = {
    ("leaderboard.md", "run_sweep(tasks"): check_python_api,
    ("metrics.md", 'run_episode("S1", "egt", seed=0)'): check_recorded_episode,
    ("rl.md", "P, E, ITERS = 32, 8, 10"): check_cross_entropy,
}


def _checks_for(block: Block) -> list[Callable[[str, Path], None]]:
    return [c for (name, snippet), c in CHECKS.items()
            if name == block.path.name and snippet in block.code]


# --------------------------------------------------------------------------- the tests
def test_docs_have_python_examples():
    assert {b.path.name for b in BLOCKS} >= {"leaderboard.md", "metrics.md", "rl.md"}


def test_every_check_matches_one_block():
    for (name, snippet) in CHECKS:
        found = [b.id for b in BLOCKS if b.path.name == name and snippet in b.code]
        assert len(found) == 1, f"{name}: {snippet!r} matches {found}, want one block"


def test_not_run_markers_precede_python_blocks():
    """A not-run marker is well formed (with a reason) and directly before a python block."""
    for path in doc_files():
        lines = path.read_text().splitlines()
        for i, ln in enumerate(lines):
            if not ANY_NOT_RUN.search(ln):
                continue
            assert NOT_RUN.match(ln), f"{path.name}:{i + 1}: write <!-- not-run: reason -->"
            nxt = FENCE.match(lines[i + 1]) if i + 1 < len(lines) else None
            assert nxt and nxt["info"].lower() in PYTHON, (
                f"{path.name}:{i + 1}: a not-run marker must be the line right before a python "
                "block's opening fence")


def test_parse_blocks_marks_only_marked_blocks():
    text = "\n".join([
        "# t", "```python", "print(1)", "```", "<!-- not-run: a fragment -->", "```python",
        "x = ...", "```", "<!-- not-run: too far -->", "", "```py", "print(2)", "```",
        "```text", "print(3)", "```", "* item:", "", "  ```python", "  print(4)", "  ```",
        "````python", "```", "print(5)", "````",
    ])
    blocks = [b for b in parse_blocks(text, Path("t.md")) if b.is_python]
    assert [(b.line, b.not_run) for b in blocks] == [(2, None), (6, "a fragment"), (11, None),
                                                     (19, None), (22, None)]
    assert blocks[3].code == "print(4)\n" and blocks[4].code == "```\nprint(5)\n"


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.id)
def test_docs_example_runs(block, tmp_path):
    if block.not_run is not None:
        pytest.skip(f"marked not-run in the Markdown: {block.not_run}")
    missing = missing_optional(block.code)
    if missing:
        pytest.skip("needs " + ", ".join(f"{m} ({OPTIONAL[m]})" for m in missing))
    res = run_script(block.code, tmp_path)
    assert res.returncode == 0, (f"{block.id} exited with {res.returncode}\n--- stdout\n"
                                 f"{res.stdout[-3000:]}\n--- stderr\n{res.stderr[-5000:]}")
    for check in _checks_for(block):
        check(res.stdout, tmp_path)


def test_python_api_example_needs_its_spawn_guard(tmp_path):
    """The harness runs a block as a real script: the leaderboard example without its
    ``__main__`` guard breaks its process pool, as it did for readers."""
    (block,) = [b for b in BLOCKS if b.path.name == "leaderboard.md"
                and "run_sweep(tasks" in b.code]
    guard = 'if __name__ == "__main__":\n'
    assert guard in block.code
    head, body = block.code.split(guard)
    unguarded = head + "".join(ln.removeprefix("    ") + "\n" for ln in body.splitlines())
    res = run_script(unguarded, tmp_path)
    assert res.returncode != 0 and "BrokenProcessPool" in res.stderr, res.stderr[-3000:]
