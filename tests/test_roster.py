"""The fixed roster (``roster="fixed"``, issue 23): every possible agent from reset to the end
of the episode, absent vehicles inactive (zero observation, reward 0, action ignored), for the
libraries that need a fixed set of agents (TorchRL, BenchMARL)."""

from __future__ import annotations

import numpy as np
import pytest
from checker_warnings import (
    PZ_ABSENT_AGENT_ZERO_OBS,
    PZ_HETEROGENEOUS_AGENTS,
    assert_only,
    warnings_of,
)
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import merge_marl

FAMILIES = ["S1", "random", "inflow-25", "inflow2-25"]


def _hold(env, lateral=1.0):
    return {a: np.array([0.0, lateral if not a.startswith("mv_") else 0.0], np.float32)
            for a in env.agents}


@pytest.mark.parametrize("scenario", FAMILIES)
def test_pettingzoo_tests_pass_on_the_fixed_roster(scenario):
    make = lambda: merge_marl.parallel_env(scenario, roster="fixed", duration_s=12.0)  # noqa: E731
    # every agent is spawned at reset: not even the "unspawned agents" notice of the dynamic
    # roster's inflow episodes
    assert warnings_of(parallel_api_test, make(), num_cycles=200) == set()
    parallel_seed_test(make)
    aec = merge_marl.env(scenario, roster="fixed", duration_s=6.0)
    assert_only(warnings_of(api_test, aec, num_cycles=100),
                PZ_HETEROGENEOUS_AGENTS | {PZ_ABSENT_AGENT_ZERO_OBS})


@pytest.mark.parametrize("scenario", ["inflow-25", "inflow2-25"])
def test_absent_vehicles_are_inactive_and_the_trajectory_is_the_dynamic_rosters(scenario):
    fixed = merge_marl.parallel_env(scenario, roster="fixed", duration_s=40.0)
    dynamic = merge_marl.parallel_env(scenario, duration_s=40.0)
    obs, infos = fixed.reset(seed=2)
    dynamic.reset(seed=2)
    roster = list(fixed.possible_agents)
    assert fixed.agents == roster
    absent = [a for a in roster if not infos[a]["active"]]
    assert absent and all(not obs[a].any() for a in absent)
    seen_exit, arrived = False, set()
    while fixed.agents:
        assert fixed.agents == roster  # nobody leaves before the end
        actions = _hold(fixed)
        for a in roster:  # an absent vehicle's action is ignored, however bad
            if a not in dynamic.agents:
                actions[a] = np.full(2, np.nan, np.float32)
        obs, rewards, terms, truncs, infos = fixed.step(actions)
        dynamic.step({a: actions[a] for a in dynamic.agents})
        arrived.update(a for a in roster if infos[a]["active"])
        for a in roster:
            if not infos[a]["active"]:
                assert rewards[a] == 0.0 or infos[a]["exited"]
                assert infos[a]["exited"] or not obs[a].any()
            if a not in arrived and not a.startswith("mv_"):  # a ramp vehicle yet to come
                assert not infos[a]["merged"] and not infos[a]["forced_stop"], a
            seen_exit |= bool(infos[a]["exited"])
        assert not any(terms.values()) or not fixed.agents  # only the episode's end
        np.testing.assert_array_equal(fixed.world.s, dynamic.world.s)
        np.testing.assert_array_equal(fixed.world.y, dynamic.world.y)
    assert seen_exit and not dynamic.agents
    assert all(truncs.values()) or all(terms.values())


def test_the_roster_is_validated_by_name():
    with pytest.raises(ValueError, match="roster"):
        merge_marl.parallel_env("S1", roster="static")
