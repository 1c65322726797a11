"""PettingZoo's own test utilities and multi-step determinism of the merge env."""

from __future__ import annotations

import numpy as np
import pytest
from checker_warnings import PZ_HETEROGENEOUS_AGENTS, PZ_UNSPAWNED_AGENTS, assert_only, warnings_of
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

import merge_marl
from merge_marl.sim.observation import AV_OBS_DIM, MV_OBS_DIM

# Any warning in this module is a test failure (PettingZoo's checkers report most of their
# findings as UserWarnings), except the exact messages listed here, each for a known reason.
pytestmark = pytest.mark.filterwarnings("error")

@pytest.mark.parametrize("scenario", ["S1", "random"])
def test_parallel_api(scenario):
    emitted = warnings_of(parallel_api_test, merge_marl.parallel_env(scenario), num_cycles=1000)
    # S1 has a fixed set of agents: no warning at all
    assert_only(emitted, {PZ_UNSPAWNED_AGENTS} if scenario == "random" else set())


def test_aec_api():
    assert_only(warnings_of(api_test, merge_marl.env(), num_cycles=300), PZ_HETEROGENEOUS_AGENTS)


def test_max_cycles():
    max_cycles_test(merge_marl)


def test_render_modes():
    render_test(lambda render_mode=None: merge_marl.env(render_mode=render_mode))


def test_parallel_seed():
    parallel_seed_test(lambda: merge_marl.parallel_env("S3"))


def _rollout(scenario: str, env_seed: int, action_seed: int, steps: int = 300):
    env = merge_marl.parallel_env(scenario)
    obs, infos = env.reset(seed=env_seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(action_seed)
    record = [(obs, {}, infos)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        record.append((obs, rew, infos, term, trunc))
    return record, env


def _same(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, tuple | list):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y, strict=True))
    if isinstance(x, np.ndarray):
        return np.array_equal(x, y)
    if hasattr(x, "keys"):  # the lazy named view
        return _same(dict(x), dict(y))
    return x == y


@pytest.mark.parametrize("scenario", ["S1", "S3", "random"])
def test_multi_step_determinism(scenario):
    a, env_a = _rollout(scenario, env_seed=7, action_seed=11)
    b, env_b = _rollout(scenario, env_seed=7, action_seed=11)
    assert len(a) == len(b) > 1
    for step_a, step_b in zip(a, b, strict=True):
        assert _same(step_a, step_b)
    assert np.array_equal(env_a.state(), env_b.state())


def test_different_seed_differs_in_s3():
    _, env_a = _rollout("S3", env_seed=1, action_seed=0)
    _, env_b = _rollout("S3", env_seed=2, action_seed=0)
    assert not np.array_equal(env_a.instance.headway, env_b.instance.headway)


def test_spaces_and_agents():
    env = merge_marl.parallel_env("S1")
    obs, infos = env.reset(seed=0)
    assert env.possible_agents == ["av_0", "mv_0", "mv_1", "mv_2", "mv_3", "mv_4"]
    assert env.agents == env.possible_agents
    assert obs["av_0"].shape == (AV_OBS_DIM,) and obs["av_0"].dtype == np.float32
    assert obs["mv_0"].shape == (MV_OBS_DIM,)
    assert env.action_space("av_0").shape == (2,)
    assert env.action_space("mv_3").shape == (2,)  # [acceleration, lateral speed]
    assert env.observation_space("av_0") is env.observation_space("av_0")
    assert env.state().shape == env.state_space.shape
    for agent in env.agents:
        assert env.observation_space(agent).contains(obs[agent])
        assert "__all__" not in infos
        assert set(infos[agent]) >= {"collision", "merged", "merge_failed", "clipped"}
        assert "view" not in infos[agent]  # the named view is merge_marl.decode


def test_agents_stay_until_the_end_and_horizon_is_duration():
    env = merge_marl.parallel_env("S1", duration_s=2.0)
    env.reset(seed=0)
    hold = {"av_0": np.zeros(2, np.float32)} | {f"mv_{i}": np.zeros(1, np.float32)
                                                 for i in range(5)}
    for _ in range(20):
        assert len(env.agents) == 6
        _, _, term, trunc, _ = env.step(hold)
    assert env.agents == []
    assert all(trunc.values()) and not any(term.values())


def test_random_family_agents_subset_of_possible():
    env = merge_marl.parallel_env("random")
    counts = set()
    for seed in range(10):
        env.reset(seed=seed)
        counts.add(len(env.agents))
        assert set(env.agents) <= set(env.possible_agents)
        assert len(env.possible_agents) == 11
    assert len(counts) > 1


def test_the_action_dicts_order_does_not_matter():
    """The step reads a dict built in the roster's order in one conversion, any other order
    agent by agent: the same episode either way (inflow: agents join and leave)."""
    import merge_marl

    runs = []
    for reverse in (False, True):
        env = merge_marl.parallel_env("inflow-25", max_cycles=300)
        env.reset(seed=4)
        rng = np.random.default_rng(4)
        states = []
        while env.agents:
            agents = env.agents[::-1] if reverse else env.agents
            values = rng.uniform(-1.0, 1.0, (len(env.agents), 2)).astype(np.float32)
            by_agent = dict(zip(env.agents, values, strict=True))
            env.step({a: by_agent[a] for a in agents})
            states.append(env.state())
        runs.append(np.array(states))
    assert len(runs[0]) == 300
    np.testing.assert_array_equal(runs[0], runs[1])
