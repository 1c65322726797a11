"""NE-MPC: a static 2x2 Nash game each behaviour step, tracked by the shared MPC.

Source: L. Zhang, S. Han, S. Grammatico, "An Efficient Game-Theoretic Planner for Automated Lane
Merging with Multi-Modal Behavior Understanding", arXiv 2311.14916 (later "Automated Lane
Merging via Game Theory and Branch MPC"). Formulation as in docs/spec.md section 8:

* opponent: the MV immediately behind the AV in the priority queue
  (:class:`merge_marl.planning.priority.PriorityQueue`; the AV's arrival projected accelerating
  at 1 m/s^2, no yield committed, see :mod:`merge_marl.baselines.base`); the AV's main-road
  leader is the vehicle immediately ahead of it in that queue;
* each behaviour step: the four joint actions forward-simulated for 3 s
  (:func:`merge_marl.planning.forward_sim.simulate_joint`), the MV scored with its *nominal* style
  (``beta = 0.5``, no online estimation, no memory between games);
* pure Nash equilibria by enumeration, ties by least social cost; if none, the closed-form 2x2
  mixed equilibrium, Merge iff P(AV Merge) > 0.5
  (:func:`merge_marl.planning.equilibria.nash_decision`);
* the chosen branch of the shared longitudinal QP
  (:class:`merge_marl.planning.mpc.LongitudinalMPC`) with the opponent's forward-simulated
  trajectory of the equilibrium cell as its prediction gives the acceleration. If that QP is
  rejected (its gap cannot be reached within the 2 m slack; the game's costs cannot see that,
  e.g. Merge in front of an MV that keeps accelerating), the other branch is solved against the
  same MV reply; if both are rejected, the MPC's fallback. ``solver_failures`` counts solver
  failures only (none expected: the QP is always feasible, docs/baselines.md).

Numbers chosen here (the source gives none in readable form): behaviour and MPC re-solve every
``decision_every = 5`` steps (2 Hz; the MPC plan's controls are applied open loop in between,
which keeps the average cost per env step well under 1 ms); AV desired speed ``v_des = 12`` m/s;
MPC horizon 30 steps (3 s). The merge-phase logic every baseline shares (lateral gate,
end-of-lane cap, after-merge IDM, fault containment) is
:class:`merge_marl.baselines.base.BasePlanner`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from merge_marl.baselines.base import MPCPlanner, plan_from
from merge_marl.planning.equilibria import nash_decision
from merge_marl.planning.mpc import comfortable_braking
from merge_marl.planning.priority import Observed


class NEMPCPolicy(MPCPlanner):
    """NE-MPC baseline: per-step static Nash game (nominal MV style), chosen branch by the MPC.

    See the module docstring for the formulation, source and every chosen number.
    """

    description = "static 2x2 Nash game each step (nominal MV style) + branch MPC (CVXPY/Clarabel)"

    def __init__(self, decision_every: int = 5, v_des: float = 12.0, beta_nominal: float = 0.5,
                 horizon: int = 30) -> None:
        if not 0.0 <= beta_nominal <= 1.0:
            raise ValueError(f"beta_nominal must be in [0, 1], got {beta_nominal!r}")
        super().__init__(decision_every, v_des, horizon)
        self.beta_nominal = beta_nominal

    def decide(self, o: Observed) -> tuple[np.ndarray, dict[str, Any]]:
        opp, mv, lead_pred, roll = self._interaction(o)
        if mv is None:
            return self._merge_without_opponent(o, lead_pred)
        C_av, C_mv = roll.c_av(), roll.c_mv(self.beta_nominal)
        eq = nash_decision(C_av, C_mv)
        branch = "merge" if eq["merge"] else "yield"
        i = 1 if eq["merge"] else 0
        if eq["cell"] is not None:
            j = eq["cell"][1]
        else:  # mixed: the MV's more likely reply
            j = 0 if eq.get("q", 0.5) >= 0.5 else 1
        res = self.mpc.solve(o.s, o.v, o.a, self.v_des, branch, roll.mv_s[i, j], roll.mv_v[i, j],
                             *lead_pred)
        chosen = branch
        if not res.ok:
            # the equilibrium's branch has no feasible plan (the game's cost model cannot see
            # that): take the other branch against that cell's MV reply before braking blindly
            branch = "yield" if branch == "merge" else "merge"
            i = 1 - i
            res = self.mpc.solve(o.s, o.v, o.a, self.v_des, branch, roll.mv_s[i, j],
                                 roll.mv_v[i, j], *lead_pred)
        t_av, _ = self.queue.arrivals(o)
        return plan_from(res, comfortable_braking(o.a), self.decision_every), {
            "decision": branch, "opponent": f"mv_{opp}", "equilibrium": eq["kind"],
            "cell": str(eq["cell"]) if eq["cell"] is not None else "none",
            "p_merge": eq["p_merge"], "equilibrium_branch": chosen, "mpc_ok": res.ok,
            "t_av": t_av}
