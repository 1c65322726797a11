"""Stable-Baselines3's ``VecEnv`` interface over the batched vector env (optional extra ``rl``).

:class:`SB3VecEnv` joins one or more :class:`merge_marl.envs.gym_env.MergeVectorEnv` (one per
scenario, say) into one SB3 ``VecEnv`` of ``sum(num_envs)`` sub-envs, so PPO trains on the
compiled batched core instead of SB3's ``DummyVecEnv`` of single envs (``benchmarks/
train_ppo.py`` measures both). A :class:`merge_marl.envs.traffic_vector.MergeTrafficVectorEnv`
(inflow traffic) joins as ``num_envs * n_av`` sub-envs, one per AV (``row * n_av + e`` is AV
``av_e`` of row ``row``): one policy for every AV, each on its own observation (parameter
sharing); an AV not on the road is a sub-env with a zero observation and reward 0, and every AV
of a row is done when its episode ends. Conventions are SB3's
(``stable_baselines3.common.vec_env``):

* ``reset()`` returns the observations only, seeded by ``seed(k)`` (sub-env ``i`` of the
  joined env gets ``k + i``; each part's own generators continue otherwise);
* ``step_wait()`` returns ``(obs, rewards, dones, infos)`` with ``dones = terminated |
  truncated``; a sub-env that ends is reset in the same step (the parts run with
  ``autoreset_mode="same_step"``), its ``infos[i]["terminal_observation"]`` is the final
  observation and ``infos[i]["TimeLimit.truncated"]`` is True for a truncation (SB3 bootstraps
  those); ``infos[i]`` also holds ``collision``, ``merged`` and ``merge_failed`` of the step (of
  the episode that ended, on a done step) and ``scenario``.

Rewards are the vector env's (the PettingZoo env's AV reward), float32 as SB3 expects.

With ``normalize_actions=True`` the action space is ``Box(-1, 1, (2,))`` and an action ``u`` is
applied as ``low + (clip(u, -1, 1) + 1) (high - low) / 2`` of the env's box (``[-6, 3]`` m/s^2,
``[-1.5, 1.5]`` m/s): SB3's Gaussian policies assume a symmetric unit box (its ``check_env``
warns otherwise), and :func:`scale_action` is the one map, used by the shipped ``ppo`` policy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from merge_marl.envs.gym_env import MergeVectorEnv, single_spaces, vector_env
from merge_marl.envs.traffic_vector import MergeTrafficVectorEnv
from merge_marl.sim.road import scale_action

INFO_KEYS = ("collision", "merged", "merge_failed")


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``parts`` (``MergeVectorEnv`` or ``MergeTrafficVectorEnv``
    instances built with ``autoreset_mode="same_step"``), concatenated in order."""

    def __init__(self, parts: Sequence[MergeVectorEnv | MergeTrafficVectorEnv],
                 normalize_actions: bool = False) -> None:
        parts = list(parts)
        if not parts:
            raise ValueError("SB3VecEnv needs at least one MergeVectorEnv")
        for p in parts:
            if not isinstance(p, MergeVectorEnv | MergeTrafficVectorEnv):
                raise TypeError(f"parts must be MergeVectorEnv or MergeTrafficVectorEnv "
                                f"instances, got {type(p).__name__}")
            if p.autoreset_mode.name != "SAME_STEP":
                raise ValueError("build the parts with autoreset_mode='same_step' (SB3 resets a "
                                 "finished sub-env in the step that ends it)")
        self.parts = parts
        self.normalize_actions = bool(normalize_actions)
        # sub-envs per row: one per AV
        self._per_row = [p.n_av if isinstance(p, MergeTrafficVectorEnv) else 1 for p in parts]
        self._bounds = np.cumsum([0] + [p.num_envs * k for p, k in
                                        zip(parts, self._per_row, strict=True)])
        obs_space, box = single_spaces()  # one AV's
        act_space = spaces.Box(-1.0, 1.0, (2,), np.float32) if self.normalize_actions else box
        super().__init__(int(self._bounds[-1]), obs_space, act_space)
        self._actions: np.ndarray | None = None

    @classmethod
    def for_scenarios(cls, scenarios: Sequence[str], envs_per_scenario: int,
                      normalize_actions: bool = False, **kwargs: Any) -> SB3VecEnv:
        """One ``vector_env(envs_per_scenario, scenario, autoreset_mode="same_step",
        **kwargs)`` per scenario (an inflow scenario: its every AV a sub-env), joined."""
        return cls([vector_env(envs_per_scenario, sc, autoreset_mode="same_step", **kwargs)
                    for sc in scenarios], normalize_actions=normalize_actions)

    # ------------------------------------------------------------------ SB3 protocol
    def reset(self) -> np.ndarray:
        obs = []
        for j, p in enumerate(self.parts):
            lo, hi = self._bounds[j], self._bounds[j + 1]
            seeds = self._seeds[lo:hi:self._per_row[j]]  # a row: its first sub-env's seed
            seed = None if any(s is None for s in seeds) else [int(s) for s in seeds]
            o, _ = p.reset(seed=seed)
            obs.append(o.reshape(-1, o.shape[-1]))
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        self._actions = scale_action(actions) if self.normalize_actions else actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_async() first")
        obs, rew, done, infos = [], [], [], []
        for j, p in enumerate(self.parts):
            lo, hi = self._bounds[j], self._bounds[j + 1]
            k, B = self._per_row[j], p.num_envs
            act = self._actions[lo:hi]
            o, r, te, tr, info = p.step(act.reshape(B, k, 2)
                                        if isinstance(p, MergeTrafficVectorEnv) else act)
            # everything per sub-env (a row's flags for each of its AVs)
            ended, truncated = np.repeat(te | tr, k), np.repeat(tr & ~te, k)
            flags = {key: np.broadcast_to(info[key].reshape(B, -1), (B, k)).reshape(-1)
                     for key in INFO_KEYS}
            final = info.get("final_obs")
            final = None if final is None else final.reshape(B * k, -1)
            name = p.scenario.name
            for n in range(B * k):
                d = {key: bool(flags[key][n]) for key in INFO_KEYS}
                d["scenario"] = name
                if ended[n]:
                    d["terminal_observation"] = final[n]
                    d["TimeLimit.truncated"] = bool(truncated[n])
                infos.append(d)
            obs.append(o.reshape(B * k, -1))
            rew.append(np.asarray(r).reshape(-1))
            done.append(ended)
        self._actions = None
        return (np.concatenate(obs), np.concatenate(rew).astype(np.float32),
                np.concatenate(done), infos)

    def close(self) -> None:
        for p in self.parts:
            p.close()

    def _part_of(self, indices) -> list[tuple[MergeVectorEnv, int]]:
        out = []
        for i in self._get_indices(indices):
            j = int(np.searchsorted(self._bounds, i, side="right") - 1)
            out.append((self.parts[j], i - int(self._bounds[j])))
        return out

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(p, attr_name) for p, _ in self._part_of(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for p, _ in self._part_of(indices):
            setattr(p, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [getattr(p, method_name)(*method_args, **method_kwargs)
                for p, _ in self._part_of(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
