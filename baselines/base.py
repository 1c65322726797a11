"""What every baseline shares: the policy glue around its decision (:class:`BasePlanner`) and,
for the MPC-based ones, the longitudinal QP and the 2x2 forward simulation (:class:`MPCPlanner`).

:class:`BasePlanner` does, for NE-MPC, SE-MPC and PGame alike:

* opponent and leader from the priority queue (:func:`queue_neighbours`), the same order as
  EGT's, with two differences (docs/baselines.md, "Second release", with their measured
  effects): the AV's own arrival is projected accelerating at ``QUEUE_ACCEL`` = 1 m/s^2 up to
  ``v_des`` (at its current speed a stopped AV never arrives, so it waited for the whole
  platoon), and a yield is not committed in the queue (each decision is a static game against
  the queue as it is; committed yields made NE-MPC yield to MV after MV and then follow the
  last MV of the platoon);
* decisions every ``decision_every`` steps, the plan's controls applied open loop in between;
* lateral motion: the AV moves toward the main lane at ``VY_MAX`` once it is in the convergence
  area and :func:`lateral_gap_ok` holds (every observed MV, predicted at constant speed over the
  1.2 s lane change, keeps the :func:`lateral_margin` bumper gap: ``2 + 0.5 v_av`` m ahead,
  ``2 + 0.8 v_mv`` m behind); otherwise it holds (or backs off, if partly across);
* end of the convergence area: the command is capped so that braking at
  ``END_RESERVE_DECEL`` = 2 m/s^2 still stops the AV 5 m before the end
  (:func:`merge_marl.planning.lane.end_of_lane_cap` with a reserve), so a blocked AV waits
  instead of failing, and may speed up while there is room (the first release's cap,
  ``-v^2 / (2 (remaining - 5))``, only ever slowed it down: it could not open the fraction of a
  metre a lane change needed in front of an MV following it, and a stopped AV never moved
  again);
* after the merge: IDM car-following (``v0 = v_des``, 1 s headway) behind the nearest MV ahead;
  before it, the command is capped by IDM toward the ramp leader when there is one
  (:func:`merge_marl.planning.priority.ramp_vehicle_cap`, the same headway): ramp vehicles
  follow each other, and the ramp lane's order decides between AVs;
* any exception inside the planner: the MPC's fallback (comfortable braking), counted in
  ``solver_failures``; ``act`` never raises.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from merge_marl.planning.forward_sim import simulate_joint
from merge_marl.planning.lane import end_of_lane_cap
from merge_marl.planning.mpc import U_MAX, U_MIN, LongitudinalMPC, MPCResult, comfortable_braking
from merge_marl.planning.priority import (
    Observed,
    PriorityQueue,
    ramp_vehicle_cap,
    unpack_av_obs,
)
from merge_marl.sim import road
from merge_marl.sim.idm import IDMParams, idm_acceleration

#: Acceleration (m/s^2) of the AV's projected arrival in the baselines' queue
#: (:func:`merge_marl.planning.priority.reachable_arrival`): a comfortable value, well inside
#: the MPC's 2.5 m/s^2 bound.
QUEUE_ACCEL: float = 1.0
#: Braking (m/s^2) a baseline AV keeps in reserve to stop before the end of the convergence
#: area (:func:`merge_marl.planning.lane.end_of_lane_cap`): comfortable, the fallback's.
END_RESERVE_DECEL: float = 2.0
#: Time headway (s) of the baselines' car following: behind the main-lane vehicle ahead after
#: the merge, and behind the ramp leader before it.
FOLLOW_HEADWAY: float = 1.0


#: The lateral gate's margins (bumper to bumper): ``LATERAL_S0 + t v`` with ``t`` =
#: ``LATERAL_T_AHEAD`` times the AV's speed for an MV ahead, ``LATERAL_T_BEHIND`` times the
#: MV's speed for an MV behind.
LATERAL_S0, LATERAL_T_AHEAD, LATERAL_T_BEHIND = 2.0, 0.5, 0.8


def lateral_margin(mv_ahead, v_av, v_mv):
    """The bumper gap (m) the lane change needs: ``LATERAL_S0 + LATERAL_T_AHEAD v_av`` to an MV
    ahead, ``LATERAL_S0 + LATERAL_T_BEHIND v_mv`` to one behind (arrays broadcast)."""
    return np.where(mv_ahead, LATERAL_S0 + LATERAL_T_AHEAD * v_av,
                    LATERAL_S0 + LATERAL_T_BEHIND * v_mv)


def lateral_gap_ok(o: Observed) -> bool:
    """True when the AV can move into the main lane now: every observed MV, predicted at
    constant speed at t = 0, 0.6 and 1.2 s, keeps the :func:`lateral_margin` bumper gap to the
    AV (at constant speed too)."""
    if len(o.ids) == 0:
        return True
    for t in (0.0, 0.6, 1.2):
        d = (o.mv_s + o.mv_v * t) - (o.s + o.v * t)          # > 0: the MV is ahead
        gap = np.abs(d) - road.VEHICLE_LENGTH
        if np.any(gap < lateral_margin(d >= 0, o.v, o.mv_v)):
            return False
    return True


def queue_neighbours(queue: PriorityQueue, o: Observed) -> tuple[int | None, int | None]:
    """``(opponent, leader)`` MV indices: the MV right behind the AV in the queue and the one
    right ahead of it (None when absent)."""
    opp = queue.opponent(o)
    order = queue.order(o)
    i = order.index("av_0")
    leader = int(order[i - 1].split("_")[1]) if i > 0 else None
    return opp, leader


class BasePlanner:
    """Shared glue of the baselines: queue, lateral motion, end-of-lane cap, after-merge IDM,
    decision period with the plan applied in between, fault containment. Subclasses implement
    :meth:`decide` returning ``(plan (accelerations from now, m/s^2), decision dict)``."""

    role = "av"
    description = ""

    def __init__(self, decision_every: int = 5, v_des: float = 12.0,
                 queue_accel: float | None = QUEUE_ACCEL) -> None:
        if not isinstance(decision_every, int) or decision_every < 1:
            raise ValueError(f"decision_every must be a positive integer, got {decision_every!r}")
        if not (math.isfinite(v_des) and v_des > 0):
            raise ValueError(f"v_des must be a positive finite speed, got {v_des!r}")
        self.decision_every = decision_every
        self.v_des = float(v_des)
        self.queue = PriorityQueue(av_accel=queue_accel, v_des=self.v_des if queue_accel else None)
        self.last_decision: dict[str, Any] = {}
        self.decisions = 0  # decide() calls this episode
        self._failures = 0
        self._plan: np.ndarray = np.zeros(0)
        self._k = 0
        self._step = 0

    # -------------------------------------------------------------- policy protocol
    def reset(self, agent: str, seed: int | None = None) -> None:
        if not agent.startswith("av_"):
            raise ValueError(f"{type(self).__name__} drives an AV (av_k), not {agent!r}")
        self.queue.reset()
        self._failures = 0
        self.decisions = 0
        self._plan = np.zeros(0)
        self._k = 0
        self._step = 0
        self._decision: dict[str, Any] = {"decision": "none", "opponent": None}
        self.last_decision = self._record(self._decision)
        self._reset_state()

    def act(self, obs: np.ndarray) -> np.ndarray:
        try:
            o = unpack_av_obs(obs)
            accel, vy = self._act(o)
        except Exception as exc:  # never crash an episode: brake comfortably, count it
            self._failures += 1
            accel, vy = comfortable_braking(float(obs[2])), 0.0  # a NaN obs brakes from 0
            self._decision = {"decision": "fallback", "opponent": None, "error": repr(exc)}
        self._step += 1
        self.last_decision = self._record(self._decision)
        return np.array([accel, vy], dtype=np.float32)

    # -------------------------------------------------------------- shared logic
    def _reset_state(self) -> None:
        """Subclass hook: per-episode state."""

    def _solver_failures(self) -> int:
        return self._failures

    def _record(self, d: dict[str, Any]) -> dict[str, Any]:
        out = dict(d)
        out["solver_failures"] = self._solver_failures()
        return out

    def _act(self, o: Observed) -> tuple[float, float]:
        if o.merged:
            self._decision = {"decision": "merged", "opponent": None}
            accel = min(self._follow(o), ramp_vehicle_cap(o, FOLLOW_HEADWAY, self.v_des))
            return max(accel, U_MIN), (road.VY_MAX if o.y < road.LANE_WIDTH else 0.0)
        if self._k >= len(self._plan) or self._step % self.decision_every == 0:
            self.decisions += 1
            self._plan, self._decision = self.decide(o)
            self._k = 0
        accel = float(self._plan[self._k]) if self._k < len(self._plan) else \
            comfortable_braking(o.a)
        self._k += 1
        if o.s >= 0.0:
            cap = end_of_lane_cap(o.v, o.conv_remaining, U_MIN, END_RESERVE_DECEL)
            accel = max(min(accel, cap), U_MIN)
        accel = min(accel, ramp_vehicle_cap(o, FOLLOW_HEADWAY, self.v_des))  # inf: no leader
        vy = 0.0
        if o.s >= 0.0:
            vy = road.VY_MAX if lateral_gap_ok(o) else (-road.VY_MAX if o.y > 0 else 0.0)
        return float(np.clip(accel, U_MIN, U_MAX)), vy

    def _follow(self, o: Observed) -> float:
        ahead = o.mv_s > o.s
        p = IDMParams(v0=self.v_des, a_max=U_MAX, b=2.0, s0=2.0)
        if ahead.any():
            j = np.argmin(np.where(ahead, o.mv_s, np.inf))
            a = idm_acceleration(o.v, o.mv_s[j] - o.s - road.VEHICLE_LENGTH, o.v - o.mv_v[j],
                                 FOLLOW_HEADWAY, p)
        else:
            a = idm_acceleration(o.v, np.inf, 0.0, FOLLOW_HEADWAY, p)
        return float(np.clip(a, U_MIN, U_MAX))

    def _mv_state(self, o: Observed, mv: int | None) -> tuple[float, float, float] | None:
        if mv is None:
            return None
        j = int(np.flatnonzero(o.ids == mv)[0])
        return float(o.mv_s[j]), float(o.mv_v[j]), float(o.mv_a[j])

    def decide(self, o: Observed) -> tuple[np.ndarray, dict[str, Any]]:
        raise NotImplementedError


def plan_from(result: MPCResult, fallback: float, length: int) -> np.ndarray:
    """The controls to apply from now: the QP's first ``length``, or the fallback held."""
    if result.ok:
        return np.asarray(result.u[:length], dtype=float)
    return np.full(1, fallback)


