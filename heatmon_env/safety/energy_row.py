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
value (a union of safe sets), and the row is the one of the station that gives it; a
station's value is ``h`` where ``g >= 0`` and ``min(h, g)`` elsewhere, so that a station
whose gap is already negative is never chosen over one whose safe set holds the UAV.

Two more rows per UAV make that promise hold in a team (``docs/extensions.md``,
"Limits"): the *speed row* keeps the planar speed at most the cap of
:func:`heatmon_env.energy_limits.speed_cap`, inside the envelope, with the first-order
barrier ``h_s = cap^2 - ||Pi v||^2`` (:func:`speed_row`); and the UAV's boundary rows on
``z`` keep it in its own altitude layer (:attr:`EnergyRowParams.layers`), at least
``safety_distance`` from every other robot's, so that no robot can stand on its flight
home: the collision rows of two robots that layers keep apart are left out
(:meth:`EnergyRowParams.separated`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .. import energy_limits
from ..energy_limits import ALPHA_FRACTION, DELTA_FRACTION, SPEED_GAIN
from ..scenario import Scenario
from ..scenario_energy import energy_per_metre, uav_layers

__all__ = ["ALPHA_FRACTION", "EnergyRowParams", "energy_row", "speed_envelope", "speed_row"]

F = NDArray[np.float64]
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
    #: (N,) each robot's planar speed cap [m/s] (:func:`speed_row`; inf for a UGV)
    caps: F | None = None
    #: (N, 2) each robot's altitude layer [z_lo, z_hi] (NaN for a UGV)
    layers: F | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> EnergyRowParams | None:
        """None without an energy section or with its row switched off."""
        e = scenario.energy
        if e is None or not e.cbf:
            return None
        pr = cls(np.array([s.position for s in e.stations], float).reshape(-1, 2),
                 np.array([s.radius for s in e.stations], float), energy_per_metre(e),
                 float(e.uav_power.p_hover), float(e.uav_power.c_v), float(e.reserve),
                 float(e.gamma))
        lay = uav_layers(e, scenario.area, scenario.robots, scenario.safety_distance)
        pr.layers = np.array([x if x is not None else (np.nan, np.nan) for x in lay], float)
        pr.caps = np.array([energy_limits.speed_cap(r.v_xy_max, speed_envelope(r.a_max, pr))
                            if r.kind == "uav" else np.inf for r in scenario.robots])
        return pr

    def separated(self, j: int, k: int) -> bool:
        """Whether the altitude layers keep robots j and k apart: two UAVs (their layers are
        ``safety_distance + LAYER_CLEARANCE`` apart), or a UAV and a UGV (the layers start
        that high above the ground)."""
        lay = self.layers
        return lay is not None and not (np.isnan(lay[j, 0]) and np.isnan(lay[k, 0]))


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
    # the station's safe set is {g >= 0, h >= 0}: with g < 0 the value is negative too (a
    # UAV flying fast towards a station it cannot reach has h = g_dot > 0)
    return a, b, ca.if_else(g >= 0, h, ca.fmin(h, g))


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
        else:  # the union of safe sets: the station with the largest value (>= 0 inside)
            take = h > best[2]
            best = (ca.if_else(take, a, best[0]), ca.if_else(take, b, best[1]),
                    ca.fmax(h, best[2]))
    return best


def speed_row(v: ca.SX, cap: float, a_max: float) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The speed row of one UAV: its planar speed at most ``cap``.

    ``h_s = cap^2 - ||Pi v||^2`` with ``h_s_dot = -2 (Pi v)^T u >= -gamma_s h_s``, a
    first-order barrier (``gamma_s = SPEED_GAIN a_max / cap``): it lets the UAV accelerate
    freely below about 78 % of the cap and holds it below the cap. Returns ``(a, b, h)``
    with ``h = h_s / (2 cap)``, about ``cap - ||Pi v||`` [m/s] near the cap.
    """
    vxy = v[:2]
    hs = cap**2 - ca.dot(vxy, vxy)
    return ca.vertcat(2.0 * vxy, 0.0), SPEED_GAIN * a_max / cap * hs, hs / (2.0 * cap)


def speed_envelope(a_max: float, pr: EnergyRowParams) -> float:
    """The largest planar speed at which the energy row is feasible in the box everywhere
    outside every station (:func:`heatmon_env.energy_limits.speed_envelope`, for the
    station that gives the least)."""
    return min(energy_limits.speed_envelope(float(a_max), float(pr.e_m), float(pr.c_v),
                                            float(rad)) for rad in pr.radii)
