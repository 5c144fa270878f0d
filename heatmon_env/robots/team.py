"""The team: every robot's state and parameters in arrays, each kind's laws run by its plant.

Every robot has a *tracked point* whose planar position counts for heat and metrics:
the UAV's position, or the point P at distance ``b`` ahead of a UGV's wheel axis.
The team state is held in arrays over all N robots:

* ``p`` (N, 3): tracked point (UGV: ``z = 0``), ``v`` (N, 3): its velocity,
* ``theta`` (N,): UGV heading (0 for UAVs).

Per physics step the tracker turns the reference (``p^d``, ``p_dot^d``, ``p_ddot^d``)
into a nominal input ``u`` (N, 3); after the safety filter the plant integrates it over
``dt`` with the input held. What a kind does is its plant's (:mod:`heatmon_env.robots.plant`:
:mod:`~heatmon_env.robots.uav`, :mod:`~heatmon_env.robots.ugv`); the team groups the robots
by kind and calls each plant once per group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..scenario import Scenario
from .plant import Plant, plant
from .ugv import UGV

__all__ = ["Team"]

F = NDArray[np.float64]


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

    Attributes
    ----------
    kinds : list of str
        Each robot's kind.
    groups : list of (Plant, rows)
        The team's plants, each with the rows of its robots (a slice for a team of one
        kind).
    speed_box : ndarray, shape (N, 3)
        Per robot the bound of a velocity command ``(v_xy, v_xy, v_z)`` (the NMPC's box; a
        planar robot's ``v_z`` is 0).
    """

    def __init__(self, scenario: Scenario) -> None:
        robots = scenario.robots
        self.n = len(robots)
        self.names = [r.name for r in robots]
        self.kinds = [r.kind for r in robots]
        self.plants = [plant(k) for k in self.kinds]
        # kind masks, read by the safety layer's row tables
        self.is_uav = np.array([k == "uav" for k in self.kinds])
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
        for j, (r, pl) in enumerate(zip(robots, self.plants)):
            pl.load(self, j, r)
        self.speed_box = np.column_stack([self.v_xy_max, self.v_xy_max, self.v_z_max])
        self.groups: list[tuple[Plant, NDArray[np.int64] | slice]] = []
        for k in dict.fromkeys(self.kinds):
            rows = np.flatnonzero([kd == k for kd in self.kinds])
            self.groups.append((plant(k), slice(None) if rows.size == self.n else rows))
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
        for pl, g in self.groups:
            pl.start(self, g)

    def input_bounds(self) -> F:
        """Bound (25) of each safety-QP variable, (N, 3) (:meth:`Plant.input_box`)."""
        out = np.zeros((self.n, 3))
        for pl, g in self.groups:
            out[g] = pl.input_box(self, g)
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
        """Nominal inputs of the low-level trackers, (N, 3) (UAV (27), UGV (30))."""
        u = np.empty((self.n, 3))
        for pl, g in self.groups:
            pl.track(self, g, p_d, v_d, a_d, u)
        return u

    def brake(self) -> F:
        """The defined safe input of a failed safety QP: UAVs brake, UGVs stop."""
        u = np.empty((self.n, 3))
        for pl, g in self.groups:
            pl.brake(self, g, u)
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
        for pl, g in self.groups:
            pl.integrate(self, g, u, dt, mid)
        return mid

    def ugv_commands(self, u: F) -> tuple[F, F]:
        """Linear and angular velocity of each UGV from its point-P input, (30), saturated."""
        return UGV.commands(self, self.ugv, u)

    @property
    def symbolic(self) -> bool:
        """Whether every robot's plant has a symbolic form (the fused period can be built)."""
        return all(pl.symbolic is not None for pl, _ in self.groups)
