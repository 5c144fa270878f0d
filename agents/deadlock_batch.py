"""The stall detection of :mod:`agents.deadlock` for many robots sampled at the same times.

:class:`BatchStallDetector` is :class:`agents.deadlock.StallDetector` for an array of
robots (the agents of the copies of a batched env), which all sample at the same times:
the same samples give the same detections. Only the detection is batched: it is the plain
rule (speed, intent and total cost over the window), of which the per-robot rule, which also
asks the pull of the POIs ahead to grow, detects a subset. A robot whose plain rule never
fires therefore has no detection and no escape in the per-robot policy either, and its run
is the same in every mode; a copy with a detection (:meth:`BatchStallDetector.detected`) is
run again by itself, so the batch never answers for a stall. The detections of one
uninterrupted stall are counted as there (``run``; ``persistent`` once it reaches
``persist``), so under the plain rule the two report the same statistics.
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .deadlock import DeadlockConfig, DeadlockStats

__all__ = ["BatchStallDetector", "batchable"]

F = NDArray[np.float64]


def batchable(config: DeadlockConfig) -> bool:
    """Whether a policy with this deadlock setting can act batched: every mode, since a copy
    with a stall is run again by itself (module docstring)."""
    return config.mode in ("off", "detect", "escape")


class BatchStallDetector:
    """Stalls of ``shape`` robots sampled at common times (as ``StallDetector``).

    A robot's history is the run of samples since its last clear (a fast or idle sample,
    or a detection); since the times are shared, the start of its window is the later of
    its run's first sample and the last common sample at or before ``t - window``
    (``StallDetector`` keeps exactly that one sample at the head of its deque).

    Parameters
    ----------
    config : DeadlockConfig
    shape : tuple of int
        The robots' array shape, e.g. ``(B, N)``.
    """

    def __init__(self, config: DeadlockConfig, shape: tuple[int, ...]) -> None:
        self.config = config
        self.speed, self.window = float(config.speed), float(config.window)
        self.min_rise = float(config.min_rise)
        self.intent_speed = float(config.intent_speed) if config.require_intent else -1.0
        self.shape = tuple(shape)
        self.reset()

    def reset(self) -> None:
        """A new episode of every robot."""
        self._t: list[float] = []  # the common sample times since the oldest one kept
        self._cost = np.zeros((64, int(np.prod(self.shape, dtype=int))))  # their costs
        self._start = np.full(self.shape, -1, np.int64)  # first sample of the run; -1: none
        self.detections = np.zeros(self.shape, np.int64)
        self.run = np.zeros(self.shape, np.int64)  # detections since the robot last moved
        self.persistent = np.zeros(self.shape, np.int64)
        self._flat = np.arange(self._cost.shape[1])

    def update(self, t: float, speed: F, cost: F, intent: F) -> NDArray[np.bool_]:
        """One common sample: planar speeds, heat costs and intended speeds, ``shape`` each;
        True where a stall is detected at ``t`` (counted)."""
        if self.config.mode == "off":
            return np.zeros(self.shape, bool)
        t = float(t)
        j = bisect.bisect_right(self._t, t - self.window + 1e-9) - 1  # last sample <= t - W
        if j > 0:  # no window starts before sample j any more: drop the older ones
            del self._t[:j]
            n = len(self._t)
            self._cost[:n] = self._cost[j:j + n]
            live = self._start >= 0  # a run older than sample j has its window start at j
            self._start[live] = np.maximum(self._start[live], j) - j
            j = 0
        k = len(self._t)
        if k == self._cost.shape[0]:
            self._cost = np.concatenate([self._cost, np.zeros_like(self._cost)])
        self._t.append(t)
        self._cost[k] = np.ravel(cost)
        slow = (speed < self.speed) & (intent > self.intent_speed)
        start = self._start
        start[~slow] = -1
        self.run[~slow] = 0
        start[slow & (start < 0)] = k
        head = np.maximum(start, j)  # StallDetector's deque head: the window's start
        t_head = np.asarray(self._t)[head]
        c_head = self._cost[head.ravel(), self._flat].reshape(self.shape)
        hit = slow & ~(t - t_head < self.window - 1e-9) & (cost > c_head * (1 + self.min_rise))
        self.detections += hit
        self.run += hit
        self.persistent += hit & (self.run >= self.config.persist)
        start[hit] = -1
        return hit

    def detected(self, copy: int) -> bool:
        """Whether any robot of copy ``copy`` (the first axis) had a detection."""
        return bool(np.any(self.detections[copy]))

    def stats(self, index: tuple[int, ...]) -> dict[str, Any]:
        """``DeadlockStats.as_dict()`` of one robot (detect mode: no escapes)."""
        return DeadlockStats(mode=self.config.mode, detections=int(self.detections[index]),
                             persistent=int(self.persistent[index])).as_dict()
