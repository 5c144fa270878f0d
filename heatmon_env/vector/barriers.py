"""The CBF-QP safety filter of Sec. III-F for B copies of a scenario at once (UAV teams).

The rows are those of :mod:`heatmon_env.safety.rows`: the same row equations
(:func:`~heatmon_env.safety.rows.braking_row`, ``braking_wall_row``, ``boundary_row``,
``no_fly_row``, ``paper_collision_row``) evaluated on numpy arrays whose axis 0 is the
vector component and whose trailing axes are the copies and the rows of one robot. Each
robot's part of the QP is decided as :meth:`heatmon_env.safety.SafetyFilter.symbolic_filter`
decides it in the fused period:

* a copy whose clipped nominal inputs satisfy every row keeps them (no solve);
* otherwise every robot of that copy takes its exact part solution,
  :func:`heatmon_env.safety.exact_qp._local_qp` (the same CasADi function, mapped over all
  cases of one step in one call); a robot whose clipped nominal satisfies all its rows
  strictly is that solution already (the unconstrained candidate) and is not solved;
* a copy in which some part has no certified candidate is reported as not ``found``: the
  caller redoes that copy's period with the scalar world (OSQP, coupled pairs, brake).

With ``keep`` (:class:`heatmon_env.safety.neighbours.NeighbourTest`), the collision rows
of pairs proven out of range for the period are not evaluated (``h`` is ``+inf`` there,
the row ``0 x <= BIG``). A part with more than :data:`EXACT_ROWS` general rows is solved
on the rows that can bind inside its box only (a row that holds on the whole box cannot
change the solution), padded with empty rows to one size per call; more than
:data:`MAX_ROWS` such rows: no candidate is certified (the caller decides).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..robots import BufferedFunction
from ..safety.exact_qp import _local_qp
from ..safety.rows import (BarrierRows, boundary_row, braking_row, braking_wall_row, no_fly_row,
                           paper_collision_row)

__all__ = ["BatchBarriers"]

F = NDArray[np.float64]
EXACT_ROWS = 3  #: general rows up to which a part is solved on all its rows
MAX_ROWS = 8  #: rows that can bind up to which a part is solved exactly
BIG = 1e300  #: right-hand side of a row that is not evaluated


class BatchBarriers:
    """Rows and exact per-robot solutions of the safety QP for a batch of UAV-team states.

    Parameters
    ----------
    table : BarrierRows
        The scenario's row table (every robot a UAV).
    """

    def __init__(self, table: BarrierRows) -> None:
        if not table.is_uav.all():
            raise ValueError("BatchBarriers: UAV teams only (UGV rows run in the scalar world)")
        self.table = table
        self.n_cbf = table.n_cbf
        self.robots = [int(j) for j in table.robots]
        rob = np.array(self.robots, int)
        self._rob = rob
        row_robot = np.array([j for _, j, _ in table.rows], int)
        pos = {j: e for e, j in enumerate(self.robots)}
        self._row_e = np.array([pos[j] for j in row_robot], int)  # enabled position per row
        first = {}  # each robot's first row (rows are ordered robot by robot)
        for i, j in enumerate(row_robot.tolist()):
            first.setdefault(j, i)
        with_rows = [e for e, j in enumerate(self.robots) if j in first]
        self._with_rows = np.array(with_rows, int)
        self._starts = np.array([first[self.robots[e]] for e in with_rows], int)
        self._box = np.array([table.box[table.variables(j)] for j in self.robots])  # (E, 3)
        # robots whose parts have the same shape (general rows, which components a boundary
        # row bounds) are solved together
        # (one pass over the rows: the table's per-robot queries scan all rows each)
        E = len(self.robots)
        gen_of: list[list[int]] = [[] for _ in range(E)]
        bnd = {True: [[None] * 3 for _ in range(E)], False: [[None] * 3 for _ in range(E)]}
        for i, (kd, j, k) in enumerate(table.rows):
            if kd in ("lo", "hi"):  # a UAV's boundary row bounds one component
                bnd[kd == "hi"][pos[int(j)]][k] = i
            else:
                gen_of[pos[int(j)]].append(i)
        sig: dict[tuple, list[int]] = {}
        for e in range(E):
            key = (len(gen_of[e]), tuple(r is not None for r in bnd[True][e]),
                   tuple(r is not None for r in bnd[False][e]))
            sig.setdefault(key, []).append(e)
        self._parts = []
        for (nr, hi_ok, lo_ok), members in sig.items():
            gen = np.array([gen_of[e] for e in members], int).reshape(len(members), nr)
            hi = np.array([[r if r is not None else 0 for r in bnd[True][e]] for e in members],
                          int)
            lo = np.array([[r if r is not None else 0 for r in bnd[False][e]] for e in members],
                          int)
            self._parts.append((np.array(members, int), gen, hi, np.array(hi_ok), lo,
                                np.array(lo_ok)))
        self._maps: dict[tuple[int, int], BufferedFunction] = {}
        self._groups()
        self.select(None)
        #: robot-steps solved in batch since construction
        self.batch_solves = 0

    # ------------------------------------------------------------------ rows
    def _groups(self) -> None:
        """Rows of the same equation and class-K form, all robots together: one call of
        the row function per group and physics step. The coefficients of the boundary
        rows are constants, written once into :attr:`_A0`."""
        t = self.table
        rows = [(i, kd, int(j), int(k)) for i, (kd, j, k) in enumerate(t.rows)]
        self._A0 = np.zeros((self.n_cbf + 1, 3))  # and an empty last row
        self._col: dict[tuple[bool, bool], tuple] = {}
        self._walls: dict[tuple[bool, bool, bool], tuple] = {}
        self._nfz = [(i, j, k) for i, kd, j, k in rows if kd == "nfz"]
        for rel in (True, False):
            for cubic in (True, False):
                sel = [(i, j, k) for i, kd, j, k in rows
                       if kd == "col" and bool(t.relative[j]) == rel and bool(t.cubic[j]) == cubic]
                if sel:
                    i, j, k = (np.array(c) for c in zip(*sel))
                    al = t.alpha[j] + np.where(t.relative[k], t.alpha[k], 0.0)
                    self._col[(rel, cubic)] = (i, j, k, al, t.alpha[j] / al)
        for upper in (False, True):
            for braking in (True, False):
                for cubic in (True, False):
                    sel = [(i, j, k) for i, kd, j, k in rows
                           if kd == ("hi" if upper else "lo") and bool(t.braking_walls[j]) == braking
                           and bool(t.cubic[j]) == cubic]
                    if sel:
                        i, j, k = (np.array(c) for c in zip(*sel))
                        bound = (t.hi[k] - t.margins[j]) if upper else t.margins[j]
                        self._A0[i, k] = 1.0 if upper else -1.0  # (24): one component
                        self._walls[(upper, braking, cubic)] = (i, j, k, bound)

    def select(self, keep: NDArray[np.bool_] | None) -> None:
        """Evaluate only the rows ``keep`` (B, n_cbf) of some copy from now on (None: all).

        The collision rows no copy keeps become ``0 x <= BIG`` with ``h = inf``, and each
        part's general rows are those kept, padded with an empty row (index ``n_cbf``).
        """
        nc = self.n_cbf
        self._b0 = np.zeros(nc + 1)
        self._h0 = np.zeros(nc + 1)
        self._b0[nc], self._h0[nc] = BIG, np.inf  # the empty row
        if keep is None:
            self._col_sel, self._parts_sel = self._col, self._parts
            return
        any_keep = np.r_[keep.reshape(-1, nc).any(axis=0), False]
        self._col_sel = {}
        for key, (i, j, k, al, share) in self._col.items():
            sel = any_keep[i]
            self._b0[i[~sel]], self._h0[i[~sel]] = BIG, np.inf
            if sel.any():
                self._col_sel[key] = (i[sel], j[sel], k[sel], al[sel], share[sel])
        self._parts_sel = []
        for members, gen, *rest in self._parts:
            kept = any_keep[gen]  # (members, nr)
            width = int(kept.sum(axis=1).max()) if gen.size else 0
            order = np.argsort(~kept, axis=1, kind="stable")[:, :width]
            g = np.take_along_axis(gen, order, axis=1)
            g[~np.take_along_axis(kept, order, axis=1)] = nc  # the empty row
            self._parts_sel.append((members, g, *rest))

    def rows(self, p: F, v: F) -> tuple[F, F, F]:
        """Every row at the states ``p``, ``v`` (B, N, 3) (those of :meth:`select`; the
        others ``0 x <= BIG``, ``h = inf``), and an empty last row.

        Returns
        -------
        A : ndarray, shape (B, n_cbf + 1, 3)
            Each row's coefficients of its own robot's acceleration.
        b, h : ndarray, shape (B, n_cbf + 1)
            Right-hand sides and barrier values.
        """
        t = self.table
        B = p.shape[0]
        P = np.moveaxis(p, -1, 0)  # (3, B, N): component first, as the row equations take
        V = np.moveaxis(v, -1, 0)
        A = np.broadcast_to(self._A0, (B, self.n_cbf + 1, 3)).copy()
        b = np.broadcast_to(self._b0, (B, self.n_cbf + 1)).copy()
        h = np.broadcast_to(self._h0, (B, self.n_cbf + 1)).copy()
        D, dt = t.d_safe, t.dt
        for (rel, cubic), (i, j, k, al, share) in self._col_sel.items():
            if rel:
                a_, b_, h_ = braking_row(P[:, :, j] - P[:, :, k], V[:, :, j] - V[:, :, k], al,
                                         share, D, t.gamma_b[j], cubic, dt)
            else:
                a_, b_, h_ = paper_collision_row(P[:, :, j], V[:, :, j], P[:, :, k], D, t.g1[j],
                                                 t.g2[j], t.share[j], cubic, True, dt)
            A[:, i, :] = np.moveaxis(a_, 0, -1)
            b[:, i], h[:, i] = b_, h_
        for (upper, braking, cubic), (i, j, k, bound) in self._walls.items():
            if braking:
                _, b_, h_ = braking_wall_row(p[:, j, k], v[:, j, k], upper, bound, t.alpha[j],
                                             t.gamma_b[j], cubic, dt)
            else:
                _, b_, h_ = boundary_row(p[:, j, k], v[:, j, k], upper, bound, t.g1[j], t.g2[j],
                                         cubic, True, dt)
            b[:, i], h[:, i] = b_, h_
        for i, j, z in self._nfz:
            o, r = t.zones_o[z], float(t.zones_d[z])
            g1, g2, cubic = float(t.g1[j]), float(t.g2[j]), bool(t.cubic[j])
            pj, vj = P[:, :, j], V[:, :, j]
            if t.braking_zones[j]:
                a_, b_, h_ = braking_row(pj[:2] - o[:, None], vj[:2], float(t.alpha[j]), 1.0, r,
                                         float(t.gamma_b[j]), cubic, dt)
            else:
                a_, b_, h_ = no_fly_row(pj, vj, o, r, g1, g2, cubic, True, dt)
            A[:, i, :2] = a_.T
            b[:, i], h[:, i] = b_, h_
        return A, b, h

    # ------------------------------------------------------------------ the QP
    def filter(self, p: F, v: F, u_nom: F,
               ) -> tuple[F, NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int64], F]:
        """Safe inputs of every copy, as the fused period computes them.

        Parameters
        ----------
        p, v, u_nom : ndarray, shape (B, N, 3)
            States and the trackers' nominal accelerations.

        Returns
        -------
        u : ndarray, shape (B, N, 3)
            Filtered inputs (robots without a safety layer keep their nominal).
        found : ndarray of bool, shape (B,)
            False where some part has no certified candidate (the scalar path decides).
        solve : ndarray of bool, shape (B,)
            Copies whose clipped nominal violated a row.
        changed : ndarray of int, shape (B, N)
            1 where a solved QP changed the robot's input by more than 1e-6.
        h : ndarray, shape (B, n_cbf)
            Barrier values.

        The parts with no certified candidate are left in :attr:`unsolved` (copies and
        robots, with the rows at this state in :attr:`last_rows`).
        """
        A, b, h = self.rows(p, v)
        self.last_rows = (A, b)
        h = h[:, :self.n_cbf]
        self.unsolved: tuple[NDArray[np.int64], NDArray[np.int64]] = (np.zeros(0, int),) * 2
        B = p.shape[0]
        R = self._rob
        u = u_nom.copy()
        xb = np.minimum(np.maximum(u_nom[:, R], -self._box), self._box)  # (25), (B, E, 3)
        u[:, R] = xb
        viol = np.full((B, R.size), -1.0)  # per enabled robot, its largest row violation
        if self.n_cbf:
            xr = xb[:, self._row_e]
            r = (A[:, :-1, 0] * xr[..., 0] + A[:, :-1, 1] * xr[..., 1]
                 + A[:, :-1, 2] * xr[..., 2] - b[:, :-1])
            viol[:, self._with_rows] = np.maximum.reduceat(r, self._starts, axis=1)
        solve = viol.max(axis=1) > 1e-9
        found = np.ones(B, bool)
        changed = np.zeros(u.shape[:2], int)
        if not solve.any():
            return u, found, solve, changed, h
        for part in self._parts_sel:
            members = part[0]
            ci, mi = np.nonzero((viol[:, members] > 0.0) & solve[:, None])
            if ci.size:
                ok, x = self._solve(part, ci, mi, A, b, u_nom)
                found[ci[~ok]] = False
                u[ci, R[members[mi]]] = x
                if not ok.all():
                    self.unsolved = (np.r_[self.unsolved[0], ci[~ok]],
                                     np.r_[self.unsolved[1], R[members[mi[~ok]]]])
        diff = np.abs(u[:, R] - u_nom[:, R]).max(axis=2) > 1e-6
        changed[:, R] = solve[:, None] & diff
        return u, found, solve, changed, h

    def _solve(self, part: tuple, ci: NDArray[np.int64], mi: NDArray[np.int64], A: F, b: F,
               u_nom: F) -> tuple[NDArray[np.bool_], F]:
        """The exact part solutions of robots ``members[mi]`` in copies ``ci``."""
        members, gen_all, hi, hi_ok, lo, lo_ok = part
        e = members[mi]
        U = self._box[e].copy()
        L = -U
        for c in range(3):
            if hi_ok[c]:
                U[:, c] = np.minimum(U[:, c], b[ci, hi[mi, c]])  # x_c <= b
            if lo_ok[c]:
                L[:, c] = np.maximum(L[:, c], -b[ci, lo[mi, c]])  # -x_c <= b
        gen = gen_all[mi]  # (K, nr)
        K, dim = ci.size, 3
        x0 = u_nom[ci, self._rob[e]]
        a_g, b_g = A[ci[:, None], gen], b[ci[:, None], gen]  # (K, nr, dim), (K, nr)
        self.batch_solves += K
        found = np.ones(K, bool)
        x = np.minimum(np.maximum(x0, L), U)
        todo = np.arange(K)
        if gen.shape[1] > EXACT_ROWS:  # only the rows that can bind inside the box
            todo, a_g, b_g = _binding_rows(a_g, b_g, U, L)
            found[:] = False
            found[todo] = True
            if not todo.size:
                return found, x
            U, L, x0 = U[todo], L[todo], x0[todo]
        nr = a_g.shape[1]
        # The first candidate of the exact solution, in numpy: x0 clipped to the tightened
        # box, taken when every general row holds (normalised, within the same tolerance)
        x_c = np.minimum(np.maximum(x0, L), U)
        nrm = np.sqrt(np.einsum("krc,krc->kr", a_g, a_g))
        nrm = np.where(nrm > 0, nrm, 1.0)
        tol = 1e-9 * (1.0 + np.abs(x0).max(axis=1))
        a_n, b_n = a_g / nrm[..., None], b_g / nrm
        box_ok = (U >= L).all(axis=1)
        ok = (np.einsum("krc,kc->kr", a_n, x_c) <= b_n + tol[:, None]).all(axis=1) & box_ok
        fd = np.ones(todo.size, bool)
        rest = np.flatnonzero(~ok)
        for i in range(nr):  # then each general row alone, in the candidates' order
            if not rest.size:
                break
            ok_i, x_i = _single_row(i, a_n[rest], b_n[rest], U[rest], L[rest], x0[rest],
                                    tol[rest])
            ok_i &= box_ok[rest]
            x_c[rest[ok_i]] = x_i[ok_i]
            rest = rest[~ok_i]
        if rest.size:
            fd[rest], x_c[rest] = self._solve_exact(dim, nr, a_g[rest], b_g[rest], U[rest],
                                                    L[rest], x0[rest])
        found[todo], x[todo] = fd, x_c
        return found, x

    def _solve_exact(self, dim: int, nr: int, a_g: F, b_g: F, U: F, L: F,
                     x0: F) -> tuple[NDArray[np.bool_], F]:
        """:func:`~heatmon_env.safety.exact_qp._local_qp` mapped over the K cases."""
        K = x0.shape[0]
        kb = 1 << max(3, int(np.ceil(np.log2(K))))  # padded to a power of two: few maps
        f = self._maps.get((nr, kb))
        if f is None:
            f = self._maps[(nr, kb)] = BufferedFunction(_local_qp(dim, nr).map(kb))
        a_in, b_in, u_in, l_in, x_in = f.args
        a_in[:] = 0.0
        b_in[:] = 1.0
        u_in[:] = 1.0
        l_in[:] = -1.0
        x_in[:] = 0.0
        if nr:  # a: (nr, dim kb) column-major, case k's block in columns dim k .. dim k + dim
            a_in[:K * dim * nr] = a_g.transpose(0, 2, 1).ravel()
            b_in[:K * nr] = b_g.ravel()
        u_in[:K * dim] = U.ravel()
        l_in[:K * dim] = L.ravel()
        x_in[:K * dim] = x0.ravel()
        f()
        return f.res[0][:K] > 0.5, f.res[1][:K * dim].reshape(K, dim).copy()


def _single_row(i: int, a: F, b: F, U: F, L: F, x0: F, tol: F) -> tuple[NDArray[np.bool_], F]:
    """The candidate with general row i alone active, for K cases at once: the steps of
    :func:`heatmon_env.safety.exact_qp._single_row` in numpy (``a`` (K, R, dim) and ``b``
    (K, R) normalised rows).

    ``x(lam) = clip(x0 - lam a_i, L, U)``; ``phi(lam) = a_i^T x(lam) - b_i`` is piecewise
    linear and non-increasing with breakpoints where a component reaches a face; its root
    ``lam* >= 0`` is interpolated exactly between the last breakpoint with ``phi >= 0`` and
    the first with ``phi <= 0``.
    """
    ai, bi = a[:, i], b[:, i]  # (K, dim), (K,)

    def x_of(lam: F) -> F:  # lam (K, T) -> (K, T, dim)
        return np.minimum(np.maximum(x0[:, None] - lam[..., None] * ai[:, None], L[:, None]),
                          U[:, None])

    def phi(lam: F) -> F:
        return np.einsum("ktc,kc->kt", x_of(lam), ai) - bi[:, None]

    nz = np.abs(ai) > 1e-12
    ac = np.where(nz, ai, 1.0)
    brk = [np.where(nz, np.maximum((x0 - bound) / ac, 0.0), 0.0) for bound in (U, L)]
    ts = np.concatenate([np.zeros((ai.shape[0], 1)),
                         np.stack(brk, axis=2).reshape(ai.shape[0], -1)], axis=1)
    f = phi(ts)
    lo = np.where(f >= 0, ts, 0.0).max(axis=1)
    hi = np.where(f <= 0, ts, np.inf).min(axis=1)
    has_root = hi < np.inf
    hi = np.where(has_root, hi, lo)
    f2 = phi(np.stack([lo, hi], axis=1))
    den = f2[:, 0] - f2[:, 1]
    lam = np.where(den > 0, lo + f2[:, 0] * (hi - lo) / np.where(den > 0, den, 1.0), lo)
    x = x_of(lam[:, None])[:, 0]
    r = np.einsum("krc,kc->kr", a, x) - b
    ok = has_root & (np.abs(r[:, i]) <= tol)
    others = np.delete(r, i, axis=1)
    ok &= (others <= tol[:, None]).all(axis=1)
    return ok, x


def _binding_rows(a: F, b: F, U: F, L: F) -> tuple[NDArray[np.int64], F, F]:
    """Per case, its rows that can bind inside the box ``[L, U]`` (a row with ``b_r >=
    max_box a_r^T x`` holds on the whole box and cannot change the solution), first,
    padded with empty rows ``0 x <= 1`` to the largest count; cases with more than
    :data:`MAX_ROWS` are left out. Returns the cases kept and their rows."""
    top = (np.einsum("krc,kc->kr", np.maximum(a, 0.0), U)
           + np.einsum("krc,kc->kr", np.minimum(a, 0.0), L))  # max of a_r^T x over the box
    bind = b < top
    cnt = bind.sum(axis=1)
    ok = np.flatnonzero(cnt <= MAX_ROWS)
    width = int(cnt[ok].max()) if ok.size else 0
    order = np.argsort(~bind[ok], axis=1, kind="stable")[:, :width]  # binding rows first
    a_c = np.take_along_axis(a[ok], order[..., None], axis=1)
    b_c = np.take_along_axis(b[ok], order, axis=1)
    pad = np.arange(width)[None, :] >= cnt[ok][:, None]
    a_c[pad], b_c[pad] = 0.0, 1.0
    return ok, a_c, b_c
