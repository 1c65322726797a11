"""Forward simulation of the four joint actions: dynamics, behaviours, cost terms."""

from __future__ import annotations

import numpy as np
import pytest

from merge_marl.planning.forward_sim import CostWeights, _arrival_time, simulate_joint
from merge_marl.sim import road


def test_euler_dynamics_and_shapes():
    r = simulate_joint(-60.0, 10.0, 0.0, -75.0, 10.0, 0.0, -40.0, 10.0, steps=30)
    assert r.av_s.shape == (2, 2, 31) and r.c_av().shape == (2, 2)
    assert np.allclose(np.diff(r.av_s, axis=-1), road.TS * r.av_v[..., :-1])
    assert np.allclose(np.diff(r.mv_s, axis=-1), road.TS * r.mv_v[..., :-1])
    assert np.allclose(np.diff(r.av_v, axis=-1), road.TS * r.av_a[..., 1:])
    assert np.all(r.av_a[..., 1:] >= -4 - 1e-9) and np.all(r.av_a[..., 1:] <= 2.5 + 1e-9)


def test_behaviours_order_the_cells():
    r = simulate_joint(-60.0, 10.0, 0.0, -70.0, 10.0, 0.0, steps=30)
    # AV Merge drives faster than AV Yield against the same MV reply
    assert np.all(r.av_v[1, :, -1] > r.av_v[0, :, -1])
    # MV Accelerate ends faster than MV Yield against AV Merge
    assert r.mv_v[1, 1, -1] > r.mv_v[1, 0, -1]
    # AV Merge ignores the MV: identical AV rows whatever the MV does
    assert np.array_equal(r.av_s[1, 0], r.av_s[1, 1])


def test_cost_terms_by_hand():
    r = simulate_joint(-100.0, 12.0, 0.0, -300.0, 12.0, 0.0, v_des=12.0, steps=20)
    # far apart and at the desired speed, free road: the AV-Merge rows cost ~0 and are safe
    assert r.unsafe[1, 1] == 0.0 and r.headway_av[1, 1] == 0.0
    assert r.speed_av[1, 1] == pytest.approx(np.mean((r.av_v[1, 1, 1:] - 12.0) ** 2))
    w = CostWeights()
    assert r.c_av(w)[1, 1] == pytest.approx(w.w_speed * r.speed_av[1, 1]
                                            + w.w_comfort * r.comfort_av[1, 1])
    C1, C0 = r.c_mv(1.0), r.c_mv(0.0)
    assert C1[0, 0] == pytest.approx(r.speed_mv[0, 0] + r.comfort_mv[0, 0]
                                     + w.penalty * r.unsafe[0, 0])
    assert C0[0, 0] == pytest.approx(w.w_headway * r.headway_mv[0, 0] + r.comfort_mv[0, 0]
                                     + w.penalty * r.unsafe[0, 0])
    with pytest.raises(ValueError, match="beta"):
        r.c_mv(1.5)


def test_conflict_is_unsafe():
    # side by side at the merge point, both keep going: (Merge, Accelerate) is unsafe
    r = simulate_joint(-20.0, 10.0, 0.0, -21.0, 10.0, 0.0, steps=30)
    assert r.unsafe[1, 1] == 1.0


def test_arrival_time_interpolation():
    s = np.array([[-2.0, -1.0, 0.5, 2.0]])
    v = np.array([[10.0, 10.0, 15.0, 15.0]])
    t = _arrival_time(s, v, np.array([0.0]))
    assert t[0] == pytest.approx(0.1 + 0.1 * (1.0 / 1.5))
    # already past: negative time; never reached: extrapolated
    assert _arrival_time(s, v, np.array([-3.0]))[0] == pytest.approx(-0.1)
    assert _arrival_time(s, v, np.array([5.0]))[0] == pytest.approx(0.3 + 3.0 / 15.0)


def test_bad_input():
    with pytest.raises(ValueError, match="mv_v"):
        simulate_joint(0.0, 10.0, 0.0, -10.0, np.nan, 0.0)
    with pytest.raises(ValueError, match="leader"):
        simulate_joint(0.0, 10.0, 0.0, -10.0, 10.0, 0.0, leader_s=5.0)


