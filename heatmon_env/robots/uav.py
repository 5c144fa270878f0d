"""The UAV: double integrator (26) with the tracking law (27), input bound (25).

Its equations are module functions that take numpy arrays or CasADi expressions alike:
:class:`UAV` and the fused periods (:mod:`heatmon_env.period`,
:mod:`heatmon_env.vector.batch`) call the same ones.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .plant import Plant, Rows, register_plant

__all__ = ["UAV", "double_integrator", "saturate", "uav_tracking_law"]

F = NDArray[np.float64]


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


@register_plant
class UAV(Plant):
    """Quadrotor (26)-(27): input the commanded acceleration, ``|u_k| <= a_max`` (25)."""

    kind = "uav"
    axes = 3
    symbolic = staticmethod(double_integrator)

    def load(self, team: Any, j: int, robot: Any) -> None:
        team.K1[j] = np.broadcast_to(np.asarray(robot.K1, float), (3,))
        team.K2[j] = np.broadcast_to(np.asarray(robot.K2, float), (3,))
        team.limits.a_max[j] = robot.a_max
        team.v_xy_max[j] = robot.v_xy_max
        team.v_z_max[j] = robot.v_z_max

    def start(self, team: Any, g: Rows) -> None:
        team.p[g] = team.start[g]

    def input_box(self, team: Any, g: Rows) -> F:
        return np.repeat(team.limits.a_max[g, None], 3, axis=1)

    def track(self, team: Any, g: Rows, p_d: F, v_d: F, a_d: F, u: F) -> None:
        u[g] = uav_tracking_law(team.p[g], team.v[g], p_d[g], v_d[g], a_d[g], team.K1[g],
                                team.K2[g])  # (27)

    def brake(self, team: Any, g: Rows, u: F) -> None:
        u[g] = saturate(-team.K2[g] * team.v[g], team.limits.a_max[g, None])

    def integrate(self, team: Any, g: Rows, u: F, dt: float, mid: F) -> None:
        ug = saturate(u[g], team.limits.a_max[g, None])  # (25)
        team.p[g], team.v[g], mid[g] = double_integrator(team.p[g], team.v[g], ug, dt)

    def velocity_bound(self, robot: Any, sides: F) -> F:
        # moving at v along an axis it needs v^2 / (2 a_max) to stop: faster than
        # sqrt(2 a_max L) it leaves the area (the tracker follows any reference)
        return np.sqrt(2.0 * robot.a_max * sides)
