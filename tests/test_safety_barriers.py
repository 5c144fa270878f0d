"""The barriers of the safety layer: their equations, their feasibility, their promise.

* each row's ``h_dot`` equals a finite difference of ``h`` along the true motion;
* from any state with ``h >= 0`` the braking input inside the box (25) satisfies the
  robot's share of the row (the feasibility argument of ``docs/model.md``);
* closed loop: the pair that moves together while closing (``three_uav_kd1`` in velocity
  mode) stays >= D apart with the relative barrier, and comes within millimetres with
  the paper's rows; head-on pairs of UAVs, a low UAV and a UGV, two UGVs; the coupled
  fallback; violations are measured from the true states, with or without a layer.
"""

import casadi as ca
import numpy as np
import pytest

import heatmon_env
from heatmon_env import bezier, load_scenario
from heatmon_env.safety.rows import braking_row, braking_wall_row, mixed_collision_rows
from heatmon_env.world import World


def numeric(fn, *shapes):
    """A numeric version of a row equation with symbolic vector arguments."""
    syms = [ca.SX.sym(f"x{i}", s) for i, s in enumerate(shapes)]

    def call(*args, **kw):
        outs = fn(*syms, **kw)
        f = ca.Function("f", syms, [ca.vertcat(*[ca.DM(o) if isinstance(o, float) else o
                                                  for o in outs])])
        return np.asarray(f(*args)).ravel()
    return call


def relative_motion(dp, dv, da, eps):
    """Relative position and velocity after eps of constant relative acceleration."""
    return dp + dv * eps + 0.5 * da * eps**2, dv + da * eps


@pytest.mark.parametrize("cubic", [True, False])
def test_braking_row_is_h_dot_and_feasible(cubic):
    rng = np.random.default_rng(0)
    row = numeric(braking_row, 3, 3)
    D, checked = 0.4, 0
    for _ in range(200):
        dp, dv = rng.normal(0, 1.0, 3), rng.normal(0, 1.0, 3)
        ai, aj = rng.uniform(0.5, 3.0, 2)
        A = ai + aj
        if np.linalg.norm(dp) < D + 0.01:
            continue
        kw = {"alpha": A, "share": ai / A, "d_safe": D, "gamma": 1.3, "cubic": cubic}
        out = row(dp, dv, **kw)
        a, b, h = out[:3], out[3], out[4]
        if h < 0:
            continue
        # h_dot from the row equals the finite difference of h along the motion
        ui, uj = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        da = ui - uj
        eps = 1e-6
        hp = row(*relative_motion(dp, dv, da, eps), **kw)[4]
        hm = row(*relative_motion(dp, dv, da, -eps), **kw)[4]
        d = np.linalg.norm(dp)
        kappa = 1.3 * h**3 if cubic else 1.3 * h
        h_dot = (b / (ai / A) - kappa * d + dp @ da) / d
        assert h_dot == pytest.approx((hp - hm) / (2 * eps), rel=1e-4, abs=1e-5)
        # feasible in the box: braking at alpha_i along dp/||dp|| meets robot i's share
        u_brake = ai * dp / d
        assert np.max(np.abs(u_brake)) <= ai + 1e-12
        assert a @ u_brake <= b + 1e-9
        checked += 1
    assert checked > 50


