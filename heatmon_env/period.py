"""The fused control period as CasADi functions: the heats' RK4 over a period, one UAV
team's physics step (references (1), trackers (27), the CBF-QP (22)-(25), plants (26)),
and the whole period. :class:`heatmon_env.world.World` evaluates them in place; the batched
env maps the same period over its copies (:mod:`heatmon_env.vector.compiled_period`).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import bezier
from .heat import rk4_heats_casadi
from .robots import Team, _unpack, double_integrator, saturate, uav_tracking_law
from .safety import SafetyFilter
from .safety.monitor import Monitor

__all__ = ["build_heat_integrator", "build_uav_period", "build_uav_step", "reference_weights"]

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
