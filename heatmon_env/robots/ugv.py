"""The UGV: unicycle (29) with the input/output linearisation about P (30).

The tracked point P lies ``b`` ahead of the wheel axis; its planar velocity is the input
(the safety QP's variables in the body frame: ``(v, b omega)``), saturated at ``v_max``,
``omega_max``; the plant is integrated on its exact arc.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .plant import Plant, Rows, register_plant

__all__ = ["UGV"]

F = NDArray[np.float64]


@register_plant
class UGV(Plant):
    """Differential-drive ground robot (29)-(30), moving in the plane (``z = 0``)."""

    kind = "ugv"
    axes = 2
    symbolic = None  # the numpy loop only

    def load(self, team: Any, j: int, robot: Any) -> None:
        team.k_ugv[j] = (robot.k1, robot.k2)
        team.b[j] = robot.b
        team.limits.v_max[j] = robot.v_max
        team.limits.omega_max[j] = robot.omega_max
        team.v_xy_max[j] = robot.v_max

    def start(self, team: Any, g: Rows) -> None:
        team.p[g, :2] = team.start[g, :2]
        team.theta[g] = team.start[g, 2]

    def input_box(self, team: Any, g: Rows) -> F:
        # the saturation of (30), inside which P moves at exactly the commanded velocity
        lim = team.limits
        return np.column_stack([lim.v_max[g], team.b[g] * lim.omega_max[g],
                                np.zeros(len(team.b[g]))])

    def track(self, team: Any, g: Rows, p_d: F, v_d: F, a_d: F, u: F) -> None:
        u[g, :2] = v_d[g, :2] + team.k_ugv[g] * (p_d[g, :2] - team.p[g, :2])  # (30)
        u[g, 2] = 0.0

    def brake(self, team: Any, g: Rows, u: F) -> None:
        u[g] = 0.0  # stop

    @staticmethod
    def commands(team: Any, g: Rows, u: F) -> tuple[F, F]:
        """Linear and angular velocity of UGVs ``g`` from their point-P input, (30),
        saturated."""
        lim = team.limits
        c, s = np.cos(team.theta[g]), np.sin(team.theta[g])
        u1, u2 = u[g, 0], u[g, 1]
        v = np.clip(u1 * c + u2 * s, -lim.v_max[g], lim.v_max[g])  # (30)
        w = (u2 * c - u1 * s) / team.b[g]  # (30)
        w = np.clip(w, -lim.omega_max[g], lim.omega_max[g])
        return v, w

    def integrate(self, team: Any, g: Rows, u: F, dt: float, mid: F) -> None:
        v, w = self.commands(team, g, u)
        b = team.b[g]
        th = team.theta[g]
        c0, s0 = np.cos(th), np.sin(th)
        wheel_x, wheel_y = team.p[g, 0] - b * c0, team.p[g, 1] - b * s0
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
        team.p[g, 0], team.p[g, 1], team.theta[g], c, s = advance(dt)
        team.v[g, 0] = v * c - b * w * s  # velocity of P
        team.v[g, 1] = v * s + b * w * c
        team.v[g, 2] = 0.0

    def velocity_bound(self, robot: Any, sides: F) -> F:
        # P moves at sqrt(v^2 + (b omega)^2) <= that of the limits (30), never in z
        s = float(np.hypot(robot.v_max, robot.b * robot.omega_max))
        return np.array([s, s, 0.0])
