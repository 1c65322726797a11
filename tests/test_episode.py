"""run_episode: Table II initial states, per-MV policies, decisions, determinism, overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest

import merge_marl
from merge_marl.eval.metrics import TIMING_METRICS
from merge_marl.policies.idm import IDMPolicy
from merge_marl.sim.scenario import get_scenario, omega_from_headway

TABLE_II_D = [173.2, 147.4, 121.6, 85.5, 70.0]


def test_s1_records_the_table_ii_initial_states_exactly():
    ep = merge_marl.run_episode("S1", "constant-speed", seed=0)
    tr = ep.trajectory
    assert tr.agents == ["av_0", "mv_0", "mv_1", "mv_2", "mv_3", "mv_4"]
    assert tr.s[0].tolist() == [-110.0] + [-d for d in TABLE_II_D]
    assert tr.v[0].tolist() == [10.0] * 6
    assert tr.a[0].tolist() == [0.0] * 6
    assert tr.y[0] == 0.0 and tr.t[0] == 0.0
    env = merge_marl.parallel_env("S1")
    env.reset(seed=0)
    assert tr.headway.tolist() == env.instance.headway.tolist()
    assert tr.headway[[0, 1, 3, 4]].tolist() == [2.0, 2.0, 1.0, 2.0]
    np.testing.assert_array_equal(tr.omega_true, omega_from_headway(tr.headway))
    assert tr.scenario == "S1" and tr.seed == 0 and tr.av_policy == "constant-speed"
    assert tr.conv_length == 100.0
    assert tr.n_steps == 300 and len(tr.t) == 301  # default horizon 30 s
    assert tr.t[-1] == 30.0
    assert set(ep.metrics) >= {"collision", "merged", "mean_jerk_mv", "terminal_speed_mv_4"}


def test_rows_match_the_env_step_by_step():
    from merge_marl.policies.constant_speed import ConstantSpeedPolicy

    tr = merge_marl.run_episode("S2", "constant-speed", seed=3, duration_s=5.0).trajectory
    env = merge_marl.parallel_env("S2", duration_s=5.0)
    obs, _ = env.reset(seed=3)
    mvs = {a: IDMPolicy(headway=h) for a, h in zip(env.agents[1:], env.instance.headway,
                                                   strict=True)}
    for a, p in mvs.items():
        p.reset(a, 3)
    av = ConstantSpeedPolicy()
    av.reset("av_0", 3)
    k = 0
    while env.agents:
        actions = {a: p.act(obs[a]) for a, p in mvs.items()}
        actions["av_0"] = av.act(obs["av_0"])
        obs, *_ = env.step(actions)
        k += 1
        np.testing.assert_array_equal(tr.s[k], env.world.s[0])
        np.testing.assert_array_equal(tr.v[k], env.world.v[0])
        np.testing.assert_array_equal(tr.a[k], env.world.a[0])
        assert tr.y[k] == env.world.y[0, 0]
        assert tr.in_main[k, 0] == env.world.merged[0, 0]
    assert k == tr.n_steps == 50


def test_same_seed_same_episode():
    a = merge_marl.run_episode("S1", "constant-speed", seed=7)
    b = merge_marl.run_episode("S1", "constant-speed", seed=7)
    assert a.trajectory == b.trajectory
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING_METRICS}  # noqa: E731
    assert strip(a.metrics).keys() == strip(b.metrics).keys()
    for key, value in strip(a.metrics).items():
        other = b.metrics[key]
        assert value == other or (math.isnan(value) and math.isnan(other)), key
    c = merge_marl.run_episode("S1", "constant-speed", seed=8)
    assert c.trajectory.headway[2] != a.trajectory.headway[2]


class RecordingAV:
    """A scripted AV exposing a decision record with numpy values."""

    role = "av"

    def __init__(self):
        self.last_decision = {}
        self.resets = []
        self.n = 0

    def reset(self, agent, seed):
        self.resets.append((agent, seed))
        self.n = 0

    def act(self, obs):
        assert obs.shape == (merge_marl.sim.observation.AV_OBS_DIM,)
        self.n += 1
        self.last_decision = {"opponent": "mv_2", "p": np.float64(0.0), "q": 1,
                              "ess": "(0, 1)", "decision": "merge", "step": self.n,
                              "omega_hat": {"mv_2": np.float32(0.5)},
                              "omega_bounds": {"mv_2": np.array([0.25, 0.75])},
                              "solver_failures": self.n // 10}
        return np.array([0.0, 1.5 if obs[0] >= 0 else 0.0], dtype=np.float32)


def test_decisions_are_recorded_and_given_to_the_env(monkeypatch):
    seen = []
    original = merge_marl.envs.parallel.MergeParallelEnv.set_av_decision

    def spy(self, decision):
        seen.append(dict(decision))
        original(self, decision)

    monkeypatch.setattr(merge_marl.envs.parallel.MergeParallelEnv, "set_av_decision", spy)
    av = RecordingAV()
    ep = merge_marl.run_episode("S1", av, seed=4, duration_s=3.0)
    tr = ep.trajectory
    assert av.resets == [("av_0", 4)]
    recs = tr.decision_records()
    assert len(recs) == tr.n_steps + 1 and recs[-1] == {}
    assert [r["step"] for r in recs[:-1]] == list(range(1, tr.n_steps + 1))
    assert recs[0]["omega_bounds"] == {"mv_2": [0.25, 0.75]}
    assert len(seen) == tr.n_steps and seen[-1]["step"] == tr.n_steps
    assert ep.metrics["solver_failures"] == tr.n_steps // 10
    truth = tr.omega_true[2]
    assert ep.metrics["style_error"] == pytest.approx(abs(0.5 - truth))
    assert np.isfinite(tr.decision_ms[:-1]).all() and np.isnan(tr.decision_ms[-1])
    assert ep.metrics["decision_ms_median"] >= 0.0


def test_every_mv_gets_its_own_policy_with_its_headway():
    built = []

    def factory(headway, **kw):
        policy = IDMPolicy(headway=headway, **kw)
        built.append(policy)
        return policy

    ep = merge_marl.run_episode("S3", "constant-speed", seed=2, mv_policy=factory,
                                mv_kwargs={"rule": "gap"}, duration_s=1.0)
    assert len(built) == 5 and len({id(p) for p in built}) == 5
    assert [p.headway for p in built] == ep.trajectory.headway.tolist()
    assert [p.agent for p in built] == ep.trajectory.mv_agents
    assert all(p.rule == "gap" for p in built)


def test_bad_policy_arguments():
    with pytest.raises(TypeError, match="own instance"):
        merge_marl.run_episode("S1", "constant-speed", seed=0, mv_policy=IDMPolicy(1.0))
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        merge_marl.run_episode("S1", "nope", seed=0)
    with pytest.raises(TypeError, match="av_kwargs"):
        merge_marl.run_episode("S1", RecordingAV(), seed=0, av_kwargs={"x": 1})


def test_overrides_reach_the_env():
    assert merge_marl.run_episode("S1", "constant-speed", 0, max_cycles=20).trajectory.n_steps == 20
    sc = get_scenario("S1", duration_s=2.0)
    assert merge_marl.run_episode(sc, "constant-speed", 0).trajectory.n_steps == 20


def test_random_family_and_class_policies():
    from merge_marl.policies.constant_speed import ConstantSpeedPolicy

    ep = merge_marl.run_episode("random", ConstantSpeedPolicy, seed=5,
                                av_kwargs={"lateral_speed": 1.0}, duration_s=2.0)
    n_mv = len(ep.trajectory.agents) - 1
    assert n_mv == len(ep.trajectory.headway) >= 2
    assert all(f"terminal_speed_mv_{i}" in ep.metrics for i in range(n_mv))
    assert ep.trajectory.av_policy == "ConstantSpeedPolicy"


def test_omega_override_is_the_recorded_truth():
    ep = merge_marl.run_episode("S1", "constant-speed", 0, mv_kwargs={"omega": 0.15},
                                duration_s=1.0)
    assert ep.trajectory.omega_true.tolist() == [0.15] * 5
    plain = merge_marl.run_episode("S1", "constant-speed", 0, duration_s=1.0).trajectory
    np.testing.assert_array_equal(plain.omega_true, omega_from_headway(plain.headway))
