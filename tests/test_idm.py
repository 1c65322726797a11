"""IDM main-road vehicles: the formula, the delay, the reactive decision, and safety."""

from __future__ import annotations

import math

import game_oracles as oracles
import numpy as np
import pytest
from seed_registry import acceptance, max_failures, min_successes

import merge_marl
from merge_marl import games
from merge_marl.policies.constant_speed import ConstantSpeedPolicy
from merge_marl.policies.idm import IDMPolicy
from merge_marl.sim.delay import DelayLine
from merge_marl.sim.idm import IDMParams, idm_acceleration
from merge_marl.sim.idm import mv_acceleration as _mv_acceleration
from merge_marl.sim.observation import MV_FIELDS, MV_INDEX

#: The hand-computed responses below are merge_v2's driver (docs/spec.md section 6); the
#: merge_v3 driver's own are in test_drivers_v3.py.
V2 = IDMParams(model="v2")


def mv_acceleration(obs, headway, omega, p: IDMParams = V2, rule: str = "game"):
    return _mv_acceleration(obs, headway, omega, p, rule)


# IDM defaults (IDMParams) and the physical bounds (merge_marl.sim.road), written out by hand
V0, A_MAX, B, S0, LENGTH, BOOST = 12.0, 1.5, 2.0, 2.0, 5.0, 3.0
A_LO, A_HI = -6.0, 3.0


def _mv_obs(**fields):
    obs = np.zeros(len(MV_FIELDS))
    for k, v in fields.items():
        obs[MV_INDEX[k]] = v
    return obs


def _idm(v, gap=math.inf, dv=0.0, T=1.5, v0=V0):
    """IDM by hand: a = a_max [1 - (v/v0)^4 - (s*/gap)^2], s* = s0 + max(0, vT + v dv /
    (2 sqrt(a_max b))); ``gap = inf``: no leader (free road)."""
    free = A_MAX * (1.0 - (v / v0) ** 4)
    if math.isinf(gap):
        return free
    s_star = S0 + max(0.0, v * T + v * dv / (2.0 * math.sqrt(A_MAX * B)))
    return free - A_MAX * (s_star / gap) ** 2


def _acc_cah_zero(a_idm, coolness=0.99):
    """Treiber & Kesting's ACC model when the constant-acceleration heuristic gives 0 (the
    virtual leader does not accelerate and is not slower than the MV), the algebraic sigmoid
    x / sqrt(1 + x^2) in place of tanh."""
    if a_idm >= 0.0:
        return a_idm
    x = a_idm / B
    return (1.0 - coolness) * a_idm + coolness * B * x / math.sqrt(1.0 + x * x)


def _acc(a_idm, v, v_lead, a_lead, gap, coolness=0.99):
    """Treiber & Kesting's ACC model written out from docs/spec.md section 6: the
    constant-acceleration heuristic ``a_CAH`` (``v^2 a_l / (v_l^2 - 2 gap a_l)`` when the
    leader stops before the gap closes, else ``a_l - max(dv, 0)^2 / (2 gap)``, ``a_l =
    min(a_lead, a_max)``), and IDM blended with it when IDM brakes harder, with the algebraic
    sigmoid ``x / sqrt(1 + x^2)``, ``x = (a_IDM - a_CAH) / b``."""
    a_l, dv = min(a_lead, A_MAX), v - v_lead
    if v_lead * dv <= -2.0 * gap * a_l:
        a_cah = v * v * a_l / (v_lead * v_lead - 2.0 * gap * a_l)
    else:
        a_cah = a_l - max(dv, 0.0) ** 2 / (2.0 * gap)
    if a_idm >= a_cah:
        return a_idm
    x = (a_idm - a_cah) / B
    return (1.0 - coolness) * a_idm + coolness * (a_cah + B * x / math.sqrt(1.0 + x * x))


