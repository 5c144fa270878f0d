"""The NMPC policy: one agent's decentralised Bezier NMPC (Sec. III-E, III-F, IV).

The problem is built once per structure (:mod:`agents.nmpc.solvers`); each ``act`` only
fills the parameters, picks the starting point (:mod:`agents.nmpc.warm_start`) and
solves; compiled, all three and the curve are one C call (:mod:`agents.nmpc.act_c`), with
the same result.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier
from heatmon_env.info import AgentInfo
from heatmon_env.info_arrays import others_array
from heatmon_env.scenario_solver import check_solver_options

from ..base import Policy, SolverStats, register_policy
from ..deadlock import DeadlockMonitor, deadlock_config, monitor_for, planned_heading
from ..validation import validate_options
from .act_fused import FusedAct
from .calls import BufferedCall
from .config import NMPCConfig, scenario_settings
from .formulation import COST_TERMS, control_points
from .solve import SolverCalls
from .solvers import ACCEPTED_STATUSES, Problem, build_problem
from .structure import nmpc_config, options_key, problem_structure
from .warm_start import WarmStart

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.parallel import HeatMonitoringEnv

__all__ = ["STATS_LEVELS", "NMPCPolicy"]

F = NDArray[np.float64]

#: The levels of ``NMPCPolicy(stats=...)``: ``lean`` (the default) and ``full``.
STATS_LEVELS = ("lean", "full")


#: instance attributes that wrap the solve (tests, callers): the act then takes numpy's path
_WRAPPED = frozenset({"call_solver", "_rti_compiled"})
#: the methods of the numpy path the compiled act stands for
_FUSED_PARTS = ("parameters", "initial_guess", "_rti_compiled", "_act_compiled")


@register_policy("nmpc")
class NMPCPolicy(FusedAct, SolverCalls, Policy):
    """Decentralised Bezier NMPC for one agent (Pagano et al., Sec. III-E, IV).

    ## Model
    The agent predicts its own closed loop over the horizon ``T_f`` on a grid of step
    ``nmpc.dt`` (default the control period; ``N_f = T_f / dt``): UAV (26)-(27), UGV
    (29)-(30) about point P, both driven by the cubic Bezier reference (1). Since the
    continuity constraints (18)-(19) start the tracking error at zero, the predicted
    tracked point equals the reference exactly; the UGV heading is integrated with RK4.
    The POI heats are predicted with (4)-(6), (36) (RK4 at ``dt``) from the own predicted
    position and the other agents' shared curves (issued one control period earlier,
    hence evaluated at ``t + control_dt``), with the nearest-robot rule of Sec. III-D.

    ## Actions
    ``action_mode = "bezier"``: the 12 world-frame control points ``[c0, c1, c2, c3]``
    flattened (UGV: ``z = 0``). ``c0, c1`` (and ``c2`` with acceleration continuity
    (20)) are fixed by the measured state and the previous curve
    (:func:`heatmon_env.bezier.continuity_points`); the free control points are the
    decision variables. Read from ``info`` (either view: :class:`heatmon_env.info.AgentInfo`
    or :class:`heatmon_env.info_arrays.AgentArrayInfo`): own ``position``, ``velocity``,
    ``theta``, ``control_points``, the heats ``xi``, the ``poi_xy`` and the control points
    the others shared.

    ## Cost
    ``min sum_k ||xi_k||_H^2 + J_v (15) + J_u (16)/(31) + J_r (17) + J_z (28)`` subject
    to the limits (10)-(11) on the predicted motion, the area (8)-(9) and optionally the
    buffered half-spaces (21). Inequalities are softened by one slack (L1 + L2 penalty).
    Solvers: ``"rti"`` (the default: ``rti_iterations`` SQP iterations per period from
    the shifted previous solution, one compiled C call, the full ``sqp`` solve as its
    fallback), ``"sqp"`` (CasADi ``sqpmethod`` with qpOASES, eigen-clip
    convexification, to convergence) or ``"ipopt"`` (MUMPS, warm start). The exact
    derivatives come from one compiled sweep over the heat prediction
    (:mod:`agents.nmpc.derivatives`, compiled once per structure and cached under
    ``~/.cache/heatmon``); ``derivatives="casadi"`` lets the solver differentiate the
    symbolic NLP instead (with optional ``jit``).

    ## Episode handling
    ``reset`` reads the scenario and the agent's ``nmpc`` settings through
    ``env.unwrapped`` (so the policy works behind PettingZoo wrappers) and builds (or
    takes from the process-wide cache) the problem; a new episode only changes
    parameters. A failed solve (solver status not success, iteration limit, NaN)
    returns the previous curve re-issued one period later
    (:func:`heatmon_env.bezier.resample`), counted in ``stats().failures``; it never
    raises.

    ## Arguments
    **options
        Any field of :class:`agents.nmpc.config.NMPCConfig` (``dt, k_v, k_u, k_omega,
        k_r, k_z, z_d, acc_continuity, buffered_halfspace, planar_halfspace, r_s,
        solver, rti_iterations, derivatives, max_iter, jit, hessian, solver_options``),
        overriding the agent's
        scenario settings; ``solver_options`` (a dict of CasADi solver options,
        ``ipopt.*`` keys going to Ipopt) is merged into the scenario's; it passes the
        allow-list of :mod:`heatmon_env.scenario_solver` (no option that names a
        program, a file or a library) unless ``trust``.
    trust : bool
        Pass this call's ``solver_options`` to CasADi unchecked (``jit``, ``compiler``,
        plugins...): for a Python call or ``--policy-arg trust=true`` only; a campaign
        design cannot set it, and a scenario's ``solver_options`` are always checked.
    deadlock : agents.deadlock.DeadlockConfig, mapping or bool, optional
        Stall detection and escape (:mod:`agents.deadlock`): the escape scales the POI
        weights of H the problem is given (parameters only, the problem is unchanged).
        Default: escape (it fires on no packaged paper config: their runs equal ``mode:
        detect``, which counts stalls and changes nothing).
    stats : {"lean", "full"}
        What ``stats()`` records beyond the solve times, iterations, status and success
        of each solve. ``"lean"`` (the default): nothing that costs an evaluation.
        ``"full"``: also the cost terms of each solution (``extra["cost_terms"]``, one
        more evaluation of the NLP's terms per solve) and the warm start's candidate
        scores (``extra["candidate_scores"]``). The decisions are the same either way.
    """

    action_mode = "bezier"

    trust_arguments = ("trust",)

    def __init__(self, *, trust: bool = False, stats: str = "lean", **options: Any) -> None:
        if not isinstance(trust, bool):
            raise ValueError(f"NMPCPolicy: trust: must be true or false, got {trust!r}")
        if stats not in STATS_LEVELS:
            raise ValueError(f"NMPCPolicy: stats: must be one of {', '.join(STATS_LEVELS)},"
                             f" got {stats!r}")
        self.stats_level = stats
        self._full = stats == "full"
        self.deadlock = deadlock_config(options.pop("deadlock", None), "NMPCPolicy")
        extra = options.get("solver_options")
        # the solver options are checked apart: the scenario may name the solver
        validate_options(NMPCConfig, "NMPCPolicy", {**options, "solver_options": {}}
                         if isinstance(extra, dict) else options)
        try:
            options_key(extra or {})
            if not trust:
                check_solver_options(extra or {}, options.get("solver"))
        except ValueError as err:
            raise ValueError(f"NMPCPolicy: {err}") from None
        # trusted (a Python call or the command line, never a file): passed to CasADi as given
        self._trusted = dict(options.pop("solver_options", None) or {}) if trust else {}
        self.options = options
        self.problem: Problem | None = None
        self._warm_start = WarmStart()
        self._calls: dict[tuple[int, str], BufferedCall | None] = {}
        self._reset_stats()

    # ------------------------------------------------------------------ episode
    def _reset_stats(self) -> None:
        self._times: list[float] = []
        self._cpu: list[float] = []
        self._iters: list[int] = []
        self._status: list[str] = []
        self._success: list[bool] = []
        self._terms: list[list[float] | None] = []  # stats="full" only
        self._scores: list[F | None] = []  # stats="full" only
        self.failures = 0
        self.rti_fallbacks = 0
        self._warm_start.reset()

    def reset(self, env: HeatMonitoringEnv, agent: str, seed: int | None = None) -> None:
        super().reset(env, agent, seed)
        base = env.unwrapped
        sc = base.scenario
        names = list(sc.agent_names)
        if agent not in names:
            raise ValueError(f"agent: must be one of {names}, got {agent!r}")
        self.config = nmpc_config(scenario_settings(sc, names.index(agent)), self.options)
        st = problem_structure(sc, agent, self.config)
        if self._trusted:
            st = dataclasses.replace(st, solver_options=options_key(
                {**st.extra_solver_options, **self._trusted}))
        self.problem = build_problem(st)
        self._others = [a for a in names if a != agent]
        st = self.problem.structure
        w = base.world
        form = self.problem.formulation
        sl = form.slices
        self._p = p = np.zeros(form.n_p)
        p[sl["gains"]] = w.gains.T.ravel()  # column-major (6, m) reshape
        p[sl["h"]] = w.h_weights
        self._h = w.h_weights.copy()
        self._monitor: DeadlockMonitor = monitor_for(self.deadlock, env)
        self._poi_w = np.ones(w.m)  # the deadlock escape's POI weights (agents.deadlock)
        p[sl["poi"]] = w.poi_xy.ravel()
        # POIs that come and go (events) change the POI centres and the mask each period;
        # without them both are fixed for the episode and are set here once
        self._events = getattr(w, "schedule", None) is not None
        # views of the parameter buffer, filled in place by parameters()
        n_stage = 2 * st.n_f + 1
        self._p_others = p[sl["others"]].reshape(n_stage, st.n_others, 2)
        # the same buffer, other-major: (n_others, n_stage, 2), the batched product's output
        self._p_others_r = self._p_others.transpose(1, 0, 2) if st.n_others else None
        self._p_prev = p[sl["prev"]].reshape(st.n_f, st.d)
        self._v = {k: p[sl[k]] for k in ("p0", "v0", "a0", "theta0", "xi0", "h", "poi")}
        self._d, self._n_free, self._horizon = st.d, st.n_free, st.horizon
        self._rti_fn = st.solver == "rti" and self.problem.functions is not None
        self._acc_row = bezier.basis_d2(np.array([st.control_dt / st.horizon]))[0] / (
            st.horizon**2)  # pddot of the previous curve at control_dt, (20)
        self._fixed_w = np.asarray(bezier.continuity_points(
            np.eye(3)[0], np.eye(3)[1], st.horizon,
            np.eye(3)[2] if st.acc_continuity else None))  # c_k = W[k] . (p0, v0, a0)
        self._state = np.zeros((3, st.d))  # rows p0, v0, a0
        # under (20) the rows are p's own p0, v0, a0 (adjacent in its layout): a view
        self._state_in_p = st.acc_continuity and sl["p0"].start == 0 and sl["a0"].stop == 3 * st.d
        if self._state_in_p:
            self._state = p[: 3 * st.d].reshape(3, st.d)
        self._lam_x = np.zeros(form.lbx.size)
        self._lam_g = np.zeros(form.lbg.size)
        self._rti_iterations = np.array([float(self.config.rti_iterations)])
        # the compiled real-time iteration's buffered call, which act() calls directly; None
        # without it (interpreted, another solver) or when a subclass wraps call_solver
        direct = self._rti_fn and type(self).call_solver is SolverCalls.call_solver
        self._rti_call = self._call(self.problem, "rti") if direct else None
        # compiled: the whole act in one C call (agents.nmpc.act_c), on its own buffers,
        # unless a subclass replaces a part of the numpy path it stands for
        self._act_call = None
        if direct and all(getattr(type(self), name) is getattr(NMPCPolicy, name)
                          for name in _FUSED_PARTS):
            self._bind_act(self.problem, w.poi_xy, self.config.rti_iterations)
        self._reset_stats()

    # ------------------------------------------------------------------ act
    def parameters(self, info: AgentInfo) -> tuple[F, F]:
        """The parameter vector of this solve, and the own curve being executed (4, d).

        The vector is the policy's own buffer, overwritten by the next call.
        """
        pr = self._problem()
        v = self._v
        d = self._d
        prev = np.asarray(info["control_points"], float)[:, :d]  # own last issued curve
        v["p0"][:] = info["position"][:d]
        v["v0"][:] = info["velocity"][:d]
        np.dot(self._acc_row, prev, out=v["a0"])  # (20)
        v["theta0"][:] = info.get("theta", 0.0)
        v["xi0"][:] = info["xi"]
        h = v["h"]
        np.multiply(self._h, self._poi_w, out=h)  # H as the deadlock escape sees it
        if self._events:  # the POIs of this period; an absent POI's heat term weighs 0
            v["poi"][:] = np.ravel(info["poi_xy"])
            active = info.get("poi_active")
            if active is not None:
                np.multiply(h, active, out=h)
        if self._p_others_r is not None:  # the others' curves, scenario order (either view)
            others = others_array(info, "control_points")
            # one batched product, each other's the same BLAS call as alone
            np.matmul(pr.formulation.others_basis, others[:, :, :2], out=self._p_others_r)
        if pr.structure.k_r > 0:
            np.matmul(pr.formulation.previous_basis, prev, out=self._p_prev)  # (17)
        return self._p, prev

    def initial_guess(self, prev: F, p: F) -> F:
        """The solver's starting point (see :mod:`agents.nmpc.warm_start`)."""
        pr = self._problem()
        last_ok = not self._success or self._success[-1]
        scorer = self._call(pr, "scorer") if pr.functions else pr.scorer
        return self._warm_start(pr.structure, pr.formulation, scorer, prev, p, last_ok,
                                self._call(pr, "score") if pr.functions else None)

    def control_points(self, x: F, p: F) -> F:
        """The control points ``(4, d)`` of decision vector ``x`` under parameters ``p``."""
        pr = self._problem()
        return control_points(pr.structure, pr.formulation.slices, x, p)

    def act(self, observation: np.ndarray, info: AgentInfo) -> np.ndarray:
        """Solve the NMPC and return the 12 control points (flattened, world frame)."""
        pr = self._problem()
        st = pr.structure
        t0 = time.perf_counter()
        c0 = time.thread_time()
        rank = None
        poi_xy = None  # fixed without POI events: the monitor has them from reset
        xi = info["xi"]
        if self._events:
            poi_xy = info["poi_xy"]
            active = info.get("poi_active")  # an absent POI is no detour target
            if active is not None and not np.all(active):
                rank = np.where(active, self._h * np.asarray(xi, float) ** 2, -np.inf)
        heading = planned_heading(info)  # planned_speed's |heading| / T_f, computed once
        self._poi_w = self._monitor.update(info["t"], info["position"], info["velocity"], xi,
                                           self._h, priority=rank, poi_xy=poi_xy,
                                           intent=float(np.hypot(*heading)) / self._horizon,
                                           heading=heading)
        ok, status, iters = False, "exception", 0
        out = np.zeros((4, 3))
        x = lam_x = lam_g = None
        # the compiled act, unless the solver calls are wrapped on this instance
        fused = self._act_call is not None and not _WRAPPED & self.__dict__.keys()
        if fused:
            prev = np.asarray(info["control_points"], float)[:, : self._d]
            p = x0 = None
        else:
            p, prev = self.parameters(info)
            x0 = self.initial_guess(prev, p)
        try:
            if fused:
                x, lam_x, lam_g, ok, status, iters, x0, p = self._act_compiled(info, prev)
                if ok:
                    out = self._act_call.res[6].copy()  # the curve, row-major (4, 3)
                else:  # the numpy path's fallback, from the same parameters and start
                    self._p[:] = p
                    p, x0 = self._p, x0.copy()
            elif self._rti_call is not None and "call_solver" not in self.__dict__:
                # the compiled real-time iteration, without call_solver's dicts
                x, lam_x, lam_g, ok, status, iters = self._rti_compiled(x0, p)
            if not ok:
                res, stats = (self._rti_fallback(pr, x0, p) if x is not None else
                              self.call_solver(x0, p))
                x = np.asarray(res["x"], float).ravel()
                status = str(stats.get("return_status", "unknown"))
                iters = int(stats.get("iter_count", 0) or 0)
                ok = (bool(stats.get("success", False)) or status in ACCEPTED_STATUSES) and bool(
                    np.isfinite(x).all())
                if ok:
                    lam_x, lam_g = res["lam_x"], res["lam_g"]
            if ok:
                self._lam_x[:] = lam_x
                self._lam_g[:] = lam_g
                if self._full:
                    self._terms.append(self._cost_terms(pr, x, p))
        except Exception as err:  # noqa: BLE001  (never crash a rollout)
            ok, status = False, f"exception: {err}"
        d = self._d
        if ok and not (fused and status == "rti"):  # else the curve came with the C call
            state = self._state
            if not self._state_in_p:
                v = self._v
                state[0] = v["p0"]
                state[1] = v["v0"]
                if st.acc_continuity:
                    state[2] = v["a0"]
            nfix = self._fixed_w.shape[0]
            np.matmul(self._fixed_w, state, out=out[:nfix, :d])
            out[nfix:, :d] = x[: self._n_free].reshape(-1, d)
        elif not ok:
            self.failures += 1
            self._lam_x[:] = 0.0
            self._lam_g[:] = 0.0
            out[:, :d] = self._warm_start.shift(st, prev)  # failure fallback
        if self._full:
            if not ok:
                self._terms.append(None)
            self._scores.append(self._warm_start.scores)
        self._times.append(time.perf_counter() - t0)
        self._cpu.append(time.thread_time() - c0)
        self._iters.append(iters)
        self._status.append(status)
        self._success.append(ok)
        return out.ravel()

    def _problem(self) -> Problem:
        if self.problem is None:
            raise RuntimeError("NMPCPolicy: call reset(env, agent) before act()")
        return self.problem

    # ------------------------------------------------------------------ stats
    def stats(self) -> SolverStats:
        """Per-solve wall and CPU (thread) time [s], iterations, status; in ``extra`` the
        solver, whether it was compiled, per-solve success, time quantiles and, with
        ``stats="full"``, the cost terms of each solve (None for a failed one) and the warm
        start's candidate scores (None where it did not score them). JSON-ready lists."""
        times = np.array(self._times, float)
        extra: dict[str, Any] = {
            "solver": self.problem.structure.solver if self.problem else None,
            "jit": bool(self.problem.jit_used) if self.problem else False,
            "compiled": bool(self.problem.compiled) if self.problem else False,
            "derivatives": self.problem.structure.derivatives if self.problem else None,
            "stats_level": self.stats_level,
            "rti_fallbacks": int(self.rti_fallbacks),
            "deadlock": self._monitor.stats.as_dict() if self.problem else None,
            "deadlock_detections": self._monitor.stats.detections if self.problem else 0,
            "success": list(self._success),
        }
        if self._full:
            extra["cost_terms"] = {name: [None if t is None else float(t[i]) for t in self._terms]
                                   for i, name in enumerate(COST_TERMS)}
            extra["candidate_scores"] = [None if s is None else [float(v) for v in s]
                                         for s in self._scores]
        if times.size:
            extra["solve_time_median"] = float(np.median(times))
            extra["solve_time_p95"] = float(np.percentile(times, 95))
            extra["solve_time_max"] = float(times.max())
        return SolverStats(
            steps=len(self._times), solves=len(self._times), failures=int(self.failures),
            solve_time=list(self._times), solve_cpu_time=list(self._cpu),
            iterations=list(self._iters), status=list(self._status), extra=extra)
