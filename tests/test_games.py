"""The 2x2 merging game: payoffs (worked example), replicator dynamics, ESS, ess_interval."""

from __future__ import annotations

import math

import game_oracles as oracles
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numba import njit
from scipy.integrate import solve_ivp

from merge_marl import games

# ----------------------------------------------------------------------------- payoffs


def test_worked_example_of_design_section_7():
    t_av, t_mv = games.arrival_times(110, 10, 121.6, 10)
    np.testing.assert_allclose(t_av, [13.66, 10.66])
    np.testing.assert_allclose(t_mv, [12.5, 9.5])
    U, V = games.payoff_matrices(110, 10, 121.6, 10, 0.5, 0.25)
    np.testing.assert_allclose(U, [[-7.1993, -6.8706], [-5.3318, -5.9811]], atol=1e-4)
    np.testing.assert_allclose(V, [[-3.4550, -2.6356], [-3.1264, -3.2849]], atol=1e-4)
    assert games.ess(U, V) == [(0, 1)]
    assert games.solve_game(U, V) == (0.0, 1.0, "(0, 1)")
    assert games.mv_yield_threshold(110, 10, 121.6, 10) == pytest.approx(0.2974, abs=1e-4)


def test_corner_eigenvalues_hand_computed():
    # Prisoner's-dilemma-like: Merge dominates for the AV, Accelerate for the MV.
    U = np.array([[1.0, 0.0], [3.0, 2.0]])
    V = np.array([[1.0, 3.0], [0.0, 2.0]])
    lam = oracles.corner_eigenvalues(U, V)
    # (p, q) = (0, 0): lambda1 = U01 - U11 = -2, lambda2 = V10 - V11 = -2
    np.testing.assert_allclose(lam[0], [-2.0, -2.0])
    # (0, 1): lambda1 = U00 - U10 = -2, lambda2 = -(V10 - V11) = 2
    np.testing.assert_allclose(lam[1], [-2.0, 2.0])
    # (1, 0): lambda1 = -(U01 - U11) = 2, lambda2 = V00 - V01 = -2
    np.testing.assert_allclose(lam[2], [2.0, -2.0])
    np.testing.assert_allclose(lam[3], [2.0, 2.0])
    assert games.ess(U, V) == [(0, 0)]


def test_eigenvalues_match_finite_difference_jacobian():
    rng = np.random.default_rng(3)
    U, V = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    lam = oracles.corner_eigenvalues(U, V)
    h = 1e-6
    for k, (p, q) in enumerate(games.CORNERS):
        sp = -1 if p == 1 else 1  # step into the unit square
        sq = -1 if q == 1 else 1
        f0 = np.array(oracles.replicator_rhs(p, q, U, V))
        fp = np.array(oracles.replicator_rhs(p + sp * h, q, U, V))
        fq = np.array(oracles.replicator_rhs(p, q + sq * h, U, V))
        jac = np.column_stack([(fp - f0) / (sp * h), (fq - f0) / (sq * h)])
        np.testing.assert_allclose(np.diag(jac), lam[k], atol=1e-5)
        np.testing.assert_allclose([jac[0, 1], jac[1, 0]], 0.0, atol=1e-5)


def test_bad_input_raises():
    with pytest.raises(ValueError, match="2, 2"):
        games.ess(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        games.ess([[np.nan, 0], [0, 0]], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="one game"):
        games.ess(np.zeros((4, 2, 2)), np.zeros((4, 2, 2)))
    with pytest.raises(ValueError, match="corner"):
        oracles.ess_interval(110, 10, 121.6, 10, 0.5, (2, 0))
    with pytest.raises(ValueError, match="interior"):
        oracles.time_averaged_orbit(np.eye(2), -np.eye(2), 0.0, 0.5)


# ----------------------------------------------------------------------------- ESS vs strict NE


def strict_nash_corners(U: np.ndarray, V: np.ndarray) -> list[tuple[int, int]]:
    """Independent oracle: pure strict Nash equilibria by enumeration, as (p, q) corners."""
    out = []
    for p, q in games.CORNERS:
        i, j = (0 if p == 1 else 1), (0 if q == 1 else 1)  # p = P(AV Yield) -> row 0
        if U[i, j] > U[1 - i, j] and V[i, j] > V[i, 1 - j]:
            out.append((p, q))
    return out


payoff = st.integers(-9, 9).map(float)
game = st.tuples(*[payoff] * 8).map(
    lambda x: (np.array(x[:4]).reshape(2, 2), np.array(x[4:]).reshape(2, 2)))


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game)
def test_ess_iff_strict_nash(g):
    U, V = g
    assert games.ess(U, V) == strict_nash_corners(U, V)


