"""The safety QP (22)-(25) solved exactly, robot by robot, as CasADi expressions.

The QP is separable: every barrier row involves one robot's input only
(:mod:`.rows`). Each robot's part -- 3 or 2 variables, its general rows (collision,
no-fly zones) and its box (25) tightened by its boundary rows, which bound single
components -- is solved by its KKT conditions: every candidate active set (none; one
general row, with any faces, by an exact breakpoint search; two or three general rows
with the remaining faces) is evaluated and the first certified one (multipliers >= 0,
all rows hold) is taken. Degenerate active sets and infeasible parts certify no
candidate: the caller then solves the joint QP with OSQP (:mod:`.osqp_qp`).

Being expressions of the state, the solutions fuse with the trackers, plants and heats
into one function per control period (:func:`heatmon_env.period.build_uav_period`).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable

import casadi as ca
import numpy as np

from .rows import BarrierRows

__all__ = ["first_candidate", "local_solution"]


def local_solution(table: BarrierRows, e: int, A: ca.SX, b: ca.SX,
                   x_nom: ca.SX, qp: Callable | None = None) -> tuple[ca.SX, ca.SX]:
    """The e-th enabled robot's part of the QP, solved exactly by enumerating active sets.

    Robot j's part has general rows and the box ``L <= x <= U`` (25) tightened by the rows
    that bound one variable (a UAV's boundary rows). For a set S of general rows held as
    equalities and a set of components fixed at a face, the minimiser of
    ``||x - x_nom||^2`` is ``x_F = x_nom,F - A_SF^T lam`` on the free components with
    ``A_SF A_SF^T lam = A_SF x_nom,F + A_S,fix x_fix - b_S``; it is the (unique) solution
    iff the multipliers of S and of the faces are >= 0 and every row holds (KKT).

    Parameters
    ----------
    table : BarrierRows
    e : int
        Position of the robot among the enabled ones.
    A, b : casadi.SX
        The rows of :meth:`BarrierRows.expressions`.
    x_nom : casadi.SX, shape (n_var,)
        Nominal inputs of all enabled robots.
    qp : callable, optional
        ``qp(e, dim, n_rows, args) -> (found, x)`` in place of the call of
        :func:`_local_qp` on ``args = (a, b, U, L, x0)`` (a caller that evaluates the
        part apart from the rest of the step).

    Returns
    -------
    found : casadi.SX
        1 when a candidate was certified (degenerate or infeasible parts: 0).
    x : casadi.SX, shape (dim,)
        The first certified candidate.
    """
    j = int(table.robots[e])
    sl = table.variables(j)
    v0, dim = sl.start, sl.stop - sl.start
    x0 = x_nom[v0:v0 + dim]
    rows = table.general_rows(e)
    hi_rows, lo_rows = table.boundary_rows(e, upper=True), table.boundary_rows(e, upper=False)
    U, L = [], []
    for c in range(dim):
        up, lo = float(table.box[v0 + c]), -float(table.box[v0 + c])
        if hi_rows[c] is not None:
            up = ca.fmin(up, b[hi_rows[c]])  # x_c <= b
        if lo_rows[c] is not None:
            lo = ca.fmax(lo, -b[lo_rows[c]])  # -x_c <= b
        U.append(up)
        L.append(lo)
    a_rows = A[rows, v0:v0 + dim] if rows else ca.SX(0, dim)
    b_rows = b[rows] if rows else ca.SX(0, 1)
    args = (a_rows, b_rows, ca.vertcat(*U), ca.vertcat(*L), x0)
    if qp is not None:
        return qp(e, dim, len(rows), args)
    found, x = _local_qp(dim, len(rows))(*args)
    return found, x


@functools.cache
def _local_qp(dim: int, n_rows: int) -> ca.Function:
    """The exact solution of ``min ||x - x0||^2 s.t. a x <= b, L <= x <= U`` with ``dim``
    variables and ``n_rows`` general rows, as a CasADi function (built once per size:
    a robot's part is a call of it, inlined into the caller's expressions).

    ``(a (n_rows, dim), b (n_rows), U (dim), L (dim), x0 (dim)) -> (found, x)``.
    """
    syms, a_rows, b_rows, U, L, x0, tol, box_ok = _prepared(dim, n_rows)
    cands: list[tuple[ca.SX, ca.SX]] = []
    for size in range(min(dim, n_rows) + 1):
        for S in itertools.combinations(range(n_rows), size):
            if size == 1:
                cands.append(_single_row(S[0], a_rows, b_rows, U, L, x0, tol))
                continue
            for faces in itertools.product((0, 1, -1), repeat=dim):
                fixed = [c for c in range(dim) if faces[c]]
                free = [c for c in range(dim) if not faces[c]]
                if size == 0 and fixed:
                    continue  # S empty: the clipped point is the only candidate
                if len(free) < size:
                    continue
                cands.append(_candidate(S, faces, a_rows, b_rows, U, L, x0, tol))
    found = ca.SX(0)
    x_sel = ca.SX.zeros(dim)
    for ok, x in reversed(cands):
        x_sel = ca.if_else(ok, x, x_sel)
        found = ca.fmax(found, ok)
    return ca.Function(f"local_qp_{dim}_{n_rows}", syms, [found * box_ok, x_sel])


@functools.cache
def first_candidate(dim: int, n_rows: int) -> ca.Function:
    """The first candidate of :func:`_local_qp` alone (no general row active: the point
    clipped to the tightened box), with the same inputs: ``-> (certified, x)``.

    Where ``certified`` is 1, :func:`_local_qp` gives ``found`` 1 and this ``x`` (up to the
    sign of a zero: it selects it by adding the rejected candidates' zeros), its other
    candidates are not needed (:mod:`heatmon_env.vector.period_kernel` skips them).
    """
    syms, a_rows, b_rows, U, L, x0, tol, box_ok = _prepared(dim, n_rows)
    ok, x = _candidate((), (0,) * dim, a_rows, b_rows, U, L, x0, tol)
    return ca.Function(f"local_qp_first_{dim}_{n_rows}", syms, [ok * box_ok, x])


def _prepared(dim: int, n_rows: int) -> tuple:
    """The symbols ``(a, b, U, L, x0)`` of a part, its rows normalised, the bounds as
    lists, the tolerance and whether the tightened box is not empty."""
    a_sym = ca.SX.sym("a", n_rows, dim)
    b_sym = ca.SX.sym("b", n_rows)
    U_sym, L_sym, x0 = ca.SX.sym("U", dim), ca.SX.sym("L", dim), ca.SX.sym("x0", dim)
    U = [U_sym[c] for c in range(dim)]
    L = [L_sym[c] for c in range(dim)]
    a_rows, b_rows = [], []
    for i in range(n_rows):
        row = a_sym[i, :].T
        nrm = ca.sqrt(ca.dot(row, row))
        nrm = ca.if_else(nrm > 0, nrm, 1.0)
        a_rows.append(row / nrm)
        b_rows.append(b_sym[i] / nrm)
    tol = 1e-9 * (1.0 + ca.mmax(ca.fabs(x0)))
    box_ok = ca.SX(1)  # the tightened box is not empty
    for c in range(dim):
        box_ok = box_ok * (U[c] >= L[c])
    return [a_sym, b_sym, U_sym, L_sym, x0], a_rows, b_rows, U, L, x0, tol, box_ok


def _single_row(i, a_rows, b_rows, U, L, x0, tol) -> tuple[ca.SX, ca.SX]:
    """Candidate with general row i the only one active, exactly, for any faces.

    ``x(lam) = clip(x0 - lam a, L, U)`` minimises over the box for a multiplier lam;
    ``phi(lam) = a^T x(lam) - b`` is continuous, piecewise linear and non-increasing,
    with breakpoints where a component reaches a face. Its root ``lam* >= 0`` lies on
    the segment between the last breakpoint with ``phi >= 0`` and the first with
    ``phi <= 0``, where phi is linear: interpolation is exact.
    """
    dim = x0.numel()
    a, b = a_rows[i], b_rows[i]

    def x_of(lam):
        return ca.vertcat(*[ca.fmin(ca.fmax(x0[c] - lam * a[c], L[c]), U[c])
                            for c in range(dim)])

    def phi(lam):
        return ca.dot(a, x_of(lam)) - b

    ts = [ca.SX(0)]
    for c in range(dim):
        nz = ca.fabs(a[c]) > 1e-12
        ac = ca.if_else(nz, a[c], 1.0)
        for bound in (U[c], L[c]):
            ts.append(ca.if_else(nz, ca.fmax((x0[c] - bound) / ac, 0.0), 0.0))
    lo, hi = ca.SX(0), ca.SX(np.inf)
    for t in ts:
        f = phi(t)
        lo = ca.if_else(f >= 0, ca.fmax(lo, t), lo)
        hi = ca.if_else(f <= 0, ca.fmin(hi, t), hi)
    has_root = hi < np.inf
    hi = ca.if_else(has_root, hi, lo)
    f_lo, f_hi = phi(lo), phi(hi)
    den = f_lo - f_hi
    lam = ca.if_else(den > 0, lo + f_lo * (hi - lo) / ca.if_else(den > 0, den, 1.0), lo)
    x = x_of(lam)
    ok = has_root * (ca.fabs(ca.dot(a, x) - b) <= tol)
    for r, (a_r, b_r) in enumerate(zip(a_rows, b_rows)):
        if r != i:
            ok = ok * (ca.dot(a_r, x) <= b_r + tol)
    return ok, x


def _candidate(S, faces, a_rows, b_rows, U, L, x0, tol) -> tuple[ca.SX, ca.SX]:
    """Candidate point of one active set and whether it satisfies the KKT conditions."""
    dim = x0.numel()
    if not S:  # no general row active: the point clipped to the tightened box
        x = ca.vertcat(*[ca.fmin(ca.fmax(x0[c], L[c]), U[c]) for c in range(dim)])
        ok = ca.SX(1)
        for a_r, b_r in zip(a_rows, b_rows):
            ok = ok * (ca.dot(a_r, x) <= b_r + tol)
        return ok, x
    free = [c for c in range(dim) if not faces[c]]
    xf = {c: (U[c] if faces[c] == 1 else L[c]) for c in range(dim) if faces[c]}
    aS = [a_rows[i] for i in S]
    rhs = ca.vertcat(*[ca.dot(ca.vertcat(*[a[c] for c in free]),
                              ca.vertcat(*[x0[c] for c in free]))
                       + sum((a[c] * xf[c] for c in xf), ca.SX(0)) - b_rows[i]
                       for a, i in zip(aS, S)])
    AF = ca.horzcat(*[ca.vertcat(*[a[c] for c in free]) for a in aS]).T  # (|S|, |F|)
    M = ca.mtimes(AF, AF.T)
    if len(S) == 1:
        det = M[0, 0]
        lam = rhs / ca.if_else(det > 1e-12, det, 1.0)
    elif len(S) == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        dd = ca.if_else(det > 1e-12, det, 1.0)
        lam = ca.vertcat(M[1, 1] * rhs[0] - M[0, 1] * rhs[1],
                         M[0, 0] * rhs[1] - M[1, 0] * rhs[0]) / dd
    else:
        det = ca.det(M)
        lam = ca.mtimes(ca.inv(ca.if_else(det > 1e-12, M, ca.SX.eye(len(S)))), rhs)
    ok = det > 1e-12
    for q in range(len(S)):
        ok = ok * (lam[q] >= -tol)
    comps = []
    for c in range(dim):
        g_c = sum((a[c] * lam[q] for q, a in enumerate(aS)), ca.SX(0))
        if faces[c] == 0:
            comps.append(x0[c] - g_c)
        else:
            mu = (x0[c] - g_c - U[c]) if faces[c] == 1 else (L[c] - x0[c] + g_c)
            ok = ok * (mu >= -tol)
            comps.append(xf[c])
    x = ca.vertcat(*comps)
    for c in free:
        ok = ok * (x[c] <= U[c] + tol) * (x[c] >= L[c] - tol)
    for i, (a_r, b_r) in enumerate(zip(a_rows, b_rows)):
        if i not in S:
            ok = ok * (ca.dot(a_r, x) <= b_r + tol)
    return ok, x
