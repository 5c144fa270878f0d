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
      handover: {low: 0.35, full: 0.95}   # the policies' charging rule, read by
                                          # agents.charging (the world passes it on)
      layers: auto            # or one altitude layer [z_lo, z_hi] per UAV (energy row on)
      stations: [{position: [x, y], radius: r}]

With the row on, every UAV also keeps its own altitude layer, at least
``safety_distance + LAYER_CLEARANCE`` from the others' (and that high above the ground
when the team has UGVs), so that no robot can stand between a UAV and its station, and its
planar speed is capped where the row stays feasible (:mod:`heatmon_env.energy_limits`;
``docs/extensions.md``, "Limits"). :func:`check_energy` refuses, in one line each, the
settings under which that promise could not be kept.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, field_validator

from .limits import (
    DELTA_FRACTION,
    LAYER_CLEARANCE,
    SPEED_CAP_FRACTION,
    altitude_layers,
    layer_thickness,
    radial_gap_rate,
    speed_cap,
    speed_envelope,
    start_energy,
)
from ...scenario_parts import NonNegative, Positive, PositiveOrList, Vec, _Strict

__all__ = ["DELTA_FRACTION", "Energy", "Station", "UAVDrain", "UGVDrain",
           "check_energy", "energy_per_metre", "layer_gap", "uav_layers"]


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


class Energy(_Strict):
    """Batteries and charging stations (see the module docstring for the layout).

    ``capacity, charge_rate, charge_speed, return_speed, gamma > 0``; ``reserve >= 0``;
    ``initial`` in ``(0, capacity]``; at least one station, each inside the area;
    ``layers`` ``auto`` or one ``[z_lo, z_hi]`` per UAV (scenario order).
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
    #: the policies' charging hand-over: passed through unread (``agents.charging``)
    handover: dict[str, Any] = Field(default_factory=dict)
    layers: Literal["auto"] | list[Vec] = "auto"
    stations: list[Station] = Field(min_length=1)

    @field_validator("layers")
    @classmethod
    def _layers(cls, v: str | list[Vec]) -> str | list[Vec]:
        for i, lay in enumerate(v if isinstance(v, list) else []):
            if len(lay) != 2 or not lay[0] <= lay[1]:
                raise ValueError(f"layer {i} must be [z_lo, z_hi] with z_lo <= z_hi, got {lay}")
        return v


def energy_per_metre(e: Energy) -> float:
    """``e_per_m = (p_hover + c_v v_r^2) / v_r``: a UAV's energy per metre at ``v_r``."""
    d = e.uav_power
    return (d.p_hover + d.c_v * e.return_speed**2) / e.return_speed


def layer_gap(safety_distance: float) -> float:
    """The least vertical distance between two UAVs' altitude layers [m]."""
    return safety_distance + LAYER_CLEARANCE


def uav_layers(e: Energy, area, robots, safety_distance: float) -> list[tuple[float, float] | None]:
    """Every robot's altitude layer ``(z_lo, z_hi)`` (None for a UGV), from ``e.layers``.

    ``auto``: the height between the walls (``lz`` less the UAVs' largest boundary margin
    at both ends; from ``layer_gap`` up when the team has UGVs, which drive at ``z = 0``) cut
    into equal layers ``layer_gap`` apart, the lowest to the UAV that starts lowest. Every
    layer is at least :func:`heatmon_env.energy_limits.layer_thickness` thick.
    Raises a one-line ``ValueError`` when they do not fit or a start lies outside its layer.
    """
    uav = [j for j, r in enumerate(robots) if r.kind == "uav"]
    gap = layer_gap(safety_distance)
    thick = [layer_thickness(robots[j].a_max, robots[j].safety.gamma_braking,
                             robots[j].safety.class_k == "cubic") for j in uav]
    margin = max((robots[j].safety.boundary_margin for j in uav), default=0.0)
    floor = max(margin, gap) if len(uav) < len(robots) else margin
    ceiling = area.lz - margin
    where = f"[{floor:g}, {ceiling:g}]" + (" (from layer_gap up: the team has UGVs)"
                                           if len(uav) < len(robots) else "")
    if e.layers == "auto":
        lays = altitude_layers([robots[j].start[2] for j in uav], floor, ceiling, gap,
                               max(thick, default=0.0))
        if isinstance(lays, str):
            raise ValueError(f"energy.layers: {lays}; with the energy row every UAV keeps its"
                             f" own altitude layer (lower safety_distance or add height)")
    else:
        lays = [tuple(x) for x in e.layers]
        if len(lays) != len(uav):
            raise ValueError(f"energy.layers: must be 'auto' or one [z_lo, z_hi] per UAV"
                             f" ({len(uav)}), got {len(lays)}")
        for i, (lo, hi) in enumerate(lays):
            if lo < floor - 1e-9 or hi > ceiling + 1e-9:
                raise ValueError(f"energy.layers.{i}: must lie in {where}, got [{lo:g}, {hi:g}]")
            if hi - lo < thick[i] - 1e-9:
                raise ValueError(f"energy.layers.{i}: must be at least {thick[i]:.3g} m thick"
                                 f" (its two braking walls at a_max {robots[uav[i]].a_max:g}),"
                                 f" got [{lo:g}, {hi:g}]")
        for i in range(len(lays)):
            for k in range(i):
                apart = max(lays[i][0], lays[k][0]) - min(lays[i][1], lays[k][1])
                if apart < gap - 1e-9:
                    raise ValueError(f"energy.layers.{i}: must be at least safety_distance +"
                                     f" {LAYER_CLEARANCE:g} = {gap:g} m from energy.layers.{k},"
                                     f" got {apart:.3g} m")
    out: list[tuple[float, float] | None] = [None] * len(robots)
    for i, j in enumerate(uav):
        lo, hi = lays[i]
        z = robots[j].start[2]
        if not lo - 1e-9 <= z <= hi + 1e-9:
            raise ValueError(f"robots.{j}.start: z must lie in its altitude layer [{lo:.4g},"
                             f" {hi:.4g}] (energy.layers {e.layers if e.layers == 'auto' else i}"
                             f" with the energy row), got {z:g}")
        out[j] = (float(lo), float(hi))
    return out