def generic(U: np.ndarray, V: np.ndarray) -> bool:
    """No payoff tie between a player's two replies (every corner eigenvalue is nonzero)."""
    return bool(np.all(U[0] != U[1]) and np.all(V[:, 0] != V[:, 1]))


def _logodds_rhs(U, V, z):
    """The replicator dynamics in log-odds ``z = (logit p, logit q)``: dz/dt = the payoff
    advantages (written out independently of oracles.payoff_advantages)."""
    p, q = 1.0 / (1.0 + math.exp(-z[0])), 1.0 / (1.0 + math.exp(-z[1]))
    e_av1, e_av2 = q * U[0, 0] + (1 - q) * U[0, 1], q * U[1, 0] + (1 - q) * U[1, 1]
    e_mv1, e_mv2 = p * V[0, 0] + (1 - p) * V[1, 0], p * V[0, 1] + (1 - p) * V[1, 1]
    return np.array([e_av1 - e_av2, e_mv1 - e_mv2])


_rhs_compiled = njit(cache=True)(_logodds_rhs)


@njit(cache=True)
def _rk4_orbit(U, V, z0, t_end, dt, n_out):
    """Classical RK4 with step ``dt`` from ``z0``; the states at ``n_out`` equally spaced
    steps over ``[t_end / 2, t_end]`` (columns), as solve_ivp's ``t_eval`` would give."""
    out = np.empty((2, n_out))
    steps = round(t_end / dt)
    first = steps // 2
    z = z0.copy()
    k_out = 0
    for k in range(steps + 1):
        if k_out < n_out and k == first + (k_out * (steps - first)) // (n_out - 1):
            out[:, k_out] = z
            k_out += 1
        if k == steps:
            break
        a = _rhs_compiled(U, V, z)
        b = _rhs_compiled(U, V, z + 0.5 * dt * a)
        c = _rhs_compiled(U, V, z + 0.5 * dt * b)
        d = _rhs_compiled(U, V, z + dt * c)
        z = z + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
    return out


def logodds_orbit(U, V, p0, q0, t_end, n_out=201):
    """The orbit in log-odds from ``(p0, q0)``, sampled over ``[t_end / 2, t_end]``: compiled
    fixed-step RK4 (dt = 0.015 s: 10 steps between samples; checked against SciPy's adaptive
    solve_ivp below)."""
    z0 = np.array([np.log(p0 / (1 - p0)), np.log(q0 / (1 - q0))])
    return _rk4_orbit(np.asarray(U, float), np.asarray(V, float), z0, float(t_end), 0.015,
                      n_out)


def test_compiled_orbit_agrees_with_scipys_adaptive_integrator():
    rng = np.random.default_rng(7)
    for _ in range(4):
        U, V = rng.uniform(-5, 5, (2, 2)), rng.uniform(-5, 5, (2, 2))
        z0 = [np.log(0.3137 / 0.6863), np.log(0.6421 / 0.3579)]
        ref = solve_ivp(lambda _t, z, U=U, V=V: _logodds_rhs(U, V, z), (0, 60.0), z0,
                        t_eval=np.linspace(30.0, 60.0, 201), rtol=1e-9, atol=1e-11).y
        np.testing.assert_allclose(logodds_orbit(U, V, 0.3137, 0.6421, 60.0), ref,
                                   rtol=1e-5, atol=1e-5)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.filter_too_much])
@given(game.filter(lambda g: generic(*g)))
def test_ess_matches_replicator_ode_in_log_odds(g):
    U, V = g
    found = games.ess(U, V)
    for p0, q0 in ((0.3137, 0.6421), (0.7713, 0.2279)):
        z = logodds_orbit(U, V, p0, q0, t_end=60.0)
        near_corner = np.minimum(np.abs(z[0]), np.abs(z[1])) > 8.0  # p, q within 3e-4 of 0/1
        if found:
            assert near_corner[-1], "orbit did not reach a corner although an ESS exists"
            corner = (int(z[0, -1] > 0), int(z[1, -1] > 0))
            assert corner in found
        else:  # closed orbit around the interior rest point: keeps coming back inside
            assert not near_corner.all()


# games without an ESS are a minority of random games: the filter is meant to reject most
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(game.filter(lambda g: generic(*g) and not games.ess(*g)))
def test_time_average_of_orbit_is_interior_rest_point(g):
    U, V = g
    rest = games.interior_rest_point(U, V)
    assert rest is not None  # a generic 2x2 game without ESS is cyclic
    avg = oracles.time_averaged_orbit(U, V, 0.3137, 0.6421, t_end=200.0)
    np.testing.assert_allclose(avg, rest, atol=0.03)
    p, q, label = games.solve_game(U, V)
    assert label == "none" and (p, q) == rest


