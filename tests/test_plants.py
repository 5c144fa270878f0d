"""Robot kinds as plant types: the registry, the team's groups, each plant against its closed form."""

from __future__ import annotations

import numpy as np
import pytest

from heatmon_env.robots import PLANTS, UAV, UGV, Plant, Team, plant, register_plant
from heatmon_env.scenario import load_scenario


def test_every_kind_of_the_schema_has_one_plant():
    assert set(PLANTS) == {"uav", "ugv"}
    assert isinstance(plant("uav"), UAV) and isinstance(plant("ugv"), UGV)
    with pytest.raises(ValueError, match=r"^kind: no robot kind 'boat'; the kinds are uav, ugv$"):
        plant("boat")
    with pytest.raises(ValueError, match="plant kind: must be new"):
        register_plant(type("Again", (Plant,), {"kind": "uav"}))


def test_the_team_runs_each_plant_once_on_its_rows():
    mixed = Team(load_scenario("uav_ugv"))
    kinds = [(pl.kind, list(np.atleast_1d(np.arange(mixed.n)[g]))) for pl, g in mixed.groups]
    assert kinds == [("uav", list(np.flatnonzero(mixed.is_uav))),
                     ("ugv", list(np.flatnonzero(~mixed.is_uav)))]
    assert not mixed.symbolic  # the UGV has no symbolic form: the numpy loop
    uavs = Team(load_scenario("three_uav_kd1"))
    assert uavs.groups[0][1] == slice(None) and uavs.symbolic
    # a velocity command's box: (v_xy, v_xy, v_z), a planar robot's v_z is 0
    j = int(np.flatnonzero(~mixed.is_uav)[0])
    assert mixed.speed_box[j].tolist() == [mixed.v_xy_max[j], mixed.v_xy_max[j], 0.0]


def test_a_uav_step_is_the_double_integrator_and_a_ugv_step_its_arc():
    team = Team(load_scenario("uav_ugv"))
    p0, v0, th0 = team.p.copy(), team.v.copy(), team.theta.copy()
    u = np.tile([0.5, -0.3, 0.2], (team.n, 1))
    dt = 0.01
    k = team.ugv
    v, w = UGV.commands(team, k, u)  # (30) at the step's start heading
    mid = team.integrate(u, dt)
    g = team.uav
    np.testing.assert_allclose(team.p[g], p0[g] + dt * v0[g] + 0.5 * dt**2 * u[g], atol=1e-15)
    np.testing.assert_allclose(mid[g], p0[g] + 0.5 * dt * v0[g] + 0.125 * dt**2 * u[g],
                               atol=1e-15)
    assert np.all(np.abs(v) <= team.limits.v_max[k]) and np.all(team.p[k, 2] == 0.0)
    np.testing.assert_allclose(team.theta[k], th0[k] + w * dt, atol=1e-15)


def test_the_velocity_bound_is_the_plants():
    sc = load_scenario("uav_ugv")
    sides = np.array([sc.area.lx, sc.area.ly, sc.area.lz])
    for r in sc.robots:
        b = plant(r.kind).velocity_bound(r, sides)
        if r.kind == "uav":
            np.testing.assert_allclose(b, np.sqrt(2 * r.a_max * sides))
        else:
            assert b[2] == 0.0 and b[0] == pytest.approx(np.hypot(r.v_max, r.b * r.omega_max))
