"""The fused control period as CasADi functions: the heats' RK4 over a period, one UAV
team's physics step (references (1), trackers (27), the CBF-QP (22)-(25), plants (26)),
and the whole period. :class:`heatmon_env.world.World` evaluates them in place; the batched
env maps the same period over its copies (:mod:`heatmon_env.vector.compiled_period`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import bezier
from .heat import rk4_heats_casadi
from .robots import Team, double_integrator, saturate, uav_tracking_law
from .safety import SafetyFilter
from .safety.monitor import Monitor

__all__ = ["build_heat_integrator", "build_uav_period", "build_uav_step", "reference_weights"]

F = NDArray[np.float64]


def _heat_step(m: int, n: int, dt: float) -> ca.Function:
    """One RK4 step of the heats and its trapezoid of ``xi^T H xi``:
    ``(x = [xi (m), cost], u = [start, mid (2, 2 n)], w = [mid, end (2, 2 n)], poi (2, m),
    gains (6, m), h (m)) -> x_next``."""
    x = ca.SX.sym("x", m + 1)
    a = ca.SX.sym("a", 2, 2 * n)
    e = ca.SX.sym("e", 2, 2 * n)
    poi, g, hw = ca.SX.sym("poi", 2, m), ca.SX.sym("g", 6, m), ca.SX.sym("h", m)
    xi0 = x[:m]
    stages = [a[:, :n], a[:, n:], e[:, n:]]  # start, middle, end of the step

    def l2_at(t: int) -> ca.SX:
        pt = stages[t]
        cols = []
        for j in range(n):
            d = poi - ca.repmat(pt[:, j], 1, m)
            cols.append(ca.sum1(d * d).T)
        return ca.horzcat(*cols)

    xi = rk4_heats_casadi(xi0, l2_at, 1, dt, [g[i, :].T for i in range(6)])[0]
    c_prev, c = ca.sum1(hw * xi0**2), ca.sum1(hw * xi**2)
    cost = x[m] + 0.5 * dt * (c_prev + c)  # trapezoid of xi^T H xi
    return ca.Function("heat_physics_step", [x, a, e, poi, g, hw], [ca.vertcat(xi, cost)])


@functools.lru_cache(maxsize=64)
def build_heat_integrator(m: int, n: int, n_sub: int, dt: float) -> ca.Function:
    """A CasADi function integrating the heats over one control period with RK4 at ``dt``.

    Built once per ``(m, n, n_sub, dt)`` (CasADi functions are immutable; each world
    evaluates it on its own buffers). The physics steps are a loop
    (``casadi.Function.mapaccum`` of one RK4 step): its size does not grow with ``n_sub``.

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
    z = ca.MX.sym("z", m + 2 * n * (2 * n_sub + 1) + 2 * m + 6 * m + m)
    o = m + 2 * n * (2 * n_sub + 1)
    pos = ca.reshape(z[m:o], 2, n * (2 * n_sub + 1))
    poi = ca.reshape(z[o:o + 2 * m], 2, m)
    g = ca.reshape(z[o + 2 * m:o + 8 * m], 6, m)
    hw = z[o + 8 * m:]
    # step k reads the columns of instants 2k, 2k + 1 (start, middle) and 2k + 1, 2k + 2
    # (middle, end): two contiguous blocks of pos, split by the loop
    loop = _heat_step(m, n, dt).mapaccum("heat_physics_steps", n_sub)
    xs = loop(ca.vertcat(z[:m], 0), pos[:, :2 * n * n_sub], pos[:, n:],
              ca.repmat(poi, 1, n_sub), ca.repmat(g, 1, n_sub), ca.repmat(hw, 1, n_sub))
    return ca.Function("heat_period_packed", [z], [xs[:, -1]])


def build_uav_step(team: Team, dt: float, safety: SafetyFilter | None = None,
                   sym: type = ca.SX, qp: Callable | None = None) -> ca.Function:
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
        (for a ``safety`` whose ``symbolic_filter`` takes MX). ``qp`` (with the safety
        layer): stands for the robots' exact parts (``qp(e, dim, n_rows, args)`` gives
        symbols, listed in ``qp.inputs``, which become inputs after ``w``); it is given the
        step's inputs by ``qp.bind([p, v, control_points, w])``.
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
            [p[:, j] for j in range(n)], [v[:, j] for j in range(n)], x_nom,
            **({"qp": qp} if qp is not None else {}))
        cols = [u[:, j] for j in range(n)]
        for e, j in enumerate(safety.robots):
            cols[j] = x[3 * e:3 * e + 3]
        u = ca.horzcat(*cols)
        extra = [ok, solve, ch, h]
    u = saturate(u, ca.DM(np.repeat(team.limits.a_max[None, :], 3, axis=0)))  # (25)
    p1, v1, mid = double_integrator(p, v, u, dt)  # (26)
    outs = ca.cse([p1, v1, mid[:2, :]] + extra)  # common subexpressions of the candidates
    split = []
    if qp is not None and use_safety:
        qp.bind([p, v, cps, wb])
        split = list(qp.inputs)
    return ca.Function("uav_physics_step", [p, v, cps, wb] + split, outs)


