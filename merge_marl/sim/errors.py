"""The scenario error, shared by every scenario family (:mod:`merge_marl.sim.scenario`,
:mod:`merge_marl.sim.inflow`, :mod:`merge_marl.sim.inflow_scenario`)."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario name, file or field is invalid. The message names the problem."""
