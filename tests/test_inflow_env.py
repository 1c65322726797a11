"""The PettingZoo env on the inflow family: PettingZoo's own tests, agents entering and
leaving, the fixed-size state, the ``controlled`` option, determinism over a whole episode."""

from __future__ import annotations

import functools
import types

import numpy as np
import pytest
from checker_warnings import PZ_HETEROGENEOUS_AGENTS, warnings_of
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test

import merge_marl
from merge_marl.envs.parallel import STATE_SLOT_FIELDS
from merge_marl.sim import idm, road
from merge_marl.sim.scenario import get_scenario

pytestmark = pytest.mark.filterwarnings("error")

def _module(scenario: str) -> types.SimpleNamespace:
    """A stand-in for a versioned env module whose factories default to ``scenario``."""
    return types.SimpleNamespace(
        parallel_env=functools.partial(merge_marl.parallel_env, scenario),
        env=functools.partial(merge_marl.env, scenario))


#: parallel_api_test expects every possible agent to have finished when no agent is left. An
#: inflow episode's pool is exactly its vehicles, and every one of them enters unless the
#: episode ends first: a collision ends it for everyone (the mixed-autonomy plan), and the
#: test's uniformly random actions make MVs rear-end each other within seconds, before the last
#: arrivals. The test then warns; it is the only warning allowed, and only for episodes that
#: ended in a collision (``test_a_full_episode_has_every_agent_finish`` shows the other case).
EARLY_END = "UserWarning: No agents present but not all possible_agents are terminated or truncated"


class _Recording:
    """Wraps the env's step to record how each episode ended."""

    def __init__(self, env):
        self.env, self.ends = env, []
        step = env.step

        def recorded(actions):
            out = step(actions)
            if not env.agents:
                self.ends.append(bool(env.world.collided[0]))
            return out
        env.step = recorded


@pytest.mark.parametrize("scenario", ["inflow-10", "inflow-100"])
def test_parallel_api(scenario):
    env = merge_marl.parallel_env(scenario)
    rec = _Recording(env)
    emitted = warnings_of(parallel_api_test, env, num_cycles=1200)
    assert emitted <= {EARLY_END}, sorted(emitted)
    if emitted:
        assert any(rec.ends), "the warning without an episode ending in a collision"


def test_a_full_episode_has_every_agent_finish():
    """Without a collision every pool vehicle enters and finishes: the test's warning does not
    fire (gentle actions: the ramp vehicles move over, nobody brakes)."""
    env = merge_marl.parallel_env("inflow-25")
    obs, _ = env.reset(seed=0)
    drive = _Drivers(env, 0)
    finished = set()
    while env.agents:
        obs, _, term, trunc, _ = env.step(drive(obs))
        finished |= {a for a in obs if term[a] or trunc[a]}
    assert not env.world.collided[0] and finished == set(env.possible_agents)


class _Drivers:
    """Every agent driven by the built-in policies (AVs by PGame), built as the env builds them
    (merge_marl.envs.drivers)."""

    def __init__(self, env, seed):
        from merge_marl.envs.drivers import hv_factory, mv_factory
        self.env, self.seed, self.pols = env, seed, {}
        self.new_mv, self.new_hv = mv_factory("idm", {}), hv_factory("ramp-idm")

    def _new(self, agent):
        from merge_marl.envs.drivers import build_driver
        return build_driver(agent, self.env.instance, lambda inst: merge_marl.make_policy("pgame"),
                            self.new_mv, self.new_hv)

    def __call__(self, obs):
        for a in self.env.agents:
            if a not in self.pols:
                self.pols[a] = self._new(a)
                self.pols[a].reset(a, self.seed)
        return {a: self.pols[a].act(obs[a]) for a in self.env.agents}


def test_aec_api_and_seed_and_max_cycles():
    emitted = warnings_of(api_test, merge_marl.env("inflow-25"), num_cycles=1200)
    assert emitted <= PZ_HETEROGENEOUS_AGENTS, sorted(emitted - PZ_HETEROGENEOUS_AGENTS)
    assert warnings_of(parallel_seed_test,
                        lambda: merge_marl.parallel_env("inflow-33")) == set()
    assert warnings_of(max_cycles_test, _module("inflow-25")) == set()