def test_mixed_row_is_h_dot_and_feasible():
    rng = np.random.default_rng(1)
    row = numeric(mixed_collision_rows, 3, 3, 3)
    D, checked = 0.4, 0
    for _ in range(200):
        dp = rng.normal(0, 1.0, 3)
        v_a = rng.normal(0, 1.0, 3)
        alpha = rng.uniform(0.5, 3.0)
        if np.linalg.norm(dp) < D + 0.01:
            continue
        kw = {"alpha": alpha, "share": 0.5, "d_safe": D, "gamma": 0.8, "cubic": True}
        out = row(dp, v_a, np.zeros(3), **kw)
        a_uav, b_uav, a_ugv, b_ugv, h = out[:3], out[3], out[4:6], out[6], out[7]
        if h < 0:
            continue
        u_a = rng.uniform(-2, 2, 3)
        w_g = np.r_[rng.uniform(-0.5, 0.5, 2), 0.0]  # the UGV's P velocity (held)
        eps = 1e-6

        h_at = [row(dp + (v_a - w_g) * e + 0.5 * u_a * e**2, v_a + u_a * e, np.zeros(3),
                    **kw)[7] for e in (eps, -eps)]
        kappa = 0.8 * h**3
        h_dot = (b_uav - 0.5 * kappa) - a_ugv @ w_g[:2] - a_uav @ u_a
        assert h_dot == pytest.approx((h_at[0] - h_at[1]) / (2 * eps), rel=1e-4, abs=1e-5)
        n = dp / np.linalg.norm(dp)
        assert a_uav @ (alpha * n) <= b_uav + 1e-9  # the UAV brakes away ...
        assert b_ugv >= 0.0  # ... and the UGV may stop (w = 0)
        checked += 1
    assert checked > 50


@pytest.mark.parametrize("upper", [False, True])
def test_braking_wall_row_is_h_dot_and_feasible(upper):
    rng = np.random.default_rng(2)
    row = numeric(braking_wall_row, 1, 1)
    checked = 0
    for _ in range(200):
        p, v = rng.uniform(0.01, 2.0), rng.normal(0, 1.0)
        kw = {"upper": upper, "bound": 2.0 if upper else 0.0, "alpha": 2.0, "gamma": 0.9,
              "cubic": True}
        if upper:
            p = 2.0 - p
        a, b, h = row(p, v, **kw)
        if h < 0:
            continue
        u, eps = rng.uniform(-2, 2), 1e-6
        hp = row(p + v * eps + 0.5 * u * eps**2, v + u * eps, **kw)[2]
        hm = row(p - v * eps + 0.5 * u * eps**2, v - u * eps, **kw)[2]
        assert (b - 0.9 * h**3) - a * u == pytest.approx((hp - hm) / (2 * eps), rel=1e-4,
                                                         abs=1e-5)
        assert a * (2.0 if not upper else -2.0) <= b + 1e-9  # full braking away is feasible
        checked += 1
    assert checked > 50


