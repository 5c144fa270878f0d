"""CBF-QP safety filter of Sec. III-F, (22)-(25) and (32)-(34), solved with OSQP.

One QP holds the inputs of every robot whose safety layer is enabled (UAV: 3
acceleration components; UGV: 2 components of the point-P velocity)::

    min_u ||u - u_nom||^2                                              (22)
    s.t.  a_r^T u <= b_r      robot-robot avoidance                    (23)
          A_b u <= b_b        area boundaries, no-fly zones            (24), (32)-(34)
          -u_max <= u <= u_max                                         (25)

Barriers (other robots' velocities are unknown: their current positions only):

* collision ``h = ||p_i - p_j||^2 - D^2``; boundary ``h = p_k - lo_k`` and ``hi_k - p_k``;
  no-fly zone ``h = ||Pi p - o||^2 - d^2`` (32).
* UAV (relative degree two): ``h_1 = h_dot + gamma_1 h`` (33) and
  ``h_1_dot >= -gamma_2 h_1^3`` (34), as printed (SPEC decision 6).
* UGV point P (relative degree one): ``h_dot >= -gamma_1 h``.
* Collision rows see only the other robot's current position, so ``h_dot`` is known
  only through this robot's own part ``2 (p_i - p_j)^T v_i``. With
  ``collision_sharing = rho`` each robot assumes the other closes in as fast as it does
  (``h_dot ~ rho * own part``; reciprocal, rho = 2, the default) or not at all (rho = 1,
  the paper's static-obstacle reading). With rho = 1, two robots flying head-on each
  allow the full closing rate and together pass inside the safety distance.

The QP is set up once; each call updates ``q``, the matrix values and the bounds in
place. When the nominal input already satisfies every constraint it *is* the QP's
solution, and no solve is needed. A failed or infeasible solve never raises: the
robots concerned get the defined safe input of :meth:`heatmon_env.robots.Team.brake`
and the failure is counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from .robots import Team
from .scenario import Scenario

__all__ = ["SafetyFilter", "SafetyStats"]

F = NDArray[np.float64]
_OK = {osqp.SolverStatus.OSQP_SOLVED.value, osqp.SolverStatus.OSQP_SOLVED_INACCURATE.value}


@dataclass
class SafetyStats:
    """Counters of the safety layer since the last reset."""

    steps: int = 0
    solves: int = 0
    interventions: int = 0  # robot-steps whose input the QP changed
    failures: int = 0  # infeasible or failed QPs (fallback applied)
    per_robot_interventions: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, int))

    def as_dict(self) -> dict:
        return {
            "steps": self.steps,
            "solves": self.solves,
            "interventions": self.interventions,
            "failures": self.failures,
        }


class SafetyFilter:
    """Minimally invasive CBF-QP over all safety-enabled robots.

    Parameters
    ----------
    scenario : Scenario
        Area, no-fly zones, safety distance and each robot's ``safety`` options.
    team : Team
        The robots (read for state and limits).
    """

    def __init__(self, scenario: Scenario, team: Team) -> None:
        self.team = team
        a = scenario.area
        n = team.n
        self.enabled = np.array([r.safety.enabled for r in scenario.robots])
        self.robots = np.flatnonzero(self.enabled)
        self.stats = SafetyStats(per_robot_interventions=np.zeros(n, int))
        self.d_safe = scenario.safety_distance
        self.g1 = np.array([r.safety.gamma1 for r in scenario.robots])
        self.g2 = np.array([r.safety.gamma2 for r in scenario.robots])
        self.share = np.array([r.safety.collision_sharing for r in scenario.robots])
        self.zones_o = np.array([z.center for z in scenario.no_fly_zones], float).reshape(-1, 2)
        self.zones_d = np.array([z.radius for z in scenario.no_fly_zones], float)
        if self.robots.size == 0:
            self.n_var = 0
            return

        # variable layout: UAV 3 (ax, ay, az), UGV 2 (ux, uy)
        dims = np.where(team.is_uav, 3, 2)
        self.var0 = np.zeros(n, int)
        off = 0
        for j in self.robots:
            self.var0[j] = off
            off += dims[j]
        self.n_var = off
        rows: list[tuple[str, int, int]] = []  # (kind, robot, other/axis/zone)
        for j in self.robots:
            r = scenario.robots[j]
            if r.safety.collision:
                rows += [("col", j, k) for k in range(n) if k != j]
            if r.safety.boundary:
                m = r.safety.boundary_margin
                axes = 3 if team.is_uav[j] else 2
                rows += [("lo", j, k) for k in range(axes)] + [("hi", j, k) for k in range(axes)]
                self._margin = m
            if r.safety.no_fly:
                rows += [("nfz", j, z) for z in range(len(scenario.no_fly_zones))]
        self.margins = np.array([r.safety.boundary_margin for r in scenario.robots])
        self.lo = np.zeros(3)
        self.hi = np.array([a.lx, a.ly, a.lz])
        self.n_cbf = len(rows)
        self.n_rows = self.n_cbf + self.n_var

        def group(kind: str, uav: bool) -> tuple[NDArray[np.int64], ...]:
            idx = [(i, j, k) for i, (kd, j, k) in enumerate(rows)
                   if kd == kind and team.is_uav[j] == uav]
            arr = np.array(idx, int).reshape(-1, 3)
            return arr[:, 0], arr[:, 1], arr[:, 2]

        self.groups = {(kd, u): group(kd, u) for kd in ("col", "lo", "hi", "nfz") for u in (True,
                                                                                         False)}
        # sparsity pattern
        mask = np.zeros((self.n_rows, self.n_var), bool)
        for i, (kd, j, k) in enumerate(rows):
            v0, d = self.var0[j], dims[j]
            if kd in ("lo", "hi"):
                mask[i, v0 + k] = True
            elif kd == "nfz":
                mask[i, v0:v0 + 2] = True
            else:
                mask[i, v0:v0 + d] = True
        mask[self.n_cbf:, :] = np.eye(self.n_var, dtype=bool)
        pattern = sp.csc_matrix(mask.astype(float))
        pattern.sort_indices()
        col_of = np.repeat(np.arange(self.n_var), np.diff(pattern.indptr))
        self._pat_rows, self._pat_cols = pattern.indices.copy(), col_of
        self.A = np.zeros((self.n_rows, self.n_var))
        self.A[self.n_cbf:, :] = np.eye(self.n_var)
        self.lower = np.full(self.n_rows, -np.inf)
        self.upper = np.full(self.n_rows, np.inf)
        bounds = team.input_bounds()
        self._box = np.concatenate([np.full(dims[j], bounds[j]) for j in self.robots])
        self.lower[self.n_cbf:] = -self._box
        self.upper[self.n_cbf:] = self._box
        # variable index of every enabled robot's components (UAV 3, UGV 2)
        self._vars = [np.arange(self.var0[j], self.var0[j] + dims[j]) for j in self.robots]
        self._flat_robot = np.concatenate([np.full(dims[j], j) for j in self.robots])
        self._flat_comp = np.concatenate([np.arange(dims[j]) for j in self.robots])
        self._A_scaled = self.A.copy()
        self._u_scaled = self.upper.copy()
        self.solver = osqp.OSQP()
        A0 = sp.csc_matrix((np.ones(pattern.nnz), pattern.indices, pattern.indptr),
                           shape=pattern.shape)
        self.solver.setup(
            sp.eye(self.n_var, format="csc"), np.zeros(self.n_var), A0, self.lower, self.upper,
            verbose=False, eps_abs=1e-5, eps_rel=1e-5, polishing=True, max_iter=4000,
            warm_starting=True,
        )
        self.h_last: dict[str, F] = {}

    def reset(self) -> None:
        """Zero the counters."""
        self.stats = SafetyStats(per_robot_interventions=np.zeros(self.team.n, int))

    # ------------------------------------------------------------------ rows
    def _build(self) -> dict[str, F]:
        """Fill ``A`` and ``upper`` for the current state; return the barrier values."""
        t = self.team
        p, v = t.p, t.v
        A, ub = self.A, self.upper
        h_out: dict[str, F] = {}
        for uav in (True, False):
            # robot-robot avoidance (23)
            rows, j, k = self.groups[("col", uav)]
            if rows.size:
                d = p[j] - p[k]
                h = np.einsum("ij,ij->i", d, d) - self.d_safe**2
                h_out.setdefault("collision", []).append((j, k, h))
                cols = self.var0[j][:, None] + np.arange(3 if uav else 2)
                rho = self.share[j]  # reciprocal: the other closes in as fast as this robot
                if uav:
                    hd = 2.0 * np.einsum("ij,ij->i", d, v[j])
                    h1 = rho * hd + self.g1[j] * h  # (33) with h_dot ~ rho * own part
                    A[rows[:, None], cols] = -2.0 * d
                    ub[rows] = 2.0 * np.einsum("ij,ij->i", v[j], v[j]) + self.g1[j] * hd \
                        + self.g2[j] / rho * h1**3  # (34), divided through by rho
                else:
                    A[rows[:, None], cols] = -2.0 * d[:, :2]
                    ub[rows] = self.g1[j] / rho * h
            # boundaries (24)
            for side, sign in (("lo", 1.0), ("hi", -1.0)):
                rows, j, ax = self.groups[(side, uav)]
                if not rows.size:
                    continue
                m = self.margins[j]
                h = (p[j, ax] - (self.lo[ax] + m)) if side == "lo" else ((self.hi[ax] - m)
                                                                        - p[j, ax])
                h_out.setdefault("boundary", []).append((j, ax, h))
                A[rows, self.var0[j] + ax] = -sign
                if uav:
                    hd = sign * v[j, ax]
                    h1 = hd + self.g1[j] * h  # (33)
                    ub[rows] = self.g1[j] * hd + self.g2[j] * h1**3  # (34)
                else:
                    ub[rows] = self.g1[j] * h
            # no-fly zones (32)-(34)
            rows, j, z = self.groups[("nfz", uav)]
            if rows.size:
                d = p[j, :2] - self.zones_o[z]
                h = np.einsum("ij,ij->i", d, d) - self.zones_d[z] ** 2  # (32)
                h_out.setdefault("no_fly", []).append((j, z, h))
                cols = self.var0[j][:, None] + np.arange(2)
                A[rows[:, None], cols] = -2.0 * d
                if uav:
                    vxy = v[j, :2]
                    hd = 2.0 * np.einsum("ij,ij->i", d, vxy)
                    h1 = hd + self.g1[j] * h  # (33)
                    ub[rows] = 2.0 * np.einsum("ij,ij->i", vxy, vxy) + self.g1[j] * hd \
                        + self.g2[j] * h1**3  # (34)
                else:
                    ub[rows] = self.g1[j] * h
        return {key: _merge(val) for key, val in h_out.items()}

    # ------------------------------------------------------------------ filter
    def filter(self, u_nom: F) -> tuple[F, dict[str, F]]:
        """Safe inputs for the current team state.

        Parameters
        ----------
        u_nom : ndarray, shape (N, 3)
            Nominal inputs from the trackers.

        Returns
        -------
        u : ndarray, shape (N, 3)
            Filtered inputs (robots without a safety layer keep their nominal input).
        h : dict
            Barrier values: ``collision``, ``boundary``, ``no_fly``, each a dict with
            ``robot``, ``other`` (robot, axis or zone) and ``h`` arrays.
        """
        if self.n_var == 0:
            return u_nom, {}
        self.stats.steps += 1
        h = self._build()
        x_nom = u_nom[self._flat_robot, self._flat_comp]
        # The projection of u_nom on the box (25) solves the QP whenever it satisfies
        # every barrier row: no solve is needed then.
        x_box = np.clip(x_nom, -self._box, self._box)
        if np.all(self.A[: self.n_cbf] @ x_box <= self.upper[: self.n_cbf] + 1e-9):
            u = u_nom.copy()
            u[self._flat_robot, self._flat_comp] = x_box
            return u, h
        self.stats.solves += 1
        # Conditioning, without changing the solution: rows that cannot bind inside the
        # box (b_r >= max over the box of a_r^T u) are dropped, the others are normalised.
        nc = self.n_cbf
        a_c, b_c = self.A[:nc], self.upper[:nc]
        norm = np.sqrt(np.einsum("ij,ij->i", a_c, a_c))
        redundant = b_c >= np.abs(a_c) @ self._box
        scale = np.where(norm > 0, norm, 1.0)
        self._A_scaled[:nc] = a_c / scale[:, None]
        self._u_scaled[:nc] = np.where(redundant, np.inf, b_c / scale)
        self.solver.update(q=-x_nom, Ax=self._A_scaled[self._pat_rows, self._pat_cols],
                           u=self._u_scaled)
        res = self.solver.solve(raise_error=False)
        u = u_nom.copy()
        x = res.x
        viol = np.max(self.A @ x - self.upper) if x is not None and np.all(np.isfinite(x)) else 1.0
        if res.info.status_val not in _OK or viol > 1e-3:
            self.stats.failures += 1
            safe = self.team.brake()
            u[self.robots] = safe[self.robots]
            changed = self.robots
        else:
            u[self._flat_robot, self._flat_comp] = x
            diff = np.abs(x - x_nom) > 1e-6
            changed = np.unique(self._flat_robot[diff])
        self.stats.interventions += len(changed)
        self.stats.per_robot_interventions[changed] += 1
        return u, h


def _merge(parts: list[tuple[F, F, F]]) -> dict[str, F]:
    return {
        "robot": np.concatenate([p[0] for p in parts]),
        "other": np.concatenate([p[1] for p in parts]),
        "h": np.concatenate([p[2] for p in parts]),
    }
