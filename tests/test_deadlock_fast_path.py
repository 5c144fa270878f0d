"""The deadlock monitor reads the heats only when a stall is possible (agents.deadlock)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from agents.deadlock import DeadlockConfig, DeadlockMonitor, StallDetector

DT = 0.05
POIS = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]
ZONES = [((0.0, 0.0), 1.0)]


def test_a_moving_sample_clears_the_stall_and_says_so():
    det = StallDetector(speed=0.05, window=1.0, intent_speed=0.1)
    for k in range(round(1.0 / DT) + 1):  # one window stalled: a detection
        det.update(k * DT, 0.0, 10.0 + k, intent=0.3)
    assert det.run == 1 and det.detections == 1
    assert not det.moving(0.0, 0.3)  # slow and asking for motion: a stall is possible
    assert det.run == 1
    assert det.moving(0.2, 0.3)  # fast
    assert det.run == 0 and det.detections == 1
    assert det.moving(0.0, 0.05)  # slow but not asking for motion
    # the history is gone: a full window again before the next detection
    t0 = 2.0
    fired = [det.update(t0 + k * DT, 0.0, 50.0 + k, intent=0.3) for k in range(21)]
    assert fired.index(True) == 20


def _path(points: list[list[float]], steps: int) -> list[np.ndarray]:
    """``steps`` points per leg along the polyline ``points`` (its start left out)."""
    out = []
    for a, b in itertools.pairwise(points):
        a, b = np.array(a), np.array(b)
        out += [a + (b - a) * k / steps for k in range(1, steps + 1)]
    return out


def _samples() -> list[tuple]:
    """Stand at the zone's edge with a rising cost (POI 2 the hottest outside the zone),
    fly round the zone to POI 2 and back: twice."""
    out, t = [], 0.0
    edge = [0.0, -1.05]
    there = _path([edge, [1.2, -1.05], [1.2, 2.95], [0.2, 2.95]], 15)
    back = _path([[0.2, 2.95], [1.2, 2.95], [1.2, -1.05], edge], 15)
    for _ in range(2):
        for k in range(round(2.5 / DT)):  # two windows and more: a persistent stall
            out.append((t, edge, [0.0, 0.0], [5.0 + t, 1.0, 2.0 + 0.1 * k], 0.3))
            t += DT
        for xy in there + back:
            out.append((t, list(xy), [0.0, 0.4], [5.0, 1.0, 2.0], 0.4))
            t += DT
    return out


def test_the_monitor_ignores_the_heats_of_a_moving_robot():
    cfg = DeadlockConfig(window=1.0)
    real = DeadlockMonitor(cfg, POIS, 0.5, zones=ZONES)
    blind = DeadlockMonitor(cfg, POIS, 0.5, zones=ZONES)
    nan = [math.nan] * 3
    changes = []
    for t, xy, v, xi, intent in _samples():
        moving = not np.hypot(*v) < cfg.speed or not intent > cfg.intent_speed
        w_real = real.update(t, xy, v, xi, np.ones(3), intent=intent, heading=[0.0, 1.0])
        # the moving robot's heats, weights and heading replaced by NaN
        w_blind = blind.update(t, xy, v, nan if moving else xi, nan if moving else np.ones(3),
                               intent=intent, heading=nan if moving else [0.0, 1.0])
        np.testing.assert_array_equal(w_blind, w_real)
        assert blind.escaping == real.escaping and blind.target == real.target
        if real.escaping != (changes[-1][1] if changes else False):
            changes.append((round(t, 6), real.escaping))
    # each escape starts at the second window's detection and ends within rho of POI 2,
    # reached on the 41st moving sample
    assert changes == [(2.05, True), (4.5, False), (9.05, True), (11.5, False)]
    assert [e["target"] for e in real.stats.events] == [2, 2]
    assert real.stats.escapes == 2 and real.stats.detections >= 4
    assert blind.stats.as_dict() == real.stats.as_dict()
