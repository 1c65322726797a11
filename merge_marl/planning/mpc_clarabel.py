"""The longitudinal MPC's QP as Clarabel's own problem data: the hot path of
:class:`merge_marl.planning.mpc.LongitudinalMPC` (``backend="clarabel"``, the default).

The same problem as the CVXPY formulation in :mod:`merge_marl.planning.mpc` (the readable
reference, ``backend="cvxpy"``; ``tests/test_mpc.py`` checks both give the same solution to
1e-6 on random instances), written once as ``min 0.5 x'Px + q'x  s.t.  Ax + s = b, s in K``
with ``x = [p_1..p_N, v_1..v_N, u_0..u_{N-1}, eps_1..eps_N]`` and ``K`` = zero cone (the 2N
dynamics rows) x nonnegative cone (the bounds, the jerk limit and the 3N soft rows).

Built once per instance: the matrices, the cones and one :class:`clarabel.DefaultSolver` with
presolve and structural-zero dropping off, so each solve only overwrites ``q``, ``b`` and the
values of the soft rows' coefficients in ``A`` (the sparsity pattern never changes: every soft
row holds its ``p_k``, ``v_k`` and ``eps_k`` entries, zero or not) and re-solves. This skips
CVXPY's parameter application (about 1 ms per solve) and the solver's set-up.
"""

from __future__ import annotations

import numpy as np

from merge_marl.sim import road

SOFT_ROWS = 3  # opponent gap, hold line, leader gap (the order of LongitudinalMPC.soft_rows)