def _numpy_rollout(av_s, av_v, mv_s, mv_v, leader_s, leader_v, v_des, boost, av_hw, mv_hw,
                   margin, mp, steps):
    """The rollout written independently with NumPy over the four cells at once (the first
    release's formulation): the reference of the compiled loop."""
    from merge_marl.games import conflict_point
    from merge_marl.planning.forward_sim import AV_A_MAX, AV_A_MIN
    from merge_marl.sim.idm import IDMParams, idm_acceleration

    L, ts = road.VEHICLE_LENGTH, road.TS
    merge = np.array([[False, False], [True, True]])
    accel = np.array([[False, True], [False, True]])
    v0 = np.stack([np.where(merge, v_des + boost, v_des), np.full((2, 2), v_des),
                   np.where(accel, mp.v0 + boost, mp.v0), np.full((2, 2), mp.v0)])
    av_idm = IDMParams(v0=v_des, a_max=AV_A_MAX, b=2.0, s0=2.0)
    T = np.array([av_hw, av_hw, mv_hw, mv_hw])[:, None, None]
    no_leader = np.array([leader_s is None, False, leader_s is None, False])[:, None, None]
    own, tgt = np.array([0, 0, 1, 1]), np.array([2, 1, 2, 0])
    X, V = np.empty((3, 2, 2)), np.empty((3, 2, 2))
    X[0], X[1], V[0], V[1] = av_s, mv_s, max(av_v, 0.0), max(mv_v, 0.0)
    X[2] = leader_s if leader_s is not None else 1.0e9
    V[2] = leader_v if leader_v is not None else 0.0
    xs, vs = [X[:2].copy()], [V[:2].copy()]
    point = float(conflict_point(float(av_s)))
    for _ in range(steps):
        v = V[own]
        gap = np.where(no_leader, np.inf, X[tgt] - X[own] - L)
        idm = np.concatenate([
            idm_acceleration(v[:2], gap[:2], (v - V[tgt])[:2], T[:2], av_idm, v0=v0[:2]),
            idm_acceleration(v[2:], gap[2:], (v - V[tgt])[2:], T[2:], mp, v0=v0[2:])])
        d = point - X[:2]
        t_arr = np.maximum(d[::-1] / np.maximum(V[1::-1], 0.1) + margin, 0.5)
        law = np.maximum(2.0 * (d - V[:2] * t_arr) / (t_arr * t_arr), idm[[1, 3]])
        virt = np.where(X[1::-1] < X[:2], np.minimum(law, 0.0), idm[[1, 3]])
        ua = np.clip(np.where(merge, idm[0], np.minimum(idm[0], virt[0])), AV_A_MIN, AV_A_MAX)
        um = np.clip(np.where(accel, np.minimum(idm[2], mp.a_max), np.minimum(idm[2], virt[1])),
                     road.A_MIN, road.A_MAX)
        X = X + V * ts
        V = V.copy()
        V[0] = np.maximum(V[0] + ua * ts, 0.0)
        V[1] = np.maximum(V[1] + um * ts, 0.0)
        xs.append(X[:2].copy())
        vs.append(V[:2].copy())
    return np.moveaxis(np.array(xs), 0, -1), np.moveaxis(np.array(vs), 0, -1)


def test_compiled_rollout_equals_a_numpy_rollout_to_the_bit():
    """The compiled loop (one home of the four cells' dynamics) against the same equations
    written with NumPy arrays over the cells, on random states, leaders and MV parameters."""
    from merge_marl.sim.idm import IDMParams

    rng = np.random.default_rng(2026)
    for _ in range(300):
        av_s, mv_s = rng.uniform(-120, 90), rng.uniform(-140, 90)
        leader = (mv_s + rng.uniform(3, 60), rng.uniform(0, 15)) if rng.random() < 0.6 \
            else (None, None)
        mp = IDMParams(v0=rng.uniform(8, 15), s0=rng.uniform(1, 3))
        kw = dict(v_des=rng.uniform(8, 14), boost=rng.uniform(0, 4), av_hw=rng.uniform(0.5, 2),
                  mv_hw=rng.uniform(0.5, 3), margin=rng.uniform(0.5, 2))
        av_v, mv_v = rng.uniform(-1, 16), rng.uniform(0, 16)
        r = simulate_joint(av_s, av_v, 0.0, mv_s, mv_v, 0.0, *leader, v_des=kw["v_des"],
                           boost=kw["boost"], av_headway=kw["av_hw"], mv_params=mp,
                           mv_headway=kw["mv_hw"], yield_margin=kw["margin"])
        S, Vt = _numpy_rollout(av_s, av_v, mv_s, mv_v, *leader, *kw.values(), mp, 30)
        np.testing.assert_array_equal(r.av_s, S[0])
        np.testing.assert_array_equal(r.mv_s, S[1])
        np.testing.assert_array_equal(r.av_v, Vt[0])
        np.testing.assert_array_equal(r.mv_v, Vt[1])
