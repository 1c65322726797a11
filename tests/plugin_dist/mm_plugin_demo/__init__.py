"""Plug-in AV policies for merge-marl's tests (a separate distribution, found by entry point).

* ``plugin-cruise``: keeps its speed and merges at 1.0 m/s lateral speed (slower than the
  built-in constant-speed reference), so its results differ from every built-in policy.
* ``plugin-flaky``: ``plugin-cruise``, but ``reset`` raises on seed 3 (an episode that fails).
* ``plugin-slow``: ``plugin-cruise`` that sleeps 0.15 s in ``reset`` (a sweep slow enough to be
  interrupted part-way; the sleep does not change any result).
"""

from __future__ import annotations

import time

import numpy as np


class CruisePolicy:
    """Plug-in test AV: holds its speed, merges at 1.0 m/s lateral speed."""

    role = "av"
    description = "plug-in test AV: holds its speed, merges at 1.0 m/s lateral speed"

    def __init__(self, lateral_speed: float = 1.0) -> None:
        self.lateral_speed = float(lateral_speed)
        self.last_decision: dict = {}

    def reset(self, agent: str, seed: int | None = None) -> None:
        self.last_decision = {"decision": "merge"}

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([0.0, self.lateral_speed if obs[0] >= 0.0 else 0.0], dtype=np.float32)


class FlakyPolicy(CruisePolicy):
    """Plug-in test AV that raises on seed 3 by design."""

    description = "plug-in test AV that raises on seed 3 by design"

    def reset(self, agent: str, seed: int | None = None) -> None:
        if seed == 3:
            raise RuntimeError("plugin-flaky fails on seed 3 by design")
        super().reset(agent, seed)


class SlowPolicy(CruisePolicy):
    """Plug-in test AV that sleeps 0.15 s per reset (results unchanged)."""

    description = "plug-in test AV that sleeps 0.15 s per episode (results unchanged)"

    def reset(self, agent: str, seed: int | None = None) -> None:
        time.sleep(0.15)
        super().reset(agent, seed)
