"""SE-MPC: a Stackelberg game (AV leads) over the shared MPC, with online aggressiveness estimation.

Source: Q. Zhang, R. Langari, H. E. Tseng, D. Filev, S. Szwabowski, S. Coskun, "A game theoretic
model predictive controller with aggressiveness estimation for mandatory lane change", IEEE T-IV
5(1), 2019. Formulation as in docs/spec.md section 8:

* opponent and leader from the priority queue (as every planner);
* the MV's cost ``C_MV(a, b) = beta speed + (1 - beta) headway + w_a a^2`` (+ the unsafe penalty)
  from the forward simulation of the joint actions (:mod:`merge_marl.planning.forward_sim`),
  with its aggressiveness ``beta`` estimated online; ``BR(a) = argmin_b C_MV(a, b)``, ties
  pessimistic for the AV (:func:`merge_marl.planning.equilibria.best_response`);
* for each AV action ``a`` the MPC QP of that branch is solved against the MV predicted with
  the decreasing-acceleration model ``a(t) = a0 max(0, 1 - t / T_d)``, ``T_d = 2`` s, where
  ``a0`` is the MV's current acceleration shaped by its reply: ``min(a_obs, -1)`` for Yield,
  ``max(a_obs, 0.5)`` for Accelerate (m/s^2, chosen); ``C_AV(a, BR(a))`` is the QP's optimal
  value (two QP solves per decision) and the AV plays ``argmin_a`` (a rejected branch costs
  ``inf``; both rejected: the MPC's fallback). Ties (relative 1e-6) go to Merge: equal costs
  mean neither branch's constraint binds within the horizon, and taking index 0 (Yield) had
  made the AV yield to MVs 4 s behind it (docs/baselines.md; random seeds 0-39: 17 -> 31 of 40
  merged).

Aggressiveness estimate (chosen method): least squares with forgetting on the MV's observed
accelerations against the two branch predictions. At each decision the forward simulation gives
the opponent's acceleration sequence under Yield (``a_Y``) and Accelerate (``a_A``) for the AV
action taken; at each later step, the MV's observed acceleration ``a_obs`` is modelled as
``a_obs = a_Y + beta (a_A - a_Y)``, so with ``x = a_A - a_Y``, ``y = a_obs - a_Y`` and forgetting
``lam = 0.98`` per sample, ``beta = clip((n0 beta0 + sum lam^k x y) / (n0 + sum lam^k x^2),
0, 1)``, prior ``beta0 = 0.5`` with weight ``n0 = 1`` (m/s^2)^2, samples with ``|x| < 0.05``
m/s^2 skipped (uninformative). Kept per MV for the episode; exposed as ``omega_hat``.

Other numbers as NE-MPC (decision and re-solve every 5 steps, ``v_des = 12`` m/s, 3 s horizon).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from merge_marl.baselines.base import MPCPlanner, plan_from
from merge_marl.planning.equilibria import best_response
from merge_marl.planning.mpc import comfortable_braking, constant_acceleration_prediction
from merge_marl.planning.priority import Observed

#: Relative tolerance under which the two branches' QP costs count as equal (ties go to Merge).
TIE_TOL: float = 1e-6


class SEMPCPolicy(MPCPlanner):
    """SE-MPC baseline: AV-led Stackelberg game on QP costs, MV aggressiveness estimated online.

    See the module docstring for the formulation, source and every chosen number.
    """

    description = ("Stackelberg game (AV leads) on MPC costs, online MV aggressiveness "
                   "estimate + branch MPC")

    def __init__(self, decision_every: int = 5, v_des: float = 12.0, horizon: int = 30,
                 decay_time: float = 2.0, forgetting: float = 0.98, prior: float = 0.5,
                 prior_weight: float = 1.0) -> None:
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        if not 0.0 <= prior <= 1.0 or prior_weight <= 0:
            raise ValueError("prior must be in [0, 1] and prior_weight > 0")
        if decay_time <= 0:
            raise ValueError(f"decay_time must be > 0 s, got {decay_time!r}")
        self.decay_time, self.forgetting = decay_time, forgetting
        self.prior, self.prior_weight = prior, prior_weight
        super().__init__(decision_every, v_des, horizon)
        self._reset_state()

    def _reset_state(self) -> None:
        super()._reset_state()
        self._num: dict[int, float] = {}
        self._den: dict[int, float] = {}
        self._pred: tuple[int, np.ndarray, np.ndarray, int] | None = None  # mv, a_Y, a_A, k

    # -------------------------------------------------------------- estimation
    def beta(self, mv: int) -> float:
        """The current aggressiveness estimate of MV ``mv`` (in [0, 1])."""
        num = self.prior_weight * self.prior + self._num.get(mv, 0.0)
        den = self.prior_weight + self._den.get(mv, 0.0)
        return float(np.clip(num / den, 0.0, 1.0))

    def observe(self, mv: int, a_obs: float, a_yield: float, a_accel: float) -> None:
        """One least-squares sample: observed acceleration against the two predictions."""
        x = a_accel - a_yield
        if abs(x) < 0.05:
            return
        lam = self.forgetting
        self._num[mv] = lam * self._num.get(mv, 0.0) + x * (a_obs - a_yield)
        self._den[mv] = lam * self._den.get(mv, 0.0) + x * x

    def _update_estimate(self, o: Observed) -> None:
        if self._pred is None:
            return
        mv, a_y, a_a, k = self._pred
        k += 1
        self._pred = (mv, a_y, a_a, k)
        hit = np.flatnonzero(o.ids == mv)
        if k < len(a_y) and len(hit):
            self.observe(mv, float(o.mv_a[hit[0]]), float(a_y[k]), float(a_a[k]))

    def _act(self, o: Observed) -> tuple[float, float]:
        if not o.merged:
            self._update_estimate(o)
        out = super()._act(o)
        self._decision["omega_hat"] = {f"mv_{m}": self.beta(m) for m in sorted(self._den)}
        return out

    # -------------------------------------------------------------- decision
    def decide(self, o: Observed) -> tuple[np.ndarray, dict[str, Any]]:
        N = self.mpc.horizon
        opp, mv, lead_pred, roll = self._interaction(o)
        if mv is None:
            self._pred = None
            return self._merge_without_opponent(o, lead_pred)
        beta = self.beta(opp)
        C_mv, C_av_sim = roll.c_mv(beta), roll.c_av()
        results, costs, replies = [], [], []
        for i, branch in ((0, "yield"), (1, "merge")):
            j = best_response(C_mv, i, C_av_sim, pessimistic=True)
            a0 = min(mv[2], -1.0) if j == 0 else max(mv[2], 0.5)
            ps, vs = constant_acceleration_prediction(mv[0], mv[1], a0, N, self.decay_time)
            res = self.mpc.solve(o.s, o.v, o.a, self.v_des, branch, ps, vs, *lead_pred)
            results.append(res)
            costs.append(res.cost)
            replies.append(j)
        # Yield only when strictly cheaper: equal costs mean neither branch's constraint binds
        # within the horizon (the MV is still far) and the plans are the same; calling it a
        # yield would also feed the estimator the yield branch's predictions for an MV that is
        # not interacting yet. A rejected Merge (inf) never wins; both rejected: the fallback.
        merge_ok = math.isfinite(costs[1])
        i = 1 if merge_ok and costs[0] >= costs[1] - TIE_TOL * max(1.0, costs[1]) else 0
        branch = ("yield", "merge")[i]
        # the estimator's two predictions for the AV action taken
        self._pred = (opp, roll.mv_a[i, 0], roll.mv_a[i, 1], 0)
        return plan_from(results[i], comfortable_braking(o.a), self.decision_every), {
            "decision": branch, "opponent": f"mv_{opp}", "mv_reply": ("yield", "accelerate")[
                replies[i]], "qp_cost": {"yield": costs[0], "merge": costs[1]},
            "beta": beta, "mpc_ok": results[i].ok}