def check_energy(e: Energy | None, area, robots, safety_distance: float = 0.5,
                 zones=()) -> None:
    """Cross-field checks of the energy section (one-line ``ValueError`` naming the field).

    Stations inside the area; ``initial`` scalar or one per robot, each ``<= capacity``;
    ``reserve < capacity``; with the energy row, ``reserve`` above the energy the row lets
    a UAV spend inside a station (``e_per_m (sqrt(r^2 + delta^2) - delta)``) so that no
    robot can run out on a station's disc, ``return_speed`` at most every UAV's
    ``v_xy_max``, and the conditions of :func:`_check_barrier`.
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
        _check_barrier(e, area, robots, safety_distance, zones)


def _check_barrier(e: Energy, area, robots, safety_distance: float, zones) -> None:
    """What the energy row's promise needs (``docs/extensions.md``, "Limits"), per UAV:

    * its safety layer on, with the braking boundary barrier (its walls and its altitude
      layer are braking-distance rows), and no no-fly zone it avoids (a zone can stand on
      its straight flight home); the area at least
      :func:`heatmon_env.energy_limits.layer_thickness` wide between its walls;
    * every station's centre inside its walls (the flight home ends there);
    * its altitude layer (:func:`uav_layers`), containing its ``nmpc.z_d`` when set;
    * flying straight home at its speed cap (:mod:`heatmon_env.energy_limits`) gains
      energy gap at a station's edge (``g_dot > 0``): else a UAV at the cap, heading home
      with a small gap, would have to speed up;
    * its initial energy at least :func:`heatmon_env.energy_limits.start_energy` (it starts
      at rest inside the row's safe set).
    """
    em = energy_per_metre(e)
    d = e.uav_power
    st = [s.position for s in e.stations]
    radii = [s.radius for s in e.stations]
    init = e.initial if isinstance(e.initial, list) else [e.initial] * len(robots)
    for j, r in enumerate(robots):
        if r.kind != "uav":
            continue
        s = r.safety
        for field, ok, want in (("enabled", s.enabled, "true"), ("boundary", s.boundary, "true"),
                                ("boundary_model", s.boundary_model == "braking", "'braking'")):
            if not ok:
                raise ValueError(f"robots.{j}.safety.{field}: must be {want} with energy.cbf"
                                 f" (the braking boundary rows keep a UAV in its altitude layer"
                                 f" and the energy row works with them), got"
                                 f" {getattr(s, field)!r}")
        if s.no_fly and zones:
            raise ValueError(f"no_fly_zones: not supported with energy.cbf for UAVs that avoid"
                             f" them (robots.{j}): a zone can stand on a UAV's straight flight"
                             f" home; remove the zones, set safety.no_fly: false or energy.cbf:"
                             f" false")
        mg = s.boundary_margin
        need = layer_thickness(r.a_max, s.gamma_braking, s.class_k == "cubic")
        for side in ("lx", "ly"):
            if getattr(area, side) - 2 * mg < need - 1e-9:
                raise ValueError(f"area.{side}: must be at least {need + 2 * mg:.3g} m with"
                                 f" energy.cbf (robots.{j}'s two braking walls at a_max"
                                 f" {r.a_max:g}, and its margins), got {getattr(area, side):g}")
        for i, (x, y) in enumerate(st):
            if not (mg <= x <= area.lx - mg and mg <= y <= area.ly - mg):
                raise ValueError(f"energy.stations.{i}.position: must lie at least robots.{j}"
                                 f".safety.boundary_margin {mg:g} inside the area with"
                                 f" energy.cbf (a UAV flies home to its centre), got [{x}, {y}]")
    layers = uav_layers(e, area, robots, safety_distance)
    for j, r in enumerate(robots):
        if r.kind != "uav":
            continue
        lo, hi = layers[j]
        env = min(speed_envelope(r.a_max, em, d.c_v, rad) for rad in radii)
        cap = speed_cap(r.v_xy_max, env)
        if not radial_gap_rate(cap, em, d.p_hover, d.c_v) > 0:
            raise ValueError(
                f"robots.{j}.v_xy_max: its planar speed cap {cap:.3g} m/s (sqrt(2) v_xy_max,"
                f" at most {SPEED_CAP_FRACTION:g} x the energy row's envelope {env:.3g} m/s) must let a"
                f" UAV flying straight home gain energy gap at a station's edge"
                f" (p_hover + c_v s^2 < e_per_m s / sqrt(1.25)); raise v_xy_max, a_max or the"
                f" stations' radius, or lower energy.return_speed")
        need = start_energy(r.start, st, radii, e.reserve, em, d.p_hover, r.a_max)
        if init[j] < need - 1e-9:
            raise ValueError(
                f"energy.initial: robots.{j} ({r.name}) must start with at least {need:.4g} J"
                f" (reserve, the flight home from its start and the energy row's margin at"
                f" rest) with the energy row on, got {init[j]:g}")


#: the section of the scenario (:mod:`heatmon_env.ext.registry`): batteries
FIELD = (Energy | None, Field(default=None, exclude_if=lambda e: e is None))


def check(scenario) -> None:
    """:func:`check_energy` with the scenario's area, robots and zones."""
    check_energy(scenario.energy, scenario.area, scenario.robots, scenario.safety_distance,
                 scenario.no_fly_zones)
