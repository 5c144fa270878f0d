"""The physical world: POI heats (the ground station's map), robots, safety layer, time.

This is the simulator of the do-mpc split and the *world* of MPE's split: it knows
nothing of observations or rewards. One :meth:`World.step` advances one control
period ``Delta t``: for each physics step ``dt`` it samples every robot's reference
curve (1), runs the trackers (27)/(30), the CBF-QP (22)-(25) and the plants, then it
integrates the heats (4)-(6) with classical RK4 at ``dt`` from the true positions
(SPEC decision 7).

Speed: for teams of UAVs the whole period (references, trackers, the exact per-robot
safety QP solutions, plants, heats) is one CasADi function evaluated in place on
preallocated buffers (:class:`heatmon_env.robots.BufferedFunction`): interpreted by
CasADi's virtual machine at first, compiled to C once the world has run a while
(:class:`heatmon_env.period_compiled.PeriodCompiler`, ``backend``), with the same result
to the last bit; a period in which some QP needs OSQP is redone step by step. Teams with UGVs run the physics steps in
numpy and the heats in one such call. Both paths evaluate the same definitions of the
UAV's equations (:func:`heatmon_env.robots.uav_tracking_law`, ``saturate``,
``double_integrator``) and agree to rounding (``tests/test_speed_paths.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import bezier
from .energy import Battery, period_hooks
from .events import POISchedule
from .heat import l_max_for_area
from .period import build_heat_integrator, build_uav_period, build_uav_step, reference_weights
from .period_compiled import JIT_AFTER, PeriodCompiler
from .period_sparse import SPARSE_AFTER, NeighbourPeriod
from .robots import BufferedFunction, Team
from .safety import SafetyFilter
from .safety.monitor import Monitor
from .scenario import Scenario, resolve_pois
from .step_result import StepResult

__all__ = ["StepResult", "World", "build_heat_integrator", "build_uav_period", "build_uav_step",
           "reference_weights"]

F = NDArray[np.float64]


class World:
    """Heats, robots, safety layer and time of one scenario.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    backend : {"auto", "compiled", "vm"}
        How the fused period of a team of UAVs is evaluated
        (:class:`heatmon_env.period_compiled.PeriodCompiler`): ``"auto"`` compiled to C
        after ``jit_after`` periods when a C compiler is there (cached), ``"compiled"``
        from the first period, ``"vm"`` interpreted by CasADi always. Same results.
    jit_after : int
        Periods ``"auto"`` runs interpreted before it turns to the compiled period.
    sparse_after : int
        A team of more UAVs than this with a safety layer runs its periods in numpy with
        the neighbour test (:class:`heatmon_env.period_sparse.NeighbourPeriod`, backend
        ``"neighbour"``) instead of the fused period.
    """

    def __init__(self, scenario: Scenario, backend: str = "auto",
                 jit_after: int = JIT_AFTER, sparse_after: int = SPARSE_AFTER) -> None:
        self.scenario = scenario
        self.team = Team(scenario)
        self.safety = SafetyFilter(scenario, self.team)
        self.monitor = Monitor(scenario, self.team.is_uav)
        self.use_safety = self.safety.n_var > 0
        self.m = scenario.poi_slots  # M, or M_max slots with events
        self.n = self.team.n
        self.n_sub = scenario.n_substeps
        self.dt = scenario.physics_dt
        self.horizon = scenario.horizon
        self._heat = BufferedFunction(build_heat_integrator(self.m, self.n, self.n_sub, self.dt))
        # only UAVs: the whole period is one fused function (safety layer included; a
        # period in which some QP needs OSQP is repeated step by step), built on first use
        self.battery = Battery.of(scenario, self.team, self.safety)  # energy: step by step
        self._fused = self.team.symbolic and self.battery is None  # every plant symbolic
        self._period_fn: BufferedFunction | None = None
        # large teams with a safety layer: numpy with the neighbour test (built on first use)
        self._neighbour = self._fused and self.use_safety and self.n > sparse_after
        self._sparse: NeighbourPeriod | None = None
        self._compiler = PeriodCompiler(
            self, backend if self._fused and not self._neighbour else "vm", jit_after)
        self._tail = np.zeros(9 * self.m)
        self._b0, self._b1, self._b2 = reference_weights(self.n_sub, self.dt, self.horizon)
        self._pos = np.zeros((2 * self.n_sub + 1, self.n, 2))
        self._ends = np.zeros((self.n_sub, self.n, 3))  # positions after each physics step
        self.h_weights = np.broadcast_to(np.asarray(scenario.heat.H, float), (self.m,)).copy()
        self.poi_xy = np.zeros((self.m, 2))
        self.xi = np.zeros(self.m)
        self.xi0 = np.zeros(self.m)
        self.gains = np.zeros((6, self.m))
        self.control_points = np.zeros((self.n, 4, 3))
        self.t = 0.0
        self.steps = 0
        # POIs that come and go (heatmon_env.events): which slots hold a POI, its id
        self.poi_active = np.ones(self.m, bool)
        self.poi_ids = np.arange(self.m)
        self.schedule = POISchedule(scenario) if scenario.events is not None else None

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the episode's POIs (if random), put robots at their starts, time at 0."""
        sc = self.scenario
        poi_xy, xi0 = resolve_pois(sc, rng)
        hg = sc.heat
        if self.schedule is not None:  # slots: initial POIs, then room for the adds
            poi_xy, xi0, l_slot = self.schedule.start(poi_xy, xi0)
        l_max = hg.l_max if hg.l_max is not None else (
            l_slot if self.schedule is not None else l_max_for_area(poi_xy, sc.area.lx,
                                                                    sc.area.ly))
        gains = np.zeros((6, self.m))
        for i, v in enumerate((hg.k_r, hg.k_d, hg.k_sigma, hg.sigma_min, hg.sigma_max, l_max)):
            gains[i] = np.broadcast_to(np.asarray(v, float), (self.m,))
        self.set_pois(poi_xy, xi0, gains)
        self.xi = self.xi0.copy()
        self.team.reset()
        self.safety.reset()
        st = self.safety.stats  # the start state is measured too
        start = self.monitor.measure(self.team.p)
        if self.battery is not None:  # the start's energy margins, measured too
            self.battery.reset_into(start, st)
        st.violations = {kd: int(np.count_nonzero(self.monitor.violated(kd, d)))
                         for kd, d in start.items()}
        st.min_distance = {kd: float(d.min()) for kd, d in start.items()}
        self.control_points = bezier.hold(self.team.p)  # Algorithm 1, line 1
        self.t = 0.0
        self.steps = 0
        if self.schedule is not None:  # POIs that come and go: this step's events
            self.schedule.apply(self)

    def set_pois(self, poi_xy: F, xi0: F, gains: F) -> None:
        """Set the episode's POI centres (M, 2), initial heats (M,) and heat gains (6, M)
        (rows ``k_r, k_d, k_sigma, sigma_min, sigma_max, l_max``); :meth:`reset` draws them,
        :class:`heatmon_env.vector.BatchWorld` loads one copy's."""
        self.poi_xy = np.array(poi_xy, dtype=float)
        self.xi0 = np.array(xi0, dtype=float)
        self.gains = np.array(gains, dtype=float)
        n_pos = 2 * self.n * (2 * self.n_sub + 1)
        h = self.h_weights * self.poi_active  # an absent POI costs nothing
        self._tail = np.concatenate([self.poi_xy.ravel(), self.gains.T.ravel(), h])
        z = self._heat.args[0]
        z[self.m + n_pos:] = self._tail
        if self._period_fn is not None:
            self._period_fn.args[0][self.m + 18 * self.n:] = self._tail

    @property
    def _period(self) -> BufferedFunction:
        """The fused period (:func:`build_uav_period`), built on first use."""
        fn = (self._compiler.first() if self._period_fn is None
              else self._compiler.poll(self.steps))
        if fn is None and self._period_fn is None:
            fn = build_uav_period(self.team, self.m, self.n_sub, self.dt, self.horizon,
                                  self.safety if self.use_safety else None, self._heat.f,
                                  self.monitor)
        if fn is not None:  # the first, or the compiled period taking over
            self._period_fn = BufferedFunction(fn)
            self._period_fn.args[0][self.m + 18 * self.n:] = self._tail
        return self._period_fn

    @property
    def backend(self) -> str:
        """What evaluates the fused period now: ``"compiled"``, ``"vm"``, for large teams
        ``"neighbour"`` (:class:`heatmon_env.period_sparse.NeighbourPeriod`) or, for teams
        with UGVs or batteries, ``"loop"`` (physics steps one by one)."""
        if not self._fused:
            return "loop"
        if self._neighbour:
            return "neighbour"
        f = self._period_fn
        return "compiled" if f is not None and f.f.class_name() == "External" else "vm"

    @property
    def heat_params(self) -> dict[str, F]:
        """Heat gains of the episode as keyword arguments of :func:`heat.heat_rate`."""
        keys = ("k_r", "k_d", "k_sigma", "sigma_min", "sigma_max", "l_max")
        return {k: self.gains[i].copy() for i, k in enumerate(keys)}

    def step(self, control_points: F) -> StepResult:
        """Advance one control period with each robot tracking its new curve.

        Parameters
        ----------
        control_points : ndarray, shape (N, 4, 3)
            World-frame reference curves issued now (UGV z is ignored).
        """
        cp = np.array(control_points, dtype=float)  # a copy: the caller keeps its array
        if cp.shape != (self.n, 4, 3):
            raise ValueError(f"control_points: expected shape {(self.n, 4, 3)}, got {cp.shape}")
        if self.battery is not None:  # an absent robot issues nothing
            self.battery.hold_absent(cp, new_period=True)
        self.control_points = cp
        if self._fused and self._neighbour:
            if self._sparse is None:
                self._sparse = NeighbourPeriod(self)
            res = self._sparse.step(cp)
        else:
            res = self._step_fused(cp) if self._fused else None
        if res is None:
            res = self._step_loop(cp)
        st = self.safety.stats
        if self.battery is not None:
            self.battery.end_period(cp, st)
        for kd in res.violations:
            st.violations[kd] += res.violations[kd]
            st.min_distance[kd] = min(st.min_distance[kd], res.min_distance[kd])
        self.t = (self.steps + 1) * self.scenario.control_dt
        self.steps += 1
        if self.schedule is not None:  # POIs that come and go: this step's events
            self.schedule.apply(self)
        return res

    def _step_fused(self, cp: F) -> StepResult | None:
        """The period in one call; None (nothing changed) when some QP needs OSQP."""
        team, m, n = self.team, self.m, self.n
        f = self._period
        z = f.args[0]
        z[:m] = self.xi
        z[m:m + 3 * n] = team.p.ravel()
        z[m + 3 * n:m + 6 * n] = team.v.ravel()
        z[m + 6 * n:m + 18 * n] = cp.ravel()
        f()
        out = f.res[0]
        o = m + 1 + 6 * n
        d_min, n_viol = {}, {}
        for kd in self.monitor.kinds:
            d_min[kd] = float(out[o])
            n_viol[kd] = int(np.rint(out[o + 1]))
            o += 2
        inter = np.zeros(n, int)
        cbf_min: dict[str, F] = {}
        if self.use_safety:
            if out[o] < 0.5:
                return None
            sf = self.safety
            n_e = len(sf.robots)
            changed = np.rint(out[o + 2:o + 2 + n_e]).astype(int)
            inter[sf.robots] = changed
            st = sf.stats
            st.steps += self.n_sub
            st.solves += int(np.rint(out[o + 1]))
            st.interventions += int(changed.sum())
            st.per_robot_interventions += inter
            cbf_min = sf.split_rows(out[o + 2 + n_e:].copy())
        team.p[:] = out[m + 1:m + 1 + 3 * n].reshape(n, 3)
        team.v[:] = out[m + 1 + 3 * n:m + 1 + 6 * n].reshape(n, 3)
        self.xi = out[:m].copy()
        return StepResult(float(out[m]), cbf_min, inter, 0, d_min, n_viol)

    def _step_loop(self, cp: F) -> StepResult:
        """Physics steps one by one (safety layer, UGVs), then the heats in one call."""
        team = self.team
        p_ref = np.einsum("kc,ncd->knd", self._b0, cp)  # (1)
        v_ref = np.einsum("kc,ncd->knd", self._b1, cp)
        a_ref = np.einsum("kc,ncd->knd", self._b2, cp)
        pos = self._pos
        pos[0] = team.p[:, :2]
        inter = np.zeros(self.n, int)
        safety, monitor = self.safety, self.monitor
        fails0 = safety.stats.failures
        h_min = None
        d_min, n_viol = {}, {}
        ends = self._ends
        if self.use_safety:
            before = safety.stats.per_robot_interventions.copy()
        ep = period_hooks(self.battery, self.n_sub, self.t, self.dt)  # batteries: energy.py
        for k in range(self.n_sub):
            u = team.track(p_ref[k], v_ref[k], a_ref[k])
            ep.before(u)
            if self.use_safety:
                u, h = safety.filter_rows(u)
                h_min = h.copy() if h_min is None else np.minimum(h_min, h, out=h_min)
            mid = team.integrate(ep.inputs(u), self.dt)
            ep.after(k, u, mid)  # drain / charge, measure, then remove the depleted
            pos[2 * k + 1] = mid[:, :2]
            pos[2 * k + 2] = team.p[:, :2]
            ends[k] = team.p
        for kd, d in ep.measured(monitor.measure(ends), monitor).items():  # true states
            d_min[kd] = float(d.min())
            n_viol[kd] = int(np.count_nonzero(monitor.violated(kd, d)))
        if self.use_safety:
            inter += safety.stats.per_robot_interventions - before
        cbf_min = safety.split_rows(h_min) if h_min is not None else {}
        f = self._heat
        z = f.args[0]
        z[: self.m] = self.xi
        z[self.m:self.m + pos.size] = pos.ravel()  # column t*n+j of pos^T, column-major
        f()
        out = f.res[0]
        self.xi = out[: self.m].copy()
        return StepResult(float(out[self.m]), cbf_min, inter, safety.stats.failures - fails0,
                          d_min, n_viol)

    def barrier_layout(self) -> dict[str, dict[str, F]]:
        """Which robot and which other robot / axis / zone each barrier row refers to."""
        return self.safety.layout() if self.use_safety else {}