class ClarabelQP:
    """The MPC QP in Clarabel's form for horizon ``N``, weights ``w_v, w_u, w_j, rho``, input
    bounds ``u_min, u_max`` (m/s^2) and jerk step ``du_max = J_MAX Ts`` (m/s^2).

    :meth:`solve` takes the same values the CVXPY parameters take and returns
    ``(status, u, eps)``: Clarabel's status name (``"optimal"`` when solved) and the controls
    and slacks (None unless solved)."""

    def __init__(self, N: int, *, w_v: float, w_u: float, w_j: float, rho: float, u_min: float,
                 u_max: float, du_max: float, solver_options: dict | None = None) -> None:
        import clarabel
        import scipy.sparse as sp

        self.N = N
        ts = road.TS
        self._w_v, self._w_j = w_v, w_j
        self._du_max = du_max
        n = 4 * N
        P_, V_, U_, E_ = 0, N, 2 * N, 3 * N  # column offsets of p, v, u, eps
        eye = sp.identity(N, format="csc")
        shift = sp.diags([np.ones(N - 1)], [-1], shape=(N, N), format="csc")  # x_{k-1} in row k
        zero = sp.csc_matrix((N, N))
        diff = eye - shift                                    # (D u)_k = u_k - u_{k-1}
        # Cost: w_v sum v^2 + u'(w_u I + w_j D'D)u + rho sum eps^2 (+ the linear terms in q).
        P = sp.block_diag([zero, 2 * w_v * eye, 2 * (w_u * eye + w_j * (diff.T @ diff)),
                           2 * rho * eye], format="csc")
        self._P = sp.triu(P, format="csc")
        # Dynamics (zero cone): p_k - p_{k-1} - Ts v_{k-1} = 0 and v_k - v_{k-1} - Ts u_{k-1} = 0,
        # the k = 1 rows with p_0, v_0 on the right-hand side.
        dyn_p = sp.hstack([eye - shift, -ts * shift, zero, zero])
        dyn_v = sp.hstack([zero, eye - shift, -ts * eye, zero])
        # Inequalities (Ax <= b): -v <= 0, v <= v_cap, -u <= -u_min, u <= u_max,
        # D u <= du_max (+ u_prev in row 0), -D u <= du_max (- u_prev), -eps <= 0.
        bounds = sp.vstack([
            sp.hstack([zero, -eye, zero, zero]), sp.hstack([zero, eye, zero, zero]),
            sp.hstack([zero, zero, -eye, zero]), sp.hstack([zero, zero, eye, zero]),
            sp.hstack([zero, zero, diff, zero]), sp.hstack([zero, zero, -diff, zero]),
            sp.hstack([zero, zero, zero, -eye])])
        # Soft rows r, k: -a p_k - b v_k - eps_k <= -c, with explicit (possibly zero) a and b.
        ones = np.ones(N)
        rows, cols, vals = [], [], []
        for r in range(SOFT_ROWS):
            k = np.arange(N)
            for col, val in ((P_ + k, ones), (V_ + k, ones), (E_ + k, -ones)):
                rows.append(r * N + k)
                cols.append(col)
                vals.append(val)
        soft = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(SOFT_ROWS * N, n))
        A = sp.vstack([dyn_p, dyn_v, bounds, soft], format="csc")
        A.sort_indices()
        self._A = A
        self._n_eq = 2 * N
        self._soft0 = A.shape[0] - SOFT_ROWS * N
        # Where each soft row's p and v coefficients sit in A.data (CSC: per column, by row).
        self._slot_p = self._slots(A, self._soft0, P_)
        self._slot_v = self._slots(A, self._soft0, V_)
        self._b = np.zeros(A.shape[0])
        m_bounds = 7 * N
        b = self._b
        b[self._n_eq + 3 * N: self._n_eq + 4 * N] = u_max
        b[self._n_eq + 2 * N: self._n_eq + 3 * N] = -u_min
        b[self._n_eq + 4 * N: self._n_eq + 6 * N] = du_max
        self._q = np.zeros(n)
        self._options = dict(solver_options or {})
        settings = self._settings(refine=False)
        cones = [clarabel.ZeroConeT(self._n_eq),
                 clarabel.NonnegativeConeT(m_bounds + SOFT_ROWS * N)]
        self._solver = clarabel.DefaultSolver(self._P, self._q, A, b, cones, settings)
        # retried with refinement on when the hot path stops short (unless the caller set it)
        self._retry = not settings.iterative_refinement_enable
        self._cones = cones
        self._refined = None  # built on first need
        self.retries = 0
        self._solved = clarabel.SolverStatus.Solved
        self._v_col, self._u_col = V_, U_

    def _settings(self, refine: bool):
        """Clarabel settings: presolve and zero-dropping off (data updates), quiet, iterative
        refinement ``refine``, then the caller's ``solver_options``.

        Iterative refinement is off on the hot path: on the baselines' recorded problems it
        doubled the solve time (p95 3.3 -> 1.1 ms without it, benchmarks/baseline_latency.py)
        and bought no accuracy (largest control difference to a 1e-11-tolerance solve 4.4e-5
        with it, 3.1e-5 without; docs/baselines.md). The rare solve that then stops short of
        the tolerances ("almost solved": 37 of about 870,000 QP solves in the 40,000-episode
        soak) is solved again with it on (:meth:`solve`)."""
        import clarabel

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.input_sparse_dropzeros = False
        settings.iterative_refinement_enable = refine
        for key, val in self._options.items():
            if not hasattr(settings, key):
                raise ValueError(f"unknown Clarabel setting {key!r}")
            setattr(settings, key, val)
        return settings

    @staticmethod
    def _slots(A, first_row: int, col0: int) -> np.ndarray:
        """``(SOFT_ROWS, N)`` indices into ``A.data`` of the soft rows' entries in columns
        ``col0 .. col0 + N - 1`` (row ``first_row + r N + k``, column ``col0 + k``)."""
        N = (A.shape[0] - first_row) // SOFT_ROWS
        out = np.empty((SOFT_ROWS, N), dtype=np.int64)
        for k in range(N):
            lo, hi = A.indptr[col0 + k], A.indptr[col0 + k + 1]
            rows = A.indices[lo:hi]
            for r in range(SOFT_ROWS):
                out[r, k] = lo + int(np.flatnonzero(rows == first_row + r * N + k)[0])
        return out

    def solve(self, p0: float, v0: float, u_prev: float, v_cap: float, v_ref: float,
              a: np.ndarray, b: np.ndarray, c: np.ndarray
              ) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """Solve for the initial state ``p0`` (m), ``v0`` (m/s), last acceleration ``u_prev``
        (m/s^2, already clipped), speed cap ``v_cap`` and reference ``v_ref`` (m/s), and the
        soft rows ``a p + b v + eps >= c`` (each ``(3, N)``)."""
        N, ts = self.N, road.TS
        V_, U_ = self._v_col, self._u_col
        q = self._q
        q[V_:V_ + N] = -2.0 * self._w_v * v_ref
        q[U_] = -2.0 * self._w_j * u_prev
        bb = self._b
        bb[0] = p0 + ts * v0                      # p_1 = p_0 + Ts v_0
        bb[N] = v0                                # v_1 - Ts u_0 = v_0
        i = self._n_eq
        bb[i + N: i + 2 * N] = v_cap
        bb[i + 4 * N] = self._du_max + u_prev     # u_0 - u_prev <= du_max
        bb[i + 5 * N] = self._du_max - u_prev     # u_prev - u_0 <= du_max
        bb[self._soft0:] = -np.asarray(c, dtype=float).ravel()
        data = self._A.data
        data[self._slot_p] = -np.asarray(a, dtype=float)
        data[self._slot_v] = -np.asarray(b, dtype=float)
        self._solver.update(q=q, b=bb, A=data)
        sol = self._solver.solve()
        if sol.status != self._solved and self._retry:
            import clarabel

            self.retries += 1
            if self._refined is None:
                self._refined = clarabel.DefaultSolver(self._P, q, self._A, bb, self._cones,
                                                       self._settings(refine=True))
            else:
                self._refined.update(q=q, b=bb, A=data)
            sol = self._refined.solve()
        if sol.status != self._solved:
            return _status_name(sol.status), None, None
        x = np.asarray(sol.x)
        return "optimal", x[U_:U_ + N].copy(), x[3 * N:].copy()


def _status_name(status) -> str:
    """Clarabel's status as a short lower-case name (e.g. ``"max_iterations"``)."""
    name = str(status).split(".")[-1]
    return "".join("_" + ch.lower() if ch.isupper() else ch for ch in name).lstrip("_")
