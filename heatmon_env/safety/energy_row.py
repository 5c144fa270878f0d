"""The energy row of the safety QP: keep enough energy to fly home to a station.

Derivation (``docs/extensions.md``, "Batteries and charging"). For a UAV with position
``p``, velocity ``v``, acceleration input ``u`` (the QP's variable) and energy ``E``
draining at ``P = p_hover + c_v ||v||^2``, and a station at ``s`` of radius ``R``:

* smoothed planar distance ``d~ = sqrt(||Pi p - s||^2 + delta^2)``, ``delta = R / 2``,
  ``n = (Pi p - s) / d~`` (``||n|| < 1``), and the distance beyond the station's edge
  ``d_s = d~ - sqrt(R^2 + delta^2)`` (0 on the edge, < 0 inside);
* the *energy gap* ``g = E - E_res - e_m d_s`` with ``e_m = (p_hover + c_v v_r^2) / v_r``
  the energy per metre flown home at ``v_r``: ``g >= 0`` outside the station means the
  battery holds the reserve plus the flight home;
* ``g_dot = -p_hover - c_v ||v||^2 - e_m n^T Pi v`` (in the drain mode; charging only
  raises ``E``), and ``g_ddot = -(2 c_v v + e_m [n; 0])^T u - e_m c`` with
  ``c = (||Pi v||^2 - (n^T Pi v)^2) / d~ >= 0``: ``g`` is a double integrator driven by u.

As the walls' barrier does for a distance, the braking-distance barrier of the gap,
``h = sqrt(2 alpha g) + g_dot``, is >= 0 iff the gap, "braked" at ``alpha``, stops
shrinking before it reaches 0. ``h_dot >= -kappa(h)`` is linear in u::

    (2 c_v v + e_m [n; 0])^T u <= kappa(h) + alpha g_dot / sqrt(2 alpha g) - e_m c

and since ``g_dot >= -sqrt(2 alpha g)`` wherever ``h >= 0``, the row is feasible inside
the box ``|u_k| <= a_max`` whenever ``a_max ||2 c_v v + e_m [n; 0]||_1 >= alpha + e_m c``;
with ``alpha = ALPHA_FRACTION a_max e_m`` that holds outside the station for every speed
up to :func:`speed_envelope`. With several stations the barrier is the largest
``h`` (a union of safe sets), and the row is the one of the station that gives it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..scenario import Scenario
from ..scenario_energy import DELTA_FRACTION, energy_per_metre

__all__ = ["ALPHA_FRACTION", "EnergyRowParams", "energy_row", "speed_envelope"]

F = NDArray[np.float64]
#: alpha of the energy gap's braking barrier, as a fraction of a_max e_m
ALPHA_FRACTION = 0.1
_EPS = 1e-12


@dataclass
class EnergyRowParams:
    """What the energy row needs of a scenario's ``energy`` section."""

    stations: F  #: (S, 2) centres
    radii: F  #: (S,)
    e_m: float  #: energy per metre of the flight home [J/m]
    p_hover: float
    c_v: float
    reserve: float
    gamma: float

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> EnergyRowParams | None:
        """None without an energy section or with its row switched off."""
        e = scenario.energy
        if e is None or not e.cbf:
            return None
        return cls(np.array([s.position for s in e.stations], float).reshape(-1, 2),
                   np.array([s.radius for s in e.stations], float), energy_per_metre(e),
                   float(e.uav_power.p_hover), float(e.uav_power.c_v), float(e.reserve),
                   float(e.gamma))


def _station_row(p: ca.SX, v: ca.SX, E: ca.SX, s: F, radius: float, pr: EnergyRowParams,
                 alpha: float, kappa: Callable) -> tuple[ca.SX, ca.SX, ca.SX]:
    delta = DELTA_FRACTION * radius
    r = p[:2] - ca.DM(s)
    dt_ = ca.sqrt(ca.dot(r, r) + delta**2)  # smoothed distance d~
    n = r / dt_
    vxy = v[:2]
    nv = ca.dot(n, vxy)
    d_s = dt_ - float(np.hypot(radius, delta))
    g = E - pr.reserve - pr.e_m * d_s  # energy gap
    g_dot = -pr.p_hover - pr.c_v * ca.dot(v, v) - pr.e_m * nv
    c = (ca.dot(vxy, vxy) - nv**2) / dt_
    q = ca.sqrt(2.0 * alpha * ca.fmax(g, 0.0))
    h = q + g_dot  # braking-distance barrier of the gap
    a = 2.0 * pr.c_v * v + pr.e_m * ca.vertcat(n, 0.0)
    b = kappa(h) + alpha * g_dot / ca.fmax(q, _EPS) - pr.e_m * c  # h_dot >= -kappa(h)
    return a, b, h


def energy_row(p: ca.SX, v: ca.SX, E: ca.SX, pr: EnergyRowParams, a_max: float,
               kappa: Callable) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The energy row ``a^T u <= b`` of one UAV and its barrier ``h`` (module docstring).

    Parameters
    ----------
    p, v : casadi.SX (3,)
        Position and velocity.
    E : casadi.SX
        Energy.
    pr : EnergyRowParams
    a_max : float
        The UAV's acceleration bound per axis (sets ``alpha``).
    kappa : callable
        The class-K function ``h -> kappa(h)``.
    """
    alpha = ALPHA_FRACTION * a_max * pr.e_m
    best = None
    for s, rad in zip(pr.stations, pr.radii):
        a, b, h = _station_row(p, v, E, s, float(rad), pr, alpha, kappa)
        if best is None:
            best = (a, b, h)
        else:  # the union of safe sets: the station with the largest h
            take = h > best[2]
            best = (ca.if_else(take, a, best[0]), ca.if_else(take, b, best[1]),
                    ca.fmax(h, best[2]))
    return best


def speed_envelope(a_max: float, pr: EnergyRowParams) -> float:
    """The largest speed ``s`` at which the energy row is feasible in the box everywhere
    outside every station: ``a_max (e_m rho - 2 c_v s) - e_m s^2 / d0 >= alpha`` with
    ``rho = R / sqrt(R^2 + delta^2)`` (the least ``||n||`` outside) and ``d0 =
    sqrt(R^2 + delta^2)`` (the least ``d~`` outside), for the smallest station."""
    rad = float(np.min(pr.radii))
    d0 = float(np.hypot(rad, DELTA_FRACTION * rad))
    rho = rad / d0
    alpha = ALPHA_FRACTION * a_max * pr.e_m
    # e_m / d0 s^2 + 2 a_max c_v s - (a_max e_m rho - alpha) = 0
    A, B, C = pr.e_m / d0, 2.0 * a_max * pr.c_v, -(a_max * pr.e_m * rho - alpha)
    if C >= 0:
        return 0.0
    return float((-B + np.sqrt(B * B - 4 * A * C)) / (2 * A))
