"""The physical world: POI heats (the ground station's map), robots, safety layer, time.

This is the simulator of the do-mpc split and the *world* of MPE's split: it knows
nothing of observations or rewards. One :meth:`World.step` advances one control
period ``Delta t``: for each physics step ``dt`` it samples every robot's reference
curve (1), runs the trackers (27)/(30), the CBF-QP (22)-(25) and the plants, then it
integrates the heats (4)-(6) with classical RK4 at ``dt`` from the true positions
(SPEC decision 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import bezier
from .heat import l_max_for_area
from .robots import Team
from .safety import SafetyFilter
from .scenario import Scenario, resolve_pois

__all__ = ["World", "StepResult", "build_heat_integrator"]

F = NDArray[np.float64]


def build_heat_integrator(m: int, n: int, n_sub: int, dt: float) -> ca.Function:
    """A CasADi function integrating the heats over one control period with RK4 at ``dt``.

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
    xi0 = ca.SX.sym("xi0", m)
    pos = ca.SX.sym("pos", 2, n * (2 * n_sub + 1))
    poi = ca.SX.sym("poi", 2, m)
    g = ca.SX.sym("gains", 6, m)
    hw = ca.SX.sym("h", m)
    k_r, k_d, k_s, s_min, s_max, l_max = (g[i, :].T for i in range(6))

    def geometry(t: int) -> tuple[ca.SX, ca.SX]:
        """Squared distances (m, n) and the rise term (m,) at stage instant t."""
        cols = []
        for j in range(n):
            d = poi - ca.repmat(pos[:, t * n + j], 1, m)
            cols.append(ca.sum1(d * d).T)
        l2 = ca.horzcat(*cols)
        lbar2 = l2[:, 0]
        for j in range(1, n):
            lbar2 = ca.fmin(lbar2, l2[:, j])
        q = lbar2 / l_max**2  # r^2 l_bar^2
        e = ca.exp(-2 * q)
        h_r = 2 * k_r * q * 4 * e / (1 + e) ** 2  # (5)
        e_arg = l2 + ca.repmat(lbar2 if n > 1 else ca.SX.zeros(m), 1, n)  # (6), footnote 1
        return e_arg, h_r

    def rate(xi: ca.SX, geo: tuple[ca.SX, ca.SX]) -> ca.SX:
        e_arg, h_r = geo
        sig = s_min + ca.tanh(k_s * xi) ** 2 * (s_max - s_min)  # (36)
        s2 = 2 * sig**2
        gauss = ca.sum2(ca.exp(-e_arg / ca.repmat(s2, 1, n)))
        return h_r - (k_d + xi) / (ca.pi * s2) * gauss  # (4), (6)

    xi = xi0
    out = []
    cost = 0
    c_prev = ca.sum1(hw * xi0**2)
    geo0 = geometry(0)
    for k in range(n_sub):
        geo_mid, geo_end = geometry(2 * k + 1), geometry(2 * k + 2)
        k1 = rate(xi, geo0)
        k2 = rate(xi + 0.5 * dt * k1, geo_mid)
        k3 = rate(xi + 0.5 * dt * k2, geo_mid)
        k4 = rate(xi + dt * k3, geo_end)
        xi = xi + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        c = ca.sum1(hw * xi**2)
        cost = cost + 0.5 * dt * (c_prev + c)
        c_prev = c
        geo0 = geo_end
        out.append(xi)
    f = ca.Function("heat_period", [xi0, pos, poi, g, hw], [ca.horzcat(*out), cost],
                    ["xi0", "pos", "poi", "gains", "h"], ["xi", "cost"])
    # one packed input and output: a CasADi call's overhead grows with its argument count
    z = ca.SX.sym("z", m + 2 * n * (2 * n_sub + 1) + 2 * m + 6 * m + m)
    args, off = [], 0
    for sym in (xi0, pos, poi, g, hw):
        k = sym.numel()
        args.append(ca.reshape(z[off:off + k], sym.size1(), sym.size2()))
        off += k
    xi_out, cost_out = f(*args)
    return ca.Function("heat_period_packed", [z], [ca.vertcat(xi_out[:, -1], cost_out)])


