"""The escape by prioritisation of :mod:`agents.deadlock`: the per-robot monitor."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import DeadlockConfig
from .detector import StallDetector

__all__ = ["N_BOUNDARY", "DeadlockMonitor", "DeadlockStats", "monitor_for", "reach_distances"]

F = NDArray[np.float64]

#: Boundary points sampled per zone for the nearest reachable point (error < r (1 - cos
#: (pi / n)), 1e-5 m for a 1 m zone).
N_BOUNDARY = 720


def reach_distances(poi_xy: ArrayLike, centers: ArrayLike, radii: ArrayLike,
                    area_xy: Sequence[float] | None = None, n: int = N_BOUNDARY) -> F:
    """Distance from each POI to its nearest reachable point (0 outside every zone).

    Parameters
    ----------
    poi_xy : (M, 2) array
        POI centres mu_i.
    centers, radii : (Z, 2) and (Z,) arrays
        The circular no-fly zones ``||Pi p - o|| >= d`` (32).
    area_xy : (lx, ly), optional
        Reachable points lie in ``[0, lx] x [0, ly]``.
    n : int
        Boundary points sampled per zone.

    Returns
    -------
    (M,) array
        0 for a POI outside every zone; otherwise the distance to the closest sampled
        point of a zone's edge outside every other zone (inf when there is none).
    """
    poi = np.asarray(poi_xy, float).reshape(-1, 2)
    c = np.asarray(centers, float).reshape(-1, 2)
    r = np.asarray(radii, float).reshape(-1)
    out = np.zeros(len(poi))
    if not len(c):
        return out
    inside = np.linalg.norm(poi[:, None] - c[None], axis=-1) < r[None]  # (M, Z)
    ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    pts = (c[:, None, :] + (r[:, None, None] * (1 + 1e-9)) * ring[None]).reshape(-1, 2)
    free = np.all(np.linalg.norm(pts[:, None] - c[None], axis=-1) >= r[None], axis=1)
    if area_xy is not None:
        lx, ly = area_xy
        free &= (pts[:, 0] >= 0) & (pts[:, 0] <= lx) & (pts[:, 1] >= 0) & (pts[:, 1] <= ly)
    pts = pts[free]
    for i in np.flatnonzero(inside.any(axis=1)):
        out[i] = np.min(np.linalg.norm(pts - poi[i], axis=1)) if len(pts) else math.inf
    return out


@dataclass
class DeadlockStats:
    """What the monitor reports (``stats().extra["deadlock"]`` of the policies)."""

    mode: str
    detections: int = 0
    #: detections of a stall that lasted ``persist`` windows: escapes in mode escape (or
    #: escapes that would start there, in mode detect, until the first one)
    persistent: int = 0
    escapes: int = 0
    escape_time: float = 0.0
    events: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"mode": self.mode, "detections": self.detections,
                "persistent": self.persistent, "escapes": self.escapes,
                "escape_time": self.escape_time, "events": list(self.events)}


class DeadlockMonitor:
    """Stall detection and the escape by prioritisation, for one robot.

    Parameters
    ----------
    config : DeadlockConfig
    poi_xy : (M, 2) array
    radius : float
        Coverage radius rho [m].
    zones : sequence of (center, radius)
        The no-fly zones of the map.
    area_xy : (lx, ly), optional
    """

    def __init__(self, config: DeadlockConfig, poi_xy: ArrayLike, radius: float,
                 zones: Sequence[tuple[Sequence[float], float]] = (),
                 area_xy: Sequence[float] | None = None) -> None:
        self.config = config
        self.radius = float(radius)
        self._zones = ([z[0] for z in zones], [z[1] for z in zones])
        self._area = area_xy
        self._set_pois(poi_xy)
        self.detector = StallDetector(config.speed, config.window, config.min_rise,
                                      config.intent_speed if config.require_intent else -1.0)
        self.stats = DeadlockStats(mode=config.mode)
        self.target: int | None = None
        self._tried: set[int] = set()
        self._blocked: list[int] = []
        self._since = 0.0
        self._active = False
        self._t_last: float | None = None
        self._cos = math.cos(math.radians(config.heading_angle))

    def _set_pois(self, poi_xy: ArrayLike) -> None:
        self.poi_xy = np.array(poi_xy, float).reshape(-1, 2)
        self.reach = reach_distances(self.poi_xy, *self._zones, self._area)
        self.weights = np.ones(len(self.poi_xy))

    @property
    def escaping(self) -> bool:
        """True during an escape window."""
        return self._active

    def update(self, t: float, xy: ArrayLike, v_xy: ArrayLike, xi: ArrayLike,
               h: ArrayLike, priority: ArrayLike | None = None,
               poi_xy: ArrayLike | None = None, intent: float = math.inf,
               heading: ArrayLike | None = None, drive: ArrayLike | None = None) -> F:
        """One control period: detect, start/end escapes; the POI weights to apply.

        Parameters
        ----------
        t : float
            Time [s].
        xy, v_xy : (2,) arrays
            The robot's planar position and velocity.
        xi, h : (M,) arrays
            The heats the robot sees and the weights of H (cost ``sum h_i xi_i^2``).
        priority : (M,) array, optional
            Ranks the detour targets (highest first); ``h xi^2`` by default; ``-inf``
            excludes a POI (an empty slot under POI events).
        poi_xy : (M, 2) array, optional
            The POI centres when they may change (an escape in progress then ends).
        intent : float
            The speed the controller asks for (:func:`planned_speed`) [m/s].
        heading : (2,) array, optional
            The planar direction the controller asks for (:func:`planned_heading`); the
            POIs within ``heading_angle`` of it are the ones ahead (none given: all).
        drive : (M,) array, optional
            What the controller pursues per POI, whose sum over the POIs ahead must rise
            during a stall: ``h xi^2`` (the NMPC's cost) by default; the PTF's rewards.

        Returns
        -------
        (M,) array
            1 in normal operation; during an escape 1 for the target and
            ``escape_weight`` for the others (the policy's own buffer).

        Notes
        -----
        A sample that cannot count towards a stall (:meth:`StallDetector.moving`) reads
        neither ``xi``, ``h``, ``drive``, ``heading`` nor ``priority``, and ``xy`` only
        during an escape: their cost is paid only when a decision can depend on them.
        """
        c = self.config
        if c.mode == "off":
            return self.weights
        if poi_xy is not None and not np.array_equal(poi_xy, self.poi_xy):
            self._set_pois(poi_xy)
            self._end()
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        det = self.detector
        v = np.asarray(v_xy, float)
        speed = float(np.hypot(v[0], v[1]))
        stalled = False
        pos = None
        # the heat terms and the POIs ahead only matter while a stall is possible at all
        if not det.moving(speed, intent):
            pos = np.asarray(xy, float)[:2]
            xi = np.asarray(xi, float)
            terms = np.asarray(h, float) * xi * xi
            stalled = det.update(t, speed, float(terms.sum()), intent,
                                 terms if drive is None else np.asarray(drive, float),
                                 self._ahead(pos, heading))
            self.stats.detections = det.detections
            stalled = stalled and det.run >= c.persist
            self.stats.persistent += int(stalled)
        if c.mode != "escape" or not (stalled or self._active):
            return self.weights
        if pos is None:
            pos = np.asarray(xy, float)[:2]
        dist = np.linalg.norm(self.poi_xy - pos, axis=1)
        if self._active:
            self.stats.escape_time += dt
            self._since += dt
            done = self.target is not None and dist[self.target] <= self.radius
            if done or self._since >= c.escape_time:
                self._end()
        if stalled:
            self._start(t, dist, terms if priority is None else np.asarray(priority, float))
        return self.weights

    def _ahead(self, xy: F, heading: ArrayLike | None) -> NDArray[np.bool_] | None:
        """The POIs within ``heading_angle`` of ``heading`` seen from ``xy`` (None: all)."""
        if heading is None or self.config.heading_angle >= 180.0:
            return None
        u = np.asarray(heading, float)[:2]
        n = float(np.hypot(u[0], u[1]))
        if not n > 0:
            return None  # no direction asked for: every POI counts
        rel = self.poi_xy - xy
        dist = np.hypot(rel[:, 0], rel[:, 1])
        cos = self._cos
        # a POI under the robot is ahead whatever the direction
        return (rel @ u >= cos * n * dist) | (dist <= 1e-9)

    def _start(self, t: float, dist: F, priority: F) -> None:
        c = self.config
        if self.target is not None:
            self._tried.add(self.target)
        blocked = np.flatnonzero((self.reach > 0) & (dist <= self.reach + c.blocked_margin))
        ok = np.ones(len(dist), bool)
        ok[blocked] = False
        ok[self.reach > self.radius] = False  # no point of its coverage disc is reachable
        ok[list(self._tried)] = False
        ok[dist <= self.radius] = False  # covered already: not a detour
        ok &= priority > -np.inf  # a POI ranked -inf (absent, POI events) is never a target
        cand = np.flatnonzero(ok)
        self.target = int(cand[np.argmax(priority[cand])]) if cand.size else None
        self._blocked = blocked.tolist()
        self._since = 0.0
        self._active = True
        self.weights[:] = 1.0
        if self.target is not None:
            self.weights[:] = c.escape_weight
            self.weights[self.target] = 1.0
        else:
            self.weights[blocked] = c.escape_weight
        self.stats.escapes += 1
        self.stats.events.append({"t": round(float(t), 6), "blocked": self._blocked,
                                  "target": self.target})

    def _end(self) -> None:
        self._tried.clear()
        self._active = False
        self.target = None
        self._blocked = []
        self.weights[:] = 1.0


def monitor_for(config: DeadlockConfig, env: Any) -> DeadlockMonitor:
    """The monitor of one robot of ``env`` (its POIs, rho, no-fly zones and area)."""
    base = env.unwrapped
    sc = base.scenario
    zones = [(z.center, z.radius) for z in sc.no_fly_zones]
    return DeadlockMonitor(config, base.world.poi_xy, sc.coverage_radius, zones,
                           (sc.area.lx, sc.area.ly))