def velocity_repro(collision_model):
    """The pair of three_uav_kd1 that flies in parallel while closing in (velocity mode)."""
    over = {f"robots.{j}.safety.collision_model": collision_model for j in range(3)}
    env = heatmon_env.parallel_env("three_uav_kd1", action_mode="velocity", overrides=over,
                                   duration=20.0, info_mode="structured")
    env.reset(seed=0)
    dmin, info = np.inf, None
    for k in range(400):
        s = 1.0 if (k // 20) % 2 == 0 else -1.0
        acts = {"uav_0": np.array([0.6 * s, 0.3, 0.0]), "uav_1": np.array([0.6 * s, -0.3, 0.0]),
                "uav_2": np.zeros(3)}
        _, _, _, _, infos = env.step(acts)
        info = infos["uav_0"]["safety"]
        dmin = min(dmin, info["min_distance"]["collision"])
    return dmin, info["totals"], env


def test_parallel_closing_pair_stays_apart():
    dmin, totals, env = velocity_repro("relative")
    p = env.world.team.p
    assert dmin >= 0.4
    assert totals["min_distance"]["collision"] == pytest.approx(dmin)
    assert totals["violations"] == {"collision": 0, "boundary": 0}
    assert totals["failures"] == 0
    assert np.linalg.norm(p[0] - p[1]) >= 0.4


def test_parallel_closing_pair_with_the_papers_rows_is_measured_unsafe():
    dmin, totals, _ = velocity_repro("paper")
    assert dmin < 0.05  # the position-only rows let the pair close to a few centimetres
    assert totals["violations"]["collision"] > 0  # and the monitor counts it ...
    assert totals["failures"] == 0  # ... while the QP reports nothing wrong


def head_on(kinds, z=1.0, model="relative", sharing=2.0, speed=0.5, gap=2.0):
    robots = []
    for j, kind in enumerate(kinds):
        x = 2.5 + (-1 if j == 0 else 1) * gap / 2
        start = [x, 2.0, z] if kind == "uav" else [x, 2.0, 0.0 if j == 0 else np.pi]
        robots.append({"kind": kind, "start": start,
                       "safety": {"collision_model": model, "collision_sharing": sharing}})
    d = {"area": {"lx": 5.0, "ly": 4.0, "lz": 3.0}, "pois": {"positions": [[2.5, 2.0]]},
         "robots": robots, "duration": 20.0, "safety_distance": 0.5}
    w = World(load_scenario(d))
    w.reset(np.random.default_rng(0))
    v = np.array([[speed, 0.0, 0.0], [-speed, 0.0, 0.0]])
    dmin = np.inf
    for _ in range(int(2 * gap / speed / 0.05)):
        res = w.step(bezier.constant_velocity(w.team.p, v, w.horizon))
        dmin = min(dmin, res.min_distance["collision"])
    return dmin, w


@pytest.mark.parametrize("kinds, z", [(("uav", "uav"), 1.0), (("uav", "ugv"), 0.1),
                                      (("ugv", "uav"), 0.2), (("ugv", "ugv"), 0.0)])
def test_head_on_pairs_keep_the_safety_distance(kinds, z):
    dmin, w = head_on(kinds, z)
    assert dmin >= 0.5
    assert w.safety.stats.violations["collision"] == 0
    assert w.safety.stats.failures == 0
    assert w.safety.stats.interventions > 0  # the rows did act


def test_head_on_paper_rows_with_static_others_touch():
    dmin, w = head_on(("uav", "uav"), model="paper", sharing=1.0)
    assert dmin < 0.5  # each allows the whole closing rate (documented as unsafe)
    assert w.safety.stats.violations["collision"] > 0


def test_uav_avoids_a_ugv_without_safety_layer_at_constant_velocity():
    """The UGV takes no share: the UAV takes the whole constraint with its measured
    velocity (a guarantee while the UGV does not accelerate)."""
    d = {"area": {"lx": 5.0, "ly": 4.0, "lz": 3.0}, "pois": {"positions": [[2.5, 2.0]]},
         "safety_distance": 0.5,
         "robots": [{"kind": "uav", "start": [3.0, 2.0, 0.15]},
                    {"kind": "ugv", "start": [1.0, 2.05, 0.0], "safety": {"enabled": False}}]}
    w = World(load_scenario(d))
    w.reset(np.random.default_rng(0))
    w.team.v[1] = [0.4, 0.0, 0.0]  # P already moving: constant velocity from the start
    v = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])
    dmin = np.inf
    for _ in range(100):
        res = w.step(bezier.constant_velocity(w.team.p, v, w.horizon))
        dmin = min(dmin, res.min_distance["collision"])
    assert dmin >= 0.5
    assert np.linalg.norm(w.team.p[0] - [3.0, 2.0, 0.15]) > 0.2  # the UAV gave way


def test_ugv_safety_layer_is_exact_where_no_row_binds():
    """A UGV's QP variables are (v, b omega), boxed by the saturation of (30): with no
    binding row the layer changes nothing, even for commands that saturate."""
    traj = []
    for enabled in (True, False):
        d = {"area": {"lx": 6.0, "ly": 6.0}, "pois": {"positions": [[3.0, 3.0]]},
             "robots": [{"kind": "ugv", "start": [2.0, 2.0, 0.7], "safety": {"enabled": enabled}}]}
        w = World(load_scenario(d))
        w.reset(np.random.default_rng(0))
        out = []
        for k in range(40):
            v = np.array([[0.9 * np.cos(0.1 * k), 0.9 * np.sin(0.1 * k), 0.0]])  # > v_max
            w.step(bezier.constant_velocity(w.team.p, v, w.horizon))
            out.append(np.r_[w.team.p[0], w.team.theta[0]])
        traj.append(np.array(out))
    np.testing.assert_allclose(traj[0], traj[1], atol=1e-12)