def test_interior_rest_point_hand_computed():
    U = np.array([[3.0, 0.0], [1.0, 2.0]])
    V = np.array([[0.0, 2.0], [3.0, -1.0]])
    # AV indifferent: 3q = q + 2(1-q) -> q = 1/2; MV: 0p + 3(1-p) = 2p - (1-p) -> p = 2/3
    assert games.interior_rest_point(U, V) == pytest.approx((2 / 3, 0.5))


# ----------------------------------------------------------------------------- ess_interval

states = st.tuples(st.floats(5, 150), st.floats(3, 15), st.floats(5, 180), st.floats(3, 15),
                   st.floats(0.05, 0.95))


@settings(max_examples=300, deadline=None)
@given(states, st.sampled_from(games.CORNERS))
def test_ess_holds_just_inside_and_fails_just_outside_the_interval(state, corner):
    """:func:`games.ess` (the package) at the edges of the interval the oracle derives."""
    d_av, v_av, d_mv, v_mv, w_av = state
    lo, hi = oracles.ess_interval(d_av, v_av, d_mv, v_mv, w_av, corner)

    def is_ess(w: float) -> bool:
        return corner in games.ess(*games.payoff_matrices(d_av, v_av, d_mv, v_mv, w_av, w))

    if np.isnan(lo):
        for w in (0.0, 0.25, 0.5, 0.75, 1.0):
            assert not is_ess(w)
        return
    for edge, inward in ((lo, 1.0), (hi, -1.0)):
        if np.isfinite(edge):
            eps = 1e-7 * max(1.0, abs(edge))
            assert is_ess(edge + inward * eps)
            assert not is_ess(edge - inward * eps)
    assert np.isfinite(lo) or np.isfinite(hi) or is_ess(0.5)


def test_yield_threshold_is_the_ess_interval_edge_in_the_worked_example():
    """The package's closed form (:func:`games.mv_yield_threshold`) is the finite edge of the
    ESS intervals of the corners (0, 1) and (0, 0) that the oracle derives from the replicator
    eigenvalues, and the spec's worked-example value 0.2974 (docs/spec.md section 7)."""
    thr = games.mv_yield_threshold(110.0, 10.0, 121.6, 10.0)
    assert thr == pytest.approx(0.29738, abs=1e-5)
    lo, hi = oracles.ess_interval(110, 10, 121.6, 10, 0.5, (0, 1))
    assert lo == -np.inf and hi == pytest.approx(thr, rel=1e-12)
    lo, hi = oracles.ess_interval(110, 10, 121.6, 10, 0.5, (0, 0))
    assert lo == pytest.approx(thr, rel=1e-12) and hi == np.inf
    assert np.isnan(oracles.ess_interval(110, 10, 121.6, 10, 0.5, (1, 1))[0])
    assert games.ess(*games.payoff_matrices(110, 10, 121.6, 10, 0.5, thr - 1e-6)) == [(0, 1)]
    assert games.ess(*games.payoff_matrices(110, 10, 121.6, 10, 0.5, thr + 1e-6)) == [(0, 0)]


def test_one_game_paths_equal_the_batched_paths():
    """The scalar shortcuts (one game, no arrays) give the batched results to the bit."""
    rng = np.random.default_rng(7)
    n = 500
    d_av, v_av = rng.uniform(-5, 150, n), rng.uniform(0, 15, n)
    d_mv, v_mv = rng.uniform(-20, 200, n), rng.uniform(0, 15, n)
    t_lead = np.where(rng.uniform(size=n) < 0.5, -np.inf, rng.uniform(0, 20, n))
    batch = games.mv_yield_threshold(d_av, v_av, d_mv, v_mv, 1.5, 0.5, t_lead)
    one = [games.mv_yield_threshold(float(d_av[i]), float(v_av[i]), float(d_mv[i]),
                                    float(v_mv[i]), 1.5, 0.5, float(t_lead[i])) for i in range(n)]
    assert np.array_equal(batch, np.array(one), equal_nan=True)
    U, V = games.payoff_matrices(d_av, v_av, d_mv, v_mv, 0.4, 0.6, 1.5, 0.5, t_lead)
    U0, V0 = games.payoff_matrices(d_av[3], v_av[3], d_mv[3], v_mv[3], 0.4, 0.6, 1.5, 0.5,
                                   t_lead[3])
    assert np.array_equal(U[3], U0) and np.array_equal(V[3], V0)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 200.0), st.floats(0.0, 20.0), st.floats(0.0, 200.0), st.floats(0.0, 20.0),
       st.floats(0.0, 1.0), st.one_of(st.just(-np.inf), st.floats(0.0, 30.0)))
