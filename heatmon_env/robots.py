"""Robot plants and their low-level trackers, Sec. IV of the paper, vectorised over a team.

Every robot has a *tracked point* whose planar position counts for heat and metrics:
the UAV's position, or the point P at distance ``b`` ahead of a UGV's wheel axis.
The team state is held in arrays over all N robots:

* ``p`` (N, 3): tracked point (UGV: ``z = 0``), ``v`` (N, 3): its velocity,
* ``theta`` (N,): UGV heading (0 for UAVs).

Per physics step the tracker turns the reference (``p^d``, ``p_dot^d``, ``p_ddot^d``)
into a nominal input ``u`` (N, 3): the UAV's commanded acceleration of (27), or the
UGV's point-P velocity ``(u_1, u_2, 0)`` of (30). After the safety filter the plant
integrates it exactly over ``dt`` with the input held: the double integrator (26)
with ``|u_k| <= a_max`` (25), or the unicycle (29) with ``v, omega`` from (30),
saturated at ``v_max``, ``omega_max``. The UAV's equations are module functions that
take numpy arrays or CasADi expressions alike: :class:`Team` and the fused period of
:func:`heatmon_env.period.build_uav_step` both call them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario

__all__ = ["BufferedFunction", "Team", "double_integrator", "saturate", "uav_tracking_law"]

F = NDArray[np.float64]


# The UAV's equations, written once for numpy arrays (:class:`Team`) and CasADi
# expressions (:func:`heatmon_env.period.build_uav_period`); any layout whose shapes agree.
def uav_tracking_law(p, v, p_d, v_d, a_d, K1, K2):
    """Commanded acceleration ``a^d = K_1 (p^d - p) + K_2 (p_dot^d - v) + p_ddot^d`` (27)."""
    return K1 * (p_d - p) + K2 * (v_d - v) + a_d  # (27)


def saturate(u, bound):
    """Each input component clipped to ``[-bound, bound]`` (25)."""
    if isinstance(u, (ca.SX, ca.MX)):
        return ca.fmin(ca.fmax(u, -bound), bound)
    return np.minimum(np.maximum(u, -bound), bound)


def double_integrator(p, v, u, dt: float):
    """The UAV plant ``p_dot = v, v_dot = u`` (26), exact over ``dt`` with ``u`` held.

    Returns
    -------
    p1, v1, mid
        Position and velocity after ``dt``, and the position at ``dt / 2``.
    """
    mid = p + 0.5 * dt * v + 0.125 * dt * dt * u
    p1 = p + (dt * v + 0.5 * dt * dt * u)  # (26)
    v1 = v + dt * u
    return p1, v1, mid


@dataclass
class _Limits:
    a_max: F  # (N,) UAV acceleration bound per axis
    v_max: F  # (N,) UGV linear speed bound
    omega_max: F  # (N,) UGV turn-rate bound


class Team:
    """State and kinematics of all robots of a scenario.

    Parameters
    ----------
    scenario : Scenario
        Robots are taken in the order of ``scenario.robots``.
    """

    def __init__(self, scenario: Scenario) -> None:
        robots = scenario.robots
        self.n = len(robots)
        self.names = [r.name for r in robots]
        self.is_uav = np.array([r.kind == "uav" for r in robots])
        self.uav = np.flatnonzero(self.is_uav)
        self.ugv = np.flatnonzero(~self.is_uav)
        self.K1 = np.zeros((self.n, 3))
        self.K2 = np.zeros((self.n, 3))
        self.k_ugv = np.zeros((self.n, 2))
        self.b = np.ones(self.n)
        self.limits = _Limits(np.full(self.n, np.inf), np.full(self.n, np.inf),
                              np.full(self.n, np.inf))
        self.v_xy_max = np.zeros(self.n)
        self.v_z_max = np.zeros(self.n)
        for j, r in enumerate(robots):
            if r.kind == "uav":
                self.K1[j] = np.broadcast_to(np.asarray(r.K1, float), (3,))
                self.K2[j] = np.broadcast_to(np.asarray(r.K2, float), (3,))
                self.limits.a_max[j] = r.a_max
                self.v_xy_max[j] = r.v_xy_max
                self.v_z_max[j] = r.v_z_max
            else:
                self.k_ugv[j] = (r.k1, r.k2)
                self.b[j] = r.b
                self.limits.v_max[j] = r.v_max
                self.limits.omega_max[j] = r.omega_max
                self.v_xy_max[j] = r.v_max
        self.start = np.array([r.start for r in robots], dtype=float)
        self.p = np.zeros((self.n, 3))
        self.v = np.zeros((self.n, 3))
        self.theta = np.zeros(self.n)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Put every robot at rest at its start (UGV start is ``[x_P, y_P, theta]``)."""
        self.p[:] = 0.0
        self.v[:] = 0.0
        self.theta[:] = 0.0
        self.p[self.uav] = self.start[self.uav]
        self.p[self.ugv, :2] = self.start[self.ugv, :2]
        self.theta[self.ugv] = self.start[self.ugv, 2]

    def input_bounds(self) -> F:
        """Bound (25) of each safety-QP variable, (N, 3): a UAV's ``a_max`` per axis; a UGV's
        body-frame point-P velocity ``(v, b omega)``: ``(v_max, b omega_max, 0)``, the
        saturation of (30), inside which P moves at exactly the commanded velocity."""
        out = np.repeat(self.limits.a_max[:, None], 3, axis=1)
        g = self.ugv
        out[g] = np.column_stack([self.limits.v_max[g], self.b[g] * self.limits.omega_max[g],
                                  np.zeros(g.size)])
        return out

    def to_body(self, u: F, j: int) -> F:
        """UGV j's planar world-frame point-P velocity in its body frame: ``R(theta)^T u``."""
        c, s = np.cos(self.theta[j]), np.sin(self.theta[j])
        return np.array([c * u[0] + s * u[1], -s * u[0] + c * u[1]])

    def to_world(self, x: F, j: int) -> F:
        """The inverse of :meth:`to_body`: ``R(theta) x``."""
        c, s = np.cos(self.theta[j]), np.sin(self.theta[j])
        return np.array([c * x[0] - s * x[1], s * x[0] + c * x[1]])

    # ------------------------------------------------------------------ tracker
    def track(self, p_d: F, v_d: F, a_d: F) -> F:
        """Nominal inputs of the low-level trackers, (N, 3).

        UAV: ``a^d = K_1 (p^d - p) + K_2 (p_dot^d - v) + p_ddot^d`` (27).
        UGV: ``u_k = p_dot^d_P,k + k_k (p^d_P,k - p_P,k)`` for k = x, y (30); ``u_z = 0``.
        """
        u = uav_tracking_law(self.p, self.v, p_d, v_d, a_d, self.K1, self.K2)  # (27)
        if self.ugv.size:
            g = self.ugv
            u[g, :2] = v_d[g, :2] + self.k_ugv[g] * (p_d[g, :2] - self.p[g, :2])  # (30)
            u[g, 2] = 0.0
        return u

    def brake(self) -> F:
        """The defined safe input of a failed safety QP: UAVs brake, UGVs stop."""
        u = saturate(-self.K2 * self.v, self.limits.a_max[:, None])
        u[self.ugv] = 0.0
        return u

    # ------------------------------------------------------------------ plant
    def integrate(self, u: F, dt: float) -> F:
        """Advance every robot by ``dt`` with input ``u`` held; return the midpoint positions.

        Returns
        -------
        ndarray, shape (N, 3)
            Tracked-point positions at ``dt / 2`` (for the heat integrator).
        """
        mid = np.empty_like(self.p)
        if self.uav.size:
            g = self.uav if self.ugv.size else slice(None)
            ug = saturate(u[g], self.limits.a_max[g, None])  # (25)
            self.p[g], self.v[g], mid[g] = double_integrator(self.p[g], self.v[g], ug, dt)
        if self.ugv.size:
            self._integrate_ugv(u, dt, mid)
        return mid

    def ugv_commands(self, u: F) -> tuple[F, F]:
        """Linear and angular velocity of each UGV from its point-P input, (30), saturated."""
        g = self.ugv
        c, s = np.cos(self.theta[g]), np.sin(self.theta[g])
        u1, u2 = u[g, 0], u[g, 1]
        v = np.clip(u1 * c + u2 * s, -self.limits.v_max[g], self.limits.v_max[g])  # (30)
        w = (u2 * c - u1 * s) / self.b[g]  # (30)
        w = np.clip(w, -self.limits.omega_max[g], self.limits.omega_max[g])
        return v, w

    def _integrate_ugv(self, u: F, dt: float, mid: F) -> None:
        g = self.ugv
        v, w = self.ugv_commands(u)
        b = self.b[g]
        th = self.theta[g]
        c0, s0 = np.cos(th), np.sin(th)
        wheel_x, wheel_y = self.p[g, 0] - b * c0, self.p[g, 1] - b * s0
        small = np.abs(w) < 1e-9
        ws = np.where(small, 1.0, w)

        def advance(h: float) -> tuple[F, F, F, F, F]:
            """Point P and heading after ``h`` on the exact arc of (29)."""
            th1 = th + w * h
            c1, s1 = np.cos(th1), np.sin(th1)
            dx = np.where(small, v * h * c0, v / ws * (s1 - s0))  # (29)
            dy = np.where(small, v * h * s0, -v / ws * (c1 - c0))
            return wheel_x + dx + b * c1, wheel_y + dy + b * s1, th1, c1, s1

        mid[g, 0], mid[g, 1], *_ = advance(0.5 * dt)
        mid[g, 2] = 0.0
        self.p[g, 0], self.p[g, 1], self.theta[g], c, s = advance(dt)
        self.v[g, 0] = v * c - b * w * s  # velocity of P
        self.v[g, 1] = v * s + b * w * c
        self.v[g, 2] = 0.0


