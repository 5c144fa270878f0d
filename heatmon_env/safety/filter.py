"""The CBF-QP safety filter of Sec. III-F: (22)-(25) with the barriers (23), (24), (32)-(34).

One QP holds the inputs of every robot whose safety layer is enabled (UAV: 3
acceleration components; UGV: the body-frame components ``(v, b omega)`` of its point-P
velocity, boxed by the saturation of (30))::

    min_u ||u - u_nom||^2                                              (22)
    s.t.  a_r^T u <= b_r      robot-robot avoidance                    (23)
          A_b u <= b_b        area boundaries, no-fly zones            (24), (32)-(34)
          -u_max <= u <= u_max                                         (25)

The rows are those of :mod:`.rows`. How the QP is solved (fastest first; every path
gives the QP's own solution):

1. The nominal input clipped to the box (25) satisfies every barrier row: it *is* the
   solution, no solve is needed.
2. Otherwise each robot's part is solved exactly (:mod:`.exact_qp`). For UAV teams these
   expressions are fused with the trackers, plants and heats into one function per
   control period (:func:`heatmon_env.period.build_uav_period`), so random Bezier actions
   run at env-steps/s above mpe2's ``simple_spread_v3`` (``bench/env_throughput.py``).
3. When some robot's part has no certified candidate, the joint QP is solved with OSQP
   (:mod:`.osqp_qp`).

Every row involves one robot's variables, so the QP is one problem per robot. When a
robot's problem has no solution (infeasible, or OSQP fails), the coupled QP (each pair's
split rows summed) is solved; with batteries, a UAV whose part is still infeasible with its
energy row is solved again without it, and that is counted (:func:`.energy_qp.relax_energy`);
when the rows conflict even then, the team takes the input of least violation
(:mod:`.relaxed`), or, should that LP fail too, the failed robots the defined safe input of
:meth:`heatmon_env.robots.Team.brake`. Each failed robot-step is counted. Nothing raises.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robots import BufferedFunction, Team
from ..scenario import Scenario
from .energy_qp import count_energy, relax_energy
from .exact_qp import local_solution
from .osqp_qp import OSQPSolver
from .relaxed import least_violation
from .rows import BarrierRows

__all__ = ["SafetyFilter", "SafetyStats"]

F = NDArray[np.float64]


@dataclass
class SafetyStats:
    """Counters of the safety layer since the last reset.

    ``violations`` and ``min_distance`` are measured by the world from the true states
    at reset and at the end of every physics step (:mod:`.monitor`), whatever the QP
    reported: per
    kind (``collision``: each robot pair, ``boundary``: each robot against the area,
    ``no_fly``: each robot against each zone; only the kinds the scenario has), the
    number of (physics step, element) with the safe set violated, and the smallest
    distance: between two robots [m] (a violation when below the safety distance), or
    the signed distance to the area's faces / a zone's edge [m] (a violation when < 0).
    """

    steps: int = 0
    solves: int = 0
    interventions: int = 0  # robot-steps whose input the QP changed
    failures: int = 0  # robot-steps whose QP had no solution (least violation / brake)
    osqp_solves: int = 0  # QPs whose solution no active-set guess certified
    coupled_solves: int = 0  # steps saved by the coupled (centralised) fallback
    per_robot_interventions: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, int))
    violations: dict[str, int] = field(default_factory=dict)
    min_distance: dict[str, float] = field(default_factory=dict)
    #: with energy rows: robot-steps whose input the QP changed with the energy row binding
    energy_interventions: int | None = None
    #: with energy rows: robot-steps solved without their energy row (infeasible with it),
    #: off every station's disc and on one (:mod:`.energy_qp`)
    energy_relaxed: int | None = None
    energy_relaxed_pad: int | None = None
    #: with batteries: :meth:`heatmon_env.energy.Battery.summary`, kept by the world
    battery: dict | None = None

    def as_dict(self) -> dict:
        return {
            "steps": self.steps,
            "solves": self.solves,
            "interventions": self.interventions,
            "failures": self.failures,
            "coupled_solves": self.coupled_solves,
            "violations": dict(self.violations),
            "min_distance": dict(self.min_distance),
            **({} if self.energy_interventions is None
               else {"energy_interventions": self.energy_interventions,
                     "energy_relaxed": self.energy_relaxed,
                     "energy_relaxed_pad": self.energy_relaxed_pad}),
            **({} if self.battery is None else {"battery": dict(self.battery)}),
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
        self.table = BarrierRows.from_scenario(scenario, team)
        self.robots = self.table.robots
        self.n_var = self.table.n_var
        self.n_cbf = self.table.n_cbf
        self._key_rows = self.table.layout()
        self._en_rows = self._key_rows["energy"][0] if "energy" in self._key_rows else None
        #: (N,) energy of every robot and whether it is in the team, shared with the world's
        #: battery (:meth:`attach_battery`); None without batteries
        self.energy: F | None = None
        self.present: NDArray[np.bool_] | None = None
        self.reset()
        # x = u[robot, comp]: the QP's variables in the team's (N, 3) input array (a
        # UGV's in its body frame)
        self._flat_robot, self._flat_comp = self.table.flat_index()
        self._ugv = [j for j in self.robots if not team.is_uav[j]]
        self._uav_vars = np.flatnonzero(team.is_uav[self._flat_robot])
        # rows at the state of the last filter_rows call, and its raw output
        self.A_cbf = np.zeros((self.n_cbf, self.n_var))
        self.b_cbf = np.zeros(self.n_cbf)
        self._row_robot = np.array([j for _, j, _ in self.table.rows], int)
        self._osqp: OSQPSolver | None = None  # built on first use
        self._osqp_coupled: OSQPSolver | None = None
        self._merge = self.table.coupling()
        #: solve the coupled pair rows, then the least violation, when a robot's own part is
        #: infeasible (off: brake)
        self.coupled_fallback = True
        self._rows_buffered: BufferedFunction | None = None  # built on first use
        self._local_buffered: list[BufferedFunction] | None = None
        self._var_slices = [self.table.variables(j) for j in self.robots]

    def reset(self) -> None:
        """Zero the counters."""
        energy = None if self._en_rows is None else 0
        self.stats = SafetyStats(per_robot_interventions=np.zeros(self.team.n, int),
                                 energy_interventions=energy, energy_relaxed=energy,
                                 energy_relaxed_pad=energy)

    def attach_battery(self, energy: F, present: NDArray[np.bool_]) -> None:
        """Read the energy rows' ``E`` from ``energy`` and leave absent robots out."""
        self.energy, self.present = energy, present

    def layout(self) -> dict[str, dict[str, F]]:
        """Which robot and which other robot / axis / zone each barrier row refers to, per
        key of :meth:`split_rows`."""
        return {key: {"robot": j.copy(), "other": k.copy()}
                for key, (_, j, k) in self._key_rows.items()}

    def split_rows(self, h: F) -> dict[str, F]:
        """Barrier values by key (``collision``, ``boundary``, ``no_fly``) from all rows."""
        return {key: h[r] for key, (r, _, _) in self._key_rows.items()}

    # ------------------------------------------------------------------ expressions
    def _expressions(self, P: list, V: list, TH: list | None,
                     x_nom: ca.SX, E: list | None = None,
                     qp: Callable | None = None) -> tuple[ca.SX, ...]:
        """Rows, barrier values, clipped nominal, its largest row violation per enabled
        robot, and the per-robot solutions."""
        A, b, h = self.table.expressions(P, V, TH, E)
        box = ca.DM(self.table.box)
        x_box = ca.fmin(ca.fmax(x_nom, -box), box)
        r = ca.mtimes(A, x_box) - b
        viol = ca.vertcat(*[ca.mmax(r[np.flatnonzero(self._row_robot == j).tolist()])
                            if np.any(self._row_robot == j) else ca.SX(-1.0)
                            for j in self.robots])
        loc = [local_solution(self.table, e, A, b, x_nom, qp) for e in range(len(self.robots))]
        return A, b, h, x_box, viol, loc

    def _build(self) -> None:
        """CasADi functions of the QP at the current state (built on first use: a world
        whose periods are fused needs them only for a period that OSQP must decide).

        All take ``[p (3 N), v (3 N), theta (N), x_nom (n_var)]``. The rows function gives
        the rows ``A x <= b`` (``A`` column-major), the barrier values ``h``, the nominal
        input clipped to the box (25) and, per enabled robot, its largest row violation
        ``max_r (a_r^T x_box - b_r)``; one local function per enabled robot its exact
        solution ``(found, x)``, needed only when that robot's clipped nominal violates a
        row (the QP separates per robot).
        """
        n, nv = self.team.n, self.n_var
        n_e = n if self._en_rows is not None else 0  # energies, after x_nom
        z = ca.SX.sym("z", 7 * n + nv + n_e)
        P = [z[3 * j:3 * j + 3] for j in range(n)]
        V = [z[3 * n + 3 * j:3 * n + 3 * j + 3] for j in range(n)]
        TH = [z[6 * n + j] for j in range(n)]
        E = [z[7 * n + nv + j] for j in range(n_e)] or None
        A, b, h, x_box, viol, loc = self._expressions(P, V, TH, z[7 * n:7 * n + nv], E)
        rows = ca.vertcat(ca.vec(ca.densify(A)), b, h, x_box, viol)
        self._rows_buffered = BufferedFunction(ca.Function("cbf_rows", [z], [rows]))
        self._local_buffered = [BufferedFunction(ca.Function(f"cbf_local_{e}", [z],
                                                             [ca.vertcat(ok, x)]))
                                for e, (ok, x) in enumerate(loc)]

    @property
    def _rows_fn(self) -> BufferedFunction:
        """The rows at the current state (:meth:`_build`)."""
        if self._rows_buffered is None:
            self._build()
        return self._rows_buffered

    @property
    def _local_fn(self) -> list[BufferedFunction]:
        """The exact per-robot solutions at the current state (:meth:`_build`)."""
        if self._local_buffered is None:
            self._build()
        return self._local_buffered

    def symbolic_filter(self, P: list, V: list, x_nom: ca.SX, qp: Callable | None = None) -> tuple[ca.SX, ...]:
        """The filter as CasADi expressions, for fusing it into a whole control period
        (teams of UAVs).

        Parameters
        ----------
        P, V : list of casadi.SX
            Each robot's position and velocity (3,).
        x_nom : casadi.SX
            Nominal inputs of the safety-enabled robots, flat (``n_var``).
        qp : callable, optional
            Stands for each robot's exact part (:func:`.exact_qp.local_solution`).

        Returns
        -------
        x : casadi.SX
            Filtered inputs (``n_var``): the clipped nominal when it satisfies every row,
            else the exact per-robot solutions.
        found : casadi.SX
            1 when x is the QP's solution, 0 when OSQP must decide (degenerate or
            infeasible): the caller then repeats the step with :meth:`filter_rows`.
        h : casadi.SX
            Barrier values of all rows.
        solve : casadi.SX
            1 when the clipped nominal violated a row (a QP was solved).
        changed : casadi.SX
            Per enabled robot, 1 when a solved QP changed its input (an intervention).
        """
        _, _, h, x_box, viol, loc = self._expressions(P, V, None, x_nom, qp=qp)
        solve = ca.mmax(viol) > 1e-9 if viol.numel() else ca.SX(0)
        found = ca.SX(1)
        for ok, _ in loc:
            found = found * ok
        x_loc = ca.vertcat(*[x for _, x in loc])
        x = ca.if_else(solve, x_loc, x_box)
        changed = []
        for j in self.robots:
            sl = self.table.variables(j)
            diff = ca.SX(0)
            for c in range(sl.start, sl.stop):
                diff = ca.fmax(diff, ca.fabs(x_loc[c] - x_nom[c]) > 1e-6)
            changed.append(solve * diff)
        return x, ca.if_else(solve, found, 1.0), h, solve, ca.vertcat(*changed)

    # ------------------------------------------------------------------ filter
    def nominal_variables(self, u_nom: F) -> F:
        """The QP's nominal variables from the trackers' inputs (N, 3): a UAV's
        acceleration, a UGV's point-P velocity in its body frame."""
        x = u_nom[self._flat_robot, self._flat_comp]
        for j in self._ugv:
            sl = self.table.variables(j)
            x[sl] = self.team.to_body(u_nom[j], j)
        return x

    def _set_inputs(self, u: F, x: F) -> None:
        """Write the QP's variables into the team's input array (UGV: back to world)."""
        u[self._flat_robot[self._uav_vars], self._flat_comp[self._uav_vars]] = x[self._uav_vars]
        for j in self._ugv:
            u[j, :2] = self.team.to_world(x[self.table.variables(j)], j)
            u[j, 2] = 0.0

    def filter_rows(self, u_nom: F) -> tuple[F, F]:
        """Safe inputs for the current team state, and the barrier values of all rows.

        Parameters
        ----------
        u_nom : ndarray, shape (N, 3)
            Nominal inputs from the trackers.

        Returns
        -------
        u : ndarray, shape (N, 3)
            Filtered inputs (robots without a safety layer keep their nominal input).
        h : ndarray, shape (n_cbf,)
            Barrier values (:meth:`split_rows` groups them by key).
        """
        self.stats.steps += 1
        f = self._rows_fn
        team = self.team
        n, nc, nv = team.n, self.n_cbf, self.n_var
        z = f.args[0]
        z[:3 * n] = team.p.ravel()
        z[3 * n:6 * n] = team.v.ravel()
        z[6 * n:7 * n] = team.theta
        x_nom = self.nominal_variables(u_nom)
        z[7 * n:7 * n + nv] = x_nom
        if self._en_rows is not None:
            z[7 * n + nv:] = self.energy
        f()
        out = f.res[0]
        h = out[nc * nv + nc:nc * nv + 2 * nc].copy()
        u = u_nom.copy()
        # The projection of u_nom on the box (25) solves the QP whenever it satisfies
        # every barrier row: no solve is needed then.
        o_box = nc * nv + 2 * nc
        x_box = out[o_box:o_box + nv]
        need = out[o_box + nv:] > 1e-9  # per enabled robot: its clipped nominal violates a row
        if self.present is not None:  # an absent robot is parked: no rows, no input
            need &= self.present[self.robots]
        if not need.any():
            self._set_inputs(u, x_box)
            return u, h
        self.stats.solves += 1
        self.A_cbf[:] = out[:nc * nv].reshape(nv, nc).T
        self.b_cbf[:] = out[nc * nv:nc * nv + nc]
        if self.present is not None and not self.present.all():
            self.b_cbf[~self.present[self._row_robot]] = np.inf
        x, found = self._solve_exact_parts(x_box, need)
        failed: list[int] = []
        if not found.all():
            x, failed = self._solve_osqp_parts(x, x_nom, self.robots[~found])
        brake = failed
        if failed and self.coupled_fallback:
            xc = self._solve_coupled(x_nom)
            if xc is not None:
                x, failed, brake = xc, [], []
                self.stats.coupled_solves += 1
        if failed and self._en_rows is not None:  # the other rows first: without energy
            x, failed = relax_energy(self, x, x_nom, failed)
            brake = failed
        if failed and self.coupled_fallback:  # the rows conflict: least violation (.relaxed)
            xl = least_violation(self._merge @ self.A_cbf, self._merge @ self.b_cbf,
                                 self.table.box)
            x, brake = (xl, []) if xl is not None else (x, failed)
        self._set_inputs(u, x)
        changed = set(self._flat_robot[np.abs(x - x_nom) > 1e-6].tolist())
        if failed:
            self.stats.failures += len(failed)
            u[brake] = team.brake()[brake]
            changed |= set(failed)
        changed_idx = np.array(sorted(changed), int)
        if self._en_rows is not None:
            count_energy(self, x, changed_idx)
        self.stats.interventions += changed_idx.size
        self.stats.per_robot_interventions[changed_idx] += 1
        return u, h

    def _solve_exact_parts(self, x: F, need: NDArray[np.bool_]) -> tuple[F, NDArray[np.bool_]]:
        """The exact solutions of the robots that ``need`` one at the last state (the
        others keep ``x``, their clipped nominal), and which robots have one."""
        x = x.copy()
        found = np.ones(len(self.robots), bool)
        z = self._rows_fn.args[0]
        for e in np.flatnonzero(need):
            f = self._local_fn[e]
            f.args[0][:] = z
            f()
            found[e] = f.res[0][0] > 0.5
            x[self._var_slices[e]] = f.res[0][1:]
        return x, found

    def _solve_exact(self) -> F | None:
        """Every robot's exact solution at the last state, None if any is missing."""
        nv = self.n_var
        x, found = self._solve_exact_parts(np.zeros(nv), np.ones(len(self.robots), bool))
        return x if found.all() else None

    def _solve_osqp_parts(self, x: F, x_nom: F, robots: NDArray[np.int64]) -> tuple[F, list[int]]:
        """OSQP for the parts of ``robots`` (the others keep ``x``): together, and when that
        fails one by one. Returns the variables and the robots left without a solution."""
        x = x.copy()
        if len(robots) > 1 and self._solve_into(x, x_nom, list(robots)):
            return x, []
        return x, [int(j) for j in robots if not self._solve_into(x, x_nom, [j])]

    def _solve_into(self, x: F, x_nom: F, robots: list[int]) -> bool:
        """Solve the parts of ``robots`` with OSQP into ``x``; False when it fails."""
        sol = self._solve_osqp(x_nom, robots)
        if sol is None:
            return False
        mask = np.isin(self._flat_robot, robots)
        x[mask] = sol[mask]
        return True

    def _solve_coupled(self, x_nom: F) -> F | None:
        """The joint QP with every split pair of collision rows summed back into its
        barrier's constraint (:meth:`BarrierRows.coupling`): the pair shares the braking
        as it can, not in fixed proportions. None when it fails too."""
        if self._merge.shape[0] == self.n_cbf:
            return None  # no pair to couple
        if self._osqp_coupled is None:
            self._osqp_coupled = OSQPSolver(self.table, self._merge)
        self.stats.osqp_solves += 1
        b = np.where(np.isfinite(self.b_cbf), self.b_cbf, 1e30)  # absent robots: 0 * inf
        return self._osqp_coupled.solve(self.A_cbf, b, x_nom)

    def _solve_osqp(self, x_nom: F, robots: list[int] | None = None) -> F | None:
        """The QP of the last state's rows (of ``robots`` only, when given) with OSQP;
        None when it fails."""
        self.stats.osqp_solves += 1
        if self._osqp is None:
            self._osqp = OSQPSolver(self.table)
        b = self.b_cbf
        if robots is not None:
            b = np.where(np.isin(self._row_robot, robots), b, np.inf)
        return self._osqp.solve(self.A_cbf, b, x_nom)
