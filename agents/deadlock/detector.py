"""The stall rule of :mod:`agents.deadlock` and what it reads of the issued curve."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["StallDetector", "planned_heading", "planned_speed"]

F = NDArray[np.float64]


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

    def moving(self, speed: float, intent: float = math.inf) -> bool:
        """True (and the history and :attr:`run` cleared) for a sample that cannot count
        towards a stall: the robot at ``speed`` or faster, or not asking for motion.

        The caller may skip :meth:`update` (and what its cost and terms take to compute)
        when this is True: ``update`` would return False and change nothing more.
        """
        if not speed < self.speed or not intent > self.intent_speed:
            self._hist.clear()
            self.run = 0
            return True
        return False

    def update(self, t: float, speed: float, cost: float, intent: float = math.inf,
               terms: F | None = None, ahead: NDArray[np.bool_] | None = None) -> bool:
        """Add one sample; True when a stall is detected at ``t`` (counted).

        ``intent``: the speed the controller asks for [m/s]; a sample counts towards a
        stall only when it exceeds the detector's ``intent_speed`` (0: any). ``terms``
        (the per-POI costs ``h_i xi_i^2``) and ``ahead`` (a mask of the POIs the robot
        heads for now): the cost of the POIs ahead must rise over the window as well.
        A detection raises :attr:`run`; a fast or idle sample sets it to 0.
        """
        if self.moving(speed, intent):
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