def test_coupled_fallback_shares_the_braking_when_a_split_part_is_infeasible():
    """UAV 1 just above the floor and falling: the floor wants it to decelerate, its share
    of the pair's braking wants it to accelerate down. The pair's own constraint (the two
    rows summed) lets UAV 0 brake for both."""
    d = {"area": {"lx": 4.0, "ly": 4.0, "lz": 3.0}, "pois": {"positions": [[2.0, 2.0]]},
         "safety_distance": 0.5,
         "robots": [{"kind": "uav", "start": [2.0, 2.0, 0.8]},
                    {"kind": "uav", "start": [2.0, 2.0, 0.1]}]}
    w = World(load_scenario(d))
    w.reset(np.random.default_rng(0))
    w.team.p[:] = [[2.0, 2.0, 0.8], [2.0, 2.0, 0.1]]
    w.team.v[:] = [[0.0, 0.0, -0.5], [0.0, 0.0, -0.2]]
    sf = w.safety
    u, _ = sf.filter_rows(np.zeros((2, 3)))
    assert sf.stats.coupled_solves == 1 and sf.stats.failures == 0
    x = u[sf._flat_robot, sf._flat_comp]
    rows = sf.table.rows
    pair = [rows.index(("col", 0, 1)), rows.index(("col", 1, 0))]
    others = [i for i in range(len(rows)) if i not in pair]
    assert (sf.A_cbf[pair] @ x).sum() <= sf.b_cbf[pair].sum() + 1e-4  # the pair's constraint
    assert np.all(sf.A_cbf[others] @ x <= sf.b_cbf[others] + 1e-4)  # and every other row
    assert np.all(np.abs(x) <= sf.table.box + 1e-9)


def test_violations_are_measured_without_a_safety_layer():
    d = {"area": {"lx": 5.0, "ly": 4.0, "lz": 3.0}, "pois": {"positions": [[2.5, 2.0]]},
         "safety_distance": 0.5,
         "no_fly_zones": [{"center": [4.0, 3.0], "radius": 0.5, "covers_pois": True}],
         "robots": [{"kind": "uav", "start": [1.5, 2.0, 1.0], "safety": {"enabled": False}},
                    {"kind": "uav", "start": [3.5, 2.0, 1.0], "safety": {"enabled": False}},
                    {"kind": "ugv", "start": [4.0, 1.0, 1.57], "safety": {"enabled": False}}]}
    env = heatmon_env.parallel_env(d, action_mode="velocity", info_mode="structured")
    _, infos = env.reset(seed=0)
    s0 = infos["uav_0"]["safety"]
    assert s0["violations"] == {"collision": 0, "boundary": 0, "no_fly": 0}
    assert s0["min_distance"]["collision"] == pytest.approx(1.5)  # UAV 1 to the UGV, 3-D
    assert s0["safety_distance"] == 0.5
    acts = {"uav_0": np.array([0.5, 0.0, -0.4]), "uav_1": np.array([-0.5, 0.0, -0.4]),
            "ugv_2": np.array([0.0, 0.5, 0.0])}
    seen = {"collision": 0, "boundary": 0, "no_fly": 0}
    for _ in range(80):
        _, _, _, _, infos = env.step(acts)
        s = infos["uav_0"]["safety"]
        assert set(s["violations"]) == set(seen) and s["qp_failures"] == 0
        for kd in seen:
            seen[kd] += s["violations"][kd]
            assert isinstance(s["violations"][kd], int)
            assert isinstance(s["min_distance"][kd], float)
    totals = infos["uav_0"]["safety"]["totals"]
    assert totals["violations"] == seen
    assert seen["collision"] > 0 and totals["min_distance"]["collision"] < 0.5
    assert seen["boundary"] > 0 and totals["min_distance"]["boundary"] < 0.0  # UAV 1's floor
    assert seen["no_fly"] > 0 and totals["min_distance"]["no_fly"] < 0.0  # the UGV
