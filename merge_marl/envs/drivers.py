"""Built-in drivers of the vehicles that are not agents: the factories of MV, AV and human ramp
driver policies that :func:`merge_marl.run_episode` and the parallel env's ``controlled`` option
share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from merge_marl.registry import Policy, get_factory, make_policy
from merge_marl.sim.human import driver_kwargs

#: Vehicle kinds an env can expose as agents (``controlled``): AVs, main-road MVs and human
#: ramp drivers (the inflow family's ``hv_k``).
KINDS = ("av", "mv", "hv")


def agent_kind(agent: str) -> str:
    """``"av"``, ``"mv"`` or ``"hv"``: the kind of vehicle an agent id names (``av_0``,
    ``mv_3``, ``hv_1``)."""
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


def _factory(spec: str | Callable[..., Policy], what: str) -> Callable[..., Policy]:
    if isinstance(spec, str):
        return get_factory(spec)  # resolve the name once, not once per vehicle
    if isinstance(spec, type) or (callable(spec) and not isinstance(spec, Policy)):
        return spec
    raise TypeError(f"{what} must be a registered name or a factory: every vehicle needs its "
                    f"own instance, got an instance of {type(spec).__name__}")


def mv_factory(mv_policy: str | Callable[..., Policy],
               mv_kwargs: dict[str, Any]) -> Callable[[float, Any], Policy]:
    """``new(headway, instance)``: one MV driver, built with the scenario fields its factory
    declares (:func:`merge_marl.sim.human.driver_kwargs`) and ``mv_kwargs`` on top; the
    factory is called as ``factory(headway=T, **kwargs)``."""
    factory = _factory(mv_policy, "mv_policy")
    return lambda headway, inst: factory(headway=headway,
                                         **driver_kwargs(factory, inst, mv_kwargs))


def batchable_mvs(mv_policy: Any, mv_kwargs: dict[str, Any] | None) -> bool:
    """Whether built-in MVs of ``mv_policy`` (with ``mv_kwargs``) can be driven as one batch
    (:class:`merge_marl.sim.driver_bank.DriverBank`): the registered ``idm`` policy, by name or
    as its factory, with no ``headway`` in ``mv_kwargs`` (the scenario gives each MV its own)."""
    if "headway" in (mv_kwargs or {}):
        return False
    return mv_policy == "idm" if isinstance(mv_policy, str) else mv_policy is get_factory("idm")


def hv_factory(hv_policy: str | Callable[..., Policy]) -> Callable[..., Policy]:
    """``new(headway, lead, lag, instance)``: one human ramp driver, called as
    ``factory(headway=T, critical=CriticalGap(lead, lag), params=IDMParams(reaction_delay=...,
    response_lag=...))`` with the scenario's driver fields (``ramp-idm``'s signature)."""
    from merge_marl.sim.gap_acceptance import CriticalGap
    from merge_marl.sim.idm import IDMParams

    factory = _factory(hv_policy, "hv_policy")

    def new(headway: float, lead: float, lag: float, inst: Any) -> Policy:
        params = IDMParams(reaction_delay=inst.reaction_delay, response_lag=inst.response_lag,
                           ease_off_gap=inst.mv_ease_off_gap,
                           ease_off_decel=inst.mv_ease_off_decel,
                           anticipation=inst.mv_anticipation, model=inst.mv_model)
        return factory(headway=headway, critical=CriticalGap(lead, lag), params=params,
                       lane_change_acc=True)
    return new


def build_driver(agent: str, instance: Any, new_av: Callable[[Any], Policy],
                 new_mv: Callable[[float, Any], Policy],
                 new_hv: Callable[..., Policy]) -> Policy:
    """The driver of vehicle ``agent`` in ``instance`` from the factories above: an MV with its
    headway, an AV, a human ramp driver with its headway and critical gaps (its arrival's,
    ``InflowInstance.ramp_arrival``). Not reset."""
    kind, number = agent_kind(agent), int(agent.split("_", 1)[1])
    if kind == "mv":
        return new_mv(float(instance.headway[number]), instance)
    if kind == "av":
        return new_av(instance)
    k = instance.ramp_arrival(agent)
    return new_hv(float(instance.arrivals.ramp_headway[k]), float(instance.critical_lead[k]),
                  float(instance.critical_lag[k]), instance)


def av_factory(av_policy: str | type | Policy, n_av: int,
               av_kwargs: dict[str, Any] | None = None) -> Callable[[Any], Policy]:
    """``new(instance)``: one AV driver per call. A registered name or a class gives a new
    instance each call, built with the scenario fields its factory declares
    (:func:`merge_marl.sim.human.driver_kwargs`: ``ramp-idm`` reads the driver model) and
    ``av_kwargs`` on top; an instance can drive one AV only (``ValueError`` when ``n_av > 1``)
    and takes no ``av_kwargs``."""
    av_kwargs = dict(av_kwargs or {})
    if isinstance(av_policy, str | type):
        factory = _factory(av_policy, "av_policy")  # an unknown name fails here, not at entry
        return lambda inst: factory(**driver_kwargs(factory, inst, av_kwargs))
    if av_kwargs:
        raise TypeError("av_kwargs only apply when av_policy is a registered name or a class")
    if n_av > 1:
        raise ValueError(f"av_policy is an instance, but the scenario has {n_av} AVs and each "
                         "needs its own: give a registered name or a class")
    instance = make_policy(av_policy)
    return lambda inst: instance