def _random_rollout(scenario: str, seed: int, controlled=("av", "mv", "hv"), **kw):
    env = merge_marl.parallel_env(scenario, controlled=controlled, **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    history = [(sorted(obs), None)]
    while env.agents:
        # gentle random actions: mostly constant speed, lane changes for ramp vehicles
        actions = {a: env.action_space(a).low * 0 + rng.uniform(-0.3, 0.3,
                                                                env.action_space(a).shape)
                   for a in env.agents}
        obs, rew, term, trunc, _infos = env.step(actions)
        history.append((sorted(obs), {a: (rew[a], term[a], trunc[a]) for a in obs}))
    return env, history


def test_agents_join_and_leave_by_the_parallel_conventions():
    env = merge_marl.parallel_env("inflow-25")
    assert len(env.possible_agents) == 43 == env.n_slots  # 10 + 25 MVs, 2 AVs, 6 humans
    obs, infos = env.reset(seed=3)
    live = set(env.agents)
    assert live == set(obs) == set(infos)
    seen, finished = set(live), set()
    exits = 0
    for _ in range(1200):
        if not env.agents:
            break
        actions = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
        for a in env.agents:  # ramp vehicles move over as soon as they may
            if not a.startswith("mv_"):
                actions[a][1] = 1.0
        before = set(env.agents)
        obs, rew, term, trunc, infos = env.step(actions)
        new = set(env.agents) - before
        # the dicts hold last step's agents and those that joined in this step
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == before | new
        for a in new:
            assert rew[a] == 0.0 and not term[a] and not trunc[a] and a not in finished
        for a in before:
            if infos[a]["exited"]:
                exits += 1
                assert term[a] and a not in env.agents and env.world.exited[0, env._slot[a]]
        ended = {a for a in obs if term[a] or trunc[a]}
        assert not (ended & set(env.agents))  # an agent leaves after the step it ends in
        finished |= ended
        seen |= new
    assert not env.agents
    assert exits > 0 and seen == finished == set(env.possible_agents)  # every agent came, went


def test_state_has_a_fixed_size_and_an_active_mask():
    env = merge_marl.parallel_env("inflow-10")
    n = env.n_slots
    assert env.state_space.shape == (3 + len(STATE_SLOT_FIELDS) * n,)
    env.reset(seed=0)
    sizes = set()
    for _ in range(400):
        st = env.state()
        sizes.add(st.shape)
        per_slot = st[3:].reshape(n, len(STATE_SLOT_FIELDS))
        active = per_slot[:, 0] == 1.0
        assert np.array_equal(active, env.world.active[0])
        assert np.array_equal(per_slot[active, 2], env.world.s[0, active].astype(np.float32))
        env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
    assert sizes == {env.state_space.shape}


def test_same_seed_same_episode_over_1200_steps():
    a = _random_rollout("inflow-33", 11)
    b = _random_rollout("inflow-33", 11)
    assert len(a[1]) == len(b[1]) and a[1] == b[1]
    for name in ("s", "v", "a", "y", "active", "merged"):
        assert np.array_equal(getattr(a[0].world, name), getattr(b[0].world, name))
    c = _random_rollout("inflow-33", 12)
    assert a[1] != c[1]


def test_only_avs_controlled_the_rest_driven_inside_the_env():
    env = merge_marl.parallel_env("inflow-25", controlled=("av",))
    assert env.possible_agents == ["av_0", "av_1"]
    obs, infos = env.reset(seed=5)
    # the episode runs on by itself until the first AV enters
    assert env.agents == list(obs) and len(obs) >= 1
    assert env.world.step_count[0] > 0
    pols, rewards, merged = {}, {}, set()
    while env.agents:
        for a in env.agents:
            if a not in pols:
                pols[a] = merge_marl.make_policy("pgame")
                pols[a].reset(a, 5)
        obs, rew, _term, _trunc, infos = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        for a, r in rew.items():
            rewards[a] = rewards.get(a, 0.0) + r
        merged |= {a for a in infos if infos[a]["merged"]}
    assert set(rewards) == {"av_0", "av_1"} == merged  # both AVs came, merged and left
    assert int(env.world.step_count[0]) == 1200 and not env.world.collided[0]
    assert rewards["av_0"] > 5.0  # the merge bonus and progress, per AV
    with pytest.raises(ValueError, match="unknown agent"):
        env.reset(seed=5)
        env.step({"mv_0": np.zeros(1, np.float32)})


def test_built_in_drivers_equal_the_episode_runner():
    """controlled=("av",): the env's built-in MV and human drivers drive exactly as
    run_traffic_episode's own instances (the same factories)."""
    from merge_marl.eval.traffic_episode import run_traffic_episode

    ep = run_traffic_episode("inflow-25", "pgame", 4)
    env = merge_marl.parallel_env("inflow-25", controlled=("av",))
    obs, _ = env.reset(seed=4)
    pols = {}
    while env.agents:
        for a in env.agents:
            if a not in pols:
                pols[a] = merge_marl.make_policy("pgame")
                pols[a].reset(a, 4)
        obs, *_ = env.step({a: pols[a].act(obs[a]) for a in env.agents})
    tr = ep.trajectory
    final = np.where(env.world.active[0] | env.world.exited[0], env.world.s[0], np.nan)
    last = tr.s[-1]
    on = np.isfinite(last)
    assert np.array_equal(final[on], last[on])


def test_entries_are_never_into_an_unsafe_gap():
    """Every vehicle that enters has, at its first row, an IDM acceleration of at least
    -a_max toward the vehicle ahead in its lane (entry_is_clear / insertion)."""
    from merge_marl.eval.traffic_episode import run_traffic_episode

    sc = get_scenario("inflow-100")
    p = idm.IDMParams()
    checked = 0
    for seed in range(8):
        tr = run_traffic_episode(sc, "egt", seed).trajectory
        heads = np.concatenate((tr.headway, np.full(8, np.nan)))
        inst = sc.sample(np.random.default_rng(seed))
        ramp_T = inst.arrivals.ramp_headway
        for col, agent in enumerate(tr.agents):
            rows = np.flatnonzero(np.isfinite(tr.s[:, col]))
            k = rows[0]
            if k == 0:
                continue
            lane = tr.in_main[k] if agent.startswith("mv_") else (
                tr.ramp_columns & ~tr.in_main[k] & np.isfinite(tr.s[k]))
            ahead = [j for j in np.flatnonzero(lane) if j != col and tr.s[k, j] > tr.s[k, col]]
            if not ahead:
                continue
            j = min(ahead, key=lambda j: tr.s[k, j])
            T = heads[col] if agent.startswith("mv_") else ramp_T[inst.ramp_arrival(agent)]
            gap = tr.s[k, j] - tr.s[k, col] - road.VEHICLE_LENGTH
            a = idm.idm_acceleration(tr.v[k, col], gap, tr.v[k, col] - tr.v[k, j], T, p)
            assert a >= -p.a_max - 1e-9, (seed, agent, k, gap)
            checked += 1
    assert checked > 100


def test_max_cycles_sizes_the_pool_between_episodes_only():
    env = merge_marl.parallel_env("inflow-25")
    assert len(env.possible_agents) == 43
    env.max_cycles = 4  # 0.4 s: only the initial road can take part
    assert env.possible_agents == [f"mv_{k}" for k in range(10)]
    env.max_cycles = None
    assert len(env.possible_agents) == 43
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="between episodes"):
        env.max_cycles = 100
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({**{a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents},
                  "hv_7": np.zeros(2, np.float32)})  # not on the road yet


@pytest.mark.parametrize("scenario", ["S1", "inflow-25"])
def test_observing_inside_the_compiled_step_changes_nothing(scenario):
    """The step that observes inside its compiled call (no arrival due) and the one observing in
    a call of its own give the same observations, rewards, flags and infos, step by step."""
    envs = [merge_marl.parallel_env(scenario), merge_marl.parallel_env(scenario)]
    envs[1]._fused_observation = False
    rng = np.random.default_rng(7)
    for env in envs:
        env.reset(seed=3)
    steps = 0
    while envs[0].agents and steps < 600:
        actions = {a: rng.uniform(-2.0, 1.0, size=2).astype(np.float32) * [1.0, 0.5]
                   for a in envs[0].agents}
        out = [env.step(dict(actions)) for env in envs]
        (obs0, *rest0), (obs1, *rest1) = out
        assert obs0.keys() == obs1.keys()
        for a in obs0:
            np.testing.assert_array_equal(obs0[a], obs1[a], err_msg=f"{a} at step {steps}")
        assert rest0 == rest1
        assert envs[0].agents == envs[1].agents
        steps += 1
    assert steps > 100
