"""The energy barrier in a team: robots that hover, block or chase each other all fly
home, none runs out, none comes closer than the safety distance; the settings under which
that promise could not hold are refused in one line; an action for a robot that left the
team is refused."""

import numpy as np
import pytest

import heatmon_env
from heatmon_env import bezier
from heatmon_env.energy_limits import speed_cap
from heatmon_env.safety.battery_study import POLICIES, run_battery_case
from heatmon_env.safety.energy_row import EnergyRowParams, speed_envelope
from heatmon_env.safety.stress import PATTERNS, reference_plan
from heatmon_env.scenario import ScenarioError, load_scenario
from heatmon_env.world import World

CONFIG = "three_uav_battery"


def _hover(env) -> dict:
    return {a: np.zeros(3, np.float32) for a in env.agents}


def _run_hovering(**overrides):
    """Every robot told only to hover (zero velocity) until the end; the world's stats."""
    env = heatmon_env.parallel_env(CONFIG, action_mode="velocity", **overrides)
    env.reset(seed=0)
    while env.agents:
        env.step(_hover(env))
    return env.world


def _assert_kept(world):
    st = world.safety.stats
    assert st.battery["depleted"] == []
    assert st.violations == {"collision": 0, "boundary": 0, "energy": 0}
    assert st.min_distance["collision"] >= world.scenario.safety_distance
    assert st.min_distance["energy"] >= 0.0
    assert st.failures == 0 and st.energy_relaxed == 0  # off the pads the row always held


def test_a_hovering_robot_behind_another_flies_home_over_it():
    # uav_2 starts with 12 J behind uav_1 on the line to the station where uav_0 sits:
    # its row binds at once and it flies home in its own layer, over uav_1 and uav_0
    w = _run_hovering(duration=14.0, **{"energy.initial": [60.0, 45.0, 12.0]})
    _assert_kept(w)
    st = w.safety.stats
    assert st.battery["charges"][2] >= 1  # it reached the pad and charged
    assert np.hypot(*(w.team.p[2, :2] - w.battery.stations[0])) <= 0.5
    assert st.energy_interventions > 0


@pytest.mark.slow
def test_hovering_robots_in_the_battery_scenario_all_fly_home_and_none_runs_out():
    w = _run_hovering()  # the whole 150 s: uav_2 and uav_1 each reach the pad in turn
    _assert_kept(w)
    assert w.t == pytest.approx(150.0)
    assert all(c >= 1 for c in w.safety.stats.battery["charges"])


def _adversarial(pattern: str, periods: int, seed: int = 0):
    sc = load_scenario(CONFIG, duration=periods * 0.05,
                       **{"energy.initial": [14.0, 12.0, 11.0]})  # the rows bind at once
    rng = np.random.default_rng(seed)
    w = World(sc)
    w.reset(rng)
    plan = reference_plan(rng, sc, pattern)
    for k in range(periods):
        w.step(plan(k, w.team.p.copy()))
    return w.safety.stats, sc.safety_distance


@pytest.mark.parametrize("pattern", ["converge", "swap", "chase", "head_on", "bezier"])
def test_adversarial_references_bring_no_two_uavs_closer_than_the_safety_distance(pattern):
    st, d = _adversarial(pattern, 40)
    assert st.violations["collision"] == 0 and st.min_distance["collision"] >= d
    assert st.violations["energy"] == 0 and st.battery["depleted"] == []


@pytest.mark.slow
@pytest.mark.parametrize("pattern", PATTERNS)
def test_adversarial_references_over_a_minute_keep_collisions_and_energy(pattern):
    st, d = _adversarial(pattern, 1200, seed=1)
    assert st.violations["collision"] == 0 and st.min_distance["collision"] >= d
    assert st.failures == 0


def test_twenty_random_battery_runs_keep_the_promise():
    res = [run_battery_case(seed, 12) for seed in range(20)]
    assert {r.policy for r in res} == set(POLICIES)
    assert {r.n_uav for r in res} >= {1, 2, 3}
    assert [r for r in res if r.energy_violations or r.depleted or r.collision_violations] == []
    assert min(r.min_distance_ratio for r in res) >= 1.0
    assert min(r.min_margin for r in res) >= 0.0
    assert sum(r.energy_interventions for r in res) > 1000  # near the limit, the row binds


