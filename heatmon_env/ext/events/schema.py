"""The ``events:`` section of a scenario: POIs added, moved and removed during an episode.

Re-exported by :mod:`heatmon_env.scenario`. Layout::

    events:
      max_pois: 6                  # M_max, POIs that may exist at once (default: M + adds)
      add:                         # POI ids M, M + 1, ... in this order
        - {t: 50.0, position: [1.8, 2.9], xi0: 8.0}
      remove:
        - {t: 100.0, poi: 3}       # id: 0 .. M - 1 the initial POIs, then the adds
      move:
        - {poi: 2, t: 30.0, path: [{t: 60.0, position: [0.6, 2.6]}, {t: 90.0, position: [1.9, 2.2]}]}

POI ``id``: the initial POIs are ``0 .. M - 1`` (their order in ``pois``), the POIs of
``add`` follow in list order. A ``move`` starts at ``t`` from where the POI is and runs
along straight segments through the ``path`` waypoints, reaching each at its time, then
stays at the last one; one move per POI. Times are seconds in ``[0, duration]`` and take
effect at the first control period boundary at or after them (:func:`event_step`).
Every add/remove/move is checked against the timeline: the POI exists (added before, not
removed yet), no POI is removed twice, positions lie in the area and outside the no-fly
zones and a path's segments keep out of them (unless a zone ``covers_pois``; with random
initial POIs a move's first segment is not checked), and ``max_pois`` is at least the
largest number of POIs existing at once (unset: ``M`` + the adds). Slots (the rows of the observation): slot ``i < M`` holds initial
POI ``i``; an added POI takes the lowest free slot at its step (a removal in the same step
frees its slot first). Per-POI heat gains given as lists have one value per slot
(``max_pois``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field, field_validator

from ...limits import MAX_POIS
from ...scenario_parts import Area, NoFlyZone, NonNegative, Real, Vec, _Strict

__all__ = ["AddPOI", "Events", "MovePOI", "RemovePOI", "Waypoint", "check_events", "event_step",
           "slot_plan"]


def _planar(v: Vec) -> Vec:
    if len(v) != 2:
        raise ValueError(f"must be [x, y], got {v}")
    return v


class AddPOI(_Strict):
    """A POI appearing at ``t`` at ``position`` ``[x, y]`` with heat ``xi0`` (finite)."""

    t: NonNegative
    position: Vec
    xi0: Real = 5.0

    @field_validator("position")
    @classmethod
    def _position(cls, v: Vec) -> Vec:
        return _planar(v)


class RemovePOI(_Strict):
    """POI ``poi`` (an id) disappearing at ``t``."""

    t: NonNegative
    poi: int = Field(ge=0)


class Waypoint(_Strict):
    """A point ``[x, y]`` of a move's path, reached at ``t``."""

    t: NonNegative
    position: Vec

    @field_validator("position")
    @classmethod
    def _position(cls, v: Vec) -> Vec:
        return _planar(v)


class MovePOI(_Strict):
    """POI ``poi`` leaving its place at ``t`` along straight segments through ``path``."""

    poi: int = Field(ge=0)
    t: NonNegative
    path: list[Waypoint] = Field(min_length=1)


class Events(_Strict):
    """POIs that come and go (see the module docstring); ``max_pois >= 1`` or unset."""

    max_pois: int | None = Field(default=None, ge=1, le=MAX_POIS,
                                 description="M_max (at most 1024); default M + adds")
    add: list[AddPOI] = Field(default_factory=list)
    remove: list[RemovePOI] = Field(default_factory=list)
    move: list[MovePOI] = Field(default_factory=list)


def event_step(t: float, control_dt: float) -> int:
    """The control step at which an event at ``t`` takes effect: ``ceil(t / control_dt)``.

    The first period boundary at or after ``t`` (a time within 1e-9 periods of a boundary
    is that boundary): from then on the POI is observed, integrated and paid for.
    """
    return math.ceil(t / control_dt - 1e-9)


def _lifetimes(ev: Events, m0: int, control_dt: float) -> tuple[list[int], list[int | None]]:
    """Step of appearance and of removal (None: never) of every POI id."""
    on = [0] * m0 + [event_step(a.t, control_dt) for a in ev.add]
    off: list[int | None] = [None] * len(on)
    for r in ev.remove:
        off[r.poi] = event_step(r.t, control_dt)
    return on, off


def slot_plan(ev: Events, m0: int, control_dt: float) -> tuple[list[int], int]:
    """The slot of every POI id and the most POIs that exist at once.

    Initial POI ``i`` holds slot ``i``; in step order, removals free their slots, then each
    add takes the lowest free slot (an add whose slot index would reach ``max_pois`` is
    reported by :func:`check_events`).
    """
    on, off = _lifetimes(ev, m0, control_dt)
    slots = list(range(m0)) + [-1] * len(ev.add)
    used = set(range(m0))
    peak = m0
    steps = sorted({s for s in on[m0:]} | {s for s in off if s is not None})
    for k in steps:
        for i, s in enumerate(off):
            if s == k and slots[i] in used:
                used.discard(slots[i])
        for i in range(m0, len(on)):
            if on[i] == k:
                free = 0
                while free in used:
                    free += 1
                slots[i] = free
                used.add(free)
        peak = max(peak, len(used))
    return slots, peak


