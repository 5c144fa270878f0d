"""The centralised NMPC: one solve per control period decides every agent's curve.

:class:`CentralNMPC` is a :class:`agents.base.TeamPolicy` (a centralised controller
decides for the team, not per agent); ``make_policy("central", agents)`` and the command
line (``--policy central``) build it through :class:`CentralNMPCPolicy`, the registered
name. The problem (:mod:`agents.central.formulation`) is built once per team structure
and cached; each call fills the parameters (every agent's measured state and own previous
curve, the heats, the POIs), picks the starting point and solves with CasADi's
``sqpmethod`` (qpOASES, exact Hessian, to convergence) or Ipopt.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier

from ..base import Policy, SolverStats, TeamPolicy, register_policy
from ..nmpc.config import NMPCConfig, scenario_settings
from ..nmpc.solvers import ACCEPTED_STATUSES, quiet_stdout, solver_options
from ..nmpc.structure import ProblemStructure, nmpc_config, problem_structure
from ..nmpc.warm_start import MULTISTART_PERIOD
from ..validation import validate_options
from .formulation import TEAM_TERMS, TeamFormulation, formulate_team

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.parallel import HeatMonitoringEnv

__all__ = ["CentralNMPC", "CentralNMPCPolicy", "TeamProblem", "build_team_problem"]

F = NDArray[np.float64]

#: Statuses accepted besides the solver's success flag.
OK_STATUSES = ACCEPTED_STATUSES | {"Solve_Succeeded", "Solve_Succeeded_Acceptable",
                                   "Solved_To_Acceptable_Level"}
#: Settings the centralised solve takes from NMPCConfig's solvers (rti is per agent).
SOLVERS = ("sqp", "ipopt")


class TeamProblem:
    """The team's formulation with its solver, cost-term and candidate-scoring functions."""

    def __init__(self, form: TeamFormulation, solver: str) -> None:
        self.formulation = form
        st = form.structures[0]
        plugin, opts = solver_options(_with_solver(st, solver))
        nlp = {"x": form.x, "p": form.p, "f": form.f, "g": form.g}
        with quiet_stdout():
            self.solver = ca.nlpsol("central_nmpc", plugin, nlp, opts)
        self.terms = ca.Function("central_terms", [form.x, form.p], [form.terms])
        self.agent_terms = ca.Function("central_agent_terms", [form.x, form.p],
                                       [form.agent_terms])
        self.scorer = ca.Function("central_fg", [form.x, form.p], [form.f, form.g])


def _with_solver(st: ProblemStructure, solver: str) -> ProblemStructure:
    import dataclasses

    return dataclasses.replace(st, solver=solver)


_CACHE: dict[tuple[tuple[ProblemStructure, ...], str], TeamProblem] = {}


def build_team_problem(sts: list[ProblemStructure], solver: str = "sqp") -> TeamProblem:
    """Build (or fetch from the process-wide cache) the team problem of ``sts``."""
    key = (tuple(sts), solver)
    hit = _CACHE.get(key)
    if hit is None:
        hit = _CACHE[key] = TeamProblem(formulate_team(list(sts)), solver)
    return hit