def test_mv_best_response_equals_the_bimatrix_cells(d_av, v_av, d_mv, v_mv, omega, t_lead):
    """The MV driver's shortcut (:func:`games.mv_best_response_yields`) against the full bimatrix
    of :func:`games.payoff_matrices` (the same game built cell by cell)."""
    d_av, v_av, d_mv, v_mv = games.game_distances(-d_av, v_av, -d_mv, v_mv)
    _, V = games.payoff_matrices(d_av, v_av, d_mv, v_mv, 0.5, omega, t_lead=t_lead)
    expected = bool(V[games.AV_MERGE, games.MV_YIELD] > V[games.AV_MERGE, games.MV_ACCELERATE])
    j_yield, j_accel = oracles.spec_mv_costs(d_av, v_av, d_mv, v_mv, omega, t_lead)
    if abs(j_yield - j_accel) > 1e-9 * max(1.0, abs(j_accel)):  # away from a rounding tie
        assert expected is (j_yield < j_accel)  # the spec, written out independently
    assert games.mv_yields_to_merge(d_av, v_av, d_mv, v_mv, omega, t_lead=t_lead) is expected
    assert bool(games.mv_best_response_yields(d_av, v_av, d_mv, v_mv, omega, t_lead,
                                              games.SAFE_HEADWAY, games.T_MIN)) is expected


def test_mv_best_response_broadcasts_and_flips_at_the_threshold():
    d = games.game_distances(-110.0, 10.0, -121.6, 10.0)  # the worked example: threshold 0.2974
    yields = games.mv_yields_to_merge(*d, np.array([[0.2, 0.29], [0.31, 0.9]]))
    assert yields.tolist() == [[True, True], [False, False]]


def test_conflict_point_is_the_merge_point_then_the_av():
    assert games.conflict_point(-30.0) == 0.0 and games.conflict_point(12.5) == 12.5
    np.testing.assert_array_equal(games.conflict_point(np.array([[-1.0], [4.0]])),
                                  [[0.0], [4.0]])


def test_mv_decision_with_a_leader_by_hand():
    """docs/spec.md section 7: S1's MV3 (121.6 m, 10 m/s) against the AV (110 m, 10 m/s) with
    MV4 (85.5 m, 10 m/s, ``t_lead = 8.55 s``) as its leader; T = 1.5 s. By hand:
    AV Merge ``t = min(12.16 - 1.5, 11) = 10.66``, ``a = 2 (110 - 106.6) / 10.66^2 = 0.059840``;
    MV Yield ``t = max(11 + 1.5, 12.16) = 12.5``, ``a = 2 (121.6 - 125) / 12.5^2 = -0.04352``;
    MV Accelerate ``t = max(min(9.5, 12.16), min(8.55 + 1.5, 12.16)) = 10.05`` (the leader
    guard binds), ``a = 2 (121.6 - 100.5) / 10.05^2 = 0.417811``. Yield iff
    ``12.5 w + (1 - w) 0.0018940 < 10.05 w + (1 - w) 0.174566 + 0.477651``, i.e.
    ``w < 0.650323 / 2.622672 = 0.24796`` (0.2974 without the leader)."""
    args = (110.0, 10.0, 121.6, 10.0)
    t_av, t_mv = games.arrival_times(*args, t_lead=8.55)
    assert t_av[1] == pytest.approx(10.66) and t_mv.tolist() == pytest.approx([12.5, 10.05])
    assert games.mv_yield_threshold(*args, t_lead=8.55) == pytest.approx(0.24796, abs=1e-5)
    assert games.mv_yield_threshold(*args) == pytest.approx(0.29738, abs=1e-5)
    for omega, expect in ((0.240, True), (0.256, False)):
        assert games.mv_yields_to_merge(*args, omega, t_lead=8.55) is expect
    # the MV driver decides the same from its own observation (leader MV4 at -85.5 m)
    from merge_marl.sim.idm import mv_acceleration
    from merge_marl.sim.observation import MV_FIELDS, MV_INDEX

    obs = np.zeros(len(MV_FIELDS))
    for name, value in dict(s=-121.6, v=10.0, leader_present=1, leader_s=-85.5, leader_v=10.0,
                            av_s=-110.0, av_v=10.0, av_signal=1).items():
        obs[MV_INDEX[name]] = value
    for omega, expect in ((0.240, True), (0.256, False)):
        _, reactive, yielding = mv_acceleration(obs, 1.0, omega)
        assert reactive and yielding is expect


