"""Every info value of every family is a number or a numeric array (issue 23): RL libraries
(TorchRL's PettingZoo wrapper, BenchMARL) turn info values into tensors, and a Python object
among them (the named view infos once carried) stops them while they build their specs. The
named view is ``merge_marl.decode(agent, obs)``."""

from __future__ import annotations

import numbers

import numpy as np
import pytest

import merge_marl
from merge_marl.sim.scenario import list_scenarios


def _numeric(value) -> bool:
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "biuf"
    return isinstance(value, bool | numbers.Number | np.bool_ | np.number)


def _actions(env) -> dict:
    return {a: np.array([0.0, 1.0 if a.startswith("av_") else 0.0], np.float32)
            for a in env.agents}


def _walk(infos: dict, where: str) -> set[str]:
    keys = set()
    for agent, info in infos.items():
        for key, value in info.items():
            assert _numeric(value), f"{where}: infos[{agent!r}][{key!r}] = {value!r}"
            keys.add(key)
    return keys


@pytest.mark.parametrize("scenario", [*list_scenarios(), {"family": "random", "n_lanes": 3}])
def test_every_info_value_of_the_parallel_env_is_numeric(scenario):
    env = merge_marl.parallel_env(scenario, duration_s=6.0)
    obs, infos = env.reset(seed=1)
    keys = _walk(infos, f"{scenario} reset")
    while env.agents:
        obs, _, _, _, infos = env.step(_actions(env))
        keys |= _walk(infos, f"{scenario} step {env.world.step_count[0]}")
    assert "view" not in keys and {"collision", "merged", "clipped", "step"} <= keys
    agent = next(iter(obs))
    assert merge_marl.decode(agent, obs[agent])  # the named view lives here


def test_every_info_value_of_the_gymnasium_envs_is_numeric():
    env = merge_marl.av_env("S1")
    _, info = env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, step_info = env.step(np.array([0.0, 1.0], np.float32))
    _walk({"av": info, "av step": step_info}, "av_env")
    vec = merge_marl.vector_env(4, "random", n_lanes=2)
    _, info = vec.reset(seed=0)
    _, _, _, _, step_info = vec.step(np.tile(np.array([0.0, 1.0], np.float32), (4, 1)))
    _walk({"vector": info, "vector step": step_info}, "vector_env")
