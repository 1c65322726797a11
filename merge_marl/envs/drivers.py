"""Built-in drivers of the vehicles that are not agents: the one factory of MV drivers that
:func:`merge_marl.run_episode` and the parallel env's ``controlled`` option share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from merge_marl.registry import Policy, get_factory
from merge_marl.sim.human import driver_kwargs

#: Vehicle kinds an env can expose as agents (``controlled``): the AV and the main-road MVs.
KINDS = ("av", "mv")


def agent_kind(agent: str) -> str:
    """``"av"`` or ``"mv"``: the kind of vehicle an agent id names (``av_0``, ``mv_3``)."""
    return agent.split("_", 1)[0]


def check_controlled(controlled: Any) -> tuple[str, ...]:
    """``controlled`` as a tuple of kinds, or a ``ValueError`` naming the problem: a non-empty
    sequence of distinct :data:`KINDS`."""
    if isinstance(controlled, str) or not hasattr(controlled, "__iter__"):
        raise ValueError(f"controlled must be a sequence of vehicle kinds from {KINDS}, e.g. "
                         f"('av',), got {controlled!r}")
    kinds = tuple(controlled)
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds or len(set(kinds)) != len(kinds):
        raise ValueError(f"controlled must list distinct vehicle kinds from {KINDS} (at least "
                         f"one), got {controlled!r}")
    return kinds


def mv_factory(mv_policy: str | Callable[..., Policy],
               mv_kwargs: dict[str, Any]) -> Callable[[float, Any], Policy]:
    """``new(headway, instance)``: one MV driver, built with the scenario fields its factory
    declares (:func:`merge_marl.sim.human.driver_kwargs`) and ``mv_kwargs`` on top."""
    if isinstance(mv_policy, str):
        factory = get_factory(mv_policy)  # resolve the name once, not once per MV
    elif isinstance(mv_policy, type) or (callable(mv_policy)
                                         and not isinstance(mv_policy, Policy)):
        factory = mv_policy
    else:
        raise TypeError("mv_policy must be a registered name or a factory called as "
                        "factory(headway=T, **mv_kwargs): every MV needs its own instance, got "
                        f"an instance of {type(mv_policy).__name__}")
    return lambda headway, inst: factory(headway=headway,
                                         **driver_kwargs(factory, inst, mv_kwargs))
