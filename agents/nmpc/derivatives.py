"""Exact derivatives of the NLP as one forward sweep over the heat prediction.

The heat prediction (4)-(6), (36) is the only expensive part of the NLP, and it depends
on the decision vector only through ``y``, the planar coordinates of the free control
points (``c3_xy``, or ``c2_xy, c3_xy`` without (20)): the own planar position on the
stage grid is affine in ``y``. So each POI's heat, its gradient ``J = d xi / d y`` and
its Hessian ``H = d^2 xi / d y^2`` are propagated together through one RK4 step, built
once as an SX :class:`casadi.Function` from :func:`heatmon_env.heat.rk4_heats_casadi`
(the one source of the heat equations), and rolled over the ``N_f`` steps with
``mapaccum`` and over the ``M`` POIs with ``map``; the cost ``sum_k ||xi_k||_H^2`` of (7)
and its derivatives are accumulated on the way. The rest of the NLP (J_v, J_u, J_r, J_z,
the slack penalty, every constraint; for a UGV the heading RK4) is small and keeps
CasADi's own SX derivatives, added exactly.

The step is differentiated at ``delta = 0`` of the second-order expansion
``xi + J delta + delta^T H delta / 2`` (positions ``+ W delta``), which gives the exact
first and second derivatives of the next heat by the chain rule; the generated C holds
one step and loops, instead of the fully unrolled prediction (``docs/nmpc.md``).

:func:`nlp_functions` returns the functions both solvers take (``fg``, ``jac_fg``,
``hess_lag`` and Ipopt's ``grad_f``, ``jac_g``, ``hess_lag_triu``), the cost terms and
the candidate scorer; :mod:`~agents.nmpc.compiled` compiles them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier
from heatmon_env.heat import rk4_heats_casadi

from .formulation import Formulation
from .structure import ProblemStructure

__all__ = ["free_xy_index", "heat_step", "heat_sweep", "nlp_functions", "state_size"]

F = NDArray[np.float64]


def free_xy_index(st: ProblemStructure) -> NDArray[np.int64]:
    """Indices in ``x`` of ``y``, the planar coordinates of the free control points."""
    return np.array([r * st.d + a for r in range(len(st.free_rows)) for a in (0, 1)])


def state_size(order: int, ny: int) -> int:
    """Length of one POI's sweep state: heat, its derivatives, and the cost's."""
    per = 1 + (ny if order >= 1 else 0) + (ny * ny if order >= 2 else 0)
    return 2 * per


def _unpack(s: ca.SX, order: int, ny: int) -> list:
    """``[value, gradient, Hessian]`` (as many as ``order`` asks) of two blocks of ``s``."""
    out, o = [], 0
    for _ in range(2):
        block = [s[o]]
        o += 1
        if order >= 1:
            block.append(s[o:o + ny])
            o += ny
        if order >= 2:
            block.append(ca.reshape(s[o:o + ny * ny], ny, ny))
            o += ny * ny
        out.append(block)
    return out


def _pack(heat: list, cost: list) -> ca.SX:
    return ca.vertcat(*[ca.vec(e) for e in heat + cost])


def heat_step(st: ProblemStructure, order: int) -> ca.Function:
    """One RK4 step of one POI's heat with its derivatives w.r.t. ``y`` up to ``order``.

    ``(s, own[6], w[3 n_fr], oth[6 N_o], poi[2], gains[6], h) -> s_next``: ``s`` holds
    ``xi, J, vec(H)`` and the cost's ``c, g_c, vec(H_c)`` (:func:`state_size`); ``own``
    the own planar position at the step's start, middle and end (at the current ``y``),
    ``w`` the Bernstein weights of the free points there (``d own / d y``), ``oth`` the
    others' positions at the same instants, then the POI's centre, gains ``k_r, k_d,
    k_sigma, sigma_min, sigma_max, l_max`` and cost weight ``H_i``.
    """
    ny, nfr, no = 2 * len(st.free_rows), len(st.free_rows), st.n_others
    s = ca.SX.sym("s", state_size(order, ny))
    own, w = ca.SX.sym("own", 6), ca.SX.sym("w", 3 * nfr)
    oth = ca.SX.sym("oth", 6 * no)
    poi, gains, h = ca.SX.sym("poi", 2), ca.SX.sym("gains", 6), ca.SX.sym("h")
    (heat, cost) = _unpack(s, order, ny)
    delta = ca.SX.sym("delta", ny)
    xi = heat[0]
    if order >= 1:
        xi = xi + ca.dot(heat[1], delta)
    if order >= 2:
        xi = xi + 0.5 * ca.bilin(heat[2], delta, delta)

    def own_at(t: int) -> ca.SX:
        pos = own[2 * t:2 * t + 2]
        if order >= 1:
            for r in range(nfr):
                pos = pos + w[t * nfr + r] * delta[2 * r:2 * r + 2]
        return pos

    def l2_at(t: int) -> ca.SX:  # (1, N) squared l_ij: own first, then the others
        cols = [ca.sumsqr(poi - own_at(t))]
        for r in range(no):
            o = t * 2 * no + 2 * r
            cols.append(ca.sumsqr(poi - oth[o:o + 2]))
        return ca.horzcat(*cols)

    (nxt,) = rk4_heats_casadi(xi, l2_at, 1, st.dt, [gains[i] for i in range(6)])
    new_heat = [nxt]
    if order >= 1:
        new_heat.append(ca.gradient(nxt, delta))
    if order >= 2:
        new_heat.append(ca.hessian(nxt, delta)[0])
    zero = ca.SX.zeros(ny)
    new_heat = [ca.substitute(e, delta, zero) for e in new_heat]
    c = [cost[0] + h * new_heat[0] ** 2]  # sum_k ||xi_k||_H^2, (7)
    if order >= 1:
        c.append(cost[1] + 2 * h * new_heat[0] * new_heat[1])
    if order >= 2:
        jj = ca.mtimes(new_heat[1], new_heat[1].T)
        c.append(cost[2] + 2 * h * (jj + new_heat[0] * new_heat[2]))
    return ca.Function(f"nmpc_heat_step{order}", [s, own, w, oth, poi, gains, h],
                       [_pack(new_heat, c)], {"cse": True})


def _stage_weights(st: ProblemStructure) -> F:
    """``w`` of :func:`heat_step` for every step: ``(3 n_fr, N_f)``."""
    nfr = len(st.free_rows)
    b = bezier.bernstein(np.arange(2 * st.n_f + 1) * st.dt / 2.0 / st.horizon)
    out = np.zeros((3 * nfr, st.n_f))
    for k in range(st.n_f):
        for t in range(3):
            for r, row in enumerate(st.free_rows):
                out[t * nfr + r, k] = b[2 * k + t, row]
    return out


def heat_sweep(st: ProblemStructure, form: Formulation, order: int) -> ca.Function:
    """``(x, p) -> (c, g_c, H_c)``: the heat cost of (7) and its ``y``-derivatives.

    The :func:`heat_step` is mapped over the POIs and accumulated over the steps.
    """
    ny, no, m, n_f = 2 * len(st.free_rows), st.n_others, st.m, st.n_f
    x, p = form.x, form.p
    sl = form.slices
    xy = form.stage_xy
    own = ca.horzcat(*[ca.vec(xy[2 * k:2 * k + 3, :].T) for k in range(n_f)])  # (6, N_f)
    if no:
        oth = ca.horzcat(*[ca.vertcat(*[form.others[:, (2 * k + t) * no + r]
                                        for t in range(3) for r in range(no)])
                           for k in range(n_f)])  # (6 N_o, N_f)
    else:
        oth = ca.SX(0, n_f)
    geo = ca.Function("nmpc_heat_geometry", [x, p], [own, oth])
    xm, pm = ca.MX.sym("x", x.sparsity()), ca.MX.sym("p", p.sparsity())
    own_m, oth_m = geo(xm, pm)
    n_s = state_size(order, ny)
    s0 = ca.vertcat(ca.reshape(pm[sl["xi0"]], 1, m), ca.MX.zeros(n_s - 1, m))
    step = heat_step(st, order).map(m)  # the POIs of one step
    sweep = step.mapaccum(f"nmpc_heat_sweep{order}", n_f)
    w = ca.DM(_stage_weights(st))
    per_poi = [ca.reshape(pm[sl[k]], n, m) for k, n in (("poi", 2), ("gains", 6), ("h", 1))]
    rep = [ca.repmat(v, 1, n_f) for v in per_poi]
    states = sweep(s0, ca.kron(own_m, ca.DM.ones(1, m)), ca.kron(w, ca.DM.ones(1, m)),
                   ca.kron(oth_m, ca.DM.ones(1, m)), *rep)
    final = ca.sum2(states[:, (n_f - 1) * m:])
    cost = _unpack_mx(final[n_s // 2:], order, ny)
    return ca.Function(f"nmpc_heat{order}", [xm, pm], cost)


def _unpack_mx(v: ca.MX, order: int, ny: int) -> list:
    out, o = [v[0]], 1
    if order >= 1:
        out.append(v[o:o + ny])
        o += ny
    if order >= 2:
        out.append(ca.reshape(v[o:o + ny * ny], ny, ny))
    return out


def nlp_functions(st: ProblemStructure, form: Formulation) -> dict[str, ca.Function]:
    """The NLP's functions with the heat from the sweep, everything else from SX.

    Returns
    -------
    dict of casadi.Function
        ``fg: (x, p) -> (f, g)``, ``f`` and ``g`` alone (Ipopt evaluates them apart; ``g``
        holds no heat); ``jac_fg: (x, p) -> (f, grad_f, g, jac_g)``
        (``sqpmethod``); ``grad_f: (x, p) -> (f, grad_f)``, ``jac_g: (x, p) -> (g,
        jac_g)`` (Ipopt); ``hess_lag: (x, p, lam_f, lam_g) -> H`` (dense, ``sqpmethod``)
        and ``hess_lag_triu`` (its upper triangle, Ipopt); ``terms: (x, p) -> `` the cost
        terms; ``fg_map``: ``fg`` of :data:`~agents.nmpc.warm_start.N_CANDIDATES` points.
    """
    from .warm_start import N_CANDIDATES

    x, p, g = form.x, form.p, form.g
    n_x = x.numel()
    rest = ca.sum1(form.rest_terms)
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    sx = {
        "rest0": ca.Function("nmpc_rest0", [x, p], [rest, g]),
        "rest1": ca.Function("nmpc_rest1", [x, p],
                             [rest, ca.gradient(rest, x), g, ca.jacobian(g, x)]),
        "rest2": ca.Function("nmpc_rest2", [x, p, lam_f, lam_g],
                             [ca.hessian(lam_f * rest + ca.dot(lam_g, g), x)[0]]),
        "terms": ca.Function("nmpc_rest_terms", [x, p], [form.rest_terms]),
    }
    heat = {k: heat_sweep(st, form, k) for k in (0, 1, 2)}
    iy = free_xy_index(st)
    ny = iy.size
    proj = ca.DM(ca.Sparsity.triplet(n_x, ny, iy.tolist(), list(range(ny))), 1.0)  # x <- y

    xm, pm = ca.MX.sym("x", n_x), ca.MX.sym("p", p.numel())
    lfm, lgm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    c0 = heat[0](xm, pm)
    f_r, g_r = sx["rest0"](xm, pm)
    fg = ca.Function("nmpc_fg", [xm, pm], [c0 + f_r, g_r], ["x", "p"], ["f", "g"])
    f_only = ca.Function("nmpc_f", [xm, pm], [c0 + f_r], ["x", "p"], ["f"])
    g_only = ca.Function("nmpc_g", [xm, pm], [g_r], ["x", "p"], ["g"])  # no heat in g
    c1, gc1 = heat[1](xm, pm)
    f_r, gf_r, g_r, jg_r = sx["rest1"](xm, pm)
    f1, gf1 = c1 + f_r, ca.mtimes(proj, gc1) + gf_r
    jac_fg = ca.Function("nmpc_jac_fg", [xm, pm], [f1, ca.densify(gf1), g_r, jg_r],
                         ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])
    grad_f = ca.Function("nmpc_grad_f", [xm, pm], [f1, ca.densify(gf1)], ["x", "p"],
                         ["f", "grad_f_x"])
    jac_g = ca.Function("nmpc_jac_g", [xm, pm], [g_r, jg_r], ["x", "p"], ["g", "jac_g_x"])
    _c2, _g2, hc2 = heat[2](xm, pm)
    hess = lfm * ca.mtimes([proj, hc2, proj.T]) + sx["rest2"](xm, pm, lfm, lgm)
    names_in = ["x", "p", "lam_f", "lam_g"]
    hess_lag = ca.Function("nmpc_hess_lag", [xm, pm, lfm, lgm], [ca.densify(hess)], names_in,
                           ["hess_gamma_x_x"])
    hess_triu = ca.Function("nmpc_hess_lag_triu", [xm, pm, lfm, lgm], [ca.triu(hess)],
                            names_in, ["hess_gamma_x_x"])
    # everything at once from the one second-order sweep (the real-time iteration's)
    c2, gc2, hc2 = heat[2](xm, pm)
    f_r, gf_r, g_r, jg_r = sx["rest1"](xm, pm)
    hess_all = lfm * ca.mtimes([proj, hc2, proj.T]) + sx["rest2"](xm, pm, lfm, lgm)
    derivs = ca.Function("nmpc_derivs", [xm, pm, lfm, lgm],
                         [c2 + f_r, ca.densify(ca.mtimes(proj, gc2) + gf_r), g_r, jg_r,
                          ca.densify(hess_all)],
                         names_in, ["f", "grad_f_x", "g", "jac_g_x", "hess_gamma_x_x"])
    terms = ca.Function("nmpc_terms", [xm, pm], [ca.vertcat(c0, sx["terms"](xm, pm))])
    return {"fg": fg, "f": f_only, "g": g_only, "jac_fg": jac_fg, "grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag,
            "hess_lag_triu": hess_triu, "terms": terms, "derivs": derivs,
            "fg_map": fg.map("nmpc_fg_map", "serial", N_CANDIDATES, [1], [])}