def test_yield_behind_a_slower_ramp_vehicle_by_hand():
    """ACC's slower-leader branch: an MV at -100 m, 12 m/s (= v0), T = 2 s, no real leader; the
    AV projected at -60 m (35 m bumper gap), 9 m/s, not accelerating, arrives first (6.67 s
    against 8.33 s) and a conservative MV (omega 0.05) yields. By hand: IDM behind it, ``s* =
    2 + 24 + 12 * 3 / (2 sqrt 3) = 36.3923``, ``a_IDM = 1.5 [1 - 1 - (36.3923 / 35)^2] =
    -1.62171``; CAH ``0 - 3^2 / (2 * 35) = -0.128571``; ``x = (a_IDM - a_CAH) / 2 = -0.746572``,
    ``a_ACC = 0.01 a_IDM + 0.99 (a_CAH + 2 x / sqrt(1 + x^2)) = -1.32802``; the free road gives
    0, so the MV brakes at -1.32802 m/s^2 (plain IDM: -1.62171)."""
    s_star = 2.0 + 24.0 + 36.0 / (2.0 * math.sqrt(3.0))
    a_idm = 1.5 * (1.0 - 1.0 - (s_star / 35.0) ** 2)
    assert a_idm == pytest.approx(-1.62171, abs=1e-5)
    assert _acc(a_idm, 12.0, 9.0, 0.0, 35.0) == pytest.approx(-1.32802, abs=1e-5)
    obs = _mv_obs(s=-100.0, v=12.0, av_s=-60.0, av_v=9.0, av_signal=1)
    acc, reactive, yielding = mv_acceleration(obs, 2.0, 0.05)
    assert reactive and yielding
    assert acc == pytest.approx(-1.32802, abs=1e-5)


def _clip(a):
    return min(max(a, A_LO), A_HI)


def _ease_off(s_mv, v_mv, s_av, v_av, T_game=1.5):
    """A yielding (lagged) MV whose projected AV is not ahead of its front bumper: arrive at the
    merge point (s = 0) ``T_game`` after the AV with a constant acceleration,
    ``2 (d - v t) / t^2`` with ``d = -s_mv`` and ``t = -s_av / v_av + T_game``, at most 0 (IDM's
    own term behind a negative gap is far below it)."""
    t = -s_av / v_av + T_game
    return min(2.0 * (-s_mv - v_mv * t) / (t * t), 0.0)


def test_idm_formula_hand_computed():
    p = IDMParams(model="v2")
    # v = 10, v0 = 12, gap 20 m, closing at 2 m/s, T = 1.5
    s_star = 2 + 10 * 1.5 + 10 * 2 / (2 * math.sqrt(1.5 * 2.0))
    expected = 1.5 * (1 - (10 / 12) ** 4 - (s_star / 20) ** 2)
    assert idm_acceleration(10.0, 20.0, 2.0, 1.5, p) == pytest.approx(expected, rel=1e-12)
    assert idm_acceleration(10.0, np.inf, 0.0, 1.5, p) == pytest.approx(1.5 * (1 - (10 / 12) ** 4))
    # opening gap (dv < 0) large enough that s* = s0
    s_star = 2.0
    expected = 1.5 * (1 - (10 / 12) ** 4 - (s_star / 20) ** 2)
    assert idm_acceleration(10.0, 20.0, -8.0, 1.5, p) == pytest.approx(expected, rel=1e-12)
    assert _idm(10.0, 20.0, -8.0) == pytest.approx(expected, rel=1e-12)


def test_scalar_and_batched_paths_are_bit_identical():
    rng = np.random.default_rng(0)
    obs = np.zeros((500, len(MV_FIELDS)))
    obs[:, MV_INDEX["s"]] = rng.uniform(-150, -50, 500)
    obs[:, MV_INDEX["v"]] = rng.uniform(5, 14, 500)
    obs[:, MV_INDEX["leader_present"]] = rng.integers(0, 2, 500)
    obs[:, MV_INDEX["leader_s"]] = obs[:, 0] + rng.uniform(4, 40, 500)
    obs[:, MV_INDEX["leader_v"]] = rng.uniform(5, 14, 500)
    obs[:, MV_INDEX["av_s"]] = obs[:, 0] + rng.uniform(-10, 30, 500)
    obs[:, MV_INDEX["av_v"]] = rng.uniform(5, 14, 500)
    obs[:, MV_INDEX["av_signal"]] = 1.0
    T = rng.uniform(0.5, 3, 500)
    w = rng.uniform(0, 1, 500)
    for rule in ("game", "gap"):
        acc, reactive, yielding = mv_acceleration(obs, T, w, rule=rule)
        assert reactive.any() and yielding.any() and (reactive & ~yielding).any()
        for i in range(500):
            a_i, r_i, y_i = mv_acceleration(obs[i], T[i], w[i], rule=rule)
            assert a_i == acc[i] and r_i == reactive[i] and y_i == yielding[i]


