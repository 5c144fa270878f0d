"""The barrier rows of the safety QP: one table for every solver.

Each row ``a_r^T x <= b_r`` involves one safety-enabled robot's variables only. A UAV's
variables are its 3 acceleration components; a UGV's are the body-frame components
``(v, b omega)`` of its point-P velocity, whose box is exactly the saturation of (30)
(so the applied velocity of P is the QP's: ``p_dot_P = R(theta) x``). The equations
below write rows in the world frame; :meth:`BarrierRows.expressions` turns a UGV's
into its body frame. The exact solver (:mod:`.exact_qp`) uses the expressions, the
OSQP fallback (:mod:`.osqp_qp`) their values.

Barriers (``SafetyConfig`` chooses; ``docs/model.md`` has the guarantees):

* collision, ``collision_model: relative`` (default): the braking-distance barrier of
  Wang, Ames and Egerstedt (IEEE T-RO 2017) on the relative state of a pair,
  ``h = sqrt(2 (alpha_i + alpha_j) (||dp|| - D)) + dp^T dv / ||dp||``, with
  ``h_dot >= -kappa(h)`` split between the two robots in proportion to
  ``alpha_i / (alpha_i + alpha_j)`` (:func:`braking_row`); a UAV-UGV pair has its
  own barrier (:func:`mixed_collision_rows`), a UGV pair the first-order one
  (:func:`point_collision_row`). A robot that does not take its share (no safety
  layer, collision rows off, or the paper's rows) is treated as moving at its measured
  velocity with zero acceleration, and the other robot takes the whole constraint.
* collision, ``collision_model: paper``: (23) from the other robot's current position
  only, ``h = ||p_i - p_j||^2 - D^2`` with (33)-(34) and ``collision_sharing``
  (:func:`paper_collision_row`). Unsafe when the others move: two robots flying
  together close to a few millimetres.
* boundary (24): ``braking`` (:func:`braking_wall_row`) or ``hocbf``
  (:func:`boundary_row`, ``h = p_k - lo_k``, ``hi_k - p_k``); no-fly zones (32):
  ``hocbf`` (:func:`no_fly_row`, ``h = ||Pi p - o||^2 - d^2``) or ``braking``
  (:func:`braking_row` against the zone's centre with ``D = d``).
* a UGV's point P is a single integrator: first-order rows ``h_dot >= -gamma_1 h``.
* energy (``energy:`` section with ``cbf: true``, UAVs): the braking-distance barrier of
  the energy gap to the nearest station and the planar speed cap (:mod:`.energy_row`);
  with it every UAV's boundary rows on ``z`` bound its own altitude layer, and the
  collision rows of two robots the layers keep apart are left out.

Every equation takes the physics step ``dt`` over which its input is held and applies the
sampled-data margins of :mod:`.sampled` (``dt = 0``: the continuous-time row).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robots import Team
from ..scenario import Scenario
from .energy_row import EnergyRowParams, energy_row, speed_row
from .layout import KEYS, TableLayout
from .sampled import EPS as _EPS
from .sampled import (
    _fmax,
    _symbolic,
    arc_margin,
    held_braking_class_k,
    held_class_k,
    held_gain,
    slack_floor,
)

__all__ = ["KEYS", "BarrierRows", "Row", "boundary_row", "braking_row", "braking_wall_row",
           "class_k", "mixed_collision_rows", "no_fly_row", "paper_collision_row",
           "point_collision_row"]

F = NDArray[np.float64]
Idx = NDArray[np.int64]
Row = tuple[str, int, int]  #: (kind, robot, other robot / axis / zone); kind col, lo, hi, nfz


# The row equations take CasADi expressions (vectors (3, 1)) or numpy arrays whose axis 0
# is the component and whose trailing axes are anything (rows, copies of a scenario:
# :mod:`heatmon_env.vector`); these helpers (and .sampled's) dispatch on the argument.
def _dot(a, b):
    if _symbolic(a, b):
        return ca.dot(a, b)
    out = a[0] * b[0]
    for i in range(1, len(a)):  # component by component, as ca.dot sums
        out = out + a[i] * b[i]
    return out


def _sqrt(x):
    return ca.sqrt(x) if _symbolic(x) else np.sqrt(x)


# ---------------------------------------------------------------------- the equations
def class_k(h: ca.SX, gamma: float, cubic: bool) -> ca.SX:
    """The outer class-K function: ``gamma h^3`` ((34), Wang et al.) or ``gamma h``."""
    return gamma * h**3 if cubic else gamma * h


def paper_collision_row(p: ca.SX, v: ca.SX, p_other: ca.SX, d_safe: float, g1: float,
                        g2: float, rho: float, cubic: bool, uav: bool,
                        dt: float = 0.0) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Robot-robot avoidance (23) against the other robot's current position only.

    ``h = ||p - p_other||^2 - D^2``; ``h_dot`` is known only through this robot's part
    ``2 (p - p_other)^T v``, scaled by ``rho`` (``collision_sharing``: 2 assumes the other
    closes in as fast, 1 that it is static). Returns ``(a, b, h)``: the row's coefficients
    of the robot's input (3 for a UAV, 2 for a UGV), its right-hand side, the barrier.
    """
    d = p - p_other
    h = _dot(d, d) - d_safe**2  # (23)
    g1 = held_gain(g1, dt)
    if uav:
        hd = 2.0 * _dot(d, v)
        h1 = rho * hd + g1 * h  # (33) with h_dot ~ rho * own part
        k = held_class_k(class_k(h1, g2, cubic), h1, dt, 2.0)
        return -2.0 * d, 2.0 * _dot(v, v) + g1 * hd + k / rho, h  # (34)
    return -2.0 * d[:2], g1 / rho * h, h


