"""Every Python example in the README runs as written and does what the text says.

Each ```python block is executed in a fresh namespace (working directory: a temporary one) with
its stdout captured; then its checker (:data:`CHECKS`, one per block, found by a snippet of the
block's code) reads what it printed and the names it defined: the printed values have the
documented form and agree with the objects the block built, and those objects are what the text
says they are (the agents, the spaces, the policies that drove, the files written). A block
without a checker, or a checker whose snippet matches no block or several, fails.
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from merge_marl.registry import list_policies

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)

BOOL = r"(True|False)"
FLOAT = r"(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?|nan)"
AGENT_LIST = r"(\[[^\]]*\])"


def _match(pattern: str, line: str) -> re.Match:
    m = re.fullmatch(pattern, line)
    assert m, f"printed {line!r}, expected the form {pattern!r}"
    return m


def _state_len(env) -> int:
    """``3 + 9 N`` over every vehicle slot (the documented state layout)."""
    return 3 + 9 * len(env.vehicles)


# --------------------------------------------------------------------------- the checkers
def check_stepping(ns, lines, cwd):
    env, infos = ns["env"], ns["infos"]
    assert env.agents == [], "the loop runs the episode to its end"
    assert env.possible_agents == ["av_0", *(f"mv_{i}" for i in range(5))]
    merged, collision, shape = _match(rf"{BOOL} {BOOL} (\(\d+,\))", lines[0]).groups()
    assert merged == str(infos["av_0"]["merged"]) and collision == str(infos["av_0"]["collision"])
    assert isinstance(infos["av_0"]["merged"], bool)
    assert isinstance(infos["av_0"]["collision"], bool)
    assert shape == str((_state_len(env),)) == "(57,)"  # 3 + 9 x (1 AV + 5 MVs)
    if infos["av_0"]["collision"]:
        assert all(ns["terminations"].values()), "a collision terminates every agent"
    (signal,) = _match(BOOL, lines[1]).groups()
    view = ns["merge_marl"].decode("mv_2", ns["observations"]["mv_2"])
    assert isinstance(view["av_signal"], bool) and signal == str(view["av_signal"])
    assert ns["observations"]["mv_2"].shape == (37,)


def check_controlled_av(ns, lines, cwd):
    env = ns["env"]
    assert env.possible_agents == ["av_0"] and env.agents == []
    assert set(ns["rewards"]) == {"av_0"}, "only the AV is an agent"
    reward, merged = _match(rf"{FLOAT} {BOOL}", lines[0]).groups()
    assert float(reward) == ns["rewards"]["av_0"]
    assert merged == str(ns["infos"]["av_0"]["merged"])
    mvs = [f"mv_{i}" for i in range(5)]
    assert lines[1] == f"dict_keys({mvs!r})", "with controlled=('mv',) the MVs are the agents"
    assert ns["mvs"].possible_agents == mvs


def check_driver_options(ns, lines, cwd):
    ep = ns["ep"]
    merged, jerk = _match(rf"{BOOL} {FLOAT}", lines[0]).groups()
    assert merged == str(ep.metrics["merged"]) and isinstance(ep.metrics["merged"], bool)
    assert float(jerk) == ep.metrics["max_jerk_mv"] and math.isfinite(float(jerk))
    # the driver options reach the drivers: the same seed without them drives differently
    default = ns["merge_marl"].run_episode("S1", "egt", seed=0)
    assert not np.array_equal(default.trajectory.a, ep.trajectory.a)


def check_plugin(ns, lines, cwd):
    episode = ns["episode"]
    assert "cautious" in list_policies("av")
    assert episode.trajectory.av_policy == "cautious"
    merged, collision, jerk = _match(rf"{BOOL} {BOOL} {FLOAT}", lines[0]).groups()
    m = episode.metrics
    assert (merged, collision) == (str(m["merged"]), str(m["collision"]))
    assert float(jerk) == m["mean_jerk_mv"]
    # the AV started on the ramp at 10 m/s: CautiousAV brakes gently, then merges
    assert episode.trajectory.a[1, 0] == pytest.approx(-0.3, abs=1e-6)
    assert m["merged"] is True and m["collision"] is False


def check_planner_api(ns, lines, cwd):
    mm, episode = ns["merge_marl"], ns["episode"]
    assert type(ns["egt"]).__name__ == "EGTPolicy" and ns["egt"].omega == 0.5
    ahead_of, style_error = _match(rf"(mv_\d+|) {FLOAT}", lines[0]).groups()
    assert ahead_of == episode.metrics["merged_ahead_of"]
    assert float(style_error) == episode.metrics["style_error"]
    assert 0.0 <= float(style_error) <= 1.0
    bounds = ast.literal_eval(lines[1])
    assert bounds == ns["last"]["omega_bounds"] and bounds
    for agent, (lo, hi) in bounds.items():
        assert re.fullmatch(r"mv_\d+", agent) and 0.0 <= lo <= hi <= 1.0
    saved = cwd / "s2-seed0.npz"
    assert saved.is_file() and mm.Trajectory.load(saved) == episode.trajectory


def check_paired_difference(ns, lines, cwd):
    summary = ast.literal_eval(lines[0])
    assert set(summary) == {"mean", "std", "ci95", "n", "n_nan"}
    jerk = ns["jerk"]
    assert set(jerk) == {"egt", "pgame"} and all(len(v) == 5 for v in jerk.values())
    diff = np.subtract(jerk["pgame"], jerk["egt"])
    assert summary["n"] == 5 and summary["n_nan"] == 0
    assert summary["mean"] == pytest.approx(diff.mean(), rel=1e-12)
    lo, hi = summary["ci95"]
    assert lo <= summary["mean"] <= hi


def check_gymnasium(ns, lines, cwd):
    shape, reward = _match(rf"(\(\d+, \d+\)) {FLOAT}", lines[0]).groups()
    assert shape == "(64, 60)" and ns["obs"].shape == (64, 60)
    assert float(reward) == pytest.approx(float(np.mean(ns["reward"])))
    assert ns["single"].spec.id == "merge_marl/MergeAV-v3"
    assert ns["envs"].num_envs == 64


def check_inflow_agents(ns, lines, cwd):
    env = ns["env"]
    possible, joined, left, shape = (ast.literal_eval(g) for g in _match(
        rf"{AGENT_LIST} {AGENT_LIST} {AGENT_LIST} (\(\d+,\))", lines[0]).groups())
    assert possible == env.possible_agents
    assert all(a.startswith(("av_", "hv_")) for a in possible), "the ramp vehicles only"
    assert sum(a.startswith("av_") for a in possible) == 2  # inflow-25: 2 of 8 ramp arrivals
    assert len(possible) == 8
    assert set(left) <= set(joined) <= set(possible) and left, "some vehicles exit in 120 s"
    assert shape == (_state_len(env),) and len(env.vehicles) > len(possible)  # MVs too
    for agent, driver in ns["drivers"].items():
        expected = "EGTPolicy" if agent.startswith("av_") else "RampIDMPolicy"
        assert type(driver).__name__ == expected


def check_inflow_avs(ns, lines, cwd):
    env = ns["env"]
    possible, collided = _match(rf"{AGENT_LIST} {BOOL}", lines[0]).groups()
    assert ast.literal_eval(possible) == env.possible_agents == ["av_0", "av_1", "av_2"]
    assert collided == str(bool(env.world.collided[0]))
    assert env.agents == [] and ns["planners"]
    assert all(type(p).__name__ == "PGamePolicy" for p in ns["planners"].values())


def check_torchrl(ns, lines, cwd):
    env = ns["env"]
    assert set(env.group_map) == {"mv", "av", "hv"}
    assert len(ns["rollout"]) == 50
    printed = [line for line in lines if line.startswith("tensor(")]  # torchrl logs too
    assert len(printed) == 1
    on_road = float(printed[0].removeprefix("tensor(").removesuffix(")"))
    assert on_road == ns["rollout"]["next", "mv", "info", "active"][-1].sum().item() > 0


def check_social_reward(ns, lines, cwd):
    default, social = (float(x) for x in _match(rf"{FLOAT} {FLOAT}", lines[0]).groups())
    assert default == round(ns["default"], 3) and social == round(ns["social"], 3)
    assert social < default - 1.0  # this seed's MVs brake hard for the AV: it pays for it
    assert ns["social_env"].world.s.tobytes() == ns["default_env"].world.s.tobytes()


def check_traffic_vector(ns, lines, cwd):
    from merge_marl.envs.traffic_vector import MergeTrafficVectorEnv

    envs = ns["envs"]
    assert isinstance(envs, MergeTrafficVectorEnv) and envs.n_av >= 2
    shape, merged = _match(r"(\(.*\)) (\d+) AVs merged", lines[0]).groups()
    assert shape == str((16, envs.n_av, 60)) and int(merged) == int(ns["info"]["merged"].sum())
    assert int(merged) > 0 and ns["reward"].shape == (16, envs.n_av)


#: ``snippet of the block's code -> checker(namespace, stdout lines, working directory)``
def check_lanes(ns, lines, cwd):
    assert lines[0] == "1"  # the MV agent reached lane 1
    changes, courtesy = (int(x) for x in lines[1].split())
    assert changes == ns["ep"].metrics["mv_lane_changes"] and courtesy >= 0
    assert int(lines[2]) == changes and changes > 0


CHECKS: dict[str, Callable] = {
    'merge_v3.parallel_env("S1")': check_stepping,
    'controlled=("av",))    # agents: ["av_0"]': check_controlled_av,
    'reaction_delay=0.3, mv_rule="gap"': check_driver_options,
    "class CautiousAV": check_plugin,
    'make_policy("egt", omega=0.5)': check_planner_api,
    "paired_difference(jerk": check_paired_difference,
    "gymnasium.make_vec": check_gymnasium,
    '"inflow-25", controlled=("av", "hv")': check_inflow_agents,
    '"inflow-33", controlled=("av",)': check_inflow_avs,
    'parallel_env("S1", n_lanes=2': check_lanes,
    "PettingZooWrapper(env=merge_marl": check_torchrl,
    'reward="social")': check_social_reward,
    'vector_env(16, "inflow-100")': check_traffic_vector,
}


def _checker(block: str) -> Callable:
    found = [check for snippet, check in CHECKS.items() if snippet in block]
    assert len(found) == 1, (f"{len(found)} checkers match this README block (want exactly one; "
                             f"add one to CHECKS):\n{block}")
    return found[0]


def test_readme_has_examples():
    assert len(BLOCKS) >= 4


def test_every_checker_matches_one_block():
    for snippet in CHECKS:
        assert sum(snippet in b for b in BLOCKS) == 1, f"{snippet!r} must match one block"


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index, tmp_path, monkeypatch, capsys):
    check = _checker(BLOCKS[index])
    if "torchrl" in BLOCKS[index]:  # the marl extra's example
        pytest.importorskip("torchrl")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    capsys.readouterr()
    exec(compile(BLOCKS[index], f"README.md[python block {index}]", "exec"), ns)
    lines = capsys.readouterr().out.splitlines()
    assert lines, "every README example prints its result"
    check(ns, lines, tmp_path)
