"""The barriers hold over the ranges the scenario schema accepts, and it refuses the rest.

* the monitor counts a distance as a violation only beyond its limit by more than its
  tolerance (1e-9 m), in numpy and CasADi alike;
* one held physics step keeps a braking barrier >= 0 from every state where it is >= 0
  (the sampled-data margins of :mod:`heatmon_env.safety.sampled`; exact for the wall and
  the radial pair), and the continuous-time rows do not;
* when the rows conflict the team takes the input of least violation, which keeps the
  robots that pin each other in a corner apart where braking did not;
* the schema refuses what lies beyond the ranges, in one line naming the field;
* closed loop (:mod:`heatmon_env.safety.sweep`): the extremes of ``gamma_braking``,
  ``class_k``, ``a_max``, ``physics_dt``, the safety distance, ``gamma1``/``gamma2`` of the
  paper's rows and a UGV's limits, with references that chase, meet head-on, fly
  together, rush into corners and zones and pile up in one corner, measure no violation
  and finite states.
"""

import casadi as ca
import numpy as np
import pytest

from heatmon_env import load_scenario
from heatmon_env.safety import filter as safety_filter
from heatmon_env.safety.monitor import TOLERANCE, Monitor
from heatmon_env.safety.relaxed import least_violation
from heatmon_env.safety.rows import braking_row, braking_wall_row
from heatmon_env.safety.sweep import Setting, run_case
from heatmon_env.scenario import ScenarioError
from heatmon_env.scenario_safety import gamma_braking_limit


# ---------------------------------------------------------------------- the monitor
def test_monitor_counts_violations_beyond_its_tolerance():
    d = {"area": {"lx": 4.0, "ly": 4.0, "lz": 3.0}, "pois": {"positions": [[2.0, 2.0]]},
         "safety_distance": 0.5, "no_fly_zones": [{"center": [3.0, 3.0], "radius": 0.5}],
         "robots": [{"kind": "uav", "start": [1.0, 1.0, 1.0]},
                    {"kind": "uav", "start": [2.0, 1.0, 1.0]}]}
    mon = Monitor(load_scenario(d), np.array([True, True]))
    assert TOLERANCE == 1e-9
    for depth, counted in ((1e-11, False), (1e-6, True)):
        # both robots depth below the floor, D - depth apart, robot 1 depth inside the zone
        p = np.array([[2.0 + 2 * depth, 3.0, -depth], [2.5 + depth, 3.0, -depth]])
        d_num = mon.measure(p)
        sym = ca.SX.sym("p", 3, 2)
        f = {kd: ca.Function(kd, [sym], [mon.violated(kd, e)]) for kd, e in
             mon.symbolic(sym).items()}
        for kd, elements in (("collision", 1), ("boundary", 2), ("no_fly", 1)):
            n_num = int(np.count_nonzero(mon.violated(kd, d_num[kd])))
            n_sym = int(np.sum(np.asarray(f[kd](p.T))))
            assert n_num == n_sym == (elements if counted else 0), (kd, depth)


# ---------------------------------------------------------------------- one held step
def _held_step_worst(row, dt: float, rng, n: int = 200_000) -> float:
    """The least ``h`` over one step of the most adverse input a 1-D row allows, over
    random states with ``h >= 0`` near the boundary (relative to alpha dt)."""
    alpha = rng.uniform(0.2, 40.0, n)
    accel = alpha * rng.uniform(1.0, np.sqrt(3.0), n)  # towards the obstacle, <= sqrt 3 alpha
    gamma = 10 ** rng.uniform(-2, 4, n)
    cubic = rng.random(n) < 0.5
    g = alpha * dt**2 * 10 ** rng.uniform(-6, 3, n)
    q = np.sqrt(2 * alpha * g)
    r = q * rng.uniform(-1.0, 3.0, n)  # closing no faster than q: h >= 0
    lower = np.empty(n)
    for c in (True, False):
        m = cubic == c
        lower[m] = row(g[m], r[m], alpha[m], gamma[m], c, dt)
    a = np.maximum(lower, -accel)  # the most adverse acceleration the row allows
    worst = np.inf
    for tau in np.linspace(0.0, dt, 41)[1:]:
        g_t = g + r * tau + 0.5 * a * tau**2
        h_t = np.sqrt(2 * alpha * np.maximum(g_t, 0.0)) + r + a * tau
        worst = min(worst, float(np.min(np.where(g_t < 0, g_t, h_t) / (alpha * dt))))
    return worst