@dataclass
class StepResult:
    """What one control period produced."""

    cost: float  # integral of xi^T H xi over the period
    cbf_min: dict[str, F]  # minimum barrier value over the period, per barrier row
    interventions: NDArray[np.int64]  # (N,) physics steps whose input the QP changed
    qp_failures: int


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
        self.use_safety = self.safety.n_var > 0
        self.m = scenario.pois.count
        self.n = self.team.n
        self.n_sub = scenario.n_substeps
        self.dt = scenario.physics_dt
        self.horizon = scenario.horizon
        self._heat = build_heat_integrator(self.m, self.n, self.n_sub, self.dt)
        ts = np.arange(self.n_sub) * self.dt / self.horizon
        self._b0 = bezier.bernstein(ts)  # (K, 4)
        self._b1 = bezier._basis_d1(ts) / self.horizon
        self._b2 = bezier._basis_d2(ts) / self.horizon**2
        self._pos = np.zeros((2 * self.n_sub + 1, self.n, 2))
        self.h_weights = np.broadcast_to(np.asarray(scenario.heat.H, float), (self.m,)).copy()
        self.poi_xy = np.zeros((self.m, 2))
        self.xi = np.zeros(self.m)
        self.xi0 = np.zeros(self.m)
        self.gains = np.zeros((6, self.m))
        self.control_points = np.zeros((self.n, 4, 3))
        self.t = 0.0
        self.steps = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the episode's POIs (if random), put robots at their starts, time at 0."""
        sc = self.scenario
        self.poi_xy, self.xi0 = resolve_pois(sc, rng)
        self.xi = self.xi0.copy()
        hg = sc.heat
        l_max = hg.l_max if hg.l_max is not None else l_max_for_area(
            self.poi_xy, sc.area.lx, sc.area.ly)
        for i, v in enumerate((hg.k_r, hg.k_d, hg.k_sigma, hg.sigma_min, hg.sigma_max, l_max)):
            self.gains[i] = np.broadcast_to(np.asarray(v, float), (self.m,))
        n_pos = 2 * self.n * (2 * self.n_sub + 1)
        self._z_static = self.m + n_pos
        self._z = np.concatenate([self.xi, np.zeros(n_pos), self.poi_xy.ravel(),
                                  self.gains.T.ravel(), self.h_weights])
        self.team.reset()
        self.safety.reset()
        self.control_points = bezier.hold(self.team.p)  # Algorithm 1, line 1
        self.t = 0.0
        self.steps = 0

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
        team = self.team
        cp = np.asarray(control_points, dtype=float)
        self.control_points = cp.copy()
        p_ref = np.einsum("kc,ncd->knd", self._b0, cp)  # (1)
        v_ref = np.einsum("kc,ncd->knd", self._b1, cp)
        a_ref = np.einsum("kc,ncd->knd", self._b2, cp)
        pos = self._pos
        pos[0] = team.p[:, :2]
        inter = np.zeros(self.n, int)
        fails0 = self.safety.stats.failures
        cbf_min: dict[str, F] = {}
        for k in range(self.n_sub):
            u = team.track(p_ref[k], v_ref[k], a_ref[k])
            if self.use_safety:
                before = self.safety.stats.per_robot_interventions.copy()
                u, h = self.safety.filter(u)
                inter += self.safety.stats.per_robot_interventions - before
                for key, val in h.items():
                    cur = cbf_min.get(key)
                    cbf_min[key] = val["h"].copy() if cur is None else np.minimum(cur, val["h"])
            mid = team.integrate(u, self.dt)
            pos[2 * k + 1] = mid[:, :2]
            pos[2 * k + 2] = team.p[:, :2]
        z = self._z
        z[: self.m] = self.xi
        z[self.m:self._z_static] = pos.ravel()  # column t*n+j of pos^T, column-major
        out = self._heat(z).full().ravel()
        self.xi = out[: self.m].copy()
        cost = out[self.m]
        self.t = (self.steps + 1) * self.scenario.control_dt
        self.steps += 1
        return StepResult(float(cost), cbf_min, inter, self.safety.stats.failures - fails0)

    def barrier_layout(self) -> dict[str, dict[str, F]]:
        """Which robot and which other robot / axis / zone each barrier row refers to."""
        if not self.use_safety:
            return {}
        out = {}
        for key, kinds in (("collision", ("col",)), ("boundary", ("lo", "hi")),
                           ("no_fly", ("nfz",))):
            robots, others = [], []
            for uav in (True, False):
                for kd in kinds:
                    _, j, k = self.safety.groups[(kd, uav)]
                    robots.append(j)
                    others.append(k)
            r = np.concatenate(robots)
            if r.size:
                out[key] = {"robot": r, "other": np.concatenate(others)}
        return out