def constant_speed(s: float, v: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Constant-speed prediction ``(s_k, v_k)``, ``k = 0..horizon``."""
    k = np.arange(horizon + 1)
    return s + v * road.TS * k, np.full(horizon + 1, v)


class MPCPlanner(BasePlanner):
    """Glue of the MPC-based baselines (NE-MPC, SE-MPC): one :class:`LongitudinalMPC` per
    instance, its failures counted and its fallback used, and the queue's opponent and leader
    turned into the inputs of the 2x2 forward simulation."""

    def __init__(self, decision_every: int, v_des: float, horizon: int) -> None:
        super().__init__(decision_every, v_des)
        self.mpc = LongitudinalMPC(horizon=horizon)

    def _solver_failures(self) -> int:
        return self._failures + self.mpc.solver_failures

    def _reset_state(self) -> None:
        self.mpc.solver_failures = 0

    def _interaction(self, o: Observed):
        """``(opponent, its state, leader prediction, joint rollout)`` from the queue; the
        state and rollout are None when the AV has no opponent."""
        N = self.mpc.horizon
        opp, leader = queue_neighbours(self.queue, o)
        lead = self._mv_state(o, leader)
        lead_pred = constant_speed(lead[0], lead[1], N) if lead else (None, None)
        mv = self._mv_state(o, opp)
        if mv is None:
            return opp, None, lead_pred, None
        roll = simulate_joint(o.s, o.v, o.a, *mv, leader_s=lead[0] if lead else None,
                              leader_v=lead[1] if lead else None, v_des=self.v_des, steps=N)
        return opp, mv, lead_pred, roll

    def _merge_without_opponent(self, o: Observed, lead_pred) -> tuple[np.ndarray, dict]:
        """No MV to play against: the merge branch behind the leader (if any)."""
        res = self.mpc.solve(o.s, o.v, o.a, self.v_des, "merge", None, None, *lead_pred)
        return plan_from(res, comfortable_braking(o.a), self.decision_every), {
            "decision": "merge", "opponent": None, "mpc_ok": res.ok}
