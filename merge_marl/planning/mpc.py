"""The shared longitudinal MPC of the baselines (docs/spec.md section 8, "Shared pieces").

One problem per :class:`LongitudinalMPC` instance, built once in ``__init__`` and solved with
Clarabel; each :meth:`solve` only re-binds values. Both branches (Merge, Yield) share the
problem: the branch changes the *values* of the soft-constraint coefficients, never the
problem's structure. Two backends hold the same problem: ``backend="cvxpy"``, the readable
reference below, one CVXPY problem of ``cp.Parameter`` objects (DPP-compliant, checked); and
``backend="clarabel"`` (the default, the hot path), the same matrices handed to one persistent
Clarabel solver (:mod:`merge_marl.planning.mpc_clarabel`), which skips CVXPY's parameter
application; a test checks both give the same solution to 1e-6.

Model (identical to :class:`merge_marl.sim.world.World`, forward Euler, ``Ts = 0.1`` s)::

    p_{k+1} = p_k + v_k Ts,   v_{k+1} = v_k + u_k Ts,   k = 0..N-1,  (p_0, v_0) = the AV now

Hard constraints: ``0 <= v_k <= v_cap``, ``U_MIN <= u_k <= U_MAX`` (-4, 2.5 m/s^2),
``|u_k - u_{k-1}| <= J_MAX * Ts`` (``J_MAX = 3`` m/s^3), ``eps_k >= 0``. ``v_cap = max(v_max,
v_0)`` so an AV that starts above ``v_max`` is not declared infeasible for it. ``u_{-1}`` is the
last applied acceleration clipped into the input bounds and into :func:`jerk_feasible_range`:
the accelerations from which the jerk limit can still keep ``0 <= v <= v_cap`` (an AV braking
at -4 m/s^2 at 0.2 m/s cannot ramp its braking off before its speed would go negative; the
simulator floors the speed at 0 and records the acceleration it really had, so the clip only
removes an infeasibility the real vehicle does not have). With these, the hard constraints
always have a solution (ramp ``u`` to 0 at the jerk limit and hold it), and so has the QP.

Soft constraints (rows ``k = 1..N``, slack ``eps_k``, the same slack for every row of step k),
written generically as ``a_k p_k + b_k v_k + eps_k >= c_k`` with ``a, b, c`` parameters filled in
NumPy (this keeps the problem DPP: a parameter only ever multiplies a variable)::

    Merge: p_k - p^_k >= L + s0 + T_h v^_k          where the opponent is in the conflict zone
    Yield: "follow" the opponent (below)
    Leader (both branches, when given): "follow" the leader

    follow x^ (AV upstream, s < 0):   p_k <= 0                 while x^_k < L + s0 + T_h v
                                                               (not yet a gap past the merge
                                                               point)
                                      x^_k - p_k >= L + s0 + T_h v_k   from then on
    follow x^ (AV in the convergence area, s >= 0): the gap row where x^ is ahead of the AV's
        constant-speed position by at least the gap (``x^_k >= p^cs_k + L + s0 + T_h v``)

``L = VEHICLE_LENGTH`` (5 m) is the centre distance of touching cars; ``s0 = 2`` m and
``T_h = 1`` s (chosen: IDM's ``s0`` and a 1 s headway). A main-road vehicle is *in the conflict
zone* at step k when its predicted position is at least ``-zone`` (``zone = 10`` m before the
merge point): from there on it can be beside, ahead of or behind the AV in the main lane; further
upstream the projected gap to an AV still on the ramp carries no risk. In the convergence area
the AV drives beside the main lane, so a merging AV is constrained only by an opponent behind its
constant-speed position ``p^cs_k = s + v k Ts``; the lateral move itself is gated by the planner.

Cost: ``sum_k w_v (v_k - v_ref)^2 + w_u u_k^2 + w_j (u_k - u_{k-1})^2 + rho eps_k^2`` with
``w_v = 1, w_u = 1, w_j = 5, rho = 1e4`` (the starting weights of docs/spec.md section 8).

The hold line switches to the gap row only once the followed vehicle is a whole gap past the
merge point (``v`` the AV's current speed): switching at ``x^_k = 0`` asked an AV waiting just
before the merge point to be a gap *behind* a vehicle that was level with it, beside it in the
other lane, which no plan can do (a stopped AV at -0.7 m and a leader crossing the merge point:
infeasible every decision).

Rejected branch and fallback: the slack is unbounded in the QP, so the QP is always feasible,
and a plan whose largest slack exceeds ``eps_max`` (2 m) is *rejected*: the branch's gap cannot
be reached (``ok=False``, ``status="gap_infeasible"``, counted in ``branch_rejections``, a
planning outcome). A *solver failure* is any other non-optimal status (solver error,
inaccurate, infeasible: none is expected, each is a defect) or a NaN in the solution, counted
in ``solver_failures``. Both return ``cost=inf`` and the **fallback acceleration**: comfortable
braking at ``FALLBACK_DECEL`` (-2 m/s^2), reached from the last applied acceleration within the
jerk limit (``clip(-2, u_prev - J_MAX Ts, u_prev + J_MAX Ts)``). It never raises for a solver
problem (only for malformed input, with a ValueError naming it).

``cvxpy`` and ``clarabel`` are imported inside ``__init__`` so importing this module stays
cheap.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from merge_marl.sim import road

U_MIN: float = -4.0
U_MAX: float = 2.5
J_MAX: float = 3.0
FALLBACK_DECEL: float = -2.0
SLACK_TOL: float = 1e-6  # m: solver tolerance on the slack bound
BRANCHES = ("merge", "yield")
BACKENDS = ("clarabel", "cvxpy")
_OPTIMAL = ("optimal",)


@dataclass(frozen=True)
class MPCResult:
    """One solve. ``accel`` (m/s^2) is the first control, or the fallback when ``not ok``;
    ``u`` ``(N,)`` controls, ``p``/``v`` ``(N+1,)`` predicted positions (m) and speeds (m/s)
    (NaN arrays when not ok), ``cost`` the optimal value (``inf`` when not ok), ``status`` the
    CVXPY status string (or ``"nan"`` / ``"error: ..."``), ``max_slack`` (m)."""

    ok: bool
    accel: float
    u: np.ndarray
    p: np.ndarray
    v: np.ndarray
    cost: float
    status: str
    max_slack: float = math.nan


class LongitudinalMPC:
    """The baselines' longitudinal QP, built once, re-solved with new parameter values.

    ``horizon`` N steps of ``road.TS``; ``v_max`` (m/s); weights ``w_v, w_u, w_j, rho``; gap
    terms ``s0`` (m), ``time_headway`` (s); ``zone`` (m before the merge point where the conflict
    zone starts); ``eps_max`` (m, bound on the slack); ``u_min``, ``u_max`` (m/s^2, the input
    bounds, default :data:`U_MIN`, :data:`U_MAX`); ``solver_options``: Clarabel settings passed
    to every solve (e.g. ``{"max_iter": 1}`` in the tests of the failure path); ``backend``:
    ``"clarabel"`` (direct, default) or ``"cvxpy"`` (the reference). See the module docstring.
    """

    def __init__(self, horizon: int = 30, *, v_max: float = 20.0, w_v: float = 1.0,
                 w_u: float = 1.0, w_j: float = 5.0, rho: float = 1.0e4, s0: float = 2.0,
                 time_headway: float = 1.0, zone: float = 10.0, eps_max: float = 2.0,
                 u_min: float = U_MIN, u_max: float = U_MAX,
                 solver_options: dict | None = None, backend: str = "clarabel") -> None:

        if not isinstance(horizon, int) or horizon < 2:
            raise ValueError(f"horizon must be an integer >= 2, got {horizon!r}")
        for name, val in (("v_max", v_max), ("w_v", w_v), ("w_u", w_u), ("w_j", w_j),
                          ("rho", rho), ("s0", s0), ("time_headway", time_headway),
                          ("zone", zone), ("eps_max", eps_max)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        self.horizon = N = horizon
        self.v_max, self.s0, self.time_headway, self.zone = v_max, s0, time_headway, zone
        self.eps_max = eps_max
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < 0 < u_max):
            raise ValueError(f"need u_min < 0 < u_max (m/s^2), got {u_min!r}, {u_max!r}")
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.solver_options = dict(solver_options or {})
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; valid: {list(BACKENDS)}")
        self.backend = backend
        self.solves = 0
        self.solver_failures = 0
        self.branch_rejections = 0
        self.problems_built = 0
        self._w_v, self._w_u, self._w_j, self._rho = w_v, w_u, w_j, rho
        if backend == "clarabel":
            from merge_marl.planning.mpc_clarabel import ClarabelQP

            self._qp = ClarabelQP(N, w_v=w_v, w_u=w_u, w_j=w_j, rho=rho, u_min=self.u_min,
                                  u_max=self.u_max, du_max=J_MAX * road.TS,
                                  solver_options=self.solver_options)
            self.problems_built += 1
        else:
            self._build_cvxpy(N, w_v, w_u, w_j, rho)

    def _build_cvxpy(self, N: int, w_v: float, w_u: float, w_j: float, rho: float) -> None:
        """The reference formulation: one DPP CVXPY problem of parameters."""
        import cvxpy as cp

        ts = road.TS

        # Variables are p_1..p_N, v_1..v_N, u_0..u_{N-1}, eps_1..eps_N (sparse; the initial
        # state enters as parameters). Rows use a parameter times a variable only (DPP).
        self._p0 = cp.Parameter(name="p0")
        self._v0 = cp.Parameter(name="v0")
        self._u_prev = cp.Parameter(name="u_prev")
        self._v_cap = cp.Parameter(name="v_cap")
        # soft rows: 0 opponent gap, 1 hold line, 2 leader gap; a_k p_k + b_k v_k + eps_k >= c_k
        self._a = cp.Parameter((3, N), name="a")
        self._b = cp.Parameter((3, N), name="b")
        self._c = cp.Parameter((3, N), name="c")

        p = cp.Variable(N, name="p")
        v = cp.Variable(N, name="v")
        u = cp.Variable(N, name="u")
        eps = cp.Variable(N, name="eps")
        du = cp.hstack([u[:1] - self._u_prev, cp.diff(u)])
        cons = [
            p[0] == self._p0 + ts * self._v0, v[0] == self._v0 + ts * u[0],
            p[1:] == p[:-1] + ts * v[:-1], v[1:] == v[:-1] + ts * u[1:],
            v >= 0, v <= self._v_cap,
            u >= self.u_min, u <= self.u_max, du <= J_MAX * ts, du >= -J_MAX * ts,
            eps >= 0,
        ]
        for r in range(3):
            cons.append(cp.multiply(self._a[r], p) + cp.multiply(self._b[r], v) + eps
                        >= self._c[r])
        # Cost expanded into 0.5 x'Px + q'x + r with a constant sparse P, so CVXPY passes it
        # to Clarabel without auxiliary variables (sum_squares of an affine expression adds some):
        # w_v sum (v - v_ref)^2 + w_u sum u^2 + w_j [(u_0 - u_prev)^2 + sum (u_k - u_{k-1})^2]
        # + rho sum eps^2.
        import scipy.sparse as sp
        diff = sp.diags([np.ones(N), -np.ones(N - 1)], [0, -1], shape=(N, N))  # row 0 = u_0
        hess_u = w_u * sp.identity(N) + w_j * (diff.T @ diff)
        self._q_v = cp.Parameter(N, name="q_v")     # -2 w_v v_ref
        self._q_u0 = cp.Parameter(name="q_u0")      # -2 w_j u_prev
        self._r = cp.Parameter(nonneg=True, name="r")  # N w_v v_ref^2 + w_j u_prev^2
        cost = (w_v * cp.sum_squares(v) + cp.quad_form(u, sp.csc_matrix(hess_u), assume_PSD=True)
                + rho * cp.sum_squares(eps) + self._q_v @ v + self._q_u0 * u[0] + self._r)
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dpp():
            raise RuntimeError("the MPC problem is not DPP; it would be recompiled every solve")
        self.problems_built += 1
        self._u, self._eps = u, eps
        self._cp = cp

    # ------------------------------------------------------------------ helpers
    def fallback(self, a_prev: float) -> float:
        """The safe acceleration (m/s^2) used when the QP fails: :func:`comfortable_braking`."""
        return comfortable_braking(a_prev)

    def _prediction(self, name: str, arr) -> np.ndarray | None:
        if arr is None:
            return None
        x = np.asarray(arr, dtype=float)
        if x.shape != (self.horizon + 1,):
            raise ValueError(f"{name} must have shape ({self.horizon + 1},) (horizon + 1), "
                             f"got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name} contains NaN or inf")
        return x

    def soft_rows(self, s: float, v: float, branch: str, opp_s=None, opp_v=None, leader_s=None,
                  leader_v=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``(a, b, c)`` coefficient arrays ``(3, N)`` of the soft rows for this state."""
        N = self.horizon
        a, b, c = np.zeros((3, N)), np.zeros((3, N)), np.zeros((3, N))
        gap0 = road.VEHICLE_LENGTH + self.s0
        th = self.time_headway
        opp_s = self._prediction("opp_s", opp_s)
        opp_v = self._prediction("opp_v", opp_v)
        leader_s = self._prediction("leader_s", leader_s)
        leader_v = self._prediction("leader_v", leader_v)
        if (opp_s is None) != (opp_v is None):
            raise ValueError("give both opp_s and opp_v, or neither")
        if (leader_s is None) != (leader_v is None):
            raise ValueError("give both leader_s and leader_v, or neither")
        p_cs = s + max(v, 0.0) * road.TS * np.arange(1, N + 1)  # the AV at constant speed

        def follow(ps: np.ndarray, row: int) -> None:
            # stay behind ps: upstream, hold at the merge point until it has passed it, then
            # keep the gap; in the convergence area, keep the gap where it is ahead of p_cs
            if s < 0.0:
                on = ps >= gap0 + th * max(v, 0.0)
                a[1] = np.minimum(a[1], -(~on).astype(float))   # p_k <= 0
            else:
                on = ps >= p_cs + gap0 + th * max(v, 0.0)
            on = on.astype(float)
            a[row], b[row] = -on, -th * on
            c[row] = on * (gap0 - ps)

        if opp_s is not None:
            ps, vs = opp_s[1:], opp_v[1:]
            if branch == "merge":
                on = ps >= -self.zone
                if s >= 0.0:  # beside the main lane: only an opponent behind constrains
                    on &= ps <= p_cs
                on = on.astype(float)
                a[0] = on
                c[0] = on * (ps + gap0 + th * vs)
            else:
                follow(ps, 0)
        if leader_s is not None:
            follow(leader_s[1:], 2)
        return a, b, c

    # ------------------------------------------------------------------ solve
    def solve(self, s: float, v: float, a_prev: float, v_ref: float, branch: str = "merge",
              opp_s=None, opp_v=None, leader_s=None, leader_v=None) -> MPCResult:
        """Solve the QP from the AV state ``s`` (m), ``v`` (m/s), last applied acceleration
        ``a_prev`` (m/s^2), reference speed ``v_ref`` (m/s), for ``branch`` "merge"/"yield".

        ``opp_*``/``leader_*`` are predictions of length ``horizon + 1`` (index 0 = now) of the
        opponent MV and of the main-road leader, or None when absent.
        """
        if branch not in BRANCHES:
            raise ValueError(f"unknown branch {branch!r}; valid: {list(BRANCHES)}")
        for name, val in (("s", s), ("v", v), ("a_prev", a_prev), ("v_ref", v_ref)):
            if not math.isfinite(val):
                raise ValueError(f"{name} must be finite, got {val!r}")
        a, b, c = self.soft_rows(s, v, branch, opp_s, opp_v, leader_s, leader_v)
        self.solves += 1
        v0 = max(float(v), 0.0)
        v_cap = max(self.v_max, v0)
        lo, hi = jerk_feasible_range(v0, v_cap, self.horizon)
        up = float(np.clip(a_prev, max(self.u_min, lo), min(self.u_max, hi)))
        if self.backend == "clarabel":
            status, u, eps = self._qp.solve(float(s), v0, up, v_cap, float(v_ref), a, b, c)
        else:
            status, u, eps = self._solve_cvxpy(float(s), v0, up, v_cap, float(v_ref), a, b, c)
        if status in _OPTIMAL:
            if u is not None and np.all(np.isfinite(u)) and np.all(np.isfinite(eps)):
                p, vv = rollout(float(s), v0, u)
                eps = np.maximum(eps, 0.0)
                # the objective evaluated from the solution in NumPy (CVXPY's value carries the
                # cancellation of the expanded constant term, ~1e-5 absolute)
                du = np.diff(np.concatenate(([up], u)))
                cost = (self._w_v * np.sum((vv[1:] - v_ref) ** 2) + self._w_u * np.sum(u * u)
                        + self._w_j * np.sum(du * du) + self._rho * np.sum(eps * eps))
                max_slack = float(np.max(eps))
                if max_slack <= self.eps_max + SLACK_TOL:
                    return MPCResult(True, float(u[0]), np.array(u), p, vv, float(cost), status,
                                     max_slack)
                self.branch_rejections += 1
                return self._not_ok(a_prev, "gap_infeasible", max_slack)
            status = "nan"
        self.solver_failures += 1
        return self._not_ok(a_prev, status)

    def _not_ok(self, a_prev: float, status: str, max_slack: float = math.nan) -> MPCResult:
        """A rejected or failed solve: the fallback acceleration, NaN plan, infinite cost."""
        nan = np.full(self.horizon + 1, np.nan)
        return MPCResult(False, self.fallback(a_prev), nan[:-1].copy(), nan, nan.copy(),
                         math.inf, status, max_slack)


    def _solve_cvxpy(self, p0: float, v0: float, up: float, v_cap: float, v_ref: float,
                     a: np.ndarray, b: np.ndarray, c: np.ndarray
                     ) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """The reference backend: bind the parameters, solve with Clarabel through CVXPY."""
        self._p0.value, self._v0.value, self._u_prev.value = p0, v0, up
        self._q_v.value = np.full(self.horizon, -2.0 * self._w_v * v_ref)
        self._q_u0.value = -2.0 * self._w_j * up
        self._r.value = self.horizon * self._w_v * v_ref ** 2 + self._w_j * up * up
        self._v_cap.value = v_cap
        self._a.value, self._b.value, self._c.value = a, b, c
        try:
            with warnings.catch_warnings():  # a non-optimal status is handled by the caller
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self._cp.CLARABEL, **self.solver_options)
            status = str(self.problem.status)
        except self._cp.error.SolverError as exc:  # numerical trouble inside Clarabel
            return f"error: {exc}", None, None
        if status not in _OPTIMAL or self._u.value is None:
            return status, None, None
        return status, np.array(self._u.value), np.array(self._eps.value)


