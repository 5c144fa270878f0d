"""Deadlock detection and escape (agents.deadlock) for the NMPC and the PTF."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.deadlock import (
    DeadlockConfig,
    DeadlockMonitor,
    StallDetector,
    deadlock_config,
    reach_distances,
)
from agents.nmpc import NMPCPolicy
from agents.ptf import PTFPolicy
from heatmon.report import metrics_report
from heatmon.rollout import simulate
from heatmon.stalls import longest_stall, visit_counts
from heatmon.trajectory import trajectory_metrics
from heatmon_env.scenario import load_scenario

CENTER = "single_uav_nofly_center"
DT = 0.05


def _feed(det: StallDetector, duration: float, speed, cost, intent=math.inf) -> list[float]:
    """Times at which ``det`` fires on samples every DT of ``speed(t)``, ``cost(t)``."""
    fired = []
    for k in range(round(duration / DT) + 1):
        t = k * DT
        if det.update(t, speed(t), cost(t), intent):
            fired.append(round(t, 6))
    return fired


# ---------------------------------------------------------------------- detection
def test_detector_fires_on_a_stall_with_rising_cost_once_per_window():
    det = StallDetector(speed=0.05, window=3.0)
    fired = _feed(det, 10.0, lambda t: 0.01, lambda t: 100.0 + 5.0 * t)
    # the first window [0, 3] completes at t = 3; the detector then starts afresh at 3.05
    assert fired == [3.0, 6.05, 9.1]
    assert det.detections == 3


def test_detector_ignores_moving_robots_falling_cost_and_short_stalls():
    rising = lambda t: 100.0 + 5.0 * t  # noqa: E731
    assert _feed(StallDetector(0.05, 3.0), 10.0, lambda t: 0.3, rising) == []
    assert _feed(StallDetector(0.05, 3.0), 10.0, lambda t: 0.0, lambda t: 100.0 - t) == []
    # slow for 2.9 s, then moving for 0.2 s, then slow again: each run is short
    speed = lambda t: 0.3 if (t % 3.1) > 2.9 else 0.0  # noqa: E731
    assert _feed(StallDetector(0.05, 3.0), 10.0, speed, rising) == []
    # a rise below min_rise (5 % over the window here) is not a stall
    assert _feed(StallDetector(0.05, 3.0, min_rise=0.2), 5.0, lambda t: 0.0, rising) == []
    assert _feed(StallDetector(0.05, 3.0, min_rise=0.1), 5.0, lambda t: 0.0, rising) == [3.0]


def test_detector_with_an_intent_speed_needs_the_controller_to_ask_for_motion():
    det = StallDetector(0.05, 3.0, intent_speed=0.1)
    rising = lambda t: 100.0 + 5.0 * t  # noqa: E731
    assert _feed(det, 5.0, lambda t: 0.0, rising, intent=0.02) == []  # parked by choice
    assert _feed(det, 5.0, lambda t: 0.0, rising, intent=0.35) == [3.0]  # blocked


def test_a_stall_needs_the_pull_of_the_pois_ahead_to_grow():
    # the robot at (0, -1.05) heads north (into a zone over POI 0); POI 1 lies behind it
    pois = [[0.0, 0.0], [0.0, -3.0]]

    def feed(cfg, xi_of_t):
        mon = DeadlockMonitor(cfg, pois, 0.5, zones=[((0.0, 0.0), 1.0)])
        for k in range(round(3.0 / DT) + 1):
            mon.update(k * DT, [0.0, -1.05], [0.0, 0.0], xi_of_t(k * DT), np.ones(2),
                       intent=0.3, heading=[0.0, 0.5])
        return mon.stats.detections

    cooling = lambda t: [10.0 - 0.5 * t, 5.0 + 2.0 * t]  # noqa: E731  (total cost rises)
    warming = lambda t: [10.0 + 0.5 * t, 5.0]  # noqa: E731
    assert feed(DeadlockConfig(mode="detect", window=3.0), cooling) == 0  # waits usefully
    assert feed(DeadlockConfig(mode="detect", window=3.0), warming) == 1  # deadlocked
    # heading_angle = 180 counts every POI: the rule without the condition fires on both
    assert feed(DeadlockConfig(mode="detect", window=3.0, heading_angle=180.0), cooling) == 1
    # the PTF's drive (its rewards) instead of the heats: a reward that keeps rising fires
    mon = DeadlockMonitor(DeadlockConfig(mode="detect"), pois, 0.5, zones=[((0.0, 0.0), 1.0)])
    for k in range(round(3.0 / DT) + 1):
        mon.update(k * DT, [0.0, -1.05], [0.0, 0.0], cooling(k * DT), np.ones(2), intent=0.3,
                   heading=[0.0, 0.5], drive=[1.0 + k * DT, 0.0])
    assert mon.stats.detections == 1


def test_the_escape_is_on_by_default():
    assert DeadlockConfig().mode == "escape" and NMPCPolicy().deadlock.mode == "escape"
    assert PTFPolicy().config.deadlock.mode == "escape"
    assert DeadlockConfig().heading_angle == 60.0


# ---------------------------------------------------------------------- geometry, escape
def test_reach_distances_and_the_central_poi_is_unreachable():
    sc = load_scenario(CENTER)
    z = sc.no_fly_zones[0]
    reach = reach_distances(sc.pois.positions, [z.center], [z.radius], (sc.area.lx, sc.area.ly))
    assert reach[2] == pytest.approx(1.0, abs=1e-4)  # POI 3 at the zone's centre, d = 1 m
    assert np.all(reach[[0, 1, 3, 4]] == 0.0)  # the others lie outside the zone
    # no point of POI 3's coverage disc (rho = 0.5 m) is outside the zone: not reachable
    assert reach[2] > sc.coverage_radius
    # a POI 0.3 m from the centre of the zone: its nearest free point is 0.7 m away
    assert reach_distances([[1.3, 0.0]], [[1.0, 0.0]], [1.0])[0] == pytest.approx(0.7, abs=1e-4)


def test_escape_targets_the_hottest_coverable_poi_and_ends_on_arrival():
    # zone of radius 1 at (0, 0) over POI 0; POIs 1 (cooler) and 2 (hotter) outside
    pois = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]
    cfg = DeadlockConfig(mode="escape", window=1.0, persist=1)
    mon = DeadlockMonitor(cfg, pois, radius=0.5, zones=[((0.0, 0.0), 1.0)])
    xi, h = np.array([20.0, 2.0, 5.0]), np.ones(3)
    w = None
    for k in range(round(1.0 / DT) + 1):  # stalled at the zone's edge, cost rising
        w = mon.update(k * DT, [0.0, -1.05], [0.0, 0.0], xi * (1 + 0.01 * k), h, intent=0.3)
    assert mon.stats.detections == 1 and mon.target == 2
    assert mon.stats.events[0]["blocked"] == [0]
    np.testing.assert_array_equal(w, [0.0, 0.0, 1.0])
    w = mon.update(1.1, [0.0, 2.6], [0.0, 0.5], xi, h)  # within rho of the target
    np.testing.assert_array_equal(w, [1.0, 1.0, 1.0])
    assert not mon.escaping and mon.stats.escapes == 1


def _stand(mon: DeadlockMonitor, t0: float, t1: float, xi0: float = 5.0) -> float:
    """Hold the robot still at the zone's edge from ``t0`` to ``t1``, its cost rising."""
    k = 0
    while t0 + k * DT <= t1 + 1e-9:
        t = t0 + k * DT
        mon.update(t, [0.0, -1.05], [0.0, 0.0], [xi0 + t, 1.0, 2.0], np.ones(3), intent=0.3)
        k += 1
    return t0 + k * DT