def _wall(g, r, alpha, gamma, cubic, dt):
    """The lower wall's row ``-u <= b`` as a bound on the acceleration away from the wall
    (g the gap, r the velocity away from it)."""
    _, b, _ = braking_wall_row(g, r, False, 0.0, alpha, gamma, cubic, dt)
    return -b


def _pair(g, r, alpha, gamma, cubic, dt):
    """The pair row along the line of centres (D = 1, share 1): the bound on the relative
    acceleration away from the other robot."""
    d = 1.0 + g
    z = np.zeros_like(d)
    _, b, _ = braking_row(np.stack([d, z, z]), np.stack([r, z, z]), alpha, 1.0, 1.0, gamma,
                          cubic, dt)
    return -b / d  # -d a_x <= b


@pytest.mark.parametrize("row", [_wall, _pair])
def test_one_held_step_keeps_the_braking_barrier(row):
    rng = np.random.default_rng(0)
    for dt in (0.001, 0.005, 0.05, 0.5):
        assert _held_step_worst(row, dt, rng) >= -1e-9  # h stays >= 0 over the step
    # the continuous-time rows (dt = 0) held over a step leave the safe set
    assert _held_step_worst(lambda *args: row(*args[:-1], 0.0), 0.05, rng) < -0.1


# ---------------------------------------------------------------------- least violation
def test_least_violation_maximises_the_worst_slack():
    box = np.array([2.0, 2.0])
    # x_0 <= -1 and -x_0 <= -1 conflict: the least violation of both is x_0 = 0
    a = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    b = np.array([-1.0, -1.0, 5.0])
    x = least_violation(a, b, box)
    assert x[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.abs(x) <= box)
    # rows out of the team (b = inf) are left out; a feasible set gives a feasible point
    x = least_violation(a[[0, 2]], np.array([-1.0, np.inf]), box)
    assert x[0] <= -1.0 + 1e-9


def test_least_violation_keeps_a_pinned_team_apart(monkeypatch):
    """Three UAVs whose control points are all on one corner: the first is pinned there by
    the walls, the next by it, and their rows conflict. The input of least violation keeps
    every distance; braking the failed robots (the previous fallback) does not."""
    res = run_case(Setting(), "pile", duration=3.0)
    assert res.failures > 0 and res.total_violations == 0
    monkeypatch.setattr(safety_filter, "least_violation", lambda *a: None)
    braked = run_case(Setting(), "pile", duration=3.0)
    assert braked.violations["collision"] > 0 and braked.closest < 0.9


# ---------------------------------------------------------------------- the schema
@pytest.mark.parametrize("over, message", [
    ({"robots.0.safety.gamma_braking": 20.0},
     "robots.0.safety.gamma_braking: must be <= 1 with a_max 2 and class_k cubic"),
    ({"robots.0.a_max": 10.0},
     "robots.0.safety.gamma_braking: must be <= 0.4472 with a_max 10 and class_k cubic"),
    ({"robots.0.safety.class_k": "linear", "robots.0.safety.gamma_braking": 2.0},
     "robots.0.safety.gamma_braking: must be <= 1 with a_max 2 and class_k linear"),
    ({"robots.0.safety.boundary_model": "hocbf", "robots.0.safety.gamma1": 3.0},
     "robots.0.safety.gamma1: must be <= 0.8164 with boundary_model hocbf"),
    ({"control_dt": 0.5, "physics_dt": 0.5, "heat.sigma_min": 0.4, "heat.sigma_max": 0.8},
     "physics_dt: must be <= 0.2236 s with robots.0.a_max 2 and a distance to keep of 0.4 m"),
])
def test_the_schema_refuses_settings_beyond_the_ranges(over, message):
    with pytest.raises(ScenarioError) as err:
        load_scenario("three_uav_kd1", **over)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_the_schema_accepts_the_limits():
    for a in (0.1, 2.0, 10.0, 50.0):
        for ck in ("cubic", "linear"):
            over = {"robots.0.a_max": a, "robots.0.safety.class_k": ck,
                    "robots.0.safety.gamma_braking": gamma_braking_limit(a, ck)}
            load_scenario("three_uav_kd1", **over)
    load_scenario("three_uav_kd1", **{"robots.0.safety.boundary_model": "hocbf",
                                      "robots.0.safety.gamma1": 0.8164})
    load_scenario("three_uav_kd1", control_dt=0.1, physics_dt=0.1, **{"heat.sigma_min": 0.2}, **{
        f"robots.{j}.{k}": v for j in range(3)
        for k, v in (("a_max", 10.0), ("safety.gamma_braking", 0.4472))})
    ugv = {"area": {"lx": 4.0, "ly": 4.0}, "pois": {"positions": [[2.0, 2.0]]},
           "physics_dt": 0.05, "robots": [{"kind": "ugv", "start": [1.0, 1.0, 0.0],
                                           "omega_max": 100.0}]}
    with pytest.raises(ScenarioError, match=r"^robots\.0\.omega_max: too large for physics_dt"):
        load_scenario(ugv)
    ugv["robots"][0]["omega_max"] = 4.0
    load_scenario(ugv)


