"""The shared longitudinal MPC: bounds, jerk, gaps, fallback, built once, optimal vs SciPy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from merge_marl.planning.mpc import (
    FALLBACK_DECEL,
    J_MAX,
    U_MAX,
    U_MIN,
    LongitudinalMPC,
    constant_acceleration_prediction,
    jerk_feasible_range,
    rollout,
)
from merge_marl.sim import road
from merge_marl.sim.world import World

TOL = 1e-5
GAP0 = road.VEHICLE_LENGTH + 2.0  # L + s0


@pytest.fixture(scope="module")
def mpc() -> LongitudinalMPC:
    return LongitudinalMPC()


def check_trajectory(m: LongitudinalMPC, r, s, v, a_prev) -> None:
    """Every hard bound and the jerk limit, read off the returned trajectory."""
    assert r.u.shape == (m.horizon,) and r.p.shape == r.v.shape == (m.horizon + 1,)
    assert r.p[0] == pytest.approx(s) and r.v[0] == pytest.approx(max(v, 0.0))
    assert np.all(r.u >= U_MIN - TOL) and np.all(r.u <= U_MAX + TOL)
    du = np.diff(np.concatenate(([np.clip(a_prev, U_MIN, U_MAX)], r.u)))
    assert np.all(np.abs(du) <= J_MAX * road.TS + TOL)
    assert np.all(r.v >= -TOL) and np.all(r.v <= max(m.v_max, v) + TOL)
    # dynamics: the simulator's forward Euler
    assert np.allclose(np.diff(r.p), road.TS * r.v[:-1], atol=1e-8)
    assert np.allclose(np.diff(r.v), road.TS * r.u, atol=1e-8)
    assert r.accel == pytest.approx(r.u[0])


def test_built_once_dpp_and_same_problem():
    mpc = LongitudinalMPC(backend="cvxpy")
    problem = mpc.problem
    assert problem.is_dpp()
    built = mpc.problems_built
    for k in range(5):
        mpc.solve(-50.0 + k, 10.0, 0.0, 12.0, "merge" if k % 2 else "yield",
                  *constant_acceleration_prediction(-70.0, 11.0, 0.0, mpc.horizon))
    assert mpc.problem is problem
    assert mpc.problems_built == built == 1


def test_random_feasible_states_meet_bounds_and_gaps(mpc):
    rng = np.random.default_rng(0)
    for _ in range(40):
        s = rng.uniform(-80, 40)
        v = rng.uniform(2, 16)
        a_prev = rng.uniform(-3, 2.5)
        v_ref = rng.uniform(5, 15)
        branch = ("merge", "yield")[rng.integers(2)]
        # feasible by construction: the MV well behind (merge) or well ahead (yield)
        offset = -rng.uniform(20, 60) if branch == "merge" else rng.uniform(20, 50)
        opp = constant_acceleration_prediction(s + offset, v + rng.uniform(-3, 0.5),
                                               rng.uniform(-0.5, 0.5), mpc.horizon)
        r = mpc.solve(s, v, a_prev, v_ref, branch, *opp)
        assert r.ok, (s, v, a_prev, v_ref, branch, r.status)
        check_trajectory(mpc, r, s, v, a_prev)
        ps, vs = opp[0][1:], opp[1][1:]
        # every soft row (gap, hold line) holds up to the reported slack
        a, b, c = mpc.soft_rows(s, v, branch, *opp)
        assert np.all(a * r.p[1:] + b * r.v[1:] + r.max_slack >= c - TOL)
        if branch == "merge":  # the merge row, written out
            zone = ps >= -mpc.zone if s < 0 else (ps >= -mpc.zone) & (ps <= s + v * 0.1 *
                                                                      np.arange(1, 31))
            slack = r.p[1:] - ps - (GAP0 + mpc.time_headway * vs)
            assert np.all(slack[zone] >= -r.max_slack - TOL)
        assert r.max_slack <= mpc.eps_max + TOL


def test_gap_holds_exactly_when_reachable(mpc):
    # AV 30 m ahead of an equally fast MV: the merge gap is easy, no slack is used
    opp = constant_acceleration_prediction(-40.0, 10.0, 0.0, mpc.horizon)
    r = mpc.solve(-10.0, 10.0, 0.0, 10.0, "merge", *opp)
    assert r.ok and r.max_slack < 1e-4
    need = GAP0 + mpc.time_headway * opp[1][1:]
    assert np.all(r.p[1:] - opp[0][1:] >= need - TOL)
    # yield with the MV ahead and past the merge point; the AV upstream holds behind the line
    opp = constant_acceleration_prediction(5.0, 12.0, 0.0, mpc.horizon)
    r = mpc.solve(-40.0, 10.0, 0.0, 12.0, "yield", *opp)
    assert r.ok and r.max_slack < 1e-4
    assert np.all(opp[0][1:] - r.p[1:] >= GAP0 + mpc.time_headway * r.v[1:] - TOL)


def test_yield_hold_line_and_leader(mpc):
    # MV will not reach the merge point within the horizon: the AV must stay at p <= 0
    opp = constant_acceleration_prediction(-60.0, 5.0, 0.0, mpc.horizon)
    r = mpc.solve(-40.0, 8.0, 0.0, 12.0, "yield", *opp)
    assert r.ok
    assert np.all(r.p <= r.max_slack + TOL)
    assert r.p[-1] > -40.0 + 5.0  # it still advances toward the line
    # a slow leader caps the AV
    lead = constant_acceleration_prediction(0.0, 6.0, 0.0, mpc.horizon)
    r = mpc.solve(-20.0, 10.0, 0.0, 12.0, "merge", leader_s=lead[0], leader_v=lead[1])
    assert r.ok
    assert np.all(lead[0][1:] - r.p[1:] >= GAP0 + mpc.time_headway * r.v[1:] - r.max_slack
                  - TOL)
    assert r.u[0] < 0


def test_unreachable_gap_is_a_rejected_branch_not_a_solver_failure():
    m = LongitudinalMPC()
    # the MV is 20 m ahead and in the conflict zone now: "merge" cannot open a gap in 0.1 s
    opp = constant_acceleration_prediction(-5.0, 10.0, 0.0, m.horizon)
    r = m.solve(-25.0, 10.0, 0.5, 12.0, "merge", *opp)
    assert not r.ok and r.status == "gap_infeasible" and r.max_slack > m.eps_max
    assert m.branch_rejections == 1 and m.solver_failures == 0
    assert math.isinf(r.cost) and np.all(np.isnan(r.u))
    # comfortable braking, reached within the jerk limit from +0.5 m/s^2
    assert r.accel == pytest.approx(0.5 - J_MAX * road.TS)
    assert m.fallback(-1.9) == pytest.approx(FALLBACK_DECEL)
    # the same instance keeps working afterwards
    assert m.solve(-25.0, 10.0, 0.5, 12.0, "yield", *opp).ok
    assert m.branch_rejections == 1 and m.solver_failures == 0


def test_solver_failure_returns_the_fallback_and_counts():
    # one interior-point iteration cannot reach optimality: a real non-optimal status
    m = LongitudinalMPC(solver_options={"max_iter": 1})
    opp = constant_acceleration_prediction(-40.0, 10.0, 0.0, m.horizon)
    r = m.solve(-10.0, 10.0, 0.5, 12.0, "merge", *opp)
    assert not r.ok and r.status not in ("optimal", "gap_infeasible")
    assert m.solver_failures == 1 and m.branch_rejections == 0
    assert math.isinf(r.cost) and r.accel == pytest.approx(0.5 - J_MAX * road.TS)


# Each case below was infeasible (a solver failure, the fallback) before the cause was fixed.
def test_braking_at_the_bound_near_standstill_is_feasible(mpc):
    # -4 m/s^2 at 0.1 m/s: the jerk limit cannot ramp the braking off before v < 0 (the
    # simulator floors v at 0); the last acceleration is clipped into jerk_feasible_range
    lo, hi = jerk_feasible_range(0.1, 20.0, 30)
    assert -4.0 < lo < -0.3 and hi >= U_MAX
    r = mpc.solve(-20.0, 0.1, -4.0, 12.0, "merge")
    assert r.ok, r.status
    assert r.u[0] >= lo - J_MAX * road.TS - TOL and np.all(r.v >= -TOL)


def test_full_throttle_at_the_speed_cap_is_feasible(mpc):
    r = mpc.solve(-60.0, 20.0, 2.5, 25.0, "merge")
    assert r.ok, r.status
    assert np.all(r.v <= 20.0 + TOL)


def test_jerk_feasible_range_is_exact():
    # ramping off from lo at the jerk limit touches v = 0 and never goes below (hand check
    # of the closed form against the forward recursion)
    v0, ts = 0.3, road.TS
    lo, _ = jerk_feasible_range(v0, 20.0, 30)
    for a, ok in ((lo, True), (lo - 1e-3, False)):
        u = np.minimum(a + J_MAX * ts * np.arange(1, 31), 0.0)
        assert (np.min(v0 + ts * np.cumsum(u)) >= -1e-12) == ok


def test_waiting_at_the_merge_point_for_a_leader_is_feasible(mpc):
    # stopped 0.66 m before the merge point, the leader crossing it: hold until the leader is a
    # gap past the merge point, then follow (the gap row at the crossing asked for -7 m)
    lead = constant_acceleration_prediction(-18.0, 7.0, 0.0, mpc.horizon)
    r = mpc.solve(-0.66, 0.0, 0.0, 12.0, "merge", leader_s=lead[0], leader_v=lead[1])
    assert r.ok and r.max_slack < 0.05  # the quadratic penalty's trade-off, not a blocked row
    past = lead[0][1:] >= GAP0
    assert np.all(r.p[1:][~past] <= r.max_slack + TOL)
    assert np.all(lead[0][1:][past] - r.p[1:][past] >= GAP0 + r.v[1:][past] - r.max_slack - TOL)


def test_yield_too_late_to_stop_is_rejected_not_failed():
    # 1 m before the merge point at 11 m/s, the MV 38 m upstream: the AV cannot stop at the
    # line (the hold line needs ~15 m): a rejected branch, the planner takes the other one
    m = LongitudinalMPC()
    opp = constant_acceleration_prediction(-38.6, 10.4, 0.0, m.horizon)
    r = m.solve(-1.06, 10.97, 0.9, 12.0, "yield", *opp)
    assert r.status == "gap_infeasible" and m.solver_failures == 0
    assert m.solve(-1.06, 10.97, 0.9, 12.0, "merge", *opp).ok


def test_unconstrained_optimum_is_cruise(mpc):
    r = mpc.solve(-100.0, 10.0, 0.0, 10.0, "merge")
    assert r.ok and np.allclose(r.u, 0.0, atol=1e-6) and r.cost == pytest.approx(0.0, abs=1e-4)


def test_optimal_value_matches_scipy():
    """Independent check: SLSQP on the same QP (small horizon) reaches the same optimum."""
    m = LongitudinalMPC(horizon=8)
    s, v, a_prev, v_ref = -30.0, 9.0, 0.2, 13.0
    lead = constant_acceleration_prediction(-12.0, 8.0, 0.0, 8)
    r = m.solve(s, v, a_prev, v_ref, "merge", leader_s=lead[0], leader_v=lead[1])
    assert r.ok
    th, ts = m.time_headway, road.TS

    def parts(x):
        u, eps = x[:8], x[8:]
        p, vv = rollout(s, v, u)
        return u, eps, p[1:], vv[1:]

    def cost(x):
        u, eps, _, vv = parts(x)
        du = np.diff(np.concatenate(([a_prev], u)))
        return np.sum((vv - v_ref) ** 2) + np.sum(u ** 2) + 5 * np.sum(du ** 2) + 1e4 * np.sum(
            eps ** 2)

    def ineq(x):
        u, eps, p, vv = parts(x)
        du = np.diff(np.concatenate(([a_prev], u)))
        return np.concatenate([u - U_MIN, U_MAX - u, J_MAX * ts - du, J_MAX * ts + du, vv,
                               m.v_max - vv, eps,
                               lead[0][1:] - p - GAP0 - th * vv + eps])

    res = minimize(cost, np.zeros(16), constraints=[{"type": "ineq", "fun": ineq}],
                   method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
    assert res.success
    assert r.cost == pytest.approx(res.fun, rel=1e-4, abs=1e-6)
    assert np.allclose(r.u, res.x[:8], atol=1e-3)


def test_rollout_matches_world():
    u = np.array([1.0, 0.5, -1.0, -2.0, 0.0])
    p, v = rollout(-20.0, 8.0, u)
    from merge_marl.sim.scenario import get_scenario
    inst = get_scenario("S1").sample(np.random.default_rng(0))
    w = World.from_instances([inst])
    w.s[0, 0], w.v[0, 0] = -20.0, 8.0
    for k, uk in enumerate(u):
        acc = np.zeros((1, w.n_slots))
        acc[0, 0] = uk
        w.step(acc, np.zeros(1))
        assert w.s[0, 0] == pytest.approx(p[k + 1]) and w.v[0, 0] == pytest.approx(v[k + 1])


def test_deterministic(mpc):
    opp = constant_acceleration_prediction(-50.0, 11.0, 0.3, mpc.horizon)
    r1 = mpc.solve(-45.0, 10.0, 0.1, 12.0, "yield", *opp)
    r2 = mpc.solve(-45.0, 10.0, 0.1, 12.0, "yield", *opp)
    assert np.array_equal(r1.u, r2.u) and r1.cost == r2.cost


def test_bad_input_names_the_problem(mpc):
    with pytest.raises(ValueError, match="branch"):
        mpc.solve(0.0, 10.0, 0.0, 10.0, "overtake")
    with pytest.raises(ValueError, match="opp_s"):
        mpc.solve(0.0, 10.0, 0.0, 10.0, "merge", np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="v must be finite"):
        mpc.solve(0.0, float("nan"), 0.0, 10.0)
    with pytest.raises(ValueError, match="leader"):
        mpc.solve(0.0, 10.0, 0.0, 10.0, leader_s=np.zeros(31))
    with pytest.raises(ValueError, match="horizon"):
        LongitudinalMPC(horizon=1)
    with pytest.raises(ValueError, match="rho"):
        LongitudinalMPC(rho=-1.0)


def test_decaying_prediction():
    s, v = constant_acceleration_prediction(0.0, 10.0, 1.0, 20, decay_time=1.0)
    # a(t) = 1 - t for t < 1 s, then 0: speed gain = sum_k (1 - 0.1 k) * 0.1 for k = 0..9
    assert v[-1] == pytest.approx(10.0 + sum((1 - 0.1 * k) * 0.1 for k in range(10)))
    assert np.allclose(np.diff(s), 0.1 * v[:-1])


def random_instances(rng, horizon: int, leaders: bool, n: int = 60):
    """``n`` random MPC inputs ``(args, kwargs)``: states, branches and opponent predictions
    that give slack-free, slack-using and rejected plans; half with a leader if ``leaders``."""
    for _ in range(n):
        s, v = rng.uniform(-60, 40), rng.uniform(0, 16)
        a_prev, v_ref = rng.uniform(-4, 2.5), rng.uniform(4, 15)
        branch = ("merge", "yield")[rng.integers(2)]
        opp = constant_acceleration_prediction(s + rng.uniform(-50, 40), rng.uniform(0, 15),
                                               rng.uniform(-2, 1.5), horizon)
        kw = {}
        if leaders:
            lead = constant_acceleration_prediction(s + rng.uniform(5, 60), rng.uniform(0, 15),
                                                    rng.uniform(-1, 1), horizon)
            if rng.random() < 0.5:
                kw = {"leader_s": lead[0], "leader_v": lead[1]}
        yield (s, v, a_prev, v_ref, branch, *opp), kw


TIGHT = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "tol_ktratio": 1e-9,
         "iterative_refinement_enable": True}


def test_direct_clarabel_equals_the_cvxpy_reference_on_random_instances():
    """The hot path (Clarabel's own data) and the readable CVXPY formulation are the same QP:
    the same controls and slacks to 1e-6, the same status, on random states with slack-free,
    slack-using and rejected branches (solved to tight tolerances, so the comparison measures
    the formulations, not the stopping rule)."""
    direct = LongitudinalMPC(solver_options=TIGHT)
    ref = LongitudinalMPC(backend="cvxpy", solver_options=TIGHT)
    assert direct.backend == "clarabel" and ref.backend == "cvxpy"
    statuses = set()
    for args, kw in random_instances(np.random.default_rng(7), direct.horizon, leaders=True):
        a, b = direct.solve(*args, **kw), ref.solve(*args, **kw)
        assert a.status == b.status and a.ok == b.ok
        statuses.add(a.status)
        assert a.max_slack == pytest.approx(b.max_slack, abs=1e-6)
        if a.ok:
            assert np.max(np.abs(a.u - b.u)) <= 1e-6
            assert a.cost == pytest.approx(b.cost, rel=1e-6, abs=1e-6)
    assert statuses == {"optimal", "gap_infeasible"}  # both outcomes were compared
    assert direct.solver_failures == ref.solver_failures == 0


def test_hot_path_settings_are_accurate_enough(mpc):
    """The default direct solver (iterative refinement off, for speed) against the CVXPY
    reference at tight tolerances: controls within 1e-4 m/s^2 (the actuator does not resolve
    less), the same decision whenever the slack is not within 1e-3 m of the 2 m bound."""
    ref = LongitudinalMPC(backend="cvxpy", solver_options=TIGHT)
    compared = 0
    for args, kw in random_instances(np.random.default_rng(11), mpc.horizon, leaders=False):
        a, b = mpc.solve(*args, **kw), ref.solve(*args, **kw)
        assert a.status in ("optimal", "gap_infeasible")
        if abs(b.max_slack - mpc.eps_max) > 1e-3:
            assert a.ok == b.ok
        if a.ok and b.ok:
            assert np.max(np.abs(a.u - b.u)) <= 1e-4
            compared += 1
    assert compared > 20


def test_hot_path_stopping_short_is_solved_again_with_refinement():
    # a yield QP from the soak (SE-MPC, random seed 3390) on which Clarabel without iterative
    # refinement stopped at "almost solved", a solver failure before the retry
    from pathlib import Path

    z = np.load(Path(__file__).parent / "data" / "mpc_almost_solved.npz")
    m = LongitudinalMPC()
    r = m.solve(float(z["s"]), float(z["v"]), float(z["a_prev"]), float(z["v_ref"]),
                str(z["branch"]), z["opp_s"], z["opp_v"], z["leader_s"], z["leader_v"])
    assert m._qp.retries == 1  # the hot path did stop short
    assert r.status in ("optimal", "gap_infeasible") and m.solver_failures == 0
    ref = LongitudinalMPC(backend="cvxpy", solver_options=TIGHT)
    b = ref.solve(float(z["s"]), float(z["v"]), float(z["a_prev"]), float(z["v_ref"]),
                  str(z["branch"]), z["opp_s"], z["opp_v"], z["leader_s"], z["leader_v"])
    assert r.status == b.status


def test_both_backends_are_built_once(mpc):
    ref = LongitudinalMPC(backend="cvxpy")
    assert ref.problem.is_dpp() and ref.problems_built == 1
    for k in range(4):
        mpc.solve(-30.0 + k, 9.0, 0.0, 12.0, ("merge", "yield")[k % 2])
    assert mpc.problems_built == 1
    with pytest.raises(ValueError, match="backend"):
        LongitudinalMPC(backend="osqp")
    with pytest.raises(ValueError, match="Clarabel setting"):
        LongitudinalMPC(solver_options={"no_such_setting": 1})
