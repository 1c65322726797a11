"""merge-marl: a PettingZoo benchmark for interactive highway on-ramp merging.

The public names below are imported lazily (PEP 562) so ``import merge_marl`` stays light: the
env pulls in PettingZoo and Numba, the runner pandas, the planners CVXPY, only when used.
Importing the package registers the Gymnasium id ``merge_marl/MergeAV-v3`` (that imports
Gymnasium itself, about 0.05 s after NumPy, not the env classes).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.3.0"


def _guard_numba_cache() -> None:
    from merge_marl import _numba_cache

    _numba_cache.refresh()  # stale callers of a changed compiled function (module docstring)


_guard_numba_cache()


def _register_gymnasium() -> None:
    from merge_marl.envs import register_gymnasium

    register_gymnasium()


_LAZY = {
    "parallel_env": "merge_marl.merge_v3",  # always the newest versioned env
    "env": "merge_marl.merge_v3",
    "raw_env": "merge_marl.merge_v3",
    "MergeParallelEnv": "merge_marl.envs.parallel",
    "Policy": "merge_marl.registry",
    "make_policy": "merge_marl.registry",
    "list_policies": "merge_marl.registry",
    "register_policy": "merge_marl.registry",
    "policy_info": "merge_marl.registry",
    "Scenario": "merge_marl.sim.scenario",
    "RandomScenario": "merge_marl.sim.scenario",
    "ScenarioError": "merge_marl.sim.scenario",
    "get_scenario": "merge_marl.sim.scenario",
    "load_scenario": "merge_marl.sim.scenario",
    "list_scenarios": "merge_marl.sim.scenario",
    "decode": "merge_marl.sim.observation",
    "run_episode": "merge_marl.eval.episode",
    "Episode": "merge_marl.eval.episode",
    "Trajectory": "merge_marl.eval.trajectory",
    "av_env": "merge_marl.envs.gym_env",
    "vector_env": "merge_marl.envs.gym_env",
}

__all__ = [*sorted(_LAZY), "__version__", "merge_v1", "merge_v2", "merge_v3"]

_register_gymnasium()


def __getattr__(name: str) -> Any:
    if name in ("merge_v1", "merge_v2", "merge_v3"):
        return importlib.import_module(f"merge_marl.{name}")
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'merge_marl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
