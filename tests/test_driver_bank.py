"""The built-in ``idm`` MVs as one batch (:class:`merge_marl.sim.driver_bank.DriverBank`): the env
and the episode runners drive them in one compiled call a step, and every vehicle moves to the
bit as one ``idm`` policy per MV moves it, vehicles entering mid-episode included."""

from __future__ import annotations

import numpy as np
import pytest

import merge_marl
from merge_marl.envs.drivers import batchable_mvs, mv_factory
from merge_marl.policies.idm import IDMPolicy
from merge_marl.sim.delay import DelayLine


def test_delay_line_fill_restarts_the_masked_entries_only():
    line = DelayLine(2)
    for k in range(3):
        line.push(np.full((1, 3), float(k)))
    line.fill(np.array([[False, True, False]]), np.full((1, 3), 9.0))
    # entry 1 restarted with 9 (its next pushes return 9 until 9s run out); the others keep
    # their history 1, 2
    assert line.push(np.full((1, 3), 3.0)).tolist() == [[1.0, 9.0, 1.0]]
    assert line.push(np.full((1, 3), 4.0)).tolist() == [[2.0, 9.0, 2.0]]
    assert line.push(np.full((1, 3), 5.0)).tolist() == [[3.0, 3.0, 3.0]]
    empty = DelayLine(1)
    empty.fill(np.array([[True]]), np.ones((1, 1)))  # no history yet: the first push fills it
    assert empty.push(np.full((1, 1), 2.0)).tolist() == [[2.0]]


def _states(scenario: str, seed: int, built_in: bool, mv_kwargs=None, **overrides):
    """Every step's ``(t, s, v, a, y)`` of all slots; ramp vehicles driven by seeded random
    actions, MVs by the env's bank (``built_in``) or by one ``idm`` policy each, here."""
    if built_in:
        env = merge_marl.parallel_env(scenario, controlled=("av", "hv"), roster="fixed",
                                      mv_kwargs=mv_kwargs, **overrides)
    else:
        env = merge_marl.parallel_env(scenario, roster="fixed", **overrides)
    obs, infos = env.reset(seed=seed)
    new_mv = mv_factory("idm", dict(mv_kwargs or {}))
    policies: dict = {}
    rng = np.random.default_rng(seed)
    rows = []
    while env.agents:
        actions = {}
        for agent in env.agents:
            if not infos[agent]["active"]:
                continue
            if agent.startswith("mv_"):
                if agent not in policies:  # built when it enters, as the env builds a driver
                    k = int(agent.split("_")[1])
                    policies[agent] = new_mv(float(env.instance.headway[k]), env.instance)
                    policies[agent].reset(agent, seed)
                actions[agent] = policies[agent].act(obs[agent])
            else:
                actions[agent] = np.array([rng.uniform(-2.0, 2.0), 1.0 if rng.random() < 0.3
                                           else 0.0], dtype=np.float32)
        obs, _, _, _, infos = env.step(actions)
        w = env.world
        rows.append(np.concatenate(([w.step_count[0]], w.s[0], w.v[0], w.a[0], w.y[0])))
    return np.array(rows)


@pytest.mark.parametrize(("scenario", "mv_kwargs", "overrides"), [
    ("S1", None, {}),
    ("random", {"omega": 0.2}, {}),
    ("S2", {"rule": "gap"}, {"mv_model": "v2"}),
    ("inflow-25", None, {"duration_s": 40.0}),
    ("inflow2-25", None, {"duration_s": 40.0}),
])
def test_built_in_idm_mvs_equal_one_idm_policy_per_mv(scenario, mv_kwargs, overrides):
    for seed in range(2):
        bank = _states(scenario, seed, True, mv_kwargs, **overrides)
        each = _states(scenario, seed, False, mv_kwargs, **overrides)
        assert bank.shape == each.shape and np.array_equal(bank, each, equal_nan=True), \
            (scenario, seed)


def test_the_episode_runners_batch_idm_mvs_and_nothing_changes():
    """``run_episode`` with the ``idm`` policy (batched in the env) gives the trajectory of a
    factory that builds the same policy (not recognised: one instance per MV)."""
    assert batchable_mvs("idm", {}) and batchable_mvs(IDMPolicy, {"omega": 0.3})
    assert not batchable_mvs("idm", {"headway": 1.0}) and not batchable_mvs("egt", {})

    def same_policy(**kwargs):
        return IDMPolicy(**kwargs)

    same_policy.scenario_kwargs = IDMPolicy.scenario_kwargs  # it reads the scenario's fields
    assert not batchable_mvs(same_policy, {})
    for scenario, kwargs in (("S3", {}), ("random", {"mv_kwargs": {"omega": 0.8}}),
                             ("inflow-25", {"duration_s": 30.0})):
        a = merge_marl.run_episode(scenario, "egt", 3, **kwargs)
        b = merge_marl.run_episode(scenario, "egt", 3, mv_policy=same_policy, **kwargs)
        for field in ("s", "v", "a", "lateral", "omega_true"):
            assert np.array_equal(getattr(a.trajectory, field), getattr(b.trajectory, field),
                                  equal_nan=True), (scenario, field)
        for key, value in a.metrics.items():
            if "decision_ms" not in key:  # (wall-clock)
                other = b.metrics[key]
                assert value == other or (value != value and other != other), (scenario, key)