def braking_row(dp: ca.SX, dv: ca.SX, alpha: float, share: float, d_safe: float,
                gamma: float, cubic: bool, dt: float = 0.0) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Braking-distance barrier of a double integrator (Wang, Ames, Egerstedt 2017).

    ``h = sqrt(2 alpha (||dp|| - D)) + dp^T dv / ||dp||`` is >= 0 iff the pair, braking
    together at ``alpha`` (the sum of what each robot can brake), stops before
    ``||dp|| = D``. ``h_dot >= -kappa(h)``, times ``||dp||``, is linear in the relative
    acceleration ``da``::

        -dp^T da <= kappa(h) ||dp|| - (dv^T dp)^2 / ||dp||^2 + ||dv||^2
                    + alpha dv^T dp / sqrt(2 alpha (||dp|| - D))

    and this robot takes ``share`` of it: ``-dp^T u <= share * rhs``. With ``dp`` and
    ``dv`` of the robot against a zone's centre (``dv = v``), it is the zone's barrier.
    Held over ``dt`` (:mod:`.sampled`): ``kappa`` capped at ``h / (dt (3 + alpha dt / q))``,
    and the last term's q floored at ``alpha dt`` while the pair separates.

    Returns
    -------
    a, b, h
        Coefficients of this robot's acceleration (``-dp``), right-hand side, barrier.
    """
    dist = _fmax(_sqrt(_dot(dp, dp)), _EPS)
    s = _dot(dp, dv)
    q = _sqrt(2.0 * alpha * _fmax(dist - d_safe, 0.0))
    h = q + s / dist  # braking-distance barrier (Wang et al.)
    k = held_braking_class_k(class_k(h, gamma, cubic), h, q, alpha, dt)
    rhs = (k * dist - s**2 / dist**2 + _dot(dv, dv)
           + alpha * s / slack_floor(q, s, alpha, dt))  # h_dot >= -kappa(h), times ||dp||
    return -dp, share * rhs, h


def braking_wall_row(p_k: ca.SX, v_k: ca.SX, upper: bool, bound: float, alpha: float,
                     gamma: float, cubic: bool, dt: float = 0.0) -> tuple[float, ca.SX, ca.SX]:
    """Boundary (24) as a braking-distance barrier: the 1-D case of :func:`braking_row`.

    With ``g = p_k - bound`` (lower) or ``bound - p_k`` (upper) and ``w`` the velocity away
    from the wall, ``h = sqrt(2 alpha g) + w``; ``h_dot >= -kappa(h)`` reads
    ``-sign u_k <= alpha w / sqrt(2 alpha g) + kappa(h)``, held over ``dt`` as
    :func:`braking_row`. Returns ``(a, b, h)`` with ``a`` the coefficient of input
    component k.
    """
    sign = -1.0 if upper else 1.0
    g = sign * (p_k - bound)
    w = sign * v_k
    q = _sqrt(2.0 * alpha * _fmax(g, 0.0))
    h = q + w
    k = held_braking_class_k(class_k(h, gamma, cubic), h, q, alpha, dt)
    return -sign, alpha * w / slack_floor(q, w, alpha, dt) + k, h


def mixed_collision_rows(dp: ca.SX, v_a: ca.SX, w_hat: ca.SX, alpha: float, share: float,
                         d_safe: float, gamma: float, cubic: bool,
                         dt: float = 0.0) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """A UAV a (double integrator) and a UGV g (point P, velocity input): one barrier.

    The UGV stops at once, so only the UAV's braking counts:
    ``h = sqrt(2 alpha_a (||dp|| - D)) + n^T v_a`` with ``dp = p_a - p_g``, ``n = dp/||dp||``.
    Its derivative is linear in both inputs, ``h_dot = c^T (v_a - w_g) + n^T u_a`` with
    ``c = alpha_a n / q + (I - n n^T) v_a / ||dp||``, and ``h_dot >= -kappa(h)`` splits into

    * UAV: ``-n^T u_a <= c^T (v_a - w_hat) + share kappa(h)``,
    * UGV: ``c^T w_g <= (1 - share) kappa(h)``,

    whose sum is the constraint (``w_hat = 0``). With an uncooperative UGV, ``share = 1``
    and ``w_hat`` its measured velocity. Returns ``(a_uav, b_uav, a_ugv, b_ugv, h)``.

    Held over ``dt`` as :func:`braking_row`; the floor of q applies to the UAV's row only
    (where ``n^T (v_a - w_hat) > 0``), whose slack it can only reduce, so that the two rows
    still sum to a condition at least as strict as ``h_dot >= -kappa(h)``.
    """
    dist = _fmax(_sqrt(_dot(dp, dp)), _EPS)
    n = dp / dist
    q = _sqrt(2.0 * alpha * _fmax(dist - d_safe, 0.0))
    h = q + _dot(n, v_a)
    tangential = (v_a - n * _dot(n, v_a)) / dist
    c = alpha * n / _fmax(q, _EPS) + tangential
    rel = v_a - w_hat
    c_uav = alpha * n / slack_floor(q, _dot(n, rel), alpha, dt) + tangential
    k = held_braking_class_k(class_k(h, gamma, cubic), h, q, alpha, dt)
    return -n, _dot(c_uav, rel) + share * k, c[:2], (1.0 - share) * k, h


def point_collision_row(dp: ca.SX, w_hat: ca.SX, share: float, d_safe: float, g1: float,
                        dt: float = 0.0) -> tuple[ca.SX, ca.SX, ca.SX]:
    """A UGV's point P (velocity input w) against another robot, first order.

    ``h = ||dp||^2 - D^2``, ``h_dot = 2 dp^T (w - w_other) >= -gamma_1 h``:
    ``-2 dp^T w <= share gamma_1 h - 2 dp^T w_hat`` (a cooperating UGV: ``share = 1/2``,
    ``w_hat = 0``; otherwise ``share = 1`` and ``w_hat`` the other's measured velocity).
    ``gamma_1`` is held over ``dt`` (:func:`.sampled.held_gain`).
    """
    h = _dot(dp, dp) - d_safe**2
    return -2.0 * dp[:2], share * held_gain(g1, dt) * h - 2.0 * _dot(dp, w_hat), h


def boundary_row(p_k: ca.SX, v_k: ca.SX, upper: bool, bound: float, g1: float, g2: float,
                 cubic: bool, uav: bool, dt: float = 0.0) -> tuple[float, ca.SX, ca.SX]:
    """Area boundary (24) on axis k: ``h = p_k - bound`` (lower) or ``bound - p_k`` (upper).

    UAV: (33)-(34); UGV: first order; held over ``dt`` (:mod:`.sampled`: ``gamma_1`` at
    most ``1 / (2 dt)``, the outer class-K term at most ``h_1 / (2 dt)``). Returns
    ``(a, b, h)`` with ``a`` the coefficient of the robot's input component k.
    """
    sign = -1.0 if upper else 1.0
    h = (bound - p_k) if upper else (p_k - bound)  # (24)
    g1 = held_gain(g1, dt)
    if uav:
        hd = sign * v_k
        h1 = hd + g1 * h  # (33)
        return -sign, g1 * hd + held_class_k(class_k(h1, g2, cubic), h1, dt, 2.0), h  # (34)
    return -sign, g1 * h, h


def no_fly_row(p: ca.SX, v: ca.SX, center: F, radius: float, g1: float, g2: float,
               cubic: bool, uav: bool, dt: float = 0.0) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Circular no-fly zone (32)-(34): ``h = ||Pi p - o||^2 - d^2``, held over ``dt`` as
    :func:`boundary_row`.

    Returns ``(a, b, h)`` with ``a`` the coefficients of the planar input components.
    """
    o = ca.DM(center) if _symbolic(p) else np.reshape(center, (2,) + (1,) * (np.ndim(p) - 1))
    d = p[:2] - o
    h = _dot(d, d) - float(radius) ** 2  # (32)
    g1 = held_gain(g1, dt)
    if uav:
        vxy = v[:2]
        hd = 2.0 * _dot(d, vxy)
        h1 = hd + g1 * h  # (33)
        k = held_class_k(class_k(h1, g2, cubic), h1, dt, 2.0)
        return -2.0 * d, 2.0 * _dot(vxy, vxy) + g1 * hd + k, h  # (34)
    return -2.0 * d, g1 * h, h


# ---------------------------------------------------------------------- the table
@dataclass
class BarrierRows(TableLayout):
    """Every barrier row of a scenario and the QP's variable layout.

    Build it with :meth:`from_scenario`. Rows are ordered robot by robot (enabled robots
    in scenario order): collisions with every other robot, then lower and upper
    boundaries per axis, then no-fly zones.
    """

    rows: list[Row]
    robots: Idx  #: safety-enabled robots, scenario order
    is_uav: NDArray[np.bool_]  #: (N,)
    dims: Idx  #: (N,) QP variables of each robot (UAV 3, UGV 2)
    var0: Idx  #: (N,) index of each enabled robot's first variable
    box: F  #: (n_var,) bound (25) of each variable
    d_safe: float
    g1: F  #: (N,) gamma_1 of each robot
    g2: F  #: (N,) gamma_2
    share: F  #: (N,) collision_sharing rho (paper collision rows)
    margins: F  #: (N,) boundary margins
    hi: F  #: (3,) upper corner of the area (the lower one is the origin)
    zones_o: F  #: (Z, 2) no-fly zone centres
    zones_d: F  #: (Z,) radii
    alpha: F  #: (N,) braking acceleration of each UAV (a_max; 0 for a UGV)
    relative: NDArray[np.bool_]  #: (N,) takes its share of the relative collision barriers
    braking_walls: NDArray[np.bool_]  #: (N,) boundary_model braking
    braking_zones: NDArray[np.bool_]  #: (N,) no_fly_model braking
    cubic: NDArray[np.bool_]  #: (N,) class_k cubic
    gamma_b: F  #: (N,) gamma_braking
    dt: float = 0.0  #: physics step over which each row's input is held (:mod:`.sampled`)
    arc: F | None = None  #: (N,) a UGV's arc margin [m/s] (:func:`.sampled.arc_margin`)
    energy: EnergyRowParams | None = None  #: the energy row's parameters (``en`` rows)

    @classmethod
    def from_scenario(cls, scenario: Scenario, team: Team) -> BarrierRows:
        """The rows of every safety-enabled robot's enabled barriers."""
        n = team.n
        cfg = [r.safety for r in scenario.robots]
        enabled = np.array([s.enabled for s in cfg])
        robots = np.flatnonzero(enabled)
        dims = np.where(team.is_uav, 3, 2)
        var0 = np.zeros(n, int)
        var0[robots] = np.concatenate([[0], np.cumsum(dims[robots])])[:-1]
        rows: list[Row] = []
        energy = EnergyRowParams.from_scenario(scenario)
        for j in robots:
            s = cfg[j]
            if s.collision:  # not against a robot the altitude layers keep apart
                rows += [("col", j, k) for k in range(n)
                         if k != j and not (energy is not None and energy.separated(j, k))]
            if s.boundary:
                axes = range(int(dims[j]))
                rows += [("lo", j, k) for k in axes] + [("hi", j, k) for k in axes]
            if s.no_fly:
                rows += [("nfz", j, z) for z in range(len(scenario.no_fly_zones))]
            if energy is not None and team.is_uav[j]:
                rows += [("en", j, 0), ("spd", j, 0)]
        bounds = team.input_bounds()
        box = np.concatenate([bounds[j, :dims[j]] for j in robots] + [np.zeros(0)])
        a = scenario.area
        zones = scenario.no_fly_zones

        def per_robot(f) -> F:
            return np.array([f(s) for s in cfg])

        return cls(
            rows=rows, robots=robots, is_uav=team.is_uav.copy(), dims=dims, var0=var0, box=box,
            d_safe=scenario.safety_distance,
            g1=per_robot(lambda s: s.gamma1), g2=per_robot(lambda s: s.gamma2),
            share=per_robot(lambda s: s.collision_sharing),
            margins=per_robot(lambda s: s.boundary_margin),
            hi=np.array([a.lx, a.ly, a.lz]),
            zones_o=np.array([z.center for z in zones], float).reshape(-1, 2),
            zones_d=np.array([z.radius for z in zones], float),
            alpha=np.where(team.is_uav, team.limits.a_max, 0.0),
            relative=enabled & per_robot(lambda s: s.collision and s.collision_model
                                         == "relative").astype(bool),
            braking_walls=per_robot(lambda s: s.boundary_model == "braking").astype(bool),
            braking_zones=per_robot(lambda s: s.no_fly_model == "braking").astype(bool),
            cubic=per_robot(lambda s: s.class_k == "cubic").astype(bool),
            gamma_b=per_robot(lambda s: s.gamma_braking), dt=float(scenario.physics_dt),
            arc=arc_margin(team, float(scenario.physics_dt)), energy=energy)

    def _row(self, kd: str, j: int, k: int, P: list, V: list,
             E: list | None = None) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Row ``(a, b, h)`` of robot j, ``a`` in the world frame (UAV 3, UGV 2 entries)."""
        uav = bool(self.is_uav[j])
        g1, g2, cubic = float(self.g1[j]), float(self.g2[j]), bool(self.cubic[j])
        gb, D, dt = float(self.gamma_b[j]), self.d_safe, self.dt
        if kd == "en":
            g = float(self.energy.gamma)
            return energy_row(P[j], V[j], E[j], self.energy, float(self.alpha[j]),
                              lambda h: class_k(h, g, cubic))
        if kd == "spd":
            return speed_row(V[j], float(self.energy.caps[j]), float(self.alpha[j]))
        if kd in ("lo", "hi"):
            upper, mg = kd == "hi", float(self.margins[j])
            bound = (float(self.hi[k]) - mg) if upper else mg
            if k == 2 and uav and self.energy is not None:  # the UAV's altitude layer
                bound = float(self.energy.layers[j, 1 if upper else 0])
            if uav and self.braking_walls[j]:
                a, b, h = braking_wall_row(P[j][k], V[j][k], upper, bound, float(self.alpha[j]),
                                           gb, cubic, dt)
            else:
                a, b, h = boundary_row(P[j][k], V[j][k], upper, bound, g1, g2, cubic, uav, dt)
            e = ca.DM.zeros(int(self.dims[j]))
            e[k] = 1.0
            return a * e, b, h
        if kd == "nfz":
            o, r = self.zones_o[k], float(self.zones_d[k])
            if uav and self.braking_zones[j]:
                a, b, h = braking_row(P[j][:2] - ca.DM(o), V[j][:2], float(self.alpha[j]), 1.0,
                                      r, gb, cubic, dt)
            else:
                a, b, h = no_fly_row(P[j], V[j], o, r, g1, g2, cubic, uav, dt)
            return (ca.vertcat(a, 0.0) if uav else a), b, h
        if not self.relative[j]:
            return paper_collision_row(P[j], V[j], P[k], D, g1, g2, float(self.share[j]), cubic,
                                       uav, dt)
        coop = bool(self.relative[k])
        w_hat = ca.DM.zeros(3) if coop else V[k]
        if uav and self.is_uav[k]:
            al = float(self.alpha[j] + (self.alpha[k] if coop else 0.0))
            return braking_row(P[j] - P[k], V[j] - V[k], al, float(self.alpha[j]) / al, D, gb,
                               cubic, dt)
        if uav:  # against a UGV
            a, b, _, _, h = mixed_collision_rows(P[j] - P[k], V[j], w_hat, float(self.alpha[j]),
                                                 0.5 if coop else 1.0, D, gb, cubic, dt)
            return a, b, h
        if self.is_uav[k] and coop:  # a UGV against a UAV that takes its share
            _, _, a, b, h = mixed_collision_rows(P[k] - P[j], V[k], ca.DM.zeros(3),
                                                 float(self.alpha[k]), 0.5, D,
                                                 float(self.gamma_b[k]), bool(self.cubic[k]), dt)
            return a, b, h
        return point_collision_row(P[j] - P[k], w_hat, 0.5 if coop else 1.0, D, g1, dt)

    def expressions(self, P: list[ca.SX], V: list[ca.SX], TH: list[ca.SX] | None = None,
                    E: list[ca.SX] | None = None) -> tuple[ca.SX, ca.SX, ca.SX]:
        """All rows ``A x <= b`` and barrier values ``h`` as expressions of the state.

        Parameters
        ----------
        P, V : list of casadi.SX
            Each robot's position and velocity (3,).
        TH : list of casadi.SX, optional
            Each robot's heading (needed when some UGV has a safety layer).
        E : list of casadi.SX, optional
            Each robot's energy (needed with energy rows).

        Returns
        -------
        A : casadi.SX, shape (n_cbf, n_var)
            Structurally sparse: each row touches one robot's variables.
        b, h : casadi.SX, shape (n_cbf,)
        """
        nv, nc = self.n_var, self.n_cbf
        A = ca.SX(nc, nv)
        b = ca.SX.zeros(nc)
        h = ca.SX.zeros(nc)
        for i, (kd, j, k) in enumerate(self.rows):
            a, b[i], h[i] = self._row(kd, j, k, P, V, E)
            if not self.is_uav[j]:  # P's arc over the step; world -> body frame: a^T R(theta) x
                b[i] -= float(self.arc[j]) * ca.norm_2(a)
                c, s = ca.cos(TH[j]), ca.sin(TH[j])
                a = ca.vertcat(c * a[0] + s * a[1], -s * a[0] + c * a[1])
            v0 = int(self.var0[j])
            if self._axis_row(kd, j):
                A[i, v0 + k] = a[k]
            elif kd == "nfz" and self.is_uav[j]:
                A[i, v0:v0 + 2] = a[:2].T
            else:
                A[i, v0:v0 + int(self.dims[j])] = a.T
        return A, b, h
