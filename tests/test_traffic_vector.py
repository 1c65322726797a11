"""The vector env on the inflow family (:class:`merge_marl.envs.traffic_vector.
MergeTrafficVectorEnv`): each row is the PettingZoo env's episode (fixed roster, AVs controlled,
MVs and human ramp drivers built in) bit for bit, across autoresets, on one and two lanes, with
either reward; its input errors name the problem; Stable-Baselines3 trains one policy for every
AV through the adapter."""

from __future__ import annotations

import numpy as np
import pytest

import merge_marl
from merge_marl.envs.traffic_vector import MergeTrafficVectorEnv


def _actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    act = rng.uniform(-3.0, 3.0, (*shape, 2)).astype(np.float32)  # some outside the box
    act[..., 1] = np.where(rng.random(shape) < 0.3, 1.2, 0.0)
    return act


def _compare(scenario: str, rows: int, seed: int, steps: int, **kwargs) -> int:
    """Step ``vector_env(rows, scenario)`` and ``rows`` PettingZoo envs side by side with the
    same AV actions; assert every AV's observation, reward, flags and infos are equal; return
    the number of autoresets seen."""
    vec = merge_marl.vector_env(rows, scenario, **kwargs)
    assert isinstance(vec, MergeTrafficVectorEnv)
    envs = [merge_marl.parallel_env(scenario, roster="fixed", controlled=("av",),
                                    max_cycles=300, **kwargs) for _ in range(rows)]
    vobs, _ = vec.reset(seed=seed)
    infos = []
    for b, env in enumerate(envs):
        obs, info = env.reset(seed=seed + b)
        infos.append(info)
        for e in range(vec.n_av):
            assert np.array_equal(obs[f"av_{e}"], vobs[b, e])
    pending = [False] * rows
    resets = 0
    rng = np.random.default_rng(seed)
    for t in range(steps):
        act = _actions(rng, (rows, vec.n_av))
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(act)
        for b, env in enumerate(envs):
            if pending[b]:  # NEXT_STEP: the row was reset, its action ignored
                obs, infos[b] = env.reset()
                resets += 1
                pending[b] = False
                assert vrew[b].tolist() == [0.0] * vec.n_av and not vterm[b] and not vtrunc[b]
                for e in range(vec.n_av):
                    assert np.array_equal(obs[f"av_{e}"], vobs[b, e]), (t, b, e)
                continue
            acts = {a: act[b, int(a.split("_")[1])] for a in env.agents
                    if infos[b][a]["active"]}
            obs, rew, term, trunc, infos[b] = env.step(acts)
            for e in range(vec.n_av):
                a = f"av_{e}"
                assert np.array_equal(obs[a], vobs[b, e]), (t, b, a)
                assert rew[a] == vrew[b, e], (t, b, a)
                for key in ("active", "merged", "exited", "clipped"):
                    assert infos[b][a][key] == vinfo[key][b, e], (t, b, a, key)
            assert term["av_0"] == vterm[b] and trunc["av_0"] == vtrunc[b], (t, b)
            assert infos[b]["av_0"]["collision"] == vinfo["collision"][b]
            pending[b] = bool(vterm[b] or vtrunc[b])
    return resets


@pytest.mark.parametrize(("scenario", "kwargs"), [
    ("inflow-100", {}),                  # every ramp vehicle an AV
    ("inflow-25", {}),                   # human ramp drivers beside the AVs
    ("inflow2-25", {"reward": "social"}),  # two lanes, lane changes, the social reward
])
def test_each_row_equals_the_pettingzoo_env_across_autoresets(scenario, kwargs):
    assert _compare(scenario, 2, 40, 620, **kwargs) >= 2


def test_same_step_autoreset_gives_the_final_and_the_next_first_observation():
    nxt = merge_marl.vector_env(2, "inflow-100", max_cycles=150)
    same = merge_marl.vector_env(2, "inflow-100", max_cycles=150, autoreset_mode="same_step")
    a, _ = nxt.reset(seed=5)
    b, _ = same.reset(seed=5)
    assert np.array_equal(a, b)
    act = np.zeros((2, nxt.n_av, 2), np.float32)
    for _ in range(150):
        a, ra, ta, tra, _ = nxt.step(act)
        b, rb, tb, trb, info = same.step(act)
        assert np.array_equal(ra, rb) and np.array_equal(ta, tb) and np.array_equal(tra, trb)
    assert trb.all() and np.array_equal(info["final_obs"], a)
    first, _, _, _, _ = nxt.step(act)  # NEXT_STEP resets now
    assert np.array_equal(first, b)


def test_bad_input_is_named():
    env = merge_marl.vector_env(2, "inflow-100")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, env.n_av, 2)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 2)))
    bad = np.zeros((2, env.n_av, 2))
    bad[1, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"\(1, 1\)"):
        env.step(bad)
    with pytest.raises(ValueError, match="headway"):
        merge_marl.vector_env(2, "inflow-100", mv_kwargs={"headway": 1.0})
    with pytest.raises(ValueError, match="inflow family"):
        MergeTrafficVectorEnv(2, "S1")
    with pytest.raises(ValueError, match="num_envs"):
        merge_marl.vector_env(0, "inflow-25")


@pytest.mark.rl
def test_sb3_trains_one_policy_for_every_av():
    sb3 = pytest.importorskip("stable_baselines3")
    from merge_marl.envs.sb3 import SB3VecEnv

    part = MergeTrafficVectorEnv(2, "inflow-100", autoreset_mode="same_step", max_cycles=150)
    venv = SB3VecEnv([part], normalize_actions=True)
    assert venv.num_envs == 2 * part.n_av and venv.observation_space.shape == (60,)
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2 * part.n_av, 60)
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, device="cpu", seed=0)
    model.learn(total_timesteps=2 * 32 * venv.num_envs)
    assert model.num_timesteps >= 2 * 32 * venv.num_envs