def test_only_a_stall_that_lasts_two_windows_starts_an_escape():
    pois = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]
    cfg = DeadlockConfig(window=1.0)
    assert cfg.mode == "escape" and cfg.persist == 2
    # held for one window (a detection), then it leaves by itself: no escape
    mon = DeadlockMonitor(cfg, pois, 0.5, zones=[((0.0, 0.0), 1.0)])
    t = _stand(mon, 0.0, 1.5)
    assert mon.stats.detections == 1 and mon.stats.persistent == 0
    assert not mon.escaping and mon.stats.escapes == 0
    w = mon.update(t, [0.0, -1.2], [0.0, -0.3], [7.0, 1.0, 2.0], np.ones(3), intent=0.3)
    np.testing.assert_array_equal(w, [1.0, 1.0, 1.0])  # moving: the stall is over
    # stopped again: the stall before the move does not count towards this one
    t = _stand(mon, t + DT, t + 1.1)
    assert mon.stats.detections == 2 and mon.stats.escapes == 0
    # the same stall for a second window without a pause: the escape, to the hottest POI
    mon = DeadlockMonitor(cfg, pois, 0.5, zones=[((0.0, 0.0), 1.0)])
    _stand(mon, 0.0, 2.05)
    assert mon.stats.detections == 2 and mon.stats.persistent == 1
    assert mon.escaping and mon.target == 2 and mon.stats.events[0]["t"] == 2.05
    # detect mode counts the persistent detection and changes nothing
    mon = DeadlockMonitor(DeadlockConfig(mode="detect", window=1.0), pois, 0.5,
                          zones=[((0.0, 0.0), 1.0)])
    _stand(mon, 0.0, 2.05)
    assert (mon.stats.detections, mon.stats.persistent, mon.stats.escapes) == (2, 1, 0)
    assert np.all(mon.weights == 1.0)