# ---------------------------------------------------------------------- closed loop
A_HI = 50.0
UGVS = ("uav", "ugv", "ugv")
SWEEP = [  # (setting, cases, duration [s]): the extremes of the accepted ranges
    (Setting(), ("ring", "pile", "rush_walls"), 2.0),
    (Setting(gamma_braking=1e-3), ("converge",), 2.0),
    (Setting(a_max=A_HI, gamma_braking=gamma_braking_limit(A_HI, "cubic")),
     ("ring", "pile"), 2.0),
    (Setting(a_max=0.1, gamma_braking=gamma_braking_limit(0.1, "cubic")), ("head_on",), 3.0),
    (Setting(a_max=10.0, gamma_braking=gamma_braking_limit(10.0, "cubic"), physics_dt=0.05),
     ("ring", "pile", "rush_walls"), 2.0),
    (Setting(physics_dt=0.001), ("head_on",), 1.0),
    (Setting(control_dt=0.1, physics_dt=0.1, a_max=10.0,
             gamma_braking=gamma_braking_limit(10.0, "cubic")), ("ring", "pile"), 4.0),
    (Setting(safety_distance=1.4), ("pile", "rush_walls"), 2.0),
    (Setting(safety_distance=0.01), ("ring",), 2.0),
    (Setting(class_k="linear"), ("pile", "ring"), 2.0),
    (Setting(class_k="linear", a_max=A_HI, gamma_braking=gamma_braking_limit(A_HI, "linear")),
     ("pile",), 2.0),
    (Setting(boundary_model="hocbf", gamma1=0.8164, gamma2=100.0), ("rush_walls",), 3.0),
    (Setting(gamma1=1.33, gamma2=100.0, a_max=10.0, physics_dt=0.05,
             gamma_braking=gamma_braking_limit(10.0, "cubic")), ("rush_zone",), 3.0),
    (Setting(no_fly_model="braking"), ("rush_zone",), 3.0),
    (Setting(kinds=UGVS, gamma1=1.3), ("ring", "pile"), 3.0),
    (Setting(kinds=("ugv", "ugv"), gamma1=1000.0, ugv=(5.0, 10.0, 0.05)),
     ("rush_walls", "pile"), 3.0),
    (Setting(kinds=UGVS, gamma1=0.01, ugv=(0.5, 1.5, 1.0)), ("head_on",), 3.0),
]


@pytest.mark.parametrize("setting, cases, duration", SWEEP, ids=[s.label() for s, _, _ in SWEEP])
def test_no_violation_over_the_accepted_ranges(setting, cases, duration):
    for case in cases:
        r = run_case(setting, case, duration)
        assert r.finite, (setting.label(), case)
        assert r.total_violations == 0, (setting.label(), case, r.violations, r.closest)
        assert r.closest >= 1.0 - 1e-9 and r.wall >= -1e-9 and r.zone >= -1e-9
        assert r.interventions > 0, (setting.label(), case)  # not vacuous: the rows acted