def test_the_speed_row_holds_the_planar_speed_at_its_cap():
    sc = load_scenario(CONFIG, duration=3.0)
    w = World(sc)
    w.reset(np.random.default_rng(0))
    far = np.array([[2.4, 4.4, 0.35], [0.1, 4.4, 1.5], [2.4, 0.1, 2.65]])
    fastest = 0.0
    for _ in range(60):  # a curve to a far corner in one horizon asks for ~4 m/s
        w.step(bezier.constant_velocity(w.team.p, (far - w.team.p) / 0.4, w.horizon))
        fastest = max(fastest, float(np.linalg.norm(w.team.v[:, :2], axis=1).max()))
    pr = w.safety.table.energy
    assert fastest <= pr.caps.max() + 1e-3
    assert fastest > 0.9 * pr.caps.max()  # and it does fly that fast


def test_the_packaged_speed_cap_lies_inside_the_rows_envelope():
    sc = load_scenario(CONFIG)
    pr = EnergyRowParams.from_scenario(sc)
    r = sc.robots[0]
    env = speed_envelope(r.a_max, pr)
    assert env == pytest.approx(0.961, abs=1e-3)
    assert pr.caps == pytest.approx([speed_cap(r.v_xy_max, env)] * 3)
    assert sc.energy.return_speed < pr.caps[0] < env < np.sqrt(2) * r.v_xy_max


def test_the_layers_are_cut_from_the_height_and_the_collision_rows_left_out():
    sc = load_scenario(CONFIG)
    pr = EnergyRowParams.from_scenario(sc)
    np.testing.assert_allclose(pr.layers, [[0.0, 0.7], [1.15, 1.85], [2.3, 3.0]])
    w = World(sc)
    kinds = {kd for kd, _, _ in w.safety.table.rows}
    assert kinds == {"lo", "hi", "en", "spd"}  # no collision rows: the layers keep them apart
    with_ugv = load_scenario(CONFIG).model_dump()
    with_ugv["robots"].append({"kind": "ugv", "name": "ugv_0", "start": [2.0, 2.0, 0.0]})
    with_ugv["energy"]["initial"] = [60.0, 45.0, 30.0, 60.0]
    with pytest.raises(ScenarioError, match=r"^robots\.0\.start: z must lie in its altitude"
                       r" layer \[0\.45, 1\]"):
        load_scenario(with_ugv)  # with a UGV the layers start at D + 0.05 above the ground


def _three(**energy):
    sc = load_scenario(CONFIG).model_dump()
    sc["energy"] = {**sc["energy"], **energy}
    return sc


def _refused(sc, message):
    with pytest.raises(ScenarioError) as err:
        load_scenario(sc)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(message), text


_LAYERS_DO_NOT_FIT = ("energy.layers: 3 UAVs need 2 gaps of 1.55 m between their altitude layers,"
                      " each layer 0.397 m thick or more, more than the 3 m of height in [0, 3]"
                      " (at most 2 UAVs)")
_LAYERS_TOO_CLOSE = ("energy.layers.1: must be at least safety_distance + 0.05 = 0.45 m from"
                     " energy.layers.0, got 0.3 m")
_STATION_IN_MARGIN = ("energy.stations.0.position: must lie at least"
                      " robots.0.safety.boundary_margin 0.2 inside the area")
_CAP_LOSES_GAP = ("robots.0.v_xy_max: its planar speed cap 0.955 m/s (sqrt(2) v_xy_max, at most"
                  " 0.98 x the energy row's envelope 0.975 m/s) must let a UAV flying straight"
                  " home gain energy gap")


@pytest.mark.parametrize("change, message", [
    ({"safety_distance": 1.5}, _LAYERS_DO_NOT_FIT),
    ({"energy.layers": [[0.0, 0.3], [1.15, 1.85], [2.3, 3.0]]},
     "energy.layers.0: must be at least 0.397 m thick (its two braking walls at a_max 2)"),
    ({"robots.1.start": [1.25, 2.25, 1.0]},
     "robots.1.start: z must lie in its altitude layer [1.15, 1.85]"),
    ({"robots.2.start": [1.25, 3.7, 1.0]}, "robots.1.start: z must lie in its altitude layer"),
    ({"energy.layers": [[0.0, 0.7], [1.0, 1.85], [2.3, 3.0]]}, _LAYERS_TOO_CLOSE),
    ({"energy.layers": [[0.0, 0.7], [1.15, 1.85]]},
     "energy.layers: must be 'auto' or one [z_lo, z_hi] per UAV (3), got 2"),
    ({"energy.layers": [[0.5, 0.2], [1.15, 1.85], [2.3, 3.0]]},
     "energy.layers: layer 0 must be [z_lo, z_hi] with z_lo <= z_hi"),
    ({"energy.initial": [60.0, 45.0, 9.0]},
     "energy.initial: robots.2 (uav_2) must start with at least 10.08 J"),
    ({"robots.1.safety.enabled": False}, "robots.1.safety.enabled: must be true with energy.cbf"),
    ({"robots.0.safety.boundary_model": "hocbf"},
     "robots.0.safety.boundary_model: must be 'braking' with energy.cbf"),
    ({"no_fly_zones": [{"center": [2.0, 2.0], "radius": 0.2}], "robots.0.safety.no_fly": True},
     "no_fly_zones: not supported with energy.cbf for UAVs that avoid them (robots.0)"),
    ({"robots.0.safety.boundary_margin": 0.2,
      "energy.stations": [{"position": [1.25, 0.1], "radius": 0.5}]}, _STATION_IN_MARGIN),
    ({"energy.return_speed": 0.9, **{f"robots.{j}.v_xy_max": 0.9 for j in range(3)}},
     _CAP_LOSES_GAP),
])
def test_settings_that_would_break_the_promise_are_refused_in_one_line(change, message):
    sc = load_scenario(CONFIG).model_dump()
    from heatmon_env.config_files import apply_overrides

    apply_overrides(sc, change, ScenarioError)
    _refused(sc, message)


