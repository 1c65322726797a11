"""merge-marl: a PettingZoo benchmark for interactive highway on-ramp merging.

The public names below are imported lazily (PEP 562) so ``import merge_marl`` stays light: the
env pulls in PettingZoo and Gymnasium, the runner pandas, the planners CVXPY, only when used.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "parallel_env": "merge_marl.merge_env",
    "env": "merge_marl.merge_env",
    "raw_env": "merge_marl.merge_env",
    "MergeParallelEnv": "merge_marl.merge_env",
    "Policy": "merge_marl.policy",
    "make_policy": "merge_marl.policy",
    "list_policies": "merge_marl.policy",
    "register_policy": "merge_marl.policy",
    "policy_info": "merge_marl.policy",
    "Scenario": "merge_marl.scenario",
    "RandomScenario": "merge_marl.scenario",
    "ScenarioError": "merge_marl.scenario",
    "get_scenario": "merge_marl.scenario",
    "load_scenario": "merge_marl.scenario",
    "list_scenarios": "merge_marl.scenario",
    "decode": "merge_marl.observation",
    "run_episode": "merge_marl.episode",
    "Episode": "merge_marl.episode",
    "Trajectory": "merge_marl.trajectory",
    "av_env": "merge_marl.gym_env",
    "vector_env": "merge_marl.gym_env",
}

__all__ = [*sorted(_LAZY), "__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'merge_marl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