def comfortable_braking(a_prev: float) -> float:
    """The planners' safe fallback acceleration (m/s^2): ``FALLBACK_DECEL`` (-2 m/s^2), reached
    from the last applied acceleration ``a_prev`` (clipped into the input bounds; 0 if not
    finite) within the jerk limit, ``clip(-2, a_prev - J_MAX Ts, a_prev + J_MAX Ts)``."""
    a_prev = float(np.clip(a_prev, U_MIN, U_MAX)) if math.isfinite(a_prev) else 0.0
    step = J_MAX * road.TS
    return float(np.clip(FALLBACK_DECEL, a_prev - step, a_prev + step))


def jerk_feasible_range(v0: float, v_cap: float, horizon: int) -> tuple[float, float]:
    """``(lo, hi)`` (m/s^2): the last accelerations from which the jerk limit can still keep
    ``0 <= v_k <= v_cap`` over ``horizon`` steps (``v0`` m/s now, ``0 <= v0 <= v_cap``).

    Ramping ``u`` off at the jerk limit from ``a``, ``u_i = a + J_MAX Ts (i + 1)``, gives
    ``v_{k+1} = v0 + Ts [(k + 1) a + J_MAX Ts (k + 1)(k + 2) / 2]``; ``v_{k+1} >= 0`` for every
    ``k`` iff ``a >= max_k [-v0 / (Ts (k + 1)) - J_MAX Ts (k + 2) / 2] = lo``, and by symmetry
    ``hi = min_k [(v_cap - v0) / (Ts (k + 1)) + J_MAX Ts (k + 2) / 2]``."""
    ts = road.TS
    k1 = np.arange(1, horizon + 1, dtype=float)
    ramp = J_MAX * ts * (k1 + 1.0) / 2.0
    return float(np.max(-v0 / (ts * k1) - ramp)), float(np.min((v_cap - v0) / (ts * k1) + ramp))


