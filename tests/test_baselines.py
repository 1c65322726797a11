"""The three baselines: registered, deterministic, never raise, PGame's potential is exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

import merge_marl
from merge_marl.baselines.pgame import (
    action_set,
    pairwise_cost,
    pairwise_terms,
    potential,
    quartic_profiles,
    self_cost,
)
from merge_marl.registry import make_policy, policy_info
from merge_marl.sim.observation import av_observation

NAMES = ("ne-mpc", "se-mpc", "pgame")


@pytest.mark.parametrize("name", NAMES)
def test_registered_av_policy(name):
    info = policy_info(name)
    assert info["role"] == "av" and info["description"]
    assert name in merge_marl.list_policies()


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("scenario,seed", [("S1", 0), ("random", 3)])
def test_episode_runs_and_is_deterministic(name, scenario, seed):
    a = merge_marl.run_episode(scenario, name, seed, duration_s=15)
    b = merge_marl.run_episode(scenario, name, seed, duration_s=15)
    assert np.array_equal(a.trajectory.s, b.trajectory.s)
    assert np.all(np.isfinite(a.trajectory.s)) and np.all(np.isfinite(a.trajectory.v))
    recs = a.trajectory.decision_records()
    assert all("solver_failures" in r and "decision" in r for r in recs[:-1] if r)
    failures = [r["solver_failures"] for r in recs if r]
    assert failures == sorted(failures)  # cumulative


def test_se_mpc_exposes_its_estimate():
    ep = merge_marl.run_episode("S1", "se-mpc", 0, duration_s=12)
    recs = [r for r in ep.trajectory.decision_records() if r.get("omega_hat")]
    assert recs, "SE-MPC never reported an aggressiveness estimate"
    for r in recs:
        assert all(0.0 <= b <= 1.0 for b in r["omega_hat"].values())


def test_se_mpc_estimator_least_squares():
    p = make_policy("se-mpc")
    p.reset("av_0", 0)
    # an MV that always does exactly the "accelerate" prediction drives beta toward 1
    for _ in range(200):
        p.observe(1, a_obs=1.0, a_yield=-1.0, a_accel=1.0)
    assert p.beta(1) > 0.95
    for _ in range(400):
        p.observe(2, a_obs=-1.0, a_yield=-1.0, a_accel=1.0)
    assert p.beta(2) < 0.05
    # uninformative samples leave the prior
    p.observe(3, a_obs=5.0, a_yield=0.0, a_accel=0.01)
    assert p.beta(3) == 0.5
    # one sample by hand: (n0 * 0.5 + x y) / (n0 + x^2), x = 2, y = 1.5
    p.observe(4, a_obs=0.5, a_yield=-1.0, a_accel=1.0)
    assert p.beta(4) == pytest.approx((0.5 + 3.0) / 5.0)


def test_act_never_raises_on_planner_errors():
    p = make_policy("ne-mpc")
    p.reset("av_0", 0)
    env = merge_marl.parallel_env("S1")
    obs, _ = env.reset(seed=0)

    def broken(*args, **kwargs):
        raise RuntimeError("solver exploded")
    p.decide = broken
    out = p.act(obs["av_0"])
    assert out.shape == (2,) and np.all(np.isfinite(out))
    assert p.last_decision["decision"] == "fallback" and p.last_decision["solver_failures"] == 1
    assert out[0] == pytest.approx(-0.3)  # braking ramps from a = 0 within the jerk limit


def test_quartic_boundary_conditions():
    s, v, a, j = quartic_profiles(-50.0, 10.0, 0.5, np.array([0.0, 8.0, 16.0]))
    assert np.allclose(s[:, 0], -50.0) and np.allclose(v[:, 0], 10.0) and np.allclose(a[:, 0], 0.5)
    assert np.allclose(v[:, -1], [0.0, 8.0, 16.0]) and np.allclose(a[:, -1], 0.0, atol=1e-12)
    # consistency of the derivatives (finite differences)
    assert np.allclose(np.gradient(s[1], 0.1)[1:-1], v[1, 1:-1], atol=1e-2)
    assert np.allclose(np.gradient(a[1], 0.1)[1:-1], j[1, 1:-1], atol=1e-6)
    s, v, a, j = action_set(-50.0, 2.0, 0.0, -4.0, 2.5)  # 16 m/s in 4 s needs > 2.5
    assert np.all(a >= -4 - 1e-9) and np.all(a <= 2.5 + 1e-9) and len(s) < 21


def test_pgame_potential_is_exact():
    """For random action sets, every unilateral deviation changes the potential by exactly the
    deviator's change in cost."""
    rng = np.random.default_rng(5)
    for _ in range(10):
        sa, va, _, ja = action_set(rng.uniform(-40, 0), rng.uniform(5, 14), rng.uniform(-1, 1),
                                   -4.0, 2.5)
        sm, vm, _, jm = action_set(rng.uniform(-60, 0), rng.uniform(5, 14), rng.uniform(-1, 1),
                                   -6.0, 3.0)
        J_av, J_mv = self_cost(va, ja, 1, 1, 12.0), self_cost(vm, jm, 1, 10, 12.0)
        P = pairwise_cost(sa, sm)
        Phi = potential(J_av, J_mv, P)
        cost_av = J_av[:, None] + P      # each player's own cost
        cost_mv = J_mv[None, :] + P
        # AV deviations i -> i' at every j; MV deviations j -> j' at every i
        assert np.allclose(Phi[:, None, :] - Phi[None, :, :],
                           cost_av[:, None, :] - cost_av[None, :, :])
        assert np.allclose(Phi[:, :, None] - Phi[:, None, :],
                           cost_mv[:, :, None] - cost_mv[:, None, :])
        # the global argmin is a pure NE of the cost game
        i, j = np.unravel_index(np.argmin(Phi), Phi.shape)
        assert cost_av[i, j] <= cost_av[:, j].min() + 1e-12
        assert cost_mv[i, j] <= cost_mv[i, :].min() + 1e-12


