"""The ``energy:`` section of a scenario: batteries, their drain, charging stations.

A scenario without this section has no batteries (every robot flies for ever, the
paper's setting) and the environment's observations keep their layout. With it, every
robot carries a battery (:mod:`heatmon_env.energy` integrates it):

* UAV drain ``P = p_hover + c_v ||v||^2`` (hover plus a speed-squared term);
* UGV drain ``P = p_idle + c_v ||v||`` (standing still costs ``p_idle``);
* a robot whose tracked point is within a station's ``radius`` (planar) and whose speed
  is at most ``charge_speed`` charges at ``charge_rate`` (drain suspended), capped at
  ``capacity``;
* a robot whose energy reaches 0 leaves the team.

With ``cbf: true`` the safety layer of every safety-enabled UAV gets one energy row
(:mod:`heatmon_env.safety.energy_row`) that keeps ``E >= reserve + e_per_m d`` outside the
stations, with ``e_per_m = (p_hover + c_v v_r^2) / v_r`` the energy per metre of the
flight home at ``return_speed`` ``v_r``. Layout::

    energy:
      capacity: 60.0          # full battery [J]
      initial: 60.0           # start level, scalar or one per robot, 0 < initial <= capacity
      reserve: 3.0            # kept on arrival at a station [J]
      uav_power: {p_hover: 1.0, c_v: 0.5}
      ugv_power: {p_idle: 0.2, c_v: 0.5}
      charge_rate: 6.0        # [J/s]
      charge_speed: 0.15      # [m/s]
      return_speed: 0.5       # v_r [m/s]
      cbf: true
      gamma: 1.0              # class-K gain of the energy row (cubic)
      handover: {low: 0.35, full: 0.95}   # the policies' charging rule (fractions)
      stations: [{position: [x, y], radius: r}]
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from .scenario_parts import NonNegative, Positive, PositiveOrList, Vec, _Strict

__all__ = ["DELTA_FRACTION", "Energy", "Handover", "Station", "UAVDrain", "UGVDrain",
           "check_energy", "energy_per_metre"]

#: the station distance is smoothed as sqrt(d^2 + delta^2), delta = DELTA_FRACTION * radius
DELTA_FRACTION = 0.5


class UAVDrain(_Strict):
    """UAV power ``P = p_hover + c_v ||v||^2`` [W]: ``p_hover > 0``, ``c_v >= 0``."""

    p_hover: Positive = 1.0
    c_v: NonNegative = 0.5


class UGVDrain(_Strict):
    """UGV power ``P = p_idle + c_v ||v||`` [W]: ``p_idle >= 0``, ``c_v >= 0``."""

    p_idle: NonNegative = 0.2
    c_v: NonNegative = 0.5


class Station(_Strict):
    """A charging station: planar ``position`` ``[x, y]`` inside the area, ``radius`` > 0."""

    position: Vec
    radius: Positive = 0.4

    @field_validator("position")
    @classmethod
    def _position(cls, v: Vec) -> Vec:
        if len(v) != 2:
            raise ValueError(f"must be [x, y], got {v}")
        return v


class Handover(_Strict):
    """The policies' charging rule: a robot whose energy falls below ``low * capacity``
    flies to its nearest station and stays until ``full * capacity``; ``0 <= low < full
    <= 1``. ``enabled: false`` leaves the return to the energy row alone."""

    enabled: bool = True
    low: NonNegative = 0.35
    full: Positive = 0.95


class Energy(_Strict):
    """Batteries and charging stations (see the module docstring for the layout).

    ``capacity, charge_rate, charge_speed, return_speed, gamma > 0``; ``reserve >= 0``;
    ``initial`` in ``(0, capacity]``; at least one station, each inside the area.
    """

    capacity: Positive = 60.0
    initial: PositiveOrList = 60.0
    reserve: NonNegative = 3.0
    uav_power: UAVDrain = UAVDrain()
    ugv_power: UGVDrain = UGVDrain()
    charge_rate: Positive = 6.0
    charge_speed: Positive = 0.15
    return_speed: Positive = 0.5
    cbf: bool = True
    gamma: Positive = 1.0
    handover: Handover = Handover()
    stations: list[Station] = Field(min_length=1)


def energy_per_metre(e: Energy) -> float:
    """``e_per_m = (p_hover + c_v v_r^2) / v_r``: a UAV's energy per metre at ``v_r``."""
    d = e.uav_power
    return (d.p_hover + d.c_v * e.return_speed**2) / e.return_speed


def check_energy(e: Energy | None, area, robots) -> None:
    """Cross-field checks of the energy section (one-line ``ValueError`` naming the field).

    Stations inside the area; ``initial`` scalar or one per robot, each ``<= capacity``;
    ``reserve < capacity``; with the energy row, ``reserve`` above the energy the row lets
    a UAV spend inside a station (``e_per_m (sqrt(r^2 + delta^2) - delta)``) so that no
    robot can run out on a station's disc, and ``return_speed`` at most every UAV's
    ``v_xy_max``.
    """
    if e is None:
        return
    for i, s in enumerate(e.stations):
        x, y = s.position
        if not (0.0 <= x <= area.lx and 0.0 <= y <= area.ly):
            raise ValueError(f"energy.stations.{i}.position: must lie inside the area"
                             f" [0, {area.lx}] x [0, {area.ly}] (got {s.position})")
    init = e.initial if isinstance(e.initial, list) else [e.initial]
    if isinstance(e.initial, list) and len(init) != len(robots):
        raise ValueError(f"energy.initial: must be a number or one per robot ({len(robots)}),"
                         f" got {len(init)} values")
    for v in init:
        if v > e.capacity:
            raise ValueError(f"energy.initial: must be in (0, capacity {e.capacity}] (got {v})")
    h = e.handover
    if not h.full <= 1.0:
        raise ValueError(f"energy.handover.full: must be in (0, 1] (got {h.full})")
    if not h.low < h.full:
        raise ValueError(f"energy.handover.low: must be in [0, full {h.full}) (got {h.low})")
    if not e.reserve < e.capacity:
        raise ValueError(f"energy.reserve: must be in [0, capacity {e.capacity}) (got {e.reserve})")
    if e.cbf:
        em = energy_per_metre(e)
        for i, s in enumerate(e.stations):
            need = em * (math.hypot(s.radius, DELTA_FRACTION * s.radius)
                         - DELTA_FRACTION * s.radius)
            if not e.reserve > need:
                raise ValueError(
                    f"energy.reserve: must be > {need:.4g} (e_per_m times the smoothed radius of"
                    f" station {i}) with the energy row on (got {e.reserve})")
        for j, r in enumerate(robots):
            if r.kind == "uav" and e.return_speed > r.v_xy_max:
                raise ValueError(f"energy.return_speed: must be <= robots.{j}.v_xy_max"
                                 f" {r.v_xy_max} (got {e.return_speed})")