class BufferedFunction:
    """A CasADi function evaluated in place on preallocated numpy buffers.

    ``Function.buffer()`` binds the inputs and outputs to numpy arrays once, so one
    evaluation costs the function's own instructions and well under a microsecond of
    call overhead (a plain ``f(x)`` call from Python costs tens of microseconds of
    argument conversion). Write the inputs into :attr:`args`, call, read :attr:`res`.
    The CasADi virtual machine evaluates it (the world's expanded period with the safety
    filter compiled at ``-O2`` measured 35 s of compile time for 2.2x less time per call;
    the batched env compiles a conditional variant of it,
    :mod:`heatmon_env.vector.compiled_period`).

    Parameters
    ----------
    f : casadi.Function
        Dense inputs and outputs.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._setup()

    def _setup(self) -> None:
        f = self.f
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._eval()

    def __getstate__(self) -> dict:
        return {"f": self.f, "args": [a.copy() for a in self.args]}

    def __setstate__(self, state: dict) -> None:
        self.f = state["f"]
        self._setup()
        for a, v in zip(self.args, state["args"]):
            a[:] = v


def _unpack(z: ca.SX, shapes: list[tuple[int, int]]) -> list[ca.SX]:
    out, off = [], 0
    for r, c in shapes:
        out.append(ca.reshape(z[off:off + r * c], r, c))
        off += r * c
    return out