def test_new_pois_end_an_escape():
    cfg = DeadlockConfig(mode="escape", window=1.0, persist=1)
    mon = DeadlockMonitor(cfg, [[0.0, 0.0], [3.0, 0.0]], 0.5, zones=[((0.0, 0.0), 1.0)])
    for k in range(round(1.0 / DT) + 1):
        mon.update(k * DT, [0.0, -1.05], [0.0, 0.0], [5.0 + k, 1.0], np.ones(2))
    assert mon.escaping and mon.target == 1
    w = mon.update(1.1, [0.0, -1.05], [0.0, 0.0], [5.0, 1.0, 1.0], np.ones(3),
                   poi_xy=[[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])  # a POI appears
    assert not mon.escaping and w.tolist() == [1.0, 1.0, 1.0]
    assert mon.reach.tolist()[1:] == [0.0, 0.0]


def test_detect_mode_counts_without_changing_the_weights():
    mon = DeadlockMonitor(DeadlockConfig(mode="detect", window=1.0), [[0.0, 0.0], [3.0, 0.0]],
                          0.5)
    for k in range(41):
        w = mon.update(k * DT, [1.5, 0.0], [0.0, 0.0], [1.0 + k, 1.0], np.ones(2))
        assert np.all(w == 1.0)
    assert mon.stats.detections == 1 and mon.stats.escapes == 0


# ---------------------------------------------------------------------- settings
@pytest.mark.parametrize("bad, field, says", [
    ({"window": -1.0}, "deadlock.window", "greater than 0"),
    ({"speed": float("nan")}, "deadlock.speed", "finite"),
    ({"escape_weight": 1.0}, "deadlock.escape_weight", "less than 1"),
    ({"min_rise": -0.1}, "deadlock.min_rise", "greater than or equal to 0"),
    ({"mode": "on"}, "deadlock.mode", "'off', 'detect' or 'escape'"),
    ({"windw": 3.0}, "deadlock.windw", "unknown option"),
    ({"heading_angle": 0.0}, "deadlock.heading_angle", "greater than 0"),
    ({"heading_angle": 270.0}, "deadlock.heading_angle", "less than or equal to 180"),
    ({"heading_angle": float("inf")}, "deadlock.heading_angle", "finite"),
    ({"persist": 0}, "deadlock.persist", "greater than or equal to 1"),
    ({"persist": 1.5}, "deadlock.persist", "integer"),
])
def test_bad_settings_are_refused_in_one_line(bad, field, says):
    for make in (NMPCPolicy, PTFPolicy):
        with pytest.raises(ValueError) as err:
            make(deadlock=bad)
        msg = str(err.value)
        assert "\n" not in msg and field in msg and says in msg, msg
    with pytest.raises(ValueError, match="deadlock: must be a mapping"):
        deadlock_config(3.0, "NMPCPolicy")
    assert deadlock_config(True, "x").mode == "escape"
    assert PTFPolicy(deadlock=False).config.deadlock.mode == "off"
    assert math.isclose(NMPCPolicy().deadlock.window, 3.0)


# ---------------------------------------------------------------------- closed loop
def _check_escape(traj, cfg: DeadlockConfig) -> None:
    sc = load_scenario(CENTER)
    z = sc.no_fly_zones[0]
    reach = reach_distances(traj.poi_xy, [z.center], [z.radius], (sc.area.lx, sc.area.ly))
    reachable = reach <= traj.coverage_radius
    assert reachable.tolist() == [True, True, False, True, True]
    visits = np.array(visit_counts(traj))
    assert np.all(visits[reachable] >= 2), visits  # every reachable POI, repeatedly
    assert visits[2] == 0
    assert int(np.sum(traj.violations["no_fly"])) == 0  # measured from true distances
    # no stall outlasts its escape: persist windows, plus the time to speed up again
    assert longest_stall(traj, cfg.speed)[0] <= cfg.persist * cfg.window + 1.0
    dl = traj.policy_stats["uav_0"].extra["deadlock"]
    assert dl["persistent"] >= 2 and dl["escapes"] == dl["persistent"] < dl["detections"]
    report = metrics_report(traj)
    assert report["solver"]["uav_0"]["extra"]["deadlock"]["detections"] == dl["detections"]
    assert report["visits_i"] == visits.tolist()


@pytest.mark.slow
def test_nmpc_escapes_the_central_no_fly_zone_with_the_defaults():
    traj = simulate(CENTER, "nmpc", duration=150.0)  # no argument: the escape is the default
    _check_escape(traj, DeadlockConfig(mode="escape"))
    visits = np.array(visit_counts(traj))
    assert np.all(visits[[0, 1, 3, 4]] >= 3), visits
    assert trajectory_metrics(traj).V > 0.2


def test_nmpc_leaves_the_central_zone_with_the_defaults_short():
    traj = simulate(CENTER, "nmpc", duration=40.0)
    dl = traj.policy_stats["uav_0"].extra["deadlock"]
    assert dl["mode"] == "escape" and dl["escapes"] >= 1
    assert dl["events"][0]["blocked"] == [2]  # POI 3, under the zone
    assert int(np.sum(traj.violations["no_fly"])) == 0
    visits = visit_counts(traj)
    assert visits[3] + visits[4] >= 1  # the far side, never reached without the escape
    cfg = DeadlockConfig()
    assert longest_stall(traj, 0.05)[0] <= cfg.persist * cfg.window + 1.0


def test_default_escape_is_bit_identical_where_the_robot_waits_usefully():
    # the corner zone: the NMPC stands at the zone's edge cooling POI 5 through it (from
    # 12.8 s and 33.8 s on) and leaves by itself; the escape must not fire
    a = simulate("single_uav_nofly", "nmpc", duration=40.0)
    b = simulate("single_uav_nofly", "nmpc", duration=40.0,
                 policy_kwargs={"deadlock": {"mode": "detect"}})
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.xi, b.xi)
    assert b.policy_stats["uav_0"].extra["deadlock"]["detections"] == 0
    assert longest_stall(b, 0.05)[0] > 3.0  # it does stand still longer than a window


