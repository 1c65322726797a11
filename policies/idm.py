"""IDM main-road vehicle policy with a sampled driving style, reacting to the AV, changing lanes
with MOBIL on several lanes (:mod:`merge_marl.sim.lane_change`).

The arithmetic is a 1 x 1 :class:`merge_marl.sim.driver_bank.DriverBank` (the compiled reactive
IDM and response lag the vector env runs for its whole batch, and the reaction delay: the MV acts
on the observation it received ``reaction_delay`` seconds ago; before that much history exists,
on its first observation); this class adds the MV's own style and the policy interface. Its
scenario fields: ``reaction_delay``, ``mv_rule``, ``response_lag`` and the rest of
:data:`merge_marl.sim.human.SCENARIO_KWARGS`
(``mv_lane_rule``: MOBIL's rule). Its action is ``[acceleration, lateral speed]``.
"""

from __future__ import annotations

import numpy as np

from merge_marl.sim.driver_bank import DriverBank
from merge_marl.sim.human import SCENARIO_KWARGS
from merge_marl.sim.idm import IDMParams, driver_config
from merge_marl.sim.scenario import omega_from_headway


class IDMPolicy:
    """IDM MV with headway-derived style; yields or accelerates against a cut-in."""

    role = "mv"
    #: scenario fields this driver reads (``reaction_delay``, ``mv_rule`` -> ``rule``)
    scenario_kwargs = SCENARIO_KWARGS
    description = "IDM main-road driver (style from its time headway), reactive to the AV's cut-in"

    def __init__(self, headway: float = 1.5, omega: float | None = None, rule: str = "game",
                 params: IDMParams | None = None, **idm_overrides: float) -> None:
        """``headway``: IDM time headway T (s); ``omega``: style (default ``omega(T)``);
        ``rule``: ``"game"`` (best response in the 2x2 game) or ``"gap"`` (gap acceptance);
        ``params``/``idm_overrides``: IDM parameters (:class:`merge_marl.sim.idm.IDMParams`)."""
        if not np.isfinite(headway) or headway <= 0:
            raise ValueError(f"headway must be a positive number of seconds, got {headway!r}")
        cfg = driver_config(rule, params, omega, **idm_overrides)
        self.params, self.rule = cfg.params, cfg.rule
        self.headway = float(headway)
        self.omega = float(omega_from_headway(headway) if cfg.omega is None else cfg.omega)
        self._bank = DriverBank(self.params, self.rule, np.full((1, 1), self.headway),
                                np.full((1, 1), self.omega))
        self.agent: str | None = None
        self.last_decision: dict = {}

    def reset(self, agent: str, seed: int | None = None) -> None:
        self.agent = agent
        self._bank.start()
        self.last_decision = {}

    def act(self, obs: np.ndarray) -> np.ndarray:
        accel, lateral = self._bank.act(np.asarray(obs).reshape(1, 1, -1))
        d = self._bank.drivers
        reactive = bool(d.reactive[0, 0])
        self.last_decision = {"reactive": reactive,
                              "decision": ("yield" if d.yielding[0, 0] else "accelerate")
                              if reactive else "follow"}
        return np.array([accel[0, 0], lateral[0, 0]], dtype=np.float32)