def _inside(field: str, xy: Sequence[float], area: Area, zones: Sequence[NoFlyZone]) -> None:
    x, y = xy
    if not (0 <= x <= area.lx and 0 <= y <= area.ly):
        raise ValueError(f"{field}: must lie in the area [0, {area.lx}] x [0, {area.ly}],"
                         f" got [{x}, {y}]")
    for k, z in enumerate(zones):
        if not z.covers_pois and np.hypot(x - z.center[0], y - z.center[1]) < z.radius:
            raise ValueError(f"{field}: lies inside no_fly_zones.{k} (center {z.center},"
                             f" radius {z.radius}); set covers_pois: true to allow")


def _segment_clear(field: str, a: Sequence[float], b: Sequence[float],
                   zones: Sequence[NoFlyZone]) -> None:
    """The straight segment a -> b keeps out of every no-fly zone (unless it covers POIs)."""
    pa, pb = np.asarray(a, float), np.asarray(b, float)
    for k, z in enumerate(zones):
        o = np.asarray(z.center, float)
        d = pb - pa
        s = float(np.clip(np.dot(o - pa, d) / max(float(np.dot(d, d)), 1e-300), 0.0, 1.0))
        if not z.covers_pois and np.linalg.norm(pa + s * d - o) < z.radius:
            raise ValueError(f"{field}: the segment to it crosses no_fly_zones.{k} (center"
                             f" {z.center}, radius {z.radius}); set covers_pois: true to allow")


def check_events(ev: Events, m0: int, area: Area, zones: Sequence[NoFlyZone], duration: float,
                 control_dt: float, initial_xy: Sequence[Sequence[float]] | None = None) -> int:
    """Check the events against the timeline; return ``M_max`` (``max_pois`` or its default).

    ``start_xy`` are the POIs' known places (the initial ones when given explicitly, then
    the adds): a move's segments from there are checked against the no-fly zones too.

    Raises
    ------
    ValueError
        One line naming the field (``events.remove.0.poi``), the rule and the value.
    """
    n_ids = m0 + len(ev.add)
    start_xy = ([list(p) for p in initial_xy] if initial_xy is not None else [None] * m0) + [
        a.position for a in ev.add]
    ids = f"0 .. {n_ids - 1}: {m0} initial, then the {len(ev.add)} adds in order"
    for kind in ("add", "remove", "move"):
        for j, e in enumerate(getattr(ev, kind)):
            times = [e.t] + ([w.t for w in e.path] if kind == "move" else [])
            for q, t in enumerate(times):
                if t > duration + 1e-9:
                    f = f"events.{kind}.{j}." + ("t" if q == 0 else f"path.{q - 1}.t")
                    raise ValueError(f"{f}: must be in [0, duration = {duration:g}] (got {t})")
            if kind != "add" and e.poi >= n_ids:
                raise ValueError(f"events.{kind}.{j}.poi: no POI {e.poi} (the ids are {ids})")
    limit = float(np.finfo(np.float32).max) / 4  # the heats stay finite in float32
    for j, a in enumerate(ev.add):
        _inside(f"events.add.{j}.position", a.position, area, zones)
        if abs(a.xi0) >= limit:
            raise ValueError(f"events.add.{j}.xi0: must be within +-{limit:.3g} (the float32"
                             f" observations' range), got {a.xi0}")
    on, off = _lifetimes(ev, m0, control_dt)
    seen: set[int] = set()
    for j, r in enumerate(ev.remove):
        if r.poi in seen:
            raise ValueError(f"events.remove.{j}.poi: POI {r.poi} is removed twice")
        seen.add(r.poi)
        if event_step(r.t, control_dt) <= on[r.poi]:
            raise ValueError(f"events.remove.{j}.t: must be at least one control period after"
                             f" POI {r.poi} appears at t = {on[r.poi] * control_dt:g} (got {r.t})")
    moved: set[int] = set()
    for j, mv in enumerate(ev.move):
        if mv.poi in moved:
            raise ValueError(f"events.move.{j}.poi: POI {mv.poi} already moves; give all its"
                             " waypoints in one path")
        moved.add(mv.poi)
        k = event_step(mv.t, control_dt)
        if k < on[mv.poi] or (off[mv.poi] is not None and k >= off[mv.poi]):
            raise ValueError(f"events.move.{j}.t: POI {mv.poi} does not exist at t = {mv.t:g}")
        prev, here = mv.t, start_xy[mv.poi]
        for q, w in enumerate(mv.path):
            if not w.t > prev:
                raise ValueError(f"events.move.{j}.path.{q}.t: must be > {prev:g}, the time"
                                 f" before it (got {w.t})")
            prev = w.t
            field = f"events.move.{j}.path.{q}.position"
            _inside(field, w.position, area, zones)
            if here is not None:
                _segment_clear(field, here, w.position, zones)
            here = w.position
    _, peak = slot_plan(ev, m0, control_dt)
    if ev.max_pois is not None and ev.max_pois < peak:
        raise ValueError(f"events.max_pois: must be >= {peak}, the most POIs that exist at"
                         f" once (got {ev.max_pois})")
    return ev.max_pois if ev.max_pois is not None else n_ids


#: the section of the scenario (:mod:`heatmon_env.ext.registry`)
FIELD = (Events | None, Field(default=None, exclude_if=lambda e: e is None))


def check(scenario) -> None:
    """The events against the scenario's timeline, area, zones and initial POIs."""
    if scenario.events is not None:
        check_events(scenario.events, scenario.pois.count, scenario.area,
                     scenario.no_fly_zones, scenario.duration, scenario.control_dt,
                     scenario.pois.positions)
