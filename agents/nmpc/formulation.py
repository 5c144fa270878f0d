"""The NLP (7)-(21) of one problem structure: variables, parameters, costs, constraints.

Each equation of the paper is built by one function below, named after what it is, with
its number in a comment; :func:`formulate` assembles them into a :class:`Formulation`,
symbolic (CasADi SX) and free of any solver choice. ``docs/nmpc.md`` derives the
formulation as implemented.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier
from heatmon_env.heat import rk4_heats_casadi

from .structure import ProblemStructure

__all__ = ["COST_TERMS", "SLACK_L1", "SLACK_L2", "Formulation", "control_points", "formulate",
           "parameter_layout"]

F = NDArray[np.float64]

#: L1 and L2 weights of the single slack that softens every inequality constraint.
SLACK_L1 = 1.0e4
SLACK_L2 = 1.0e4
#: Names of the cost terms reported per solve, in the order of the cost function.
COST_TERMS = ("heat", "J_v", "J_u", "J_r", "J_z", "slack")


@dataclass(eq=False)
class Formulation:
    """The symbolic NLP ``min f(x, p) s.t. lbg <= g(x, p) <= ubg, lbx <= x <= ubx``.

    ``x`` holds the free control-point coordinates and, last, the slack ``s``. ``terms``
    are the cost terms :data:`COST_TERMS` (``f`` is their sum); ``residuals`` give the
    same cost as ``f = ||residuals||^2 + SLACK_L1 s``, for a Gauss-Newton Hessian.
    ``others_basis`` and ``previous_basis`` are the Bernstein matrices that turn the
    others' and the own previous control points into parameters. ``stage_xy`` is the own
    planar position on the RK4 stage grid ``(2 N_f + 1, 2)`` and ``others`` the others'
    ``(2, (2 N_f + 1) N_others)`` (column ``q N_others + r``), the inputs of the heat
    prediction, from which :mod:`~agents.nmpc.derivatives` builds its sweep.

    The symbolic heat prediction (the unrolled RK4 over ``N_f`` steps, most of the
    formulation's construction time) is built on the first read of ``f``, ``terms`` or
    ``residuals``: the compiled sweep needs only ``rest_terms`` (the cost terms after the
    heat) and the prediction's inputs.
    """

    x: ca.SX
    p: ca.SX
    g: ca.SX
    rest_terms: ca.SX
    lbx: F
    ubx: F
    lbg: F
    ubg: F
    slices: dict[str, slice]
    n_p: int
    others_basis: F
    previous_basis: F
    stage_xy: ca.SX | None = None
    others: ca.SX | None = None
    #: ``() -> (heat cost, its residuals)``, called once, on the first read of the cost
    heat: Callable[[], tuple[ca.SX, ca.SX]] | None = field(default=None, repr=False)
    #: the residuals after the heat's, in the order of ``residuals``
    rest_residuals: tuple[ca.SX, ...] = field(default=(), repr=False)
    _cost: tuple[ca.SX, ca.SX, ca.SX] | None = field(default=None, init=False, repr=False)

    def _full_cost(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        if self._cost is None:
            if self.heat is None:
                raise ValueError("Formulation: no heat prediction to build the cost from")
            heat, r_heat = self.heat()
            terms = ca.vertcat(heat, self.rest_terms)  # COST_TERMS
            self._cost = (ca.sum1(terms), terms, ca.vertcat(r_heat, *self.rest_residuals))
        return self._cost

    @property
    def f(self) -> ca.SX:
        """The cost, the sum of ``terms``."""
        return self._full_cost()[0]

    @property
    def terms(self) -> ca.SX:
        """The cost terms :data:`COST_TERMS`."""
        return self._full_cost()[1]

    @property
    def residuals(self) -> ca.SX:
        """``f = ||residuals||^2 + SLACK_L1 s``."""
        return self._full_cost()[2]


def parameter_layout(st: ProblemStructure) -> tuple[dict[str, slice], int]:
    """Slices of the parameter vector by name, and its length."""
    n_stage = 2 * st.n_f + 1
    sizes = [("p0", st.d), ("v0", st.d), ("a0", st.d), ("theta0", 1), ("xi0", st.m),
             ("poi", 2 * st.m), ("gains", 6 * st.m), ("h", st.m),
             ("others", 2 * n_stage * st.n_others), ("prev", st.d * st.n_f)]
    out, o = {}, 0
    for name, n in sizes:
        out[name] = slice(o, o + n)
        o += n
    return out, o


def _continuity_weights(st: ProblemStructure) -> F:
    """``W`` with ``c_k = W[k, 0] p0 + W[k, 1] v0 + W[k, 2] a0`` for the fixed points.

    (18)-(20) are linear in the state, so evaluating ``bezier.continuity_points`` on the
    unit vectors gives their coefficients: the symbolic and the numeric control points
    come from that one function.
    """
    e = np.eye(3)
    return bezier.continuity_points(e[0], e[1], st.horizon, e[2] if st.acc_continuity else None)


def control_points(st: ProblemStructure, slices: dict[str, slice], x: F, p: F) -> F:
    """The four control points ``(4, d)`` of decision vector ``x`` under parameters ``p``."""
    a0 = p[slices["a0"]] if st.acc_continuity else None
    fixed = bezier.continuity_points(p[slices["p0"]], p[slices["v0"]], st.horizon, a0)
    free = np.reshape(x[: st.n_free], (len(st.free_rows), st.d))
    return np.vstack([fixed, free])


class _SoftConstraints:
    """Inequality rows softened by the one slack ``s``: ``lo - s <= expr <= hi + s``."""

    def __init__(self, slack: ca.SX) -> None:
        self.slack = slack
        self.rows: list[ca.SX] = []
        self.lbg: list[float] = []
        self.ubg: list[float] = []

    def upper(self, expr: ca.SX, hi: float) -> None:
        expr = ca.vec(expr)
        self.rows.append(expr - self.slack)
        self.lbg.extend([-np.inf] * expr.numel())
        self.ubg.extend([hi] * expr.numel())

    def box(self, expr: ca.SX, lo: float, hi: float) -> None:
        self.upper(expr, hi)
        expr = ca.vec(expr)
        self.rows.append(expr + self.slack)
        self.lbg.extend([lo] * expr.numel())
        self.ubg.extend([np.inf] * expr.numel())


# ----------------------------------------------------------------- reference and prediction
def _reference(st: ProblemStructure, cp: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """p^d, its velocity and acceleration (1) on the RK4 stage grid ``tau_q = q dt / 2``."""
    s = np.arange(2 * st.n_f + 1) * st.dt / 2.0 / st.horizon
    pos = ca.mtimes(ca.DM(bezier.bernstein(s)), cp)
    vel = ca.mtimes(ca.DM(bezier.basis_d1(s) / st.horizon), cp)
    acc = ca.mtimes(ca.DM(bezier.basis_d2(s) / st.horizon**2), cp)
    return pos, vel, acc


def _ugv_heading(st: ProblemStructure, vel: ca.SX, theta0: ca.SX) -> ca.SX:
    """Heading at ``t_1 .. t_Nf``: RK4 of ``theta' = (u_2 cos - u_1 sin) / b`` (29)-(30)."""
    b, dt = st.gains[2], st.dt

    def rate(th: ca.SX, q: int) -> ca.SX:
        return (vel[q, 1] * ca.cos(th) - vel[q, 0] * ca.sin(th)) / b

    theta, out = theta0, []
    for k in range(st.n_f):
        q = 2 * k
        k1 = rate(theta, q)
        k2 = rate(theta + 0.5 * dt * k1, q + 1)
        k3 = rate(theta + 0.5 * dt * k2, q + 1)
        k4 = rate(theta + dt * k3, q + 2)
        theta = theta + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(theta)
    return ca.vertcat(*out)


def _ugv_inputs(st: ProblemStructure, vel_k: ca.SX, theta: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Linear and angular velocity ``v_k, omega_k`` from ``u = pdot^d`` (30)."""
    u1, u2 = vel_k[:, 0], vel_k[:, 1]
    v_lin = u1 * ca.cos(theta) + u2 * ca.sin(theta)
    omega = (u2 * ca.cos(theta) - u1 * ca.sin(theta)) / st.gains[2]
    return v_lin, omega


def _heat_prediction(st: ProblemStructure, par: Callable[[str], ca.SX], pos: ca.SX,
                     others: ca.SX | None) -> list[ca.SX]:
    """``xi_1 .. xi_Nf``: RK4 of (4)-(6), (36) from ``xi(0)`` (14), nearest-robot rule."""
    m, no = st.m, st.n_others
    poi = ca.reshape(par("poi"), 2, m)
    g = ca.reshape(par("gains"), 6, m)

    def l2_at(q: int) -> ca.SX:
        """(m, N) squared l_ij: own predicted position first, then the others' curves."""
        d_own = poi - ca.repmat(pos[q, 0:2].T, 1, m)
        cols = [ca.sum1(d_own * d_own).T]
        for r in range(no):
            dr = poi - ca.repmat(others[:, q * no + r], 1, m)
            cols.append(ca.sum1(dr * dr).T)
        return ca.horzcat(*cols)

    return rk4_heats_casadi(par("xi0"), l2_at, st.n_f, st.dt, [g[i, :].T for i in range(6)])


# ----------------------------------------------------------------- constraints
def _uav_motion_limits(c: _SoftConstraints, st: ProblemStructure, vel_k: ca.SX,
                       acc: ca.SX) -> None:
    a_max, v_xy_max, v_z_max = st.limits
    c.box(vel_k[:, 0:2], -v_xy_max, v_xy_max)  # (10)
    c.box(vel_k[:, 2], -v_z_max, v_z_max)
    # (11): u_k = pddot^d(t_k) is affine in t, so its extremes over the grid are at t_1
    # and t_Nf: two samples are exactly the sampled constraint
    c.box(acc[[2, 2 * st.n_f], :], -a_max, a_max)


def _ugv_motion_limits(c: _SoftConstraints, st: ProblemStructure, v_lin: ca.SX,
                       omega: ca.SX) -> None:
    v_max, omega_max = st.limits
    c.box(v_lin, -v_max, v_max)  # (10)-(11)
    c.box(omega, -omega_max, omega_max)


def _area(c: _SoftConstraints, st: ProblemStructure, pos_k: ca.SX) -> None:
    for axis in range(st.d):  # (9): predicted tracked point inside the area
        c.box(pos_k[:, axis], 0.0, st.area[axis])


def _buffered_halfspaces(c: _SoftConstraints, st: ProblemStructure, pos_k: ca.SX, p0: ca.SX,
                         others: ca.SX) -> None:
    """(21): ``(p_k - (p_r + p_0)/2)^T p_ri + r_s ||p_ri|| <= 0``, p_ri = p_r - p_0."""
    dims = 2 if (st.planar_halfspace or not st.uav) else 3
    no, rows = st.n_others, []
    for r in range(no):
        for k, q in enumerate(range(2, 2 * st.n_f + 1, 2)):
            pr = others[:, q * no + r]
            if dims == 3:  # others' z is not shared in the plane: use own start z
                pr = ca.vertcat(pr, p0[2])
            pi0 = p0[0:dims]
            p_ri = pr - pi0  # SPEC decision 5
            nrm = ca.sqrt(ca.sumsqr(p_ri) + 1e-12)
            rows.append(ca.dot(pos_k[k, 0:dims].T - (pr + pi0) / 2, p_ri) + st.r_s * nrm)
    c.upper(ca.vertcat(*rows), 0.0)


# ----------------------------------------------------------------- cost terms
# each returns (value, residual): value = ||residual||^2, except the slack's L1 part


def _heat_cost(xis: list[ca.SX], h: ca.SX) -> tuple[ca.SX, ca.SX]:
    value = ca.SX(0)
    for xk in xis:
        value = value + ca.sum1(h * xk**2)  # sum_k ||xi_k||_H^2, (7)
    return value, ca.vertcat(*[ca.sqrt(h) * xk for xk in xis])


def _velocity_cost(st: ProblemStructure, vel_k: ca.SX) -> tuple[ca.SX, ca.SX]:
    return st.k_v * ca.sumsqr(vel_k), np.sqrt(st.k_v) * ca.vec(vel_k)  # J_v (15)


def _uav_input_cost(st: ProblemStructure, acc_u: ca.SX) -> tuple[ca.SX, ca.SX | None]:
    if st.k_u <= 0:
        return ca.SX(0), None
    return st.k_u * ca.sumsqr(acc_u), np.sqrt(st.k_u) * ca.vec(acc_u)  # J_u (16), R = I


def _ugv_input_cost(st: ProblemStructure, v_lin: ca.SX, omega: ca.SX) -> tuple[ca.SX, ca.SX]:
    value = st.k_u * ca.sumsqr(v_lin) + st.k_omega * ca.sumsqr(omega)  # J_u (31)
    return value, ca.vertcat(np.sqrt(st.k_u) * v_lin, np.sqrt(st.k_omega) * omega)


def _reference_cost(st: ProblemStructure, pos_k: ca.SX, prev: ca.SX) -> tuple[ca.SX, ca.SX | None]:
    if st.k_r <= 0:
        return ca.SX(0), None
    return st.k_r * ca.sumsqr(pos_k - prev), np.sqrt(st.k_r) * ca.vec(pos_k - prev)  # J_r (17)


def _height_cost(st: ProblemStructure, z_k: ca.SX) -> tuple[ca.SX, ca.SX]:
    return st.k_z * ca.sumsqr(z_k - st.z_d), np.sqrt(st.k_z) * (z_k - st.z_d)  # J_z (28)


def _slack_penalty(slack: ca.SX) -> tuple[ca.SX, ca.SX]:
    return SLACK_L1 * slack + SLACK_L2 * slack**2, np.sqrt(SLACK_L2) * slack


# ----------------------------------------------------------------- assembly
def formulate(st: ProblemStructure) -> Formulation:
    """The NLP of one problem structure (see the module doc and ``docs/nmpc.md``)."""
    d, n_f = st.d, st.n_f
    slices, n_p = parameter_layout(st)
    p = ca.SX.sym("p", n_p)

    def par(name: str) -> ca.SX:
        return p[slices[name]]

    x = ca.SX.sym("x", st.n_free + 1)
    slack = x[st.n_free]
    # the fixed points are eliminated (18)-(20); the free ones are the decision variables
    state = (par("p0"), par("v0"), par("a0"))
    fixed = [sum(float(w) * s for w, s in zip(row, state) if w != 0.0)
             for row in _continuity_weights(st)]
    free = [x[i * d:(i + 1) * d] for i in range(len(st.free_rows))]
    cp = ca.horzcat(*fixed, *free).T  # (4, d)

    # own closed loop. UAV (26)-(27): the tracking error obeys e'' = -K1 e - K2 e', an
    # autonomous linear system, and (18)-(19) make e(0) = e'(0) = 0, so the exact
    # prediction is p_k = p^d(t_k), v_k = pdot^d(t_k), u_k = pddot^d(t_k). UGV (29)-(30):
    # point P obeys pdot_P = u = pdot^d + k (p^d - p_P), again with zero initial error,
    # so p_P = p^d and u = pdot^d; the heading is integrated.
    pos, vel, acc = _reference(st, cp)
    steps = list(range(2, 2 * n_f + 1, 2))  # t_1 .. t_Nf on the stage grid
    pos_k, vel_k = pos[steps, :], vel[steps, :]
    others = ca.reshape(par("others"), 2, (2 * n_f + 1) * st.n_others) if st.n_others else None

    c = _SoftConstraints(slack)
    if st.uav:
        _uav_motion_limits(c, st, vel_k, acc)
        _area(c, st, pos_k)
        j_u, r_u = _uav_input_cost(st, acc[steps[:-1], :])  # k = 1 .. N_f - 1
        j_z, r_z = _height_cost(st, pos_k[:, 2])
    else:
        v_lin, omega = _ugv_inputs(st, vel_k, _ugv_heading(st, vel, par("theta0")))
        _ugv_motion_limits(c, st, v_lin, omega)
        _area(c, st, pos_k)
        j_u, r_u = _ugv_input_cost(st, v_lin, omega)
        j_z, r_z = ca.SX(0), None
    if st.buffered_halfspace and st.n_others:
        _buffered_halfspaces(c, st, pos_k, par("p0"), others)

    def heat() -> tuple[ca.SX, ca.SX]:
        return _heat_cost(_heat_prediction(st, par, pos, others), par("h"))

    j_v, r_v = _velocity_cost(st, vel_k)
    j_r, r_r = _reference_cost(st, pos_k, ca.reshape(par("prev"), d, n_f).T)
    j_s, r_s = _slack_penalty(slack)
    rest_terms = ca.vertcat(j_v, j_u, j_r, j_z, j_s)  # COST_TERMS after the heat
    residuals = tuple(r for r in (r_v, r_s, r_z, r_u, r_r) if r is not None)

    # (8): the free control points inside the area (hard bounds), slack >= 0
    hi = np.array(st.area[:d])
    lbx = np.r_[np.zeros(st.n_free), 0.0]
    ubx = np.r_[np.tile(hi, len(st.free_rows)), np.inf]
    tau = np.arange(2 * n_f + 1) * st.dt / 2.0
    return Formulation(
        x=x, p=p, g=ca.vertcat(*c.rows), rest_terms=rest_terms, heat=heat,
        rest_residuals=residuals, lbx=lbx, ubx=ubx, lbg=np.asarray(c.lbg),
        ubg=np.asarray(c.ubg), slices=slices, n_p=n_p,
        # the others' curves were issued one control period earlier
        others_basis=bezier.bernstein((tau + st.control_dt) / st.horizon),
        previous_basis=bezier.bernstein((tau[steps] + st.control_dt) / st.horizon),  # (17)
        stage_xy=pos[:, 0:2], others=others,
    )
