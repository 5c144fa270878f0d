"""The safety QP's fallback inside the batch: the parts the exact solution leaves undecided.

:meth:`heatmon_env.safety.SafetyFilter.filter_rows` decides a robot part without a
certified exact solution by OSQP: the part's own QP (the robot's rows and box), and when
that is infeasible the coupled QP of the whole team (every split pair of collision rows
summed back into its barrier's row, :meth:`BarrierRows.coupling`), whose solution then
replaces every robot's. :class:`CoupledFallback` solves the same QPs, the same way, with
DAQP (an exact active-set solver shipped in the CasADi wheel, ``casadi.conic(...,
"daqp")``) on the batch's rows of one physics step, so such a copy stays in the batch. Its
solutions agree with OSQP's polished ones to rounding (``tests/test_vector_coupled.py``).
A copy whose coupled QP is infeasible too is left to the scalar world (least violation,
braking), counted there.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robots import BufferedFunction
from ..safety import SafetyFilter
from .barriers import BatchBarriers

__all__ = ["CoupledFallback", "filter_by_daqp"]

F = NDArray[np.float64]
ROW_TOL = 1e-6  #: a DAQP solution counts when it violates no row by more than this


class CoupledFallback:
    """Part and coupled QPs of one copy's physics step, by DAQP.

    Parameters
    ----------
    sf : SafetyFilter
        The scalar world's filter (a UAV team): its row table, pair coupling and whether
        the coupled fallback is on (``coupled_fallback``).
    """

    def __init__(self, sf: SafetyFilter) -> None:
        t = sf.table
        self.enabled = bool(sf.coupled_fallback)
        self.robots = [int(j) for j in sf.robots]
        self.n_cbf, self.n_var = t.n_cbf, sf.n_var
        self.box = np.asarray(t.box, float)
        self._row_robot = np.array([int(j) for _, j, _ in t.rows], int)
        start = {j: t.variables(j).start for j in self.robots}
        self._cols = np.array([[start[j] + c for c in range(3)] for j in self._row_robot],
                              int).reshape(-1, 3)
        self._merge = np.asarray(sf._merge, float)
        self._solvers: dict[tuple[int, int], ca.Function] = {}
        #: parts and coupled QPs solved, and how many were infeasible
        self.part_solves = self.coupled_solves = self.infeasible = 0

    def _qp(self, n_rows: int, n_var: int) -> tuple[BufferedFunction, dict[str, int]]:
        """DAQP for ``n_rows`` dense rows of ``n_var`` variables, on numpy buffers (a plain
        call converts every argument: ~1 ms here, where the solve takes microseconds)."""
        key = (n_rows, n_var)
        if key not in self._solvers:
            h = ca.Sparsity.dense(n_var, n_var)
            a = ca.Sparsity.dense(n_rows, n_var)
            f = ca.conic("heatmon_fallback", "daqp", {"h": h, "a": a}, {"error_on_fail": False})
            bf = BufferedFunction(f)
            idx = {k: f.index_in(k) for k in ("h", "g", "a", "lba", "uba", "lbx", "ubx")}
            bf.args[idx["h"]][:] = (2 * np.eye(n_var)).ravel()
            bf.args[idx["lba"]][:] = -np.inf
            self._solvers[key] = (bf, idx)
        return self._solvers[key]

    def _solve(self, a: F, b: F, x_nom: F, box: F) -> F | None:
        """``min ||x - x_nom||^2  s.t.  a x <= b, |x| <= box``; None when infeasible."""
        if np.isnan(b).any() or (b == -np.inf).any():
            return None  # a row no point satisfies: infeasible, as the world's OSQP finds
        b = np.where(b == np.inf, 1e30, b)  # rows not in play: never binding
        keep = b < np.abs(a) @ box  # rows that cannot bind inside the box change nothing
        a, b = a[keep], b[keep]
        if not keep.any():
            return np.minimum(np.maximum(x_nom, -box), box)
        f, idx = self._qp(a.shape[0], a.shape[1])
        for arg in f.args[len(idx):]:  # no warm start (x0, multipliers) from another QP
            arg[:] = 0.0
        f.args[idx["g"]][:] = -2 * x_nom
        f.args[idx["a"]][:] = a.ravel(order="F")  # column-major
        f.args[idx["uba"]][:] = b
        f.args[idx["lbx"]][:] = -box
        f.args[idx["ubx"]][:] = box
        f()
        x = f.res[0].copy()
        # infeasible: DAQP's point violates a row (the status is not kept by buffers)
        if not (np.isfinite(x).all() and (a @ x - b <= ROW_TOL).all()
                and (np.abs(x) <= box + ROW_TOL).all()):
            self.infeasible += 1
            return None
        return x

    def decide(self, A: F, b: F, u_nom: F, u: F, robots: NDArray[np.int64]) -> bool:
        """Decide one copy's undecided parts in place, as ``filter_rows`` does.

        Parameters
        ----------
        A, b : ndarray, shapes (n_cbf + k, 3), (n_cbf + k,)
            The copy's rows (:meth:`BatchBarriers.rows`: own-robot coefficients).
        u_nom : ndarray, shape (N, 3)
            Nominal inputs.
        u : ndarray, shape (N, 3)
            The filtered inputs so far; the decided parts are written into it.
        robots : ndarray of int
            Robots whose parts have no certified exact solution.

        Returns
        -------
        bool
            False when the coupled QP is infeasible too (or off): the scalar world decides.
        """
        nc = self.n_cbf
        A, b = A[:nc], b[:nc]
        parts = {}
        for j in robots:
            rows = self._row_robot == j
            sl = slice(self._cols[rows][0, 0], self._cols[rows][0, 0] + 3) if rows.any() \
                else None
            self.part_solves += 1
            x = self._solve(A[rows], b[rows], u_nom[j], self.box[sl]) if sl else None
            if x is None:
                break
            parts[int(j)] = x
        else:
            for j, x in parts.items():
                u[j] = x
            return True
        if not self.enabled:
            return False
        a_full = np.zeros((nc, self.n_var))
        a_full[np.arange(nc)[:, None], self._cols] = A
        x_nom = np.concatenate([u_nom[j] for j in self.robots])
        self.coupled_solves += 1
        x = self._solve(self._merge @ a_full, self._merge @ np.where(np.isfinite(b), b, 1e30),
                        x_nom, self.box)
        if x is None:
            return False
        for e, j in enumerate(self.robots):
            u[j] = x[3 * e:3 * e + 3]
        return True


def filter_by_daqp(bb: BatchBarriers, fallback: CoupledFallback, p: F, v: F, u_nom: F,
                   ) -> tuple[F, NDArray[np.bool_], NDArray[np.int64]]:
    """:meth:`BatchBarriers.filter` for the few copies the compiled period left undecided:
    every part to solve by DAQP (``fallback``: the part's QP, else the coupled one), where
    the exact candidates' numpy machinery costs more for a handful of copies.

    Returns
    -------
    u : ndarray, shape (K, N, 3)
    found : ndarray of bool, shape (K,)
        False where the coupled QP is infeasible too (the scalar world decides).
    changed : ndarray of int, shape (K, N)
    """
    A, b, _ = bb.rows(p, v)
    R = bb._rob
    u = u_nom.copy()
    u[:, R] = np.minimum(np.maximum(u_nom[:, R], -bb._box), bb._box)  # (25)
    K = p.shape[0]
    viol = np.full((K, R.size), -1.0)  # per enabled robot, its largest row violation
    if bb.n_cbf:
        xr = u[:, R][:, bb._row_e]
        r = np.einsum("krc,krc->kr", A[:, :-1], xr) - b[:, :-1]
        viol[:, bb._with_rows] = np.maximum.reduceat(r, bb._starts, axis=1)
    solve = viol.max(axis=1) > 1e-9
    found = np.ones(K, bool)
    for c in np.flatnonzero(solve):
        found[c] = fallback.decide(A[c], b[c], u_nom[c], u[c], R[viol[c] > 0.0])
    changed = np.zeros(u.shape[:2], int)
    changed[:, R] = solve[:, None] & (np.abs(u[:, R] - u_nom[:, R]).max(axis=2) > 1e-6)
    return u, found, changed