def test_pairwise_cost_by_hand():
    sa = np.array([[0.0, 1.0]])
    sb = np.array([[-10.0, -9.0], [-3.0, -2.0]])
    P = pairwise_cost(sa, sb, zone=20.0)
    # pair 0: gap 5 at both samples; pair 1: gap -2 -> 0 (overlap) at both
    assert P[0, 0] == pytest.approx(5.0 / (5.0 + 1e-4))
    assert P[0, 1] == pytest.approx(5.0 / 1e-4 + 1000.0)


def test_pairwise_cost_with_lane_change_margins_and_the_ramp_by_hand():
    # AV 10 m ahead of the MV (bumper gap 5 m) at 10 m/s: the lane change needs 2 + 0.8 * 10
    # = 10 m behind it, so with speeds the pair overlaps; without, it does not
    sa, sb = np.array([[10.0, 11.0]]), np.array([[0.0, 1.0]])
    va, vb = np.full((1, 2), 10.0), np.full((1, 2), 10.0)
    assert pairwise_cost(sa, sb) == pytest.approx(5.0 / (5.0 + 1e-4))
    assert pairwise_cost(sa, sb, v_a=va, v_b=vb) == pytest.approx(5.0 / (5.0 + 1e-4) + 1000.0)
    # MV 20 m ahead (bumper 15 m) of the AV at 10 m/s: needs 2 + 0.5 * 10 = 7 m: no overlap
    assert pairwise_cost(sb, sb + 20.0, v_a=va, v_b=vb) == pytest.approx(5.0 / (15.0 + 1e-4))
    # an AV still on the ramp (s < 0) is not in the MV's lane with ramp_end=0: no cost at all
    ramp, mv = np.array([[-3.0, -2.0]]), np.array([[-3.0, -2.0]])
    assert pairwise_cost(ramp, mv)[0, 0] > 1000.0
    assert pairwise_cost(ramp, mv, ramp_end=0.0)[0, 0] == 0.0


def test_pairwise_terms_do_not_count_an_overlap_every_pair_shares():
    # AV stopped at 2 m, an MV stopped 6.5 m behind it (bumper gap 1.5 m < the 2 m the lane
    # change needs behind a stopped MV). AV profiles: stay, or move 0.5 m per sample; the MV
    # stays. Sample 0 (gap 1.5) is blocked for both pairs: shared, not counted. Staying keeps
    # the gap at 1.5 m (blocked at samples 1, 2: overlap); moving gives 2.0, 2.5 m (free)
    sa = np.array([[2.0, 2.0, 2.0], [2.0, 2.5, 3.0]])
    va = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    sb, vb = np.full((1, 3), -4.5), np.zeros((1, 3))
    gap_term, overlap = pairwise_terms(sa, sb, v_a=va, v_b=vb, ramp_end=0.0)
    assert overlap[:, 0].tolist() == [True, False]
    assert gap_term[1, 0] == pytest.approx(5.0 * (1 / 1.5001 + 1 / 2.0001 + 1 / 2.5001) / 3)
    assert pairwise_cost(sa, sb, v_a=va, v_b=vb, ramp_end=0.0)[1, 0] == pytest.approx(
        gap_term[1, 0])
    # one profile blocked throughout: no joint choice escapes, so the overlap counts
    assert pairwise_terms(sa[:1], sb, v_a=va[:1], v_b=vb, ramp_end=0.0)[1].all()
    # shared blocked samples after a free one are not the leading run: they count
    sa2 = np.array([[2.0, 3.0, 2.0], [2.0, 3.0, 2.0]])
    assert pairwise_terms(sa2, sb, v_a=va, v_b=vb, ramp_end=0.0)[1].all()