state_with_leader = st.tuples(
    st.one_of(st.just(0.0), st.floats(0.0, 150.0)), st.floats(0.0, 15.0), st.floats(0.0, 180.0),
    st.floats(0.0, 15.0), st.one_of(st.just(-np.inf), st.floats(0.0, 20.0)))


@settings(max_examples=400, deadline=None)
@given(state_with_leader)
def test_mv_yield_threshold_is_the_interval_the_estimator_relies_on(state):
    """Algorithm 3 (policies/style.py) reads ``mv_yield_threshold`` as the style at which a
    challenged MV's best response to Merge switches: Yield for every ``omega`` below it,
    Accelerate above it (a threshold outside (0, 1): one response for every style). Over random
    challenged states (the AV arrives first, the MV's leader no later: docs/spec.md section 6;
    ``d_av = 0`` is an AV in the convergence area), against the spec's costs written out
    independently (:func:`game_oracles.spec_mv_costs`):

    * the threshold is the spec's root, and the decision is the spec's at every style;
    * the orientation (Yield below) holds wherever yielding asks at most 0.5 m/s^2 of mean
      deceleration and the MV's leader arrives strictly before the AV. Where yielding asks more,
      the comfort term can outweigh the time lost and the orientation flips (conservative
      drivers accelerate): e.g. ``d_av = 0``, 5.5 m/s against ``d_mv = 7.4 m`` at 12.7 m/s
      (threshold 0.65, Yield *above* it). Where the leader arrives together with the AV (a tie,
      ``t_lead`` equal to the AV's arrival time) it can flip too (pinned below). The
      estimator's reading is wrong there (docs/spec.md section 7, "Online style estimation")."""
    d_av, v_av, d_mv, v_mv, t_lead = state
    own_av, own_mv = d_av / max(v_av, 0.1), d_mv / max(v_mv, 0.1)
    assume(own_av < own_mv and t_lead <= own_av)
    thr = games.mv_yield_threshold(d_av, v_av, d_mv, v_mv, t_lead=t_lead)
    spec = oracles.spec_mv_yield_threshold(d_av, v_av, d_mv, v_mv, t_lead)
    if np.isnan(spec):
        assert np.isnan(thr)
        return
    assert thr == pytest.approx(spec, rel=1e-9, abs=1e-12)
    t_yield = max(own_av + games.SAFE_HEADWAY, own_mv, games.T_MIN)
    gentle = abs(games.mean_acceleration(d_mv, v_mv, t_yield)) <= 0.5 and t_lead < own_av
    eps = 1e-6 * max(1.0, abs(thr))
    for omega in np.linspace(0.0, 1.0, 21):
        if abs(omega - thr) > eps:
            spec_yields = oracles.spec_mv_yields(d_av, v_av, d_mv, v_mv, omega, t_lead)
            assert games.mv_yields_to_merge(d_av, v_av, d_mv, v_mv, omega,
                                            t_lead=t_lead) is spec_yields
            if gentle:
                assert spec_yields is bool(omega < thr), (omega, thr)


def test_the_estimators_orientation_flips_when_the_leader_ties_with_the_av():
    """A known limit, not a target (found by the property test above): the AV standing at the
    conflict point (``d_av = 0``, ``v_av = 0``: it arrives now) and the MV's leader arriving at
    the same instant (``t_lead = 0``). Yielding is gentle (-0.33 m/s^2 of mean deceleration
    over the 1.5 s headway), yet the threshold, 2.17, lies above every style while the MV
    accelerates at every style: Yield would be *below* it."""
    args = (0.0, 0.0, 9.0, 6.25)
    thr = games.mv_yield_threshold(*args, t_lead=0.0)
    assert thr == pytest.approx(oracles.spec_mv_yield_threshold(*args, 0.0)) and thr > 1.0
    assert not any(games.mv_yields_to_merge(*args, omega, t_lead=0.0)
                   for omega in (0.0, 0.5, 1.0))


def test_the_estimators_orientation_flips_when_yielding_is_harsh():
    """The counterexample of the docstring above, pinned (a known limit, not a target)."""
    args = (0.0, 5.48, 7.37, 12.65)
    thr = games.mv_yield_threshold(*args)
    assert thr == pytest.approx(oracles.spec_mv_yield_threshold(*args)) and 0.6 < thr < 0.7
    assert not games.mv_yields_to_merge(*args, 0.3) and games.mv_yields_to_merge(*args, 0.9)