class CentralNMPC(TeamPolicy):
    """Centralised Bezier NMPC for the whole team (the reference of the decentralised one).

    Parameters
    ----------
    agents : list of str
    **options
        Fields of :class:`agents.nmpc.config.NMPCConfig` applied to every agent over
        its scenario settings, as for :class:`agents.nmpc.NMPCPolicy`; ``solver`` is
        ``"sqp"`` (the default, whatever the scenario sets: the real-time iteration is
        the decentralised problem's) or ``"ipopt"``.

    Each agent's :meth:`stats` entry reports the team's solves (one per control period).
    A failed solve (status not success, NaN) re-issues every agent's previous curve one
    period later, counted in ``failures``; it never raises.
    """

    def __init__(self, agents: list[str], **options: Any) -> None:
        self.options = check_options(options)
        self.solver_name = self.options.pop("solver", "sqp")
        self.agents = list(agents)
        self.policies = {a: _AgentView(self, a) for a in self.agents}
        self.action_mode = "bezier"
        self.charging = None
        self.problem: TeamProblem | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, env: HeatMonitoringEnv, seed: int | None = None) -> None:
        from ..charging import charging_rule

        base = env.unwrapped
        sc = base.scenario
        names = list(sc.agent_names)
        if sorted(names) != sorted(self.agents):
            raise ValueError(f"agents: must be the scenario's {names}, got {self.agents}")
        self.agents = names
        over = {**self.options, "solver": "sqp", "derivatives": "casadi"}
        sts = [problem_structure(sc, a, nmpc_config(scenario_settings(sc, j), over))
               for j, a in enumerate(names)]
        self.problem = build_team_problem(sts, self.solver_name)
        form = self.problem.formulation
        sl = form.slices
        w = base.world
        self._p = np.zeros(form.n_p)
        self._p[sl["gains"]] = w.gains.T.ravel()
        self._h = w.h_weights.copy()
        self._p[sl["h"]] = self._h
        self._p[sl["poi"]] = w.poi_xy.ravel()
        st = form.structures[0]
        self._acc = bezier.basis_d2(np.array([st.control_dt / st.horizon]))[0] / st.horizon**2
        self._shift = bezier.resample(np.eye(4), st.control_dt, st.horizon)
        self._lam_x = np.zeros(form.lbx.size)
        self._lam_g = np.zeros(form.lbg.size)
        self._calls = 0
        self._last_ok = True
        self._times: list[float] = []
        self._cpu: list[float] = []
        self._iters: list[int] = []
        self._status: list[str] = []
        self._terms: list[list[float] | None] = []
        self.failures = 0
        self.charging = charging_rule(env)

    # ------------------------------------------------------------------ act
    def parameters(self, infos: dict[str, Any]) -> tuple[F, list[F]]:
        """The parameter vector of this solve and each agent's executed curve (4, d)."""
        form = self._problem().formulation
        sl, p = form.slices, self._p
        prevs = []
        for j, (a, st) in enumerate(zip(self.agents, form.structures)):
            info, d = infos[a], st.d
            prev = np.asarray(info["control_points"], float)[:, :d]
            prevs.append(prev)
            p[sl[f"{j}.p0"]] = np.asarray(info["position"], float)[:d]
            p[sl[f"{j}.v0"]] = np.asarray(info["velocity"], float)[:d]
            p[sl[f"{j}.a0"]] = self._acc @ prev  # (20)
            p[sl[f"{j}.theta0"]] = info.get("theta", 0.0)
            p[sl[f"{j}.prev"]] = (form.previous_basis @ prev).ravel()  # (17)
        info = infos[self.agents[0]]
        p[sl["xi0"]] = info["xi"]
        p[sl["poi"]] = np.ravel(info["poi_xy"])
        active = info.get("poi_active")  # an absent POI's heat term weighs 0 (events)
        p[sl["h"]] = self._h if active is None else self._h * np.asarray(active, float)
        return p, prevs

    def _free(self, cps: list[F]) -> F:
        """The decision vector of the agents' curves ``cps`` (each (4, d)), slack 0."""
        form = self._problem().formulation
        parts = [np.concatenate([cp[r] for r in st.free_rows])
                 for cp, st in zip(cps, form.structures)]
        return np.clip(np.r_[np.concatenate(parts), 0.0], form.lbx, form.ubx)

    def initial_guess(self, prevs: list[F], p: F) -> F:
        """The shifted previous curves; every few solves (and after a failure) the best of
        them, a stop, and each agent heading for one of the hottest POIs (nearest first)."""
        form = self._problem().formulation
        shifted = [self._shift @ prev for prev in prevs]
        x_shift = self._free(shifted)
        self._calls += 1
        if (self._calls - 1) % MULTISTART_PERIOD and self._last_ok:
            return x_shift
        cands = [x_shift, self._free([np.vstack([s[:3], s[2:3]]) for s in shifted]),
                 self._free(self._heading(shifted, p, greedy=True)),
                 self._free(self._heading(shifted, p, greedy=False))]
        best, score = x_shift, np.inf
        for x in cands:
            f, g = self._problem().scorer(x, p)
            g = np.asarray(g).ravel()
            viol = float(np.max(np.maximum(np.maximum(form.lbg - g, g - form.ubg), 0.0),
                                initial=0.0))
            s = float(f) + 1e4 * (viol + viol**2)
            if np.isfinite(s) and s < score:
                best, score = x.copy(), s
                best[-1] = viol
        return best

    def _heading(self, shifted: list[F], p: F, greedy: bool) -> list[F]:
        """Each agent's curve heading at full speed for a hot POI: distinct POIs, the
        hottest to the nearest agent (``greedy``) or in agent order."""
        form = self._problem().formulation
        sl = form.slices
        m = form.structures[0].m
        poi = p[sl["poi"]].reshape(m, 2)
        order = list(np.argsort(-(p[sl["h"]] * p[sl["xi0"]] ** 2)))
        out, free = [], list(range(len(shifted)))
        goal: dict[int, int] = {}
        for i in order:
            if not free:
                break
            if greedy:
                j = min(free, key=lambda j: float(np.linalg.norm(shifted[j][0, :2] - poi[i])))
            else:
                j = free[0]
            goal[j] = int(i)
            free.remove(j)
        for j, (s, st) in enumerate(zip(shifted, form.structures)):
            cp = s.copy()
            if j in goal:
                target = cp[0].copy()
                target[:2] = poi[goal[j]]
                if st.d == 3:
                    target[2] = st.z_d
                base = cp[2] if st.acc_continuity else cp[1]
                u = target - base
                reach = st.horizon * st.planar_speed / 3.0
                cp[3] = base + reach * u / max(float(np.linalg.norm(u)), 1e-9)
                if not st.acc_continuity:
                    cp[2] = base + 0.5 * reach * u / max(float(np.linalg.norm(u)), 1e-9)
            out.append(cp)
        return out

    def solve(self, infos: dict[str, Any]) -> tuple[list[F], bool]:
        """One team solve: each agent's control points (4, 3) and whether it succeeded."""
        pr = self._problem()
        form = pr.formulation
        t0, c0 = time.perf_counter(), time.process_time()
        p, prevs = self.parameters(infos)
        x0 = self.initial_guess(prevs, p)
        ok, status, iters, terms = False, "exception", 0, None
        x = x0
        try:
            with quiet_stdout():
                res = pr.solver(x0=x0, p=p, lbx=form.lbx, ubx=form.ubx, lbg=form.lbg,
                                ubg=form.ubg, lam_x0=self._lam_x, lam_g0=self._lam_g)
            st = pr.solver.stats()
            x = np.asarray(res["x"], float).ravel()
            status = str(st.get("return_status", "unknown"))
            iters = int(st.get("iter_count", 0) or 0)
            # sqpmethod may flag a solve its status calls succeeded (0-1 iterations) as
            # no success: the status decides
            ok = (bool(st.get("success", False)) or status in OK_STATUSES) and bool(
                np.all(np.isfinite(x)))
            if ok:
                self._lam_x[:] = np.asarray(res["lam_x"]).ravel()
                self._lam_g[:] = np.asarray(res["lam_g"]).ravel()
                terms = np.asarray(pr.terms(x, p), float).ravel().tolist()
        except Exception as err:  # noqa: BLE001  (never crash a rollout)
            ok, status = False, f"exception: {err}"
        out = []
        for j, (st, prev) in enumerate(zip(form.structures, prevs)):
            cp = np.zeros((4, 3))
            if ok:
                cp[:, :st.d] = self.curve(j, x, p)
            else:
                cp[:, :st.d] = self._shift @ prev  # failure fallback
            out.append(cp)
        if not ok:
            self.failures += 1
            self._lam_x[:] = 0.0
            self._lam_g[:] = 0.0
        self._last_ok = ok
        self._times.append(time.perf_counter() - t0)
        self._cpu.append(time.process_time() - c0)
        self._iters.append(iters)
        self._status.append(status)
        self._terms.append(terms)
        return out, ok

    def curve(self, j: int, x: F, p: F) -> F:
        """Agent ``j``'s control points (4, d) in decision vector ``x`` under ``p``."""
        form = self._problem().formulation
        st, sl = form.structures[j], form.slices
        a0 = p[sl[f"{j}.a0"]] if st.acc_continuity else None
        fixed = bezier.continuity_points(p[sl[f"{j}.p0"]], p[sl[f"{j}.v0"]], st.horizon, a0)
        free = np.reshape(x[form.x_slices[j]], (len(st.free_rows), st.d))
        return np.vstack([fixed, free])

    def act(self, observations: dict, infos: dict) -> dict[str, np.ndarray]:
        """Every agent's 12 control points from one team solve (the charging rule's
        action instead for an agent it sends home)."""
        cps, _ = self.solve(infos)
        rule = self.charging
        out = {}
        for a, cp in zip(self.agents, cps):
            if a not in observations:
                continue
            act = rule.action(a, infos[a]) if rule is not None else None
            out[a] = cp.ravel() if act is None else act
        return out

    def _problem(self) -> TeamProblem:
        if self.problem is None:
            raise RuntimeError("CentralNMPC: call reset(env) before act()")
        return self.problem

    def team_stats(self) -> SolverStats:
        """The team's solves: wall and CPU time, iterations, status, cost terms."""
        extra: dict[str, Any] = {
            "solver": self.solver_name, "central": True, "team": list(self.agents),
            "success": [s is not None for s in self._terms],
            "cost_terms": {name: [None if t is None else float(t[i]) for t in self._terms]
                           for i, name in enumerate(TEAM_TERMS)}}
        return SolverStats(steps=len(self._times), solves=len(self._times),
                           failures=int(self.failures),
                           solve_time=[float(t) for t in self._times],
                           solve_cpu_time=[float(t) for t in self._cpu],
                           iterations=list(self._iters), status=list(self._status),
                           extra=extra)

    def stats(self) -> dict[str, SolverStats]:
        s = self.team_stats() if self.problem is not None else SolverStats()
        return {a: s for a in self.agents}