def test_game_rule_is_the_best_response_to_merge():
    """Random MV/AV (and, every other case, a real leader) pairs: the challenge condition, the
    decision and the acceleration of every branch against values computed here."""
    rng = np.random.default_rng(1)
    branches = {(lead, kind): 0 for lead in (False, True)
                for kind in ("follow", "yield", "accelerate")}
    for k in range(600):
        s_mv, v_mv = rng.uniform(-160, -60), rng.uniform(6, 14)
        s_av, v_av = s_mv + rng.uniform(1, 20), rng.uniform(6, 14)  # upstream: conflict at 0
        w = rng.uniform(0, 1)
        T = 1.5
        fields = dict(s=s_mv, v=v_mv, av_s=s_av, av_v=v_av, av_signal=1)
        has_leader = k % 2 == 1
        if has_leader:
            s_lead, v_lead = s_mv + LENGTH + rng.uniform(5, 60), rng.uniform(6, 14)
            fields |= dict(leader_present=1, leader_s=s_lead, leader_v=v_lead)
            t_lead = (0.0 - s_lead) / v_lead
            a_real = _idm(v_mv, s_lead - s_mv - LENGTH, v_mv - v_lead, T)
            a_boost = _idm(v_mv, s_lead - s_mv - LENGTH, v_mv - v_lead, T, v0=V0 + BOOST)
        else:
            t_lead = -math.inf
            a_real = _idm(v_mv, T=T)
            a_boost = _idm(v_mv, T=T, v0=V0 + BOOST)
        acc, reactive, yielding = mv_acceleration(_mv_obs(**fields), T, w)
        # challenged: the AV arrives first, the MV's real leader (if any) before the AV
        t_av, t_mv = -s_av / v_av, -s_mv / v_mv
        assert reactive == (t_av < t_mv and t_lead <= t_av)
        d = games.game_distances(s_av, v_av, s_mv, v_mv)
        assert d == pytest.approx((-s_av, v_av, -s_mv, v_mv))
        expect_yield = reactive and oracles.spec_mv_yields(*d, w, t_lead)  # the spec, by hand
        assert yielding == expect_yield
        if not reactive:
            kind = "follow"
            assert acc == pytest.approx(_clip(a_real), rel=1e-12, abs=1e-12)
        elif yielding:
            kind = "yield"
            assert acc <= _clip(a_real) + 1e-12  # min(real leader, virtual leader)
            if s_av - s_mv < LENGTH:  # level (overlapping): no leader, the ease-off law
                a_virtual = _ease_off(s_mv, v_mv, s_av, v_av)
                assert acc == pytest.approx(_clip(min(a_real, a_virtual)), rel=1e-12,
                                            abs=1e-12)
            else:  # the AV ahead (a_av = 0), followed with ACC; slower: CAH < 0
                gap = s_av - s_mv - LENGTH
                a_virtual = _acc(_idm(v_mv, gap, v_mv - v_av, T), v_mv, v_av, 0.0, gap)
                if v_av >= v_mv:
                    assert a_virtual == pytest.approx(_acc_cah_zero(
                        _idm(v_mv, gap, v_mv - v_av, T)), rel=1e-12, abs=1e-12)
                assert acc == pytest.approx(_clip(min(a_real, a_virtual)), rel=1e-12,
                                            abs=1e-12)
        else:
            kind = "accelerate"
            assert acc == pytest.approx(_clip(min(a_boost, A_MAX)), rel=1e-12, abs=1e-12)
        branches[has_leader, kind] += 1
    assert all(n >= 10 for n in branches.values()), branches