@pytest.mark.slow
@pytest.mark.parametrize("config", ["single_uav", "single_uav_nofly", "three_uav_kd1",
                                    "three_uav_kd0", "uav_ugv", "two_uav_experiment"])
def test_default_escape_leaves_the_paper_configs_unchanged(config):
    a = simulate(config, "nmpc")
    b = simulate(config, "nmpc", policy_kwargs={"deadlock": {"mode": "detect"}})
    np.testing.assert_array_equal(a.p, b.p)
    assert sum(b.policy_stats[x].extra["deadlock"]["detections"] for x in b.agents) == 0


def test_ptf_escapes_the_central_no_fly_zone():
    traj = simulate(CENTER, "ptf", duration=150.0, policy_kwargs={"deadlock": True})
    _check_escape(traj, DeadlockConfig(mode="escape"))


@pytest.mark.slow
def test_without_escape_the_nmpc_stalls_and_the_stall_is_counted():
    traj = simulate(CENTER, "nmpc", duration=60.0, policy_kwargs={"deadlock": {"mode": "detect"}})
    assert longest_stall(traj, 0.05)[0] > 40.0  # stands at the zone's edge
    assert visit_counts(traj)[3:] == [0, 0]  # never reaches the far side
    dl = traj.policy_stats["uav_0"].extra["deadlock"]
    assert dl["mode"] == "detect" and dl["detections"] >= 10 and dl["escapes"] == 0


@pytest.mark.slow
def test_escape_changes_nothing_without_a_deadlock():
    runs = {m: simulate("single_uav", "ptf", duration=150.0, policy_kwargs={"deadlock": m})
            for m in (False, True)}
    np.testing.assert_array_equal(runs[False].p, runs[True].p)
    assert runs[True].policy_stats["uav_0"].extra["deadlock"]["detections"] == 0


def test_detect_mode_leaves_the_nmpc_unchanged():
    a = simulate("single_uav_nofly", "nmpc", duration=5.0, policy_kwargs={"deadlock": False})
    b = simulate("single_uav_nofly", "nmpc", duration=5.0,
                 policy_kwargs={"deadlock": {"mode": "detect"}})
    np.testing.assert_array_equal(a.p, b.p)
