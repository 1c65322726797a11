"""The MV response lag: the Euler first-order recursion, its bypass in emergencies, validation,
the zero-lag path bit for bit, and the platoon it produces (collision-free, string-stable)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import merge_marl
from merge_marl.sim.driver_bank import OneDriver
from merge_marl.sim.idm import IDMParams, lag_step
from merge_marl.sim.observation import MV_INDEX, MV_OBS_DIM
from merge_marl.sim.scenario import ScenarioError


def _free_obs(v: float) -> np.ndarray:
    o = np.zeros(MV_OBS_DIM)
    o[MV_INDEX["s"]], o[MV_INDEX["v"]] = -500.0, v
    o[MV_INDEX["av_s"]] = -2000.0  # the AV far upstream: never challenging
    return o


def test_step_change_gives_the_euler_first_order_response():
    """Commanded acceleration jumps from 0 to 1 m/s^2: a_k = 1 - (1 - Ts/tau)^k (hand values
    for tau = 0.3 s: 1/3, 5/9, 19/27)."""
    applied = np.zeros((1, 1))
    lagged = np.array([[True]])
    got = []
    for _ in range(3):
        lag_step(applied, np.ones((1, 1)), 0.1 / 0.3, 3.0, lagged)
        got.append(applied[0, 0])
    np.testing.assert_allclose(got, [1 / 3, 5 / 9, 19 / 27], rtol=1e-12)


def test_first_step_and_zero_lag_apply_the_command_as_it_is():
    applied = np.full((1, 2), 7.0)
    lag_step(applied, np.array([[0.4, -0.2]]), 1 / 3, 3.0, np.array([[False, False]]))
    assert applied.tolist() == [[0.4, -0.2]]


def test_emergency_braking_bypasses_the_lag():
    applied = np.array([[0.5, 0.5]])
    lag_step(applied, np.array([[-5.0, -2.0]]), 1 / 3, 3.0, np.array([[True, True]]))
    # -5 < -3: min(0.5 + (-5.5)/3, -5) = -5; -2 is no emergency: 0.5 - 2.5/3
    np.testing.assert_allclose(applied, [[-5.0, 0.5 - 2.5 / 3]], rtol=1e-12)


def test_one_driver_lags_its_free_road_acceleration_and_reset_restarts():
    p = IDMParams(model="v2", reaction_delay=0.0)
    d = OneDriver(p, "game", 1.5, 0.5)
    cmd0 = 1.5 * (1 - (5.0 / 12.0) ** 4)          # IDM free road at 5 m/s
    cmd1 = 1.5 * (1 - (10.0 / 12.0) ** 4)         # ... at 10 m/s
    assert d(_free_obs(5.0))[0] == pytest.approx(cmd0, rel=1e-12)  # first step: the command
    assert d(_free_obs(10.0))[0] == pytest.approx(cmd0 + (cmd1 - cmd0) / 3, rel=1e-12)
    d.reset()
    assert d(_free_obs(10.0))[0] == pytest.approx(cmd1, rel=1e-12)
    instant = OneDriver(IDMParams(model="v2", reaction_delay=0.0, response_lag=0.0), "game",
                        1.5, 0.5)
    instant(_free_obs(5.0))
    assert instant(_free_obs(10.0))[0] == instant.last_command == pytest.approx(cmd1, rel=1e-12)


@pytest.mark.parametrize("value, message", [(0.05, "0 \\(instant response\\) or >= the step"),
                                            (-0.1, "a number of seconds in \\[0, 1.0\\]")])
def test_bad_lag_is_named(value, message):
    with pytest.raises(ScenarioError, match="'response_lag' must be " + message):
        merge_marl.parallel_env("S1", response_lag=value)
    with pytest.raises(ValueError, match="response_lag must be"):
        IDMParams(model="v2", response_lag=value)


#: constant-speed AV + IDM MVs of the first release (S1-S3, random, seeds 0-2), before the lag
FIRST_RELEASE = "553af324fb5d64ce5551e9701920a5b41aa3f0985ce758fd8c0e4161d88d2c49"


def test_zero_lag_reproduces_the_first_release_bit_for_bit():
    h = hashlib.sha256()
    for sc in ("S1", "S2", "S3", "random"):
        for seed in range(3):
            tr = merge_marl.run_episode(sc, "constant-speed", seed, response_lag=0.0,
                                     mv_model="v2").trajectory
            for k in ("s", "v", "a", "y"):
                h.update(np.ascontiguousarray(getattr(tr, k)).tobytes())
    assert h.hexdigest() == FIRST_RELEASE


def test_the_lag_changes_the_traffic_and_both_envs_agree():
    act = np.array([0.8, 0.0], dtype=np.float32)
    single, vec = merge_marl.av_env("S3"), merge_marl.vector_env(1, "S3")
    instant = merge_marl.av_env("S3", response_lag=0.0)
    for e in (single, instant):
        e.reset(seed=4)
    vec.reset(seed=4)
    a = np.stack([single.step(act)[0] for _ in range(120)])
    b = np.stack([vec.step(act[None])[0][0] for _ in range(120)])
    c = np.stack([instant.step(act)[0] for _ in range(120)])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


class _Parked:
    """An AV that brakes to a stop where it starts (far upstream): the MVs drive alone."""

    role = "av"

    def reset(self, agent: str, seed: int | None) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([-6.0, 0.0], dtype=np.float32)


def test_platoon_alone_is_collision_free_in_the_random_family():
    for seed in range(500, 600):
        ep = merge_marl.run_episode("random", _Parked(), seed, av_distance_range=(1500.0, 1500.0))
        assert not ep.metrics["collision"], f"seed {seed}"


def _equilibrium_platoon(headways: list[float], v: float = 10.0) -> dict:
    """A platoon at IDM equilibrium at speed ``v``: gap ``(s0 + v T) / sqrt(1 - (v/v0)^4)``."""
    p = IDMParams(model="v2")
    d = [60.0]
    for T in reversed(headways[:-1]):
        d.insert(0, d[0] + 5.0 + (p.s0 + v * T) / np.sqrt(1.0 - (v / p.v0) ** 4))
    n = len(headways)
    return {"name": "platoon", "mv_distances": d, "mv_speeds": [v] * n,
            "mv_headway_mean": headways, "mv_headway_std": [0.0] * n, "av_distance": 1500.0,
            "av_speed": 0.0, "duration_s": 40.0}


@pytest.mark.parametrize("headways", [[2.0, 2.0, 1.0, 1.0, 2.0], [1.0] * 5, [3.0] * 5])
def test_string_stable_after_a_leader_speed_disturbance(headways):
    """The leader holds 10 m/s, brakes at -2 m/s^2 for 2 s and recovers at +1 for 4 s; every
    follower's peak |v - 10| is no larger than its leader's (Table II headways, lag on)."""
    from merge_marl.policies.idm import IDMPolicy

    env = merge_marl.parallel_env(_equilibrium_platoon(headways), max_cycles=400)
    obs, _ = env.reset(seed=0)
    lead = env.agents[-1]
    drivers = {a: IDMPolicy(headway=float(h)) for a, h in
               zip(env.agents[1:-1], env.instance.headway, strict=False)}
    for a, d in drivers.items():
        d.reset(a, 0)
    peak = np.zeros(len(headways))
    for k in range(400):
        t = k * 0.1
        acts = {a: d.act(obs[a]) for a, d in drivers.items()}
        acts[lead] = np.array([-2.0 if 5 <= t < 7 else (1.0 if 7 <= t < 11 else 0.0)],
                              dtype=np.float32)
        acts["av_0"] = np.array([-6.0, 0.0], dtype=np.float32)
        obs, *_ = env.step(acts)
        peak = np.maximum(peak, np.abs(env.world.v[0, 1:] - 10.0))
        if not env.agents:
            break
    assert peak[-1] == pytest.approx(4.0)  # the disturbance itself
    assert np.all(np.diff(peak[::-1]) <= 1e-9), peak[::-1]


def _challenged_obs(av_s: float) -> np.ndarray:
    """An MV at -50 m, 10 m/s, no leader, challenged by a signalling AV at ``av_s`` (10 m/s)."""
    o = np.zeros(MV_OBS_DIM)
    o[MV_INDEX["s"]], o[MV_INDEX["v"]] = -50.0, 10.0
    o[MV_INDEX["av_s"]], o[MV_INDEX["av_v"]], o[MV_INDEX["av_signal"]] = av_s, 10.0, 1.0
    return o


def test_decision_hysteresis_holds_a_decision_for_the_reaction_time():
    """Gap rule, T = 1.5 s: the AV 25 m ahead (bumper gap 20 m >= 2 + 10 * 1.5) gets a Yield,
    15 m ahead an Accelerate. Alternating every step, the lagged driver changes its mind only
    after holding a decision 5 steps (0.5 s); the instant driver follows every step."""
    yield_obs, accel_obs = _challenged_obs(-25.0), _challenged_obs(-35.0)
    lagged = OneDriver(IDMParams(model="v2", reaction_delay=0.5), "gap", 1.5, 0.5)
    instant = OneDriver(IDMParams(model="v2", response_lag=0.0), "gap", 1.5, 0.5)
    seq = [yield_obs] + [accel_obs, yield_obs] * 6
    got = [lagged(o)[2] for o in seq]
    assert got[:5] == [True] * 5 and got[5] is False  # held 5 steps (0.5 s), then changed
    assert [instant(o)[2] for o in seq] == [i % 2 == 0 for i in range(len(seq))]