def rollout(s: float, v: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and speeds ``(N+1,)`` under controls ``u`` by the simulator's forward Euler
    (``p += v Ts`` with the old speed, then ``v += u Ts``), without the speed floor."""
    ts = road.TS
    vv = np.concatenate(([v], v + ts * np.cumsum(u)))
    p = np.concatenate(([s], s + ts * np.cumsum(vv[:-1])))
    return p, vv


def constant_acceleration_prediction(s: float, v: float, a: float, horizon: int,
                                     decay_time: float | None = None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Forward-Euler prediction ``(s_k, v_k)``, ``k = 0..horizon``, of a vehicle at ``s`` (m),
    ``v`` (m/s) with acceleration ``a`` (m/s^2), speed floored at 0 as in the simulator.

    With ``decay_time`` ``T_d`` (s) the acceleration decreases linearly,
    ``a(t) = a * max(0, 1 - t / T_d)`` (SE-MPC's MV model); without it, it stays constant.
    """
    ts = road.TS
    t = np.arange(horizon) * ts
    acc = np.full(horizon, float(a)) if decay_time is None else \
        float(a) * np.maximum(0.0, 1.0 - t / decay_time)
    ss, vs = np.empty(horizon + 1), np.empty(horizon + 1)
    ss[0], vs[0] = s, max(v, 0.0)
    for k in range(horizon):
        ss[k + 1] = ss[k] + vs[k] * ts
        vs[k + 1] = max(vs[k] + acc[k] * ts, 0.0)
    return ss, vs
