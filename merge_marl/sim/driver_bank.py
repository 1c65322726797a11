"""The built-in human MV drivers as a batch: :class:`Drivers` (``(B, M)``, after their reaction
delay: the vector env's and the likelihood estimator's), :class:`DriverBank` (with the reaction
delay: the ``idm`` policy's, 1 x 1, and the PettingZoo env's built-in MVs) and
:class:`OneDriver` (one driver after its delay, a scalar call).

Each step a driver, from what it perceived (:mod:`merge_marl.sim.idm`'s reactive IDM and
response lag, :mod:`merge_marl.sim.lane_change`'s MOBIL lane changes on several lanes),
commands an acceleration and a lateral speed. This module only holds their state and calls
the compiled kernels in order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from merge_marl import games
from merge_marl.sim import road
from merge_marl.sim.delay import DelayLine
from merge_marl.sim.human import omega_from_headway, scenario_kwargs
from merge_marl.sim.idm import (
    IDMParams,
    anticipate,
    check_rule,
    driver_config,
    lag_step,
    param_vector,
    rate_bounds,
    reactive_idm,
    relax_headway,
)
from merge_marl.sim.lane_change import DRIVER_B_SAFE, lane_change_step, mobil_vector
from merge_marl.sim.mobil import MobilParams
from merge_marl.sim.observation import MV_INDEX

_LEFT, _RIGHT = MV_INDEX["left_lane"], MV_INDEX["right_lane"]


class Drivers:
    """The built-in human drivers of a ``(B, M)`` batch after their reaction delay: the reactive
    IDM (:func:`reactive_idm`, with the decision hysteresis) commands an acceleration, the
    response lag (:func:`lag_step`) turns it into the applied one. The one implementation for
    the ``idm`` policy (:class:`DriverBank`, a 1 x 1 batch), the env's built-in MVs and the
    vector env.

    ``headway`` (s) and ``omega`` ``(B, M)`` are read at every step (a caller may rewrite rows
    of them, as the vector env's autoreset does); the state (applied accelerations, decisions)
    lives here, and :meth:`reset` restarts rows: their first command is applied as it is."""

    def __init__(self, params: IDMParams, rule: str, headway: np.ndarray,
                 omega: np.ndarray) -> None:
        check_rule(rule, "rule")
        if headway.shape != omega.shape or headway.ndim != 2:
            raise ValueError(f"headway and omega must be (B, M) arrays of one shape, got "
                             f"{headway.shape} and {omega.shape}")
        # read at every step; a read-only array cannot be rewritten anyway, so it is copied
        # (the kernels then see one layout and flag: Numba compiles each anew)
        self.headway = headway if headway.flags.writeable else headway.copy()
        self.omega = omega if omega.flags.writeable else omega.copy()
        self._prm = param_vector(params)
        self._game = rule == "game"
        self._hold = params.hold_steps
        self._gain = params.lag_gain
        self._lag_on = params.response_lag > 0
        self._emergency = float(params.emergency_decel)
        self._tau = float(params.reaction_delay) if params.anticipation else 0.0
        self._v3 = params.model == "v3"
        self._starts_lagged = params.starts_lagged
        # merge_v3's rate bounds per step (merge_v2: none), lag_step
        self._rates = rate_bounds(params)
        self._relax_gain = road.TS / float(params.relax_time)
        shape = headway.shape
        self.effective_headway = np.full(shape, np.nan)  # merge_v3's relaxing headway (s)
        self._last_gap = np.full(shape, np.inf)         # merge_v3: last gap to the leader (m)
        self.command = np.zeros(shape)   # commanded (IDM/ACC) acceleration, m/s^2
        self.applied = np.zeros(shape)   # applied acceleration after the lag, m/s^2
        self.reactive = np.zeros(shape, dtype=np.bool_)
        self.yielding = np.zeros(shape, dtype=np.bool_)
        # lane changes (merge_marl.sim.lane_change): the state of each driver's manoeuvre
        self._mobil = mobil_vector(MobilParams(rule=params.lane_rule, b_safe=DRIVER_B_SAFE))
        self.lateral = np.zeros(shape)  # lateral speed command, m/s
        self.lane_direction = np.zeros(shape, dtype=np.int8)
        self.lane_target = np.zeros(shape)
        self.own_y = np.full(shape, np.nan)
        self.lane_wait = np.zeros(shape, dtype=np.int64)
        self.courtesy = np.zeros(shape, dtype=np.bool_)
        self._lagged = np.zeros(shape, dtype=np.bool_)  # per driver: one may enter mid-episode
        self._last = np.full(shape, -1, dtype=np.int8)
        self._since = np.zeros(shape, dtype=np.int64)
        self._stood = np.zeros(shape, dtype=np.int64)  # merge_v3's yield patience
        self.reset()

    def reset(self, rows: np.ndarray | slice | tuple = slice(None)) -> None:
        """Start new drivers: in ``rows`` (all by default: new episodes), or, given a
        ``(rows, columns)`` index, those drivers only (vehicles that enter mid-episode)."""
        self._lagged[rows] = self._starts_lagged  # IDMParams.starts_lagged
        self.applied[rows] = 0.0
        self._last[rows] = -1
        self._since[rows] = 0
        self._stood[rows] = 0
        self.lane_direction[rows] = 0
        self.own_y[rows] = np.nan
        self.lane_wait[rows] = 0
        self.courtesy[rows] = False
        self.lateral[rows] = 0.0
        if self._v3:
            self.effective_headway[rows] = np.nan
            self._last_gap[rows] = np.inf

    def step(self, obs: np.ndarray, lo: int = 0, hi: int | None = None) -> np.ndarray:
        """Applied accelerations ``(hi - lo, M)`` (m/s^2, a view) of rows ``lo:hi`` from their
        perceived observations ``obs`` ``(hi - lo, M, MV_OBS_DIM)`` (float64, any strides)."""
        if not obs.flags.writeable or (obs.flags.f_contiguous and not obs.flags.c_contiguous):
            # Numba compiles each array layout and flag anew: a read-only or column-major
            # observation (a one-row batch's transposed view) takes the common C layout
            obs = np.ascontiguousarray(obs)
            if not obs.flags.writeable:
                obs = obs.copy()
        if lo == 0 and hi is None:  # the whole batch (the policy's 1 x 1 call): no views
            arrays = (self.headway, self.omega, self.command, self.reactive, self.yielding,
                      self._last, self._since, self._stood, self.applied, self._lagged,
                      self.effective_headway, self._last_gap)
        else:
            r = slice(lo, hi)
            arrays = (self.headway[r], self.omega[r], self.command[r], self.reactive[r],
                      self.yielding[r], self._last[r], self._since[r], self._stood[r],
                      self.applied[r], self._lagged[r], self.effective_headway[r],
                      self._last_gap[r])
        hw, om, cmd, reactive, yielding, last, since, stood, applied, lagged, eff, gaps = arrays
        if self._tau > 0.0:  # temporal anticipation: what it perceived, extrapolated to now
            seen = np.empty(obs.shape)
            anticipate(obs, self._tau, seen)
            obs = seen
        if self._v3:  # merge_v3 follows with the relaxing headway
            relax_headway(obs, hw, eff, gaps, self._relax_gain, road.VEHICLE_LENGTH,
                          self._prm[0], games.V_MIN)
            hw = eff
        reactive_idm(obs, hw, om, self._prm, self._game, cmd, reactive, yielding, last, since,
                     stood, self._hold)
        if obs.shape[0] * obs.shape[1] > 1 or obs[0, 0, _LEFT] > 0.5 or obs[0, 0, _RIGHT] > 0.5:
            # MOBIL, on several lanes (one driver on one lane: nowhere to go, skip the call)
            self._lane_changes(obs, hw, om, cmd, reactive, lo, hi)
        lag_step(applied, cmd, self._gain, self._emergency, lagged, *self._rates)
        lagged[:] = self._lag_on
        return applied

    def _lane_changes(self, obs, hw, om, cmd, reactive, lo, hi) -> None:
        """The lateral commands of rows ``lo:hi`` (:mod:`merge_marl.sim.lane_change`; on one
        lane the kernel finds nowhere to go and commands 0)."""
        r = slice(lo, hi)
        lane_change_step(obs, hw, om, self._prm, self._mobil, cmd, reactive,
                         self.lane_direction[r], self.lane_target[r], self.own_y[r],
                         self.lane_wait[r], self.courtesy[r], self.lateral[r])


def idm_styles(instances: Sequence[Any], width: int,
               omega: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Time headway (s) and style ``(len(instances), width)`` of the ``idm`` drivers of each
    scenario instance's MVs, ``mv_k`` at column ``k``: its headway and ``omega(T)``, or the
    ``omega`` override (columns past the instance's MVs: 1 s, no vehicle drives with them)."""
    headway = np.ones((len(instances), width))
    for j, inst in enumerate(instances):
        given = np.asarray(inst.headway, dtype=np.float64)
        headway[j, :given.size] = given
    styles = (np.full(headway.shape, float(omega)) if omega is not None
              else np.asarray(omega_from_headway(headway), dtype=np.float64))
    return headway, styles


class DriverBank:
    """The ``idm`` policy's drivers of a ``(B, M)`` batch, reaction delay included: each acts on
    the observation it received ``reaction_delay`` ago (:class:`merge_marl.sim.delay.DelayLine`;
    a driver that has just started, on its first one) through :class:`Drivers`. Observations
    come in as the env gives them (float32) and actions go out as a policy returns them
    (float32), so a bank drives each vehicle to the bit as one ``idm`` policy per vehicle does
    (the policy itself is a 1 x 1 bank; the PettingZoo env drives its built-in MVs with one).

    ``headway`` (s) and ``omega`` are ``(B, M)`` arrays, as for :class:`Drivers`;
    :meth:`of_instances` builds the bank of scenario instances' MVs as the ``idm`` policy
    builds each of them."""

    def __init__(self, params: IDMParams, rule: str, headway: np.ndarray,
                 omega: np.ndarray, omega_override: float | None = None) -> None:
        self.drivers = Drivers(params, rule, headway, omega)
        self._delay = DelayLine(params.delay_steps)
        self._fresh = np.ones(headway.shape, dtype=np.bool_)
        self._omega_override = omega_override

    @classmethod
    def of_instances(cls, instances: Sequence[Any], width: int,
                     mv_kwargs: dict[str, Any]) -> DriverBank:
        """The bank of ``instances``' MVs (row ``j`` = ``instances[j]``, ``width`` columns):
        the ``idm`` policy's configuration from the scenario's driver fields with
        ``mv_kwargs`` on top (:func:`merge_marl.sim.idm.driver_config`, as
        :func:`merge_marl.envs.drivers.mv_factory` builds one policy), each MV's headway and
        style (:func:`idm_styles`)."""
        cfg = driver_config(**{**scenario_kwargs(instances[0]), **mv_kwargs})
        return cls(cfg.params, cfg.rule, *idm_styles(instances, width, cfg.omega), cfg.omega)

    def restart(self, rows: np.ndarray, instances: Sequence[Any]) -> None:
        """New episodes ``instances`` in rows ``rows``: their MVs' headways and styles, and
        every driver of those rows started afresh."""
        headway, omega = idm_styles(instances, self.drivers.headway.shape[1],
                                    self._omega_override)
        self.drivers.headway[rows] = headway
        self.drivers.omega[rows] = omega
        self.start(rows)

    def start(self, index: np.ndarray | slice | tuple = slice(None)) -> None:
        """Start drivers afresh (all by default; ``index`` as for :meth:`Drivers.reset`): their
        next :meth:`act` acts on its own observation, with no history."""
        self.drivers.reset(index)
        self._fresh[index] = True

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(acceleration (m/s^2), lateral speed (m/s))``, float32 ``(B, M)`` arrays, from this
        step's observations ``obs`` ``(B, M, MV_OBS_DIM)`` (a driver not on the road may get
        any finite observation: its output is the caller's to ignore)."""
        if self._fresh.any():
            self._delay.fill(self._fresh, obs)
            self._fresh[:] = False
        seen = self._delay.push(obs)
        applied = self.drivers.step(np.asarray(seen, dtype=np.float64))
        return applied.astype(np.float32), self.drivers.lateral.astype(np.float32)


class OneDriver:
    """One MV's built-in driver after its reaction delay (:class:`Drivers` of one): the ``idm``
    policy's per-step call. :meth:`reset` starts a new episode."""

    def __init__(self, params: IDMParams, rule: str, headway: float, omega: float) -> None:
        self._drivers = Drivers(params, rule, np.full((1, 1), float(headway)),
                                np.full((1, 1), float(omega)))

    def reset(self) -> None:
        self._drivers.reset()

    def __call__(self, obs: np.ndarray) -> tuple[float, bool, bool]:
        """``(applied accel (m/s^2), reactive, yielding)`` from one perceived observation
        ``(MV_OBS_DIM,)``; the commanded acceleration is ``last_command``."""
        d = self._drivers
        a = d.step(np.asarray(obs, dtype=np.float64).reshape(1, 1, -1))
        return float(a[0, 0]), bool(d.reactive[0, 0]), bool(d.yielding[0, 0])

    @property
    def last_command(self) -> float:
        """The commanded (IDM/ACC) acceleration of the last call (m/s^2)."""
        return float(self._drivers.command[0, 0])

    @property
    def last_lateral(self) -> float:
        """The lateral speed command of the last call (m/s; 0 unless changing lanes)."""
        return float(self._drivers.lateral[0, 0])