class _AgentView(Policy):
    """One agent's entry of the team (its stats are the team's)."""

    def __init__(self, team: CentralNMPC, agent: str) -> None:
        self.team, self.agent = team, agent

    def act(self, observation: np.ndarray, info: Any) -> np.ndarray:
        raise RuntimeError("CentralNMPC decides for the whole team: call the team's act()")

    def stats(self) -> SolverStats:
        return self.team.stats()[self.agent] if self.team.problem else SolverStats()


def check_options(options: dict[str, Any]) -> dict[str, Any]:
    """The options, checked: NMPCConfig fields, ``solver`` one of :data:`SOLVERS`.

    Raises
    ------
    ValueError
        One line naming the bad option and its allowed values.
    """
    options = dict(options)
    solver = options.get("solver", "sqp")
    if solver not in SOLVERS:
        raise ValueError(f"CentralNMPC: solver: must be one of {list(SOLVERS)}, got {solver!r}")
    for key in ("jit", "trust"):
        if options.get(key):
            raise ValueError(f"CentralNMPC: {key}: must be false (the team problem is"
                             f" interpreted), got {options[key]!r}")
    validate_options(NMPCConfig, "CentralNMPC", {k: v for k, v in options.items()
                                                 if k != "solver_options"})
    if options.get("solver_options"):
        raise ValueError("CentralNMPC: solver_options: not taken (the scenario's solver"
                         " settings are the decentralised problem's)")
    return options


@register_policy("central")
class CentralNMPCPolicy(Policy):
    """The registered name of :class:`CentralNMPC`: ``make_policy("central", agents)``
    builds the team (:meth:`make_team`); one instance alone does not decide."""

    def __init__(self, **options: Any) -> None:
        self.options = check_options(options)

    @classmethod
    def make_team(cls, agents: list[str], **options: Any) -> CentralNMPC:
        """The centralised team policy of ``agents``."""
        return CentralNMPC(agents, **options)

    def act(self, observation: np.ndarray, info: Any) -> np.ndarray:
        raise RuntimeError("CentralNMPCPolicy decides for the whole team: build it with"
                           " make_policy('central', agents)")
