"""Online deadlock detection and escape by prioritisation, shared by the NMPC and PTF.

The paper leaves deadlocks open ("POIs attracting a single robot in opposite directions",
Sec. VIII) and suggests "an online deadlock detection mechanism to guarantee escape using,
for instance, a prioritization rule". This module is that mechanism; it changes only what
the inner controller sees (one weight per POI), never the controller itself.

Detection (:class:`StallDetector`)
    A *stall* is a robot whose planar speed ``||v_xy||`` stays below ``speed`` [m/s] for
    ``window`` [s] while its heat cost ``xi^T H xi`` rises over that window (ends above
    ``(1 + min_rise)`` times its start) and, with ``require_intent`` (the default), while
    the controller asks for motion in every control period of the window: the mean planar
    speed of its last issued curve, ``||Pi (c_3 - c_0)|| / T_f``, is above
    ``intent_speed``. The robot is then blocked, not waiting: without that condition a
    robot that waits by choice (the paper's asynchronous NMPC parks robots until a heat
    grows, Sec. V-C) counts as stalled. Last, what the controller pursues at the POIs
    *ahead* (within ``heading_angle`` of the issued curve's direction ``Pi (c_3 - c_0)``)
    must grow as well: their heat cost for the NMPC, their rewards for the PTF. A robot
    held at a zone's edge while it cools the POI it heads for (the diffusion (6) reaches
    through the zone) waits productively: its reason to go there decays and it turns by
    itself; a deadlocked one heads for POIs whose pull keeps growing.
    ``heading_angle = 180`` counts every POI (the rule without this condition). After a
    detection the detector starts afresh, so a stall that lasts is detected once per
    window; :attr:`StallDetector.run` counts the detections of one uninterrupted stall
    (the robot slow and asking for motion throughout).

Persistence
    Only a stall that lasts ``persist`` consecutive windows starts an escape (the
    ``persist``-th detection of one uninterrupted stall, and every one after it). A
    robot held for one window that then leaves by itself (the controller turns once the
    pull of another POI wins) is not deadlocked: an escape started there only trades the
    controller's own choice for the detour target's, and was measured to cost more.

Escape (:class:`DeadlockMonitor`)
    At a persistent detection, the POIs *blocked* from where the robot is are the ones it cannot get
    closer to: a POI inside a no-fly zone whose nearest reachable point (the closest point
    of the area outside every zone) is within ``blocked_margin`` of the robot's distance to
    it. The *detour target* is the highest-priority POI that is neither blocked, nor
    uncoverable (no point of its coverage disc reachable), nor a target already tried in
    this chain of escapes (consecutive escapes, each started during the previous one). For the escape window the controller sees every POI but the
    target with its weight scaled by ``escape_weight`` (0: ignored), so it heads for the
    target; normal operation resumes when the target is covered (a robot within the
    coverage radius rho) or after ``escape_time`` seconds. A persistent detection during an
    escape starts a new one with the current target counted as tried.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from .validation import validate_options

__all__ = ["DeadlockConfig", "DeadlockMonitor", "DeadlockStats", "StallDetector",
           "deadlock_config", "monitor_for", "planned_heading", "planned_speed",
           "reach_distances"]

F = NDArray[np.float64]

#: Boundary points sampled per zone for the nearest reachable point (error < r (1 - cos
#: (pi / n)), 1e-5 m for a 1 m zone).
N_BOUNDARY = 720


class DeadlockConfig(BaseModel):
    """Settings of the deadlock detection and escape; every number must be finite.

    ``mode``: ``"off"`` (nothing), ``"detect"`` (count stalls, change nothing) or
    ``"escape"`` (count and escape; the default: it fires on no packaged paper config, so
    their runs are bit-identical to ``"detect"``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    mode: Literal["off", "detect", "escape"] = "escape"
    speed: float = Field(default=0.05, gt=0, description="stall: ||v_xy|| below it [m/s]")
    window: float = Field(default=3.0, gt=0, description="stall: for this long [s]")
    min_rise: float = Field(default=0.0, ge=0, description="stall: relative rise of the cost")
    require_intent: bool = Field(
        default=True, description="stall: only while the controller asks for motion")
    intent_speed: float = Field(default=0.1, gt=0, description="stall: the mean speed of"
                                " the issued curve above it [m/s]")
    heading_angle: float = Field(default=60.0, gt=0, le=180,
                                 description="stall: the cost of the POIs within this angle"
                                 " of the issued curve's direction rises too [deg]")
    persist: int = Field(default=2, ge=1, description="escape: only when the stall lasts"
                         " this many consecutive windows")
    escape_time: float = Field(default=20.0, gt=0, description="longest escape window [s]")
    escape_weight: float = Field(default=0.0, ge=0, lt=1,
                                 description="scale of the non-target POIs during an escape")
    blocked_margin: float = Field(default=0.2, gt=0,
                                  description="blocked: within it of the nearest reachable"
                                  " distance [m]")


def deadlock_config(value: DeadlockConfig | Mapping[str, Any] | bool | None,
                    owner: str) -> DeadlockConfig:
    """A :class:`DeadlockConfig` from a config, a mapping, a bool (escape / off) or None.

    Raises
    ------
    ValueError
        One line naming the bad field and its range, e.g. ``NMPCPolicy: deadlock.window:
        must be greater than 0, got -1``.
    """
    if value is None:
        return DeadlockConfig()
    if isinstance(value, DeadlockConfig):
        return value
    if isinstance(value, bool):
        return DeadlockConfig(mode="escape" if value else "off")
    if not isinstance(value, Mapping):
        raise ValueError(f"{owner}: deadlock: must be a mapping of DeadlockConfig fields, a"
                         f" bool or None, got {value!r}")
    return validate_options(_Settings, owner, {"deadlock": value}).deadlock


class _Settings(BaseModel):
    """The ``deadlock`` option of a policy (its errors then read ``deadlock.FIELD``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    deadlock: DeadlockConfig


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


class StallDetector:
    """Low speed while the heat cost rises, for a time window (see the module docstring)."""

    def __init__(self, speed: float, window: float, min_rise: float = 0.0,
                 intent_speed: float = 0.0) -> None:
        self.speed, self.window, self.min_rise = float(speed), float(window), float(min_rise)
        self.intent_speed = float(intent_speed)
        # (t, cost, per-POI terms or None) since the robot slowed
        self._hist: deque[tuple[float, float, F | None]] = deque()
        self.detections = 0
        #: detections since the robot last moved (or stopped asking for motion)
        self.run = 0

    def reset(self) -> None:
        """Forget the history and the counts (a new episode)."""
        self._hist.clear()
        self.detections = 0
        self.run = 0

    def update(self, t: float, speed: float, cost: float, intent: float = math.inf,
               terms: F | None = None, ahead: NDArray[np.bool_] | None = None) -> bool:
        """Add one sample; True when a stall is detected at ``t`` (counted).

        ``intent``: the speed the controller asks for [m/s]; a sample counts towards a
        stall only when it exceeds the detector's ``intent_speed`` (0: any). ``terms``
        (the per-POI costs ``h_i xi_i^2``) and ``ahead`` (a mask of the POIs the robot
        heads for now): the cost of the POIs ahead must rise over the window as well.
        A detection raises :attr:`run`; a fast or idle sample sets it to 0.
        """
        if not speed < self.speed or not intent > self.intent_speed:
            self._hist.clear()
            self.run = 0
            return False
        hist = self._hist
        hist.append((float(t), float(cost), None if terms is None else np.array(terms, float)))
        # keep exactly one sample at or before t - window: the window's start
        while len(hist) > 1 and hist[1][0] <= t - self.window + 1e-9:
            hist.popleft()
        t_start, c_start, terms_start = hist[0]
        rise = 1 + self.min_rise
        if t - t_start < self.window - 1e-9 or not cost > c_start * rise:
            return False
        if (terms is not None and ahead is not None and terms_start is not None
                and not np.sum(terms[ahead]) > np.sum(terms_start[ahead]) * rise):
            return False
        self.detections += 1
        self.run += 1
        hist.clear()
        return True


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
        """
        c = self.config
        if c.mode == "off":
            return self.weights
        if poi_xy is not None and not np.array_equal(poi_xy, self.poi_xy):
            self._set_pois(poi_xy)
            self._end()
        xi = np.asarray(xi, float)
        h = np.asarray(h, float)
        xy = np.asarray(xy, float)[:2]
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        terms = h * xi * xi
        stalled = self.detector.update(t, float(np.hypot(*np.asarray(v_xy, float)[:2])),
                                       float(np.sum(terms)), intent,
                                       terms if drive is None else np.asarray(drive, float),
                                       self._ahead(xy, heading))
        self.stats.detections = self.detector.detections
        stalled = stalled and self.detector.run >= c.persist
        self.stats.persistent += int(stalled)
        if c.mode != "escape":
            return self.weights
        dist = np.linalg.norm(self.poi_xy - xy, axis=1)
        if self.escaping:
            self.stats.escape_time += dt
            self._since += dt
            done = self.target is not None and dist[self.target] <= self.radius
            if done or self._since >= c.escape_time:
                self._end()
        if stalled:
            self._start(t, dist, h * xi * xi if priority is None else np.asarray(priority, float))
        return self.weights

    def _ahead(self, xy: F, heading: ArrayLike | None) -> NDArray[np.bool_] | None:
        """The POIs within ``heading_angle`` of ``heading`` seen from ``xy`` (None: all)."""
        if heading is None or self.config.heading_angle >= 180.0:
            return None
        u = np.asarray(heading, float)[:2]
        n = float(np.hypot(*u))
        if not n > 0:
            return None  # no direction asked for: every POI counts
        rel = self.poi_xy - xy
        dist = np.hypot(rel[:, 0], rel[:, 1])
        cos = math.cos(math.radians(self.config.heading_angle))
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


def planned_speed(info: Mapping[str, Any], horizon: float) -> float:
    """The mean planar speed ``||Pi (c_3 - c_0)|| / T_f`` [m/s] of the robot's last issued
    curve (``info["control_points"]``; a velocity command is issued as a straight curve)."""
    cp = np.asarray(info["control_points"], float)
    return float(np.hypot(*(cp[3, :2] - cp[0, :2]))) / horizon


def planned_heading(info: Mapping[str, Any]) -> F:
    """The planar direction ``Pi (c_3 - c_0)`` of the robot's last issued curve (not
    normalised; a velocity command is issued as a straight curve)."""
    cp = np.asarray(info["control_points"], float)
    return cp[3, :2] - cp[0, :2]


def monitor_for(config: DeadlockConfig, env: Any) -> DeadlockMonitor:
    """The monitor of one robot of ``env`` (its POIs, rho, no-fly zones and area)."""
    base = env.unwrapped
    sc = base.scenario
    zones = [(z.center, z.radius) for z in sc.no_fly_zones]
    return DeadlockMonitor(config, base.world.poi_xy, sc.coverage_radius, zones,
                           (sc.area.lx, sc.area.ly))
