"""What the two vector envs (:mod:`merge_marl.envs.gym_env`'s and
:mod:`merge_marl.envs.traffic_vector`'s) share: the autoreset modes (Gymnasium's
``AutoresetMode``: ``NEXT_STEP``, the 1.x default, and ``SAME_STEP``, what Stable-Baselines3
expects), the checks of their common arguments and the per-row seeds."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode


def check_autoreset_mode(autoreset_mode: AutoresetMode | str) -> AutoresetMode:
    """``NEXT_STEP`` or ``SAME_STEP`` (the enum, its value or its lower-case name), or a
    ValueError naming the valid ones."""
    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    names = {k: m for m in modes for k in (m, m.value, m.name.lower())}
    mode = names.get(autoreset_mode) if isinstance(autoreset_mode, str | AutoresetMode) \
        else None
    if mode is None:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in modes]}, "
                         f"got {autoreset_mode!r}")
    return mode


def check_vector_args(num_envs: Any, max_cycles: Any, mv_policy: Any,
                      mv_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """A ValueError naming a bad argument: ``num_envs`` and ``max_cycles`` positive integers,
    ``mv_policy`` ``"idm"`` (the batched drivers are the idm policy's), no ``headway`` in
    ``mv_kwargs`` (the scenario gives each MV its own); returns ``mv_kwargs`` as a new dict."""
    if mv_policy != "idm":
        raise ValueError(f"vector_env drives MVs with the batched IDM only (mv_policy='idm'),"
                         f" got {mv_policy!r}; av_env accepts any registered MV policy")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, int) or max_cycles < 1:
        raise ValueError(f"max_cycles must be a positive integer, got {max_cycles!r}")
    mv_kwargs = dict(mv_kwargs or {})
    if "headway" in mv_kwargs:
        raise ValueError("mv_kwargs may not set 'headway': it comes from the scenario")
    return mv_kwargs


def row_seeds(seed: int | Sequence[int], num_envs: int) -> list[int]:
    """The per-row seeds of ``reset(seed=...)``: ``k + i`` for an integer ``k``, or a sequence
    of ``num_envs`` seeds (a ValueError otherwise)."""
    seeds = ([seed + i for i in range(num_envs)] if isinstance(seed, int | np.integer)
             else list(seed))
    if len(seeds) != num_envs:
        raise ValueError(f"reset(seed=...) got {len(seeds)} seeds for {num_envs} sub-envs")
    return seeds
