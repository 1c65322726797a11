"""The scenario error and the field checks shared by every scenario family
(:mod:`merge_marl.sim.scenario`, :mod:`merge_marl.sim.inflow`,
:mod:`merge_marl.sim.inflow_scenario`, :mod:`merge_marl.sim.human`)."""

from __future__ import annotations

import math
from typing import Any


class ScenarioError(ValueError):
    """A scenario name, file or field is invalid. The message names the problem."""


def check_field(cond: bool, name: str, value: Any, requirement: str) -> None:
    """Raise :class:`ScenarioError` ``scenario field 'name' <requirement>, got <value>`` unless
    ``cond``."""
    if not cond:
        raise ScenarioError(f"scenario field '{name}' {requirement}, got {value!r}")


def finite_number(x: Any) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