def build_uav_period(team: Team, m: int, n_sub: int, dt: float, horizon: float,
                     safety: SafetyFilter | None = None,
                     heat: ca.Function | None = None,
                     monitor: Monitor | None = None,
                     step: ca.Function | None = None) -> ca.Function:
    """One whole control period of a team of UAVs as one function.

    :func:`build_uav_step` at the instants ``k dt`` of the reference curves, k = 0 ..
    ``n_sub - 1``, as a loop (``casadi.Function.mapaccum`` of one physics step with its
    true distances and the safety layer's counters: the graph, its build and its C do not
    grow with ``n_sub``), then the heats with :func:`build_heat_integrator`: the same
    operations as :meth:`World.step` performs step by step.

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
        the period calls it in place of :func:`build_uav_step` (an MX step: conditional
        calls inside it stay conditional).
    """
    n = team.n
    use_safety = safety is not None and safety.n_var > 0
    if step is None:
        step = build_uav_step(team, dt, safety if use_safety else None)
    if heat is None:
        heat = build_heat_integrator(m, n, n_sub, dt)
    body, n_acc = _physics_step_body(step, n, monitor, safety if use_safety else None)
    z = ca.MX.sym("z", m + 18 * n + 9 * m)
    xi0 = z[:m]
    P = ca.reshape(z[m:m + 3 * n], 3, n)
    V = ca.reshape(z[m + 3 * n:m + 6 * n], 3, n)
    CP = z[m + 6 * n:m + 18 * n]
    tail = z[m + 18 * n:]
    W = np.hstack(reference_weights(n_sub, dt, horizon))  # (n_sub, 12)
    # the accumulators start where one step's value leaves them unchanged: fmin with +inf,
    # sums from 0, the product from 1 (so the loop's result is the unrolled one's)
    acc0 = ca.DM(np.concatenate([a for _, a in n_acc]))
    x0 = ca.vertcat(ca.vec(P), ca.vec(V), CP, acc0)
    loop = body.mapaccum("uav_physics_steps", n_sub)
    xs, planar = loop(x0, ca.DM(W.T))
    x_end = xs[:, -1]
    P_end, V_end = x_end[:3 * n], x_end[3 * n:6 * n]
    acc = x_end[18 * n:]
    xi_cost = heat(ca.vertcat(xi0, ca.vec(ca.horzcat(P[:2, :], planar)), tail))
    out = [xi_cost, P_end, V_end]
    o = 0
    for name, a in n_acc:
        v = acc[o:o + a.size]
        o += a.size
        out.append(ca.mmin(v) if name == "d_min" else v)
    return ca.Function("uav_period", [z], [ca.vertcat(*out)])


def _physics_step_body(step: ca.Function, n: int, monitor: Monitor | None,
                       safety: SafetyFilter | None) -> tuple[ca.Function, list]:
    """One physics step for :func:`build_uav_period`'s loop: ``(x, w) -> (x_next,
    planar)`` with ``x = [p (3 n), v (3 n), control points (12 n), accumulators]`` and
    ``planar`` the (2, 2 n) planar positions at the middle and end of the step; the
    accumulators (names and start values) in the period's output order."""
    sym = ca.MX if step.is_a("MXFunction") else ca.SX
    acc: list[tuple[str, np.ndarray]] = []
    for kd in (monitor.kinds if monitor is not None else ()):
        acc += [("d_min", np.full(monitor.sizes[kd], np.inf)), ("sum", np.zeros(1))]
    if safety is not None:
        n_e = len(safety.robots)
        acc += [("prod", np.ones(1)), ("sum", np.zeros(1)), ("sum", np.zeros(n_e)),
                ("fmin", np.full(safety.n_cbf, np.inf))]
    n_a = int(sum(a.size for _, a in acc))
    x = sym.sym("x", 18 * n + n_a)
    w = sym.sym("w", 12)
    P, V = ca.reshape(x[:3 * n], 3, n), ca.reshape(x[3 * n:6 * n], 3, n)
    CP = ca.reshape(x[6 * n:18 * n], 12, n)
    extra = [sym.sym(f"q{i}", step.sparsity_in(i)) for i in range(4, step.n_in())]
    r = step(P, V, CP, w, *extra)  # extra: a split step's parts of the QP (period_kernel)
    P1, V1 = r[0], r[1]
    new = []
    if monitor is not None:
        for kd, d in monitor.symbolic(P1).items():
            new += [d, ca.sum1(monitor.violated(kd, d))]
    if safety is not None:
        new += [r[3], r[4], r[5], r[6]]
    parts, o = [], 18 * n
    for (name, a), v in zip(acc, new):
        prev = x[o:o + a.size]
        o += a.size
        if name in ("d_min", "fmin"):
            parts.append(ca.fmin(prev, v))
        elif name == "sum":
            parts.append(prev + v)
        else:
            parts.append(prev * v)
    x1 = ca.vertcat(ca.vec(P1), ca.vec(V1), x[6 * n:18 * n], *parts)
    return ca.Function("uav_physics_step_acc", [x, w] + extra,
                       [x1, ca.horzcat(r[2], P1[:2, :])]), acc


def reference_weights(n_sub: int, dt: float, horizon: float) -> tuple[F, F, F]:
    """Bernstein weights of ``p^d``, ``p_dot^d``, ``p_ddot^d`` (1) at the physics steps'
    instants ``k dt``, k = 0 .. n_sub - 1, each (n_sub, 4): ``p^d(k dt) = W0[k] @ C``."""
    ts = np.arange(n_sub) * dt / horizon
    return bezier.bernstein(ts), bezier.basis_d1(ts) / horizon, bezier.basis_d2(ts) / horizon**2