def test_an_area_too_narrow_for_two_braking_walls_is_refused():
    sc = load_scenario(CONFIG).model_dump()
    sc["robots"] = [{**sc["robots"][0], "start": [0.2, 0.2, 1.0], "a_max": 1.0}]
    sc["area"] = {"lx": 0.4, "ly": 4.5, "lz": 3.0}
    sc["pois"] = {"positions": [[0.2, 1.0]], "xi0": 1.0}
    sc["energy"] = {**sc["energy"], "initial": 60.0,
                    "stations": [{"position": [0.2, 0.5], "radius": 0.3}]}
    _refused(sc, "area.lx: must be at least 0.5 m with energy.cbf (robots.0's two braking walls"
             " at a_max 1, and its margins), got 0.4")


def test_the_checks_apply_to_the_energy_row_only():
    sc = _three(cbf=False, initial=[60.0, 45.0, 1.0])
    sc["robots"][1]["start"] = [1.25, 2.25, 0.35]  # same altitude, far apart: allowed
    sc["no_fly_zones"] = [{"center": [2.0, 2.0], "radius": 0.2}]
    assert load_scenario(sc).energy.cbf is False


def test_an_action_for_a_robot_that_left_the_team_is_counted_and_dropped():
    env = heatmon_env.parallel_env(CONFIG, action_mode="velocity", duration=2.0,
                                   **{"energy.cbf": False, "energy.initial": [60.0, 60.0, 0.2]})
    obs, _ = env.reset(seed=0)
    while "uav_2" in env.agents:
        obs, _, _, _, infos = env.step(_hover(env))
    assert "uav_2" in obs  # its last observation: a loop over obs acts for it once more
    assert infos["uav_0"]["battery_ignored_actions_uav_2"] == 0
    p = env.world.team.p.copy()
    for k in (1, 2):
        _, _, _, _, infos = env.step({a: np.ones(3, np.float32) * 0.5 for a in obs})
        assert infos["uav_0"]["battery_ignored_actions_uav_2"] == k
        assert env.structured_infos["uav_1"]["battery"]["ignored_actions"] == {
            "uav_0": 0, "uav_1": 0, "uav_2": k}
    np.testing.assert_array_equal(env.world.team.p[2], p[2])  # parked: it never moved
    assert env.agents == ["uav_0", "uav_1"]
    env.reset(seed=0)
    _, _, _, _, infos = env.step(_hover(env))
    assert infos["uav_0"]["battery_ignored_actions_uav_2"] == 0  # a new episode


@pytest.mark.parametrize("seed", [212, 261])
def test_with_two_stations_a_uav_keeps_to_the_station_whose_safe_set_holds_it(seed):
    # two random runs of the study with two stations in which, before a station's value
    # was negative where its gap is, a UAV that had drained on one pad was let off it
    # towards the other station (flying at it fast, g_dot > 0 there) with less than the
    # reserve: 192 energy violations in run 212, a robot that ran out in run 261
    r = run_battery_case(seed, 60)
    assert r.energy_violations == 0 and r.depleted == 0
    assert r.min_margin >= 0.0


def test_an_nmpc_height_outside_its_layer_is_refused_by_the_nmpc():
    from agents.nmpc.config import scenario_settings

    sc = load_scenario(CONFIG, **{"robots.0.nmpc.z_d": 1.0})
    with pytest.raises(ValueError, match=r"^robots\.0\.nmpc\.z_d: must lie in its altitude"
                       r" layer \[0, 0\.7\]"):
        scenario_settings(sc, 0)