def test_gap_acceptance_rule():
    p = IDMParams(model="v2")
    v, T = 10.0, 1.5
    need = p.s0 + v * T  # 17 m bumper to bumper
    for ahead, expect in ((need + 0.5, True), (need - 0.5, False)):
        obs = _mv_obs(s=-150.0, v=v, av_s=-150.0 + 5.0 + ahead, av_v=v, av_signal=1)
        acc, reactive, yielding = mv_acceleration(obs, T, 0.5, rule="gap")
        assert reactive and yielding == expect
        if expect:  # the AV (same speed, not accelerating) is a virtual leader `ahead` m away
            expected = min(_idm(v, T=T), _acc_cah_zero(_idm(v, ahead, 0.0, T)))
        else:  # no real leader: free road with the boosted desired speed
            expected = min(_idm(v, T=T, v0=V0 + BOOST), A_MAX)
        assert acc == pytest.approx(expected, rel=1e-12)


def test_yield_to_a_level_av_eases_off_instead_of_braking_fully():
    """PGame's seed 7122 (docs/baselines.md): a conservative MV (T = 2.2 s, omega 0.15) at
    -24.9 m, 6.1 m/s, the AV level with it (centre 2.6 m ahead, the bodies overlap) at -22.3 m,
    9.95 m/s. Its IDM term behind that 'leader' (gap -2.4 m, floored at 0.1 m) is -6 m/s^2 after
    clipping: it stopped dead on the main road. Now the ease-off law: t = 22.3 / 9.95 + 1.5 =
    3.7412 s, 2 (24.9 - 6.1 t) / t^2 = 2 (24.9 - 22.821) / 13.997 = +0.2970 > 0, so 0: it
    coasts."""
    obs = _mv_obs(s=-24.9, v=6.1, av_s=-22.3, av_v=9.95, av_signal=1)
    acc, reactive, yielding = mv_acceleration(obs, 2.2, 0.15, rule="gap")
    assert reactive and not yielding  # plain gap acceptance: a level AV is no accepted gap
    acc, reactive, yielding = mv_acceleration(obs, 2.2, 0.15)
    assert reactive and yielding
    t = 22.3 / 9.95 + 1.5
    assert t == pytest.approx(3.7412, abs=1e-4)
    assert 2.0 * (24.9 - 6.1 * t) / t**2 == pytest.approx(0.2970, abs=1e-4)
    assert _idm(6.1, 0.1, 6.1 - 9.95, 2.2) < A_LO  # what following the overlapping AV asked
    assert acc == 0.0
    # the first release's instant driver (no lag) still brakes behind it
    acc_instant, _, _ = mv_acceleration(obs, 2.2, 0.15, IDMParams(model="v2", reaction_delay=0.0,
                                                                  response_lag=0.0))
    assert acc_instant == A_LO


# --------------------------------------------------------------------------- with a real leader
# MV at -100 m, 10 m/s, T = 1.5; its real leader 35 m ahead (bumper to bumper) at 12 m/s arrives
# at the merge point (s = 0) after 5 s; the AV at 14 m/s is then before the MV (10 s).
_LEAD = dict(s=-100.0, v=10.0, leader_present=1, leader_s=-60.0, leader_v=12.0)
_A_REAL = _idm(10.0, 35.0, -2.0)  # by hand:
# s* = 2 + 15 - 20 / (2 sqrt 3) = 11.2265; 1.5 [1 - (10/12)^4 - (11.2265/35)^2] = 0.62229
_A_BOOST = _idm(10.0, 35.0, -2.0, v0=V0 + BOOST)  # 1.5 [1 - (10/15)^4 - (11.2265/35)^2] = 1.04938


def test_hand_computed_real_leader_values():
    assert _A_REAL == pytest.approx(0.62229, abs=1e-5)
    assert _A_BOOST == pytest.approx(1.04938, abs=1e-5)
    assert idm_acceleration(10.0, 35.0, -2.0, 1.5) == pytest.approx(_A_REAL, rel=1e-12)


@pytest.mark.parametrize("rule", ["game", "gap"])
def test_leader_only_follow_when_not_challenged(rule):
    # AV merged (signal off): plain IDM to the real leader
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(**_LEAD, av_s=-80.0, av_v=14.0, av_signal=0), 1.5, 0.5, rule=rule)
    assert (reactive, yielding) == (False, False)
    assert acc == pytest.approx(_A_REAL, rel=1e-12)
    # the AV arrives before the MV (60 / 14 = 4.3 s) but also before the MV's leader (5 s):
    # the AV cuts in ahead of the leader, not ahead of this MV
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(**_LEAD, av_s=-60.0, av_v=14.0, av_signal=1), 1.5, 0.5, rule=rule)
    assert (reactive, yielding) == (False, False)
    assert acc == pytest.approx(_A_REAL, rel=1e-12)
    # the AV arrives after the MV (100 / 8 = 12.5 s > 10 s)
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(**_LEAD, av_s=-100.0, av_v=8.0, av_signal=1), 1.5, 0.5, rule=rule)
    assert (reactive, yielding) == (False, False)
    assert acc == pytest.approx(_A_REAL, rel=1e-12)