def test_pgame_brakes_only_when_every_joint_choice_overlaps():
    """Seed 7209's end state (docs/baselines.md): the AV stopped 2.6 m into the convergence
    area, its opponent stopped 1.9 m behind it. Every joint potential exceeds 1000 (the slow
    MV's efficiency cost 10 (12 - v)^2 alone is about 1,440 for its best profiles), which the
    published rule read as 'brake': the AV stood still for good. Pulling forward frees the
    gap, so PGame does."""
    p = make_policy("pgame")
    p.reset("av_0", 0)
    a = p.act(_av_obs(2.6, 0.0, [(1, -4.3, 0.0)], conv=97.4))
    d = p.last_decision
    assert d["opponent"] == "mv_1" and d["decision"] != "brake"
    assert d["potential"] > 1000.0
    assert a[0] > 0.0


def test_lateral_margin_by_hand():
    from merge_marl.baselines.base import lateral_margin

    assert lateral_margin(True, 10.0, 4.0) == pytest.approx(2.0 + 0.5 * 10.0)   # MV ahead
    assert lateral_margin(False, 10.0, 4.0) == pytest.approx(2.0 + 0.8 * 4.0)   # MV behind


def test_reachable_arrival_by_hand():
    from merge_marl.planning.priority import reachable_arrival

    # 0.7 m from rest at 1 m/s^2: sqrt(2 * 0.7 / 1)
    assert reachable_arrival(0.7, 0.0, 1.0, 12.0) == pytest.approx(math.sqrt(1.4))
    # 100 m from 4 m/s: 8 s up to 12 m/s covers 64 m, then 36 m at 12 m/s: 8 + 3
    assert reachable_arrival(100.0, 4.0, 1.0, 12.0) == pytest.approx(11.0)
    # at or above v_des: the current speed
    assert reachable_arrival(60.0, 15.0, 1.0, 12.0) == pytest.approx(4.0)
    assert reachable_arrival(-1.0, 5.0, 1.0, 12.0) == 0.0


def test_baselines_queue_puts_a_stopped_av_ahead_of_a_far_mv():
    # the AV stopped 0.7 m before the merge point, an MV 30 m upstream at 8 m/s (3.75 s away):
    # at the current speed the AV never arrives and has no opponent; the baselines' queue
    # (reachable arrival, 1.18 s) makes that MV its opponent
    from merge_marl.planning.priority import Observed, PriorityQueue

    o = Observed(s=-0.7, v=0.0, a=0.0, y=0.0, conv_remaining=100.0, merged=False,
                 ids=np.array([0]), mv_s=np.array([-30.0]), mv_v=np.array([8.0]),
                 mv_a=np.array([0.0]))
    assert PriorityQueue().opponent(o) is None
    assert PriorityQueue(av_accel=1.0, v_des=12.0).opponent(o) == 0
    assert make_policy("ne-mpc").queue.av_accel == 1.0
    with pytest.raises(ValueError, match="av_accel"):
        PriorityQueue(av_accel=-1.0, v_des=12.0)


def _av_obs(s, v, mvs, conv=100.0):
    """An AV observation: ego ``s, v``; ``mvs`` = [(id, s, v), ...] in the first slots."""
    return av_observation(s, v, conv_remaining=conv, mvs=mvs)


def test_se_mpc_ties_go_to_merge_and_keep_the_queue_slot():
    # the MV 50 m behind: within the 3 s horizon neither branch's rows bind, both QPs cost the
    # same; the first release took Yield (index 0) and gave the MV the AV's slot
    p = make_policy("se-mpc")
    p.reset("av_0", 0)
    p.act(_av_obs(-100.0, 11.0, [(0, -150.0, 11.0)]))
    d = p.last_decision
    assert d["opponent"] == "mv_0"
    assert d["qp_cost"]["yield"] == pytest.approx(d["qp_cost"]["merge"], rel=1e-6)
    assert d["decision"] == "merge"


def test_se_mpc_prefers_a_feasible_yield_to_a_rejected_merge():
    # MV 6 m behind the AV at the same 11 m/s, 25 m before the merge point: merging ahead of it
    # needs L + s0 + T_h v = 18 m, out of reach -> Merge rejected (inf), Yield feasible; the
    # tie rule once compared inf - 1e-6 inf (NaN) and took the rejected Merge
    p = make_policy("se-mpc")
    p.reset("av_0", 0)
    p.act(_av_obs(-25.0, 11.0, [(0, -31.0, 11.0)]))
    d = p.last_decision
    assert math.isinf(d["qp_cost"]["merge"]) and math.isfinite(d["qp_cost"]["yield"])
    assert d["decision"] == "yield"
