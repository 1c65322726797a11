"""The learned baseline: a PPO policy trained on the vector env, run in NumPy alone.

Trained by ``benchmarks/train_ppo.py`` (Stable-Baselines3 PPO, optional extra ``rl``) on the
merge_v2 AV observation (``AV_OBS_DIM`` = 60 floats, :mod:`merge_marl.sim.observation`) for
**6,004,736 env steps, 366 s of wall time** on the 2-core reference machine; the training facts
(env steps, wall time, scenarios, seed) are stored in the weights file and returned by
:func:`training_facts`. What it saw: S1, S2, S3 and the random family (8 sub-envs
each, ``MergeVectorEnv(autoreset_mode="same_step")`` joined by
:class:`merge_marl.envs.sb3.SB3VecEnv`), the env's AV reward (progress, jerk penalty, merge
bonus, collision and merge-failure penalties: :mod:`merge_marl.sim.rewards`), observations
normalised by SB3's ``VecNormalize`` (statistics frozen at the end of training and shipped).
Training episodes come from generators seeded 900000 + i, disjoint from every evaluation seed.

Inference, exactly SB3's deterministic ``predict``: ``x = clip((obs - mean) / sqrt(var + eps),
-clip, clip)``; two tanh layers of 64; the linear output is the Gaussian's mean ``u`` in the
unit box (a weights file with ``squash``, from ``train_ppo.py --squash``: ``tanh(u)``),
clipped to ``[-1, 1]`` and mapped onto the AV's action box
(:func:`merge_marl.sim.road.scale_action`: ``[-6, 3]`` m/s^2, ``[-1.5, 1.5]`` m/s).
No torch at run time; weights in ``ppo_weights.npz`` beside this module (40 kB).

What it does (docs/rl.md, fresh seeds 5000-5039 per scenario): merges in all 40 S1, S2 and S3
episodes without collision, ahead of the platoon leader ``mv_4``, accelerating at the box's
3 m/s^2 (the reward has no term for the MVs); on the random family it merged in 16 and collided
in 5 of 40.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from merge_marl.sim.road import scale_action

WEIGHTS = Path(__file__).with_name("ppo_weights.npz")


@lru_cache(maxsize=4)
def _load(path: str) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as z:
        return network({k: z[k] for k in z.files})


def network(arrays: dict[str, Any]) -> dict[str, Any]:
    """The arrays of a weights file (``W{k}``, ``b{k}``, ``obs_mean``, ``obs_var``,
    ``clip_obs``, ``epsilon``, optional ``squash``) as the network :func:`_forward` runs:
    ``layers`` the ``(W, b)`` pairs in order, ``squash`` a bool."""
    data = dict(arrays)
    n = sum(1 for k in data if k.startswith("W"))
    data["layers"] = [(data[f"W{k}"], data[f"b{k}"]) for k in range(n)]
    data["squash"] = bool(data.get("squash", False))  # (weights before the option: False)
    return data


def normalised(d: dict[str, Any], obs: np.ndarray) -> np.ndarray:
    """The network's input: ``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` as float32
    (SB3 feeds its network float32; the imitation network trained on the same)."""
    x = np.asarray(obs, dtype=np.float64)
    return np.clip((x - d["obs_mean"]) / np.sqrt(d["obs_var"] + float(d["epsilon"])),
                   -float(d["clip_obs"]), float(d["clip_obs"])).astype(np.float32)


def training_facts(path: str | Path = WEIGHTS) -> dict[str, Any]:
    """The training budget and setup stored with the weights (JSON fields of train_ppo.py)."""
    return json.loads(str(_load(str(path))["facts"]))


def unit_actions(obs: np.ndarray, path: str | Path = WEIGHTS) -> np.ndarray:
    """SB3's deterministic action (the Gaussian mean, or its tanh for a squashed policy; unit
    box, not yet clipped) for observations ``obs`` ``(..., AV_OBS_DIM)`` (60 floats, the
    merge_v2 AV layout of :mod:`merge_marl.sim.observation`): the pure-NumPy forward pass."""
    return _forward(_load(str(path)), obs)


def _forward(d: dict[str, Any], obs: np.ndarray) -> np.ndarray:
    x = normalised(d, obs).astype(np.float64)
    layers = d["layers"]
    for W, b in layers[:-1]:
        x = np.tanh(x @ W.T + b)
    W, b = layers[-1]
    u = x @ W.T + b
    return np.tanh(u) if d["squash"] else u  # a squashed (gSDE) policy: tanh of the mean


class PPOPolicy:
    """AV policy: the shipped PPO network (module docstring), deterministic."""

    role = "av"
    description = "PPO (Stable-Baselines3) trained on the vector env, NumPy inference"

    def __init__(self, weights: str | Path = WEIGHTS) -> None:
        weights = Path(weights)
        if not weights.is_file():
            raise ValueError(f"{type(self).__name__} weights not found: {weights}")
        self.weights = weights
        self._net = _load(str(weights))
        self.last_decision: dict = {}

    def reset(self, agent: str, seed: int | None = None) -> None:
        if not agent.startswith("av_"):
            raise ValueError(f"{type(self).__name__} drives an AV (av_k), not {agent!r}")
        self.last_decision = {"decision": "learned"}

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"{type(self).__name__} got a non-finite observation")
        u = np.clip(_forward(self._net, obs), -1.0, 1.0)
        return scale_action(u).astype(np.float32)