def test_leader_close_and_slow_brakes_at_the_bound():
    # 3 m gap, closing at 8 m/s: s* = 2 + 15 + 80 / (2 sqrt 3) = 40.09 -> IDM far below A_MIN
    obs = _mv_obs(s=-100.0, v=10.0, leader_present=1, leader_s=-92.0, leader_v=2.0)
    raw = _idm(10.0, 3.0, 8.0)
    assert raw < A_LO
    assert idm_acceleration(10.0, 3.0, 8.0, 1.5) == pytest.approx(raw, rel=1e-12)
    acc, reactive, _ = mv_acceleration(obs, 1.5, 0.5)
    assert not reactive and acc == A_LO


def test_leader_gap_rule_yield_and_accelerate():
    # AV at -75 m (20 m ahead bumper to bumper >= s0 + v T = 17): yield; t_av = 75/14 = 5.36 s
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(**_LEAD, av_s=-75.0, av_v=14.0, av_signal=1), 1.5, 0.5, rule="gap")
    assert reactive and yielding
    a_virtual = _acc_cah_zero(_idm(10.0, 20.0, 10.0 - 14.0))  # = 0.66511 (>= 0: plain IDM)
    assert a_virtual == pytest.approx(0.66511, abs=1e-5)
    assert acc == pytest.approx(min(_A_REAL, a_virtual), rel=1e-12)
    assert acc == pytest.approx(_A_REAL, rel=1e-12)  # the real leader binds here
    # AV at -80 m (15 m < 17 m): accelerate, IDM to the real leader with v0 + boost
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(**_LEAD, av_s=-80.0, av_v=14.0, av_signal=1), 1.5, 0.5, rule="gap")
    assert reactive and not yielding
    assert acc == pytest.approx(min(_A_BOOST, A_MAX), rel=1e-12)


def test_leader_game_rule_decides_by_omega():
    # AV at -80 m, 14 m/s: challenged (t_av = 5.71 s, leader 5 s, MV 10 s)
    obs = _mv_obs(**_LEAD, av_s=-80.0, av_v=14.0, av_signal=1)
    d = games.game_distances(-80.0, 14.0, -100.0, 10.0)
    t_lead = 60.0 / 12.0
    threshold = oracles.spec_mv_yield_threshold(*d, t_lead)  # the spec, written out
    assert games.mv_yield_threshold(*d, t_lead=t_lead) == pytest.approx(threshold, rel=1e-12)
    assert 0.1 < threshold < 0.9
    a_virtual = _acc_cah_zero(_idm(10.0, 15.0, 10.0 - 14.0))  # 15 m to the AV, opening
    assert a_virtual == pytest.approx(0.57839, abs=1e-5) and a_virtual < _A_REAL
    # below the threshold: yield (the virtual leader binds); above: accelerate
    for omega, expect_yield, expect_acc in ((threshold - 0.1, True, a_virtual),
                                            (threshold + 0.1, False, min(_A_BOOST, A_MAX))):
        assert oracles.spec_mv_yields(*d, omega, t_lead) == expect_yield
        acc, reactive, yielding = mv_acceleration(obs, 1.5, omega, rule="game")
        assert reactive and yielding == expect_yield
        assert acc == pytest.approx(expect_acc, rel=1e-12)
    # the leader's arrival is part of the game: without it the same MV, at the same omega,
    # yields (its threshold is above 1 here), the AV a virtual leader behind the free-road term
    omega = threshold + 0.1
    assert oracles.spec_mv_yield_threshold(*d) > 1.0
    acc, reactive, yielding = mv_acceleration(
        _mv_obs(s=-100.0, v=10.0, av_s=-80.0, av_v=14.0, av_signal=1), 1.5, omega, rule="game")
    assert reactive and yielding
    assert a_virtual < _idm(10.0)
    assert acc == pytest.approx(a_virtual, rel=1e-12)


