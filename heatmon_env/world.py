"""The physical world: POI heats (the ground station's map), robots, safety layer, time.

This is the simulator of the do-mpc split and the *world* of MPE's split: it knows
nothing of observations or rewards. One :meth:`World.step` advances one control
period ``Delta t``: for each physics step ``dt`` it samples every robot's reference
curve (1), runs the trackers (27)/(30), the CBF-QP (22)-(25) and the plants, then it
integrates the heats (4)-(6) with classical RK4 at ``dt`` from the true positions
(SPEC decision 7).

Speed: for teams of UAVs the whole period (references, trackers, the exact per-robot
safety QP solutions, plants, heats) is one CasADi function evaluated in place on
preallocated buffers (:class:`heatmon_env.robots.BufferedFunction`); a period in which
some QP needs OSQP is redone step by step. Teams with UGVs run the physics steps in
numpy and the heats in one such call. Both paths evaluate the same definitions of the
UAV's equations (:func:`heatmon_env.robots.uav_tracking_law`, ``saturate``,
``double_integrator``) and agree to rounding (``tests/test_speed_paths.py``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import bezier
from .events import POISchedule
from .heat import l_max_for_area, rk4_heats_casadi
from .robots import BufferedFunction, Team, double_integrator, saturate, uav_tracking_law
from .safety import SafetyFilter
from .safety.monitor import Monitor
from .scenario import Scenario, resolve_pois

__all__ = ["StepResult", "World", "build_heat_integrator", "build_uav_period", "build_uav_step",
           "reference_weights"]

F = NDArray[np.float64]


def _heat_period(xi0: ca.SX, pos_at, poi: ca.SX, g: ca.SX, hw: ca.SX, m: int, n: int,
                 n_sub: int, dt: float) -> tuple[ca.SX, ca.SX]:
    """RK4 of the heats over one period; ``pos_at(t)`` is the (2, n) planar positions at
    stage instant t (start, middle, end of each physics step: t = 0 .. 2 n_sub)."""

    def l2_at(t: int) -> ca.SX:
        pt = pos_at(t)
        cols = []
        for j in range(n):
            d = poi - ca.repmat(pt[:, j], 1, m)
            cols.append(ca.sum1(d * d).T)
        return ca.horzcat(*cols)

    xis = rk4_heats_casadi(xi0, l2_at, n_sub, dt, [g[i, :].T for i in range(6)])
    cost = 0
    c_prev = ca.sum1(hw * xi0**2)
    for xi in xis:
        c = ca.sum1(hw * xi**2)
        cost = cost + 0.5 * dt * (c_prev + c)  # trapezoid of xi^T H xi
        c_prev = c
    return xi, cost


def _unpack(z: ca.SX, shapes: list[tuple[int, int]]) -> list[ca.SX]:
    out, off = [], 0
    for r, c in shapes:
        out.append(ca.reshape(z[off:off + r * c], r, c))
        off += r * c
    return out


@functools.lru_cache(maxsize=64)
def build_heat_integrator(m: int, n: int, n_sub: int, dt: float) -> ca.Function:
    """A CasADi function integrating the heats over one control period with RK4 at ``dt``.

    Built once per ``(m, n, n_sub, dt)`` (CasADi functions are immutable; each world
    evaluates it on its own buffers).

    Parameters
    ----------
    m, n : int
        Numbers of POIs and robots.
    n_sub : int
        Physics steps per control period.
    dt : float
        Physics step.

    Returns
    -------
    casadi.Function
        ``z -> [xi_end (m), cost]`` with the packed input ``z = [xi0 (m), pos (2, n (2 n_sub
        + 1)), poi (2, m), gains (6, m), h (m)]``, each block in column-major order.
        ``pos`` holds the robots' planar positions at the start, middle and end of each
        physics step (column ``t * n + j``); ``gains`` rows are ``k_r, k_d, k_sigma,
        sigma_min, sigma_max, l_max``; ``cost`` is the trapezoidal integral of
        ``xi^T H xi`` over the period. Same equations as :func:`heatmon_env.heat.heat_rate`.
    """
    # one packed input and output: a CasADi call's overhead grows with its argument count
    z = ca.SX.sym("z", m + 2 * n * (2 * n_sub + 1) + 2 * m + 6 * m + m)
    xi0, pos, poi, g, hw = _unpack(z, [(m, 1), (2, n * (2 * n_sub + 1)), (2, m), (6, m), (m, 1)])
    xi, cost = _heat_period(xi0, lambda t: pos[:, t * n:(t + 1) * n], poi, g, hw, m, n, n_sub, dt)
    return ca.Function("heat_period_packed", [z], [ca.vertcat(xi, cost)])


def build_uav_step(team: Team, dt: float, safety: SafetyFilter | None = None,
                   sym: type = ca.SX) -> ca.Function:
    """One physics step of a team of UAVs as a CasADi function.

    The reference (1) from Bernstein weights, the tracker (27), the safety filter
    (:meth:`SafetyFilter.symbolic_filter`, exact per-robot QP solutions), the input bound
    (25) and the double integrator (26): the equations of :class:`heatmon_env.robots.Team`
    (the same functions), as :meth:`World.step` runs them step by step.

    Returns
    -------
    casadi.Function
        ``(p (3, n), v (3, n), control_points (12, n), w (12)) -> [p_1, v_1, mid_xy (2, n)]``
        and with a safety layer also ``[found, solve, changed, h]`` of
        :meth:`SafetyFilter.symbolic_filter`; ``w`` holds the Bernstein weights of
        ``p^d, p_dot^d, p_ddot^d`` at the step's instant, control point i of robot j is
        ``control_points[3 i:3 i + 3, j]``. ``sym=casadi.MX`` builds it from MX symbols
        (for a ``safety`` whose ``symbolic_filter`` takes MX).
    """
    n = team.n
    use_safety = safety is not None and safety.n_var > 0
    p = sym.sym("p", 3, n)
    v = sym.sym("v", 3, n)
    cps = sym.sym("cp", 12, n)
    wb = sym.sym("w", 12)  # Bernstein weights of p, p_dot, p_ddot at this instant
    c = [cps[3 * i:3 * i + 3, :] for i in range(4)]  # control point i of every robot, (3, n)
    p_d = sum(wb[i] * c[i] for i in range(4))  # (1)
    v_d = sum(wb[4 + i] * c[i] for i in range(4))
    a_d = sum(wb[8 + i] * c[i] for i in range(4))
    u = uav_tracking_law(p, v, p_d, v_d, a_d, ca.DM(team.K1.T), ca.DM(team.K2.T))  # (27)
    extra = []
    if use_safety:  # (22)-(25)
        x_nom = ca.vertcat(*[u[:, j] for j in safety.robots])
        x, ok, h, solve, ch = safety.symbolic_filter(
            [p[:, j] for j in range(n)], [v[:, j] for j in range(n)], x_nom)
        cols = [u[:, j] for j in range(n)]
        for e, j in enumerate(safety.robots):
            cols[j] = x[3 * e:3 * e + 3]
        u = ca.horzcat(*cols)
        extra = [ok, solve, ch, h]
    u = saturate(u, ca.DM(np.repeat(team.limits.a_max[None, :], 3, axis=0)))  # (25)
    p1, v1, mid = double_integrator(p, v, u, dt)  # (26)
    outs = ca.cse([p1, v1, mid[:2, :]] + extra)  # common subexpressions of the candidates
    return ca.Function("uav_physics_step", [p, v, cps, wb], outs)


def build_uav_period(team: Team, m: int, n_sub: int, dt: float, horizon: float,
                     safety: SafetyFilter | None = None,
                     heat: ca.Function | None = None,
                     monitor: Monitor | None = None,
                     step: ca.Function | None = None) -> ca.Function:
    """One whole control period of a team of UAVs, fused into one function.

    :func:`build_uav_step` ``n_sub`` times at the instants ``k dt`` of the reference
    curves, then the heats with :func:`build_heat_integrator`: the same operations as
    :meth:`World.step` performs step by step.

    Returns
    -------
    casadi.Function
        ``z -> [xi_end (m), cost, p_end (3 n), v_end (3 n)]``, with a monitor then per
        measured kind ``[smallest distance over the period, violations]``
        (:class:`heatmon_env.safety.monitor.Monitor`, at the end of every physics step),
        and with a safety layer also ``[found, solves, interventions (per enabled robot),
        h_min (n_cbf)]`` (``found`` is 0 when some physics step needs OSQP), with ``z =
        [xi0 (m), p (3 n), v (3 n), control_points (12 n), poi (2, m), gains (6, m),
        h (m)]``; ``p``, ``v`` and ``control_points`` in the row-major order of arrays
        (n, 3) and (n, 4, 3). Given ``step`` (the signature of :func:`build_uav_step`),
        the period calls it in place of :func:`build_uav_step` and stays an MX function
        (conditional calls inside it stay conditional); otherwise it is expanded to SX.
    """
    n = team.n
    use_safety = safety is not None and safety.n_var > 0
    expand = step is None
    if step is None:
        step = build_uav_step(team, dt, safety if use_safety else None)
    if heat is None:
        heat = build_heat_integrator(m, n, n_sub, dt)
    z = ca.MX.sym("z", m + 18 * n + 9 * m)
    xi0 = z[:m]
    P = ca.reshape(z[m:m + 3 * n], 3, n)
    V = ca.reshape(z[m + 3 * n:m + 6 * n], 3, n)
    CP = ca.reshape(z[m + 6 * n:m + 18 * n], 12, n)
    tail = z[m + 18 * n:]
    W = np.hstack(reference_weights(n_sub, dt, horizon))  # (n_sub, 12)
    planar = [P[:2, :]]
    found, solves, changed, h_min = 1, 0, 0, None
    kinds = monitor.kinds if monitor is not None else ()
    d_min = {kd: None for kd in kinds}
    n_viol = {kd: 0 for kd in kinds}
    for k in range(n_sub):
        r = step(P, V, CP, ca.DM(W[k]))
        P, V = r[0], r[1]
        planar += [r[2], P[:2, :]]
        for kd, d in (monitor.symbolic(P).items() if monitor is not None else ()):
            d_min[kd] = d if d_min[kd] is None else ca.fmin(d_min[kd], d)
            n_viol[kd] = n_viol[kd] + ca.sum1(monitor.violated(kd, d))
        if use_safety:
            found = found * r[3]
            solves = solves + r[4]
            changed = changed + r[5]
            h_min = r[6] if h_min is None else ca.fmin(h_min, r[6])
    xi_cost = heat(ca.vertcat(xi0, ca.vec(ca.horzcat(*planar)), tail))
    out = [xi_cost, ca.vec(P), ca.vec(V)]
    for kd in kinds:
        out += [ca.mmin(d_min[kd]), n_viol[kd]]
    if use_safety:
        out += [found, solves, changed, h_min]
    # expanded to one SX function: cheap to build, faster to evaluate than the MX graph
    f = ca.Function("uav_period", [z], [ca.vertcat(*out)])
    return f.expand() if expand else f


def reference_weights(n_sub: int, dt: float, horizon: float) -> tuple[F, F, F]:
    """Bernstein weights of ``p^d``, ``p_dot^d``, ``p_ddot^d`` (1) at the physics steps'
    instants ``k dt``, k = 0 .. n_sub - 1, each (n_sub, 4): ``p^d(k dt) = W0[k] @ C``."""
    ts = np.arange(n_sub) * dt / horizon
    return bezier.bernstein(ts), bezier.basis_d1(ts) / horizon, bezier.basis_d2(ts) / horizon**2


@dataclass
class StepResult:
    """What one control period produced."""

    cost: float  # integral of xi^T H xi over the period
    cbf_min: dict[str, F]  # minimum barrier value over the period, per barrier row
    interventions: NDArray[np.int64]  # (N,) physics steps whose input the QP changed
    qp_failures: int  # robot-steps whose QP had no solution (brake applied)
    #: per measured kind (collision, boundary, no_fly), the smallest true distance at the
    #: end of the period's physics steps (:mod:`heatmon_env.safety.monitor`) [m]
    min_distance: dict[str, float] = field(default_factory=dict)
    #: per measured kind, the (physics step, element) pairs that violated the safe set
    violations: dict[str, int] = field(default_factory=dict)


class World:
    """Heats, robots, safety layer and time of one scenario.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    """

    def __init__(self, scenario: Scenario) -> None:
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
        self._fused = self.team.ugv.size == 0
        self._period_fn: BufferedFunction | None = None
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
        if self._period_fn is None:
            self._period_fn = BufferedFunction(build_uav_period(
                self.team, self.m, self.n_sub, self.dt, self.horizon,
                self.safety if self.use_safety else None, self._heat.f, self.monitor))
            self._period_fn.args[0][self.m + 18 * self.n:] = self._tail
        return self._period_fn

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
        self.control_points = cp
        res = self._step_fused(cp) if self._fused else None
        if res is None:
            res = self._step_loop(cp)
        st = self.safety.stats
        for kd in self.monitor.kinds:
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
        for k in range(self.n_sub):
            u = team.track(p_ref[k], v_ref[k], a_ref[k])
            if self.use_safety:
                u, h = safety.filter_rows(u)
                h_min = h.copy() if h_min is None else np.minimum(h_min, h, out=h_min)
            mid = team.integrate(u, self.dt)
            pos[2 * k + 1] = mid[:, :2]
            pos[2 * k + 2] = team.p[:, :2]
            ends[k] = team.p
        for kd, d in monitor.measure(ends).items():  # the true states, every physics step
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
