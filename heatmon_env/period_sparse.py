"""The control period of a large UAV team with its safety layer: numpy, neighbours only.

The fused period (:func:`heatmon_env.period.build_uav_period`) holds every pair's rows and
every robot's exact QP over all its rows as one symbolic graph: its size, build time and
cost per period grow with the pairs times the active sets of ``N - 1`` rows. For teams of
more than :data:`SPARSE_AFTER` UAVs the world runs :class:`NeighbourPeriod` instead: the
same equations on arrays, step by step (:func:`heatmon_env.robots.uav_tracking_law`,
``saturate``, ``double_integrator``; the rows and exact per-robot solutions of
:class:`heatmon_env.vector.barriers.BatchBarriers`; the heats by the world's integrator),
with the collision rows of the pairs that cannot interact during the period left out
(:class:`heatmon_env.safety.neighbours.NeighbourTest`; the QP's solution is unchanged).

A part with no certified exact candidate is solved with OSQP on its own rows; when that
fails too (infeasible), the robot takes the input of least violation of its rows
(:func:`heatmon_env.safety.relaxed.least_violation`), or brakes should that LP fail, and
the robot-step is counted as a failure. (The coupled pair QP of the scalar filter is not
tried here.) Rows of pairs out of range report ``h = +inf`` in ``cbf_min``.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from .robots import double_integrator, saturate, uav_tracking_law
from .safety.neighbours import NeighbourTest
from .safety.relaxed import least_violation
from .step_result import StepResult

__all__ = ["SPARSE_AFTER", "NeighbourPeriod"]

F = NDArray[np.float64]
#: teams of UAVs with a safety layer and more robots than this run :class:`NeighbourPeriod`
SPARSE_AFTER = 6
_OK = {osqp.SolverStatus.OSQP_SOLVED.value, osqp.SolverStatus.OSQP_SOLVED_INACCURATE.value}


class NeighbourPeriod:
    """One control period of a team of UAVs in numpy, with the neighbour test.

    Parameters
    ----------
    world : World
        A world of UAVs with a safety layer and no batteries.
    """

    def __init__(self, world) -> None:
        from .vector.barriers import BatchBarriers  # the vector package imports the world

        self.world = world
        team = world.team
        self.barriers = BatchBarriers(world.safety.table)
        self.test = NeighbourTest(world.safety.table, team.limits.a_max,
                                  world.n_sub * world.dt)
        self._W = np.stack([world._b0, world._b1, world._b2], axis=1)  # (n_sub, 3, 4)
        self._a_max = team.limits.a_max[:, None]
        self._row_robot = np.array([j for _, j, _ in world.safety.table.rows], int)
        #: rows evaluated in the last period (the neighbour test's result)
        self.rows_kept = 0

    def step(self, cp: F):
        """Advance the world's team and heats one period; returns its ``StepResult``."""
        w = self.world
        team, sf, bar = w.team, w.safety, self.barriers
        n_sub, dt, n = w.n_sub, w.dt, w.n
        p, v = team.p[None].copy(), team.v[None].copy()
        keep = self.test.keep(p, v)
        self.rows_kept = int(keep.sum())
        bar.select(keep)
        refs = np.einsum("kwc,ncd->kwnd", self._W, cp)  # (1): (n_sub, 3, N, 3)
        pos, ends = w._pos, w._ends
        pos[0] = p[0, :, :2]
        inter = np.zeros(n, int)
        h_min = np.full(sf.n_cbf, np.inf)
        st = sf.stats
        fails = 0
        for k in range(n_sub):
            r = refs[k]
            u = uav_tracking_law(p[0], v[0], r[0], r[1], r[2], team.K1, team.K2)[None]  # (27)
            u_nom = u
            u, _, solve, changed, h = bar.filter(p, v, u)  # (22)-(24)
            if solve[0]:
                st.solves += 1
            failed = bar.unsolved[1]
            if failed.size:
                fails += self._fallback(u[0], u_nom[0], p[0], v[0], failed)
                changed = np.zeros((1, n), int)
                x = u[0, sf.robots]
                changed[0, sf.robots] = np.abs(x - u_nom[0, sf.robots]).max(axis=1) > 1e-6
                changed[0, failed] = 1
            inter += changed[0]
            np.minimum(h_min, h[0], out=h_min)
            u = saturate(u, self._a_max)  # (25)
            p, v, mid = double_integrator(p, v, u, dt)  # (26)
            pos[2 * k + 1] = mid[0, :, :2]
            pos[2 * k + 2] = p[0, :, :2]
            ends[k] = p[0]
        d_min, n_viol = {}, {}
        for kd, d in w.monitor.measure(ends).items():  # true states, every physics step
            d_min[kd] = float(d.min())
            n_viol[kd] = int(np.count_nonzero(w.monitor.violated(kd, d)))
        st.steps += n_sub
        st.interventions += int(inter.sum())
        st.per_robot_interventions += inter
        st.failures += fails
        team.p[:], team.v[:] = p[0], v[0]
        f = w._heat
        z = f.args[0]
        z[:w.m] = w.xi
        z[w.m:w.m + pos.size] = pos.ravel()
        f()
        w.xi = f.res[0][:w.m].copy()
        return StepResult(float(f.res[0][w.m]), sf.split_rows(h_min), inter, fails, d_min,
                          n_viol)

    def _fallback(self, u: F, u_nom: F, p: F, v: F, failed: NDArray[np.int64]) -> int:
        """Parts with no certified exact candidate: OSQP on the robot's rows, else least
        violation, else brake. Writes ``u`` (N, 3); returns the robot-steps failed."""
        from .vector.barriers import BIG

        A, b = self.barriers.last_rows
        sf, team = self.world.safety, self.world.team
        sf.stats.osqp_solves += len(failed)
        fails = 0
        brake = None
        for j in failed:
            rows = np.flatnonzero((self._row_robot == j) & (b[0, :-1] < BIG))
            a_j, b_j = A[0, rows], b[0, rows]
            box = sf.table.box[sf.table.variables(int(j))]
            x = _osqp_part(a_j, b_j, box, u_nom[j])
            if x is None:
                fails += 1
                x = least_violation(a_j, b_j, box)
            if x is None:
                if brake is None:
                    brake = team.brake()
                x = brake[j]
            u[j] = x
        return fails


def _osqp_part(a: F, b: F, box: F, x_nom: F) -> F | None:
    """``min ||x - x_nom||^2  s.t.  a x <= b, -box <= x <= box`` with OSQP (one robot's
    part); None when it fails or its point violates a row by more than 1e-3."""
    nv = box.size
    norm = np.sqrt(np.einsum("ij,ij->i", a, a))
    scale = np.where(norm > 0, norm, 1.0)
    A = sp.csc_matrix(np.vstack([a / scale[:, None], np.eye(nv)]))
    lo = np.r_[np.full(len(b), -np.inf), -box]
    hi = np.r_[b / scale, box]
    solver = osqp.OSQP()
    solver.setup(sp.eye(nv, format="csc"), -x_nom, A, lo, hi, verbose=False, eps_abs=1e-5,
                 eps_rel=1e-5, polishing=True, max_iter=4000)
    res = solver.solve(raise_error=False)
    x = res.x
    if res.info.status_val not in _OK or x is None or not np.all(np.isfinite(x)):
        return None
    if len(b) and np.max(a @ x - b) > 1e-3:
        return None
    return np.clip(x, -box, box)