def test_reaction_delay_is_half_a_second():
    line = DelayLine(5)
    out = [line.push(np.array([float(k)]))[0] for k in range(10)]
    assert out == [0, 0, 0, 0, 0, 0, 1, 2, 3, 4]
    pol = IDMPolicy(headway=1.5, model="v2")
    pol.reset("mv_0")
    free = _mv_obs(s=-100.0, v=10.0)
    blocked = _mv_obs(s=-100.0, v=10.0, leader_present=1, leader_s=-92.0, leader_v=5.0)
    first = [pol.act(free)[0] for _ in range(6)]
    assert pol.last_decision["decision"] == "follow"
    reacted = [pol.act(blocked)[0] for _ in range(6)]
    # still acting on the old view: free-road IDM (float32 action)
    assert all(a == first[0] for a in first + reacted[:5])
    assert first[0] == pytest.approx(_idm(10.0), rel=1e-6)
    # 0.5 s later it brakes for the slow leader 3 m ahead: IDM far below A_MIN, clipped
    assert _idm(10.0, 3.0, 5.0) < A_LO
    assert reacted[5] == A_LO


def _challenge(headway: float, steps: int = 20):
    """One MV behind an AV that accelerates to cut in ahead of it; MV from its obs only."""
    env = merge_marl.parallel_env({
        "mv_distances": [121.6], "mv_speeds": [10.0], "mv_headway_mean": [headway],
        "mv_model": "v2",
        "mv_headway_std": [0.0], "av_distance": 110.0, "av_speed": 10.0})
    obs, _ = env.reset(seed=0)
    mv = IDMPolicy(headway=headway, model="v2")  # merge_v2 (spec section 6)
    mv.reset("mv_0")
    decisions, accels = [], []
    for _ in range(steps):
        a = mv.act(obs["mv_0"])
        decisions.append(mv.last_decision["decision"])
        accels.append(float(a[0]))
        obs, *_ = env.step({"av_0": np.array([1.0, 0.0], np.float32), "mv_0": a})
    return decisions, accels


def test_aggressive_mv_accelerates_conservative_mv_yields():
    # the first 0.5 s the MVs act on their initial view (reaction delay); the next 1.5 s show
    # the decision (pushed long enough, even an aggressive driver eventually gives way)
    dec_aggr, acc_aggr = _challenge(headway=1.0)   # omega 0.75
    dec_cons, acc_cons = _challenge(headway=2.0)   # omega 0.25
    assert set(dec_aggr[6:20]) == {"accelerate"} and min(acc_aggr[6:20]) > 0.3
    assert set(dec_cons[6:20]) == {"yield"} and max(acc_cons[6:20]) < -0.3


def test_no_mv_mv_collision_in_200_random_scenarios():
    """The platoon alone (the AV parked on the ramp) never collides, on 200 acceptance seeds."""
    env = merge_marl.parallel_env("random")
    mv_crashes = 0
    for seed in acceptance("mv_platoon_collision_free"):
        obs, _ = env.reset(seed=seed)
        pols = {a: IDMPolicy(headway=h) for a, h in zip(env.agents[1:], env.instance.headway,
                                                         strict=True)}
        for a, p in pols.items():
            p.reset(a, seed)
        while env.agents:
            actions = {a: p.act(obs[a]) for a, p in pols.items()}
            actions["av_0"] = np.zeros(2, np.float32)  # hold speed, stay on the ramp
            obs, *_ = env.step(actions)
        mv_crashes += int(env.world.crashed[0, 1:].any())
    assert mv_crashes == 0


def test_constant_speed_av_has_failures_in_s1(acceptance_report):
    """The instrument tells a blind merge: the constant-speed AV collides or fails to merge in
    S1 at a rate between 0.2 and 0.5 (development seeds 0-199: 64 of 200, 32%), i.e. in at
    least ``min_successes(100, 0.2) = 11`` and at most ``max_failures(100, 0.5) = 62`` of the
    100 acceptance seeds: the scenario punishes it without being impossible."""
    seeds = acceptance("constant_speed_failures")
    env = merge_marl.parallel_env("S1")
    bad = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        pols = {a: IDMPolicy(headway=h) for a, h in zip(env.agents[1:], env.instance.headway,
                                                         strict=True)}
        for a, p in pols.items():
            p.reset(a, seed)
        av = ConstantSpeedPolicy()
        while env.agents:
            actions = {a: p.act(obs[a]) for a, p in pols.items()}
            actions["av_0"] = av.act(obs["av_0"])
            obs, _, _, _, infos = env.step(actions)
        bad += infos["av_0"]["collision"] or infos["av_0"]["merge_failed"]
    lo, hi = min_successes(len(seeds), 0.2), max_failures(len(seeds), 0.5)
    acceptance_report("constant-speed S1 collided or failed", f"{bad}/{len(seeds)} (need "
                      f"{lo}..{hi})")
    assert lo <= bad <= hi, bad


def test_equilibrium_flow_and_lane_capacity_by_hand():
    from merge_marl.sim.idm import equilibrium_flow, lane_capacity

    p = IDMParams(model="v2")  # v0 = 12, s0 = 2, delta = 4
    # at 9 m/s, T = 1.5 s: s_e = 15.5 / sqrt(1 - 0.75^4) = 18.7415 m; q = 3600 * 9 / 23.7415
    s_e = 15.5 / math.sqrt(1 - 0.75 ** 4)
    assert float(equilibrium_flow(9.0, 1.5, p)) == pytest.approx(3600 * 9 / (s_e + 5.0))
    cap, v_cap = lane_capacity(1.5, p)
    grid = np.linspace(0.01, 11.99, 20001)
    assert cap == pytest.approx(float(equilibrium_flow(grid, 1.5, p).max()), rel=1e-6)
    assert cap == pytest.approx(1396.3, abs=0.1) and v_cap == pytest.approx(7.92, abs=0.01)
    assert lane_capacity(1.0, p)[0] > cap > lane_capacity(2.0, p)[0]
    with pytest.raises(ValueError, match="headway"):
        lane_capacity(0.0, p)


def test_desired_and_equilibrium_gap_agree_with_the_compiled_idm():
    """``sim.idm.desired_gap`` is the ``s*`` inside the compiled IDM, and at the
    ``equilibrium_gap`` a driver behind a leader at its own speed does not accelerate."""
    from merge_marl.sim.idm import desired_gap, equilibrium_gap

    rng = np.random.default_rng(3)
    for _ in range(50):
        v, v_lead, T = rng.uniform(0, 11.9), rng.uniform(0, 14), rng.uniform(0.5, 3)
        gap = rng.uniform(1, 80)
        free = A_MAX * (1 - (v / V0) ** 4)
        expect = free - A_MAX * (desired_gap(v, v_lead, T) / gap) ** 2
        assert idm_acceleration(v, gap, v - v_lead, T) == pytest.approx(expect, abs=1e-12)
        assert idm_acceleration(v, float(equilibrium_gap(v, T)), 0.0, T) == pytest.approx(
            0.0, abs=1e-12)
    # by hand: 10 m/s behind a leader at 8 m/s, T = 1.5 s: 2 + 15 + 20 / (2 sqrt 3) = 22.7735
    assert desired_gap(10.0, 8.0, 1.5) == pytest.approx(22.7735, abs=1e-4)


def test_desired_gap_of_one_pair_equals_the_array_path():
    """The scalar path of ``desired_gap`` (one arrival's entry) gives the array path's bits."""
    from merge_marl.sim.idm import IDMParams, desired_gap

    rng = np.random.default_rng(0)
    v, vl, T = rng.uniform(0, 30, 500), rng.uniform(0, 30, 500), rng.uniform(0.5, 3, 500)
    p = IDMParams(s0=2.5, a_max=1.2, b=1.7)
    many = desired_gap(v, vl, T, p)
    one = [desired_gap(float(a), float(b), float(c), p) for a, b, c in zip(v, vl, T, strict=True)]
    assert all(type(x) is float for x in one)
    assert np.array_equal(np.array(one), many)
    # by hand: 2 + 10 * 1.5 + 10 * (10 - 12) / (2 sqrt(1.5 * 2)) = 11.2265 m
    assert desired_gap(10.0, 12.0, 1.5) == pytest.approx(11.2265, abs=1e-4)
