"""Batteries: drain and charge follow the model, the energy row keeps enough energy to fly
home, robots that run out leave the team, bad energy sections are refused, observations
of scenarios without batteries keep their layout."""

import numpy as np
import pytest

import heatmon_env
from agents.base import make_policy
from heatmon_env import bezier
from heatmon_env.energy import ABSENT_POSITION, Battery, uav_drain
from heatmon_env.robots import Team
from heatmon_env.safety.energy_row import EnergyRowParams, speed_envelope
from heatmon_env.safety.energy_stress import PATTERNS, run_energy_scenario
from heatmon_env.scenario import ScenarioError, list_configs, load_scenario
from heatmon_env.world import World

CONFIG = "three_uav_battery"


def _one_robot(**energy):
    """The battery scenario with uav_0 only, its energy section updated."""
    sc = load_scenario(CONFIG).model_dump()
    sc["robots"] = sc["robots"][:1]
    sc["robots"][0]["start"] = [2.0, 3.5, 1.0]  # far from the station
    sc["energy"] = {**sc["energy"], "initial": 60.0, **energy}
    return sc


# ---------------------------------------------------------------------- the model
def test_one_step_of_drain_is_the_integral_of_the_power():
    sc = load_scenario(_one_robot())
    e = sc.energy
    team = Team(sc)
    bat = Battery(sc, team)
    p0 = np.array([[2.0, 3.5, 1.0]])  # far from the station
    v0 = np.array([[0.3, -0.4, 0.1]])
    u = np.array([[1.5, 0.5, -2.0]])
    dt = 0.005
    team.p[:], team.v[:] = p0 + v0 * dt, v0 + u * dt
    bat.step(p0, v0, u, dt)
    t = np.linspace(0.0, dt, 20001)
    speed2 = np.sum((v0 + u * t[:, None]) ** 2, axis=1)
    power = e.uav_power.p_hover + e.uav_power.c_v * speed2  # P = p_hover + c_v ||v||^2
    spent = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))
    assert 60.0 - bat.E[0] == pytest.approx(spent, rel=1e-9)
    d = e.uav_power
    assert uav_drain(v0[0], u[0], dt, d.p_hover, d.c_v) == pytest.approx(spent, rel=1e-9)


def test_hovering_a_control_period_costs_p_hover_times_the_period():
    env = heatmon_env.parallel_env(_one_robot(cbf=False))
    env.reset(seed=0)
    w = env.world
    p = w.team.p[0].copy()
    env.step({"uav_0": bezier.hold(p).ravel()})
    # at rest on its own position the tracker asks for nothing: only hover drain
    assert 60.0 - w.battery.E[0] == pytest.approx(1.0 * 0.05, rel=1e-9)


@pytest.mark.parametrize("start, expected", [(50.0, 50.0 + 6.0 * 0.05), (59.9, 60.0)])
def test_charging_at_a_station_raises_energy_at_the_rate_capped_at_capacity(start, expected):
    sc = _one_robot(initial=start)
    sc["robots"][0]["start"] = [1.25, 0.5, 1.0]  # on the station, at rest
    env = heatmon_env.parallel_env(sc)
    _, infos = env.reset(seed=0)
    obs, _, _, _, infos = env.step({"uav_0": bezier.hold(env.world.team.p[0]).ravel()})
    assert env.world.battery.E[0] == pytest.approx(expected, abs=1e-12)
    assert infos["uav_0"]["battery_charging"] == 1 and infos["uav_0"]["battery_charges"] == 1
    bat = env.structured_infos["uav_0"]["battery"]  # the nested view says the same
    assert bat["charging"] and bat["charges"] == 1 and bat["energy"] == pytest.approx(expected)
    assert obs["uav_0"][-1] == pytest.approx(expected / 60.0, abs=1e-6)  # energy fraction


# ---------------------------------------------------------------------- the energy row
def test_the_packaged_scenario_is_inside_the_rows_speed_envelope():
    sc = load_scenario(CONFIG)
    pr = EnergyRowParams.from_scenario(sc)
    for r in sc.robots:
        assert speed_envelope(r.a_max, pr) >= r.v_xy_max


def test_fast_random_check_of_the_energy_row():
    res = [run_energy_scenario(seed, 10) for seed in range(len(PATTERNS))]
    assert sum(r.energy_interventions for r in res) > 0  # the row had work to do
    assert [r for r in res if r.violations or r.depleted] == []


@pytest.mark.slow
def test_the_energy_row_holds_over_hundreds_of_random_runs():
    res = [run_energy_scenario(seed, 8) for seed in range(300)]
    assert len(res) == 300
    assert {r.pattern for r in res} == set(PATTERNS)
    bad = [r for r in res if r.violations or r.depleted]
    assert bad == [], f"energy below the reserve away from a station: {bad[:3]}"
    assert min(r.min_margin for r in res) >= 0.0
    assert sum(r.energy_interventions for r in res) > 1000  # near the limit, it binds


def test_without_the_row_the_same_start_runs_out_and_is_measured():
    sc = _one_robot(cbf=False, initial=3.5)
    sc["robots"][0]["start"] = [2.0, 4.0, 1.0]
    w = World(load_scenario(sc))
    w.reset(np.random.default_rng(0))
    for _ in range(80):
        w.step(bezier.constant_velocity(w.team.p, np.array([[0.0, -0.5, 0.0]]), w.horizon))
    st = w.safety.stats
    assert st.violations["energy"] > 0 and st.battery["depleted"] == [0]


# ---------------------------------------------------------------------- team shrink
@pytest.mark.parametrize("policy", ["nmpc", "ptf"])
def test_a_robot_that_runs_out_leaves_the_team_and_the_others_go_on(policy):
    team = make_policy(policy, ["uav_0", "uav_1", "uav_2"])
    env = heatmon_env.parallel_env(CONFIG, duration=3.0, action_mode=team.action_mode,
                                   **{"energy.cbf": False, "energy.initial": [60.0, 60.0, 0.3]})
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    problems = {a: (id(p.problem), id(getattr(p.problem, "solver", None)))
                for a, p in team.policies.items()} if policy == "nmpc" else None
    died, steps = None, 0
    while env.agents:
        obs, rew, term, _, infos = env.step(team.act(obs, infos))
        steps += 1
        if term.get("uav_2"):
            died = steps
            assert "uav_2" in obs and rew["uav_2"] == rew["uav_0"]
            assert not term["uav_0"] and not term["uav_1"]
            assert env.agents == ["uav_0", "uav_1"]
        elif died is not None:
            assert set(obs) == {"uav_0", "uav_1"} and not any(term.values())
            other = env.structured_infos["uav_0"]["others"]["uav_2"]
            np.testing.assert_array_equal(other["position"], ABSENT_POSITION)
            np.testing.assert_array_equal(other["control_points"], bezier.hold(ABSENT_POSITION))
            np.testing.assert_array_equal(infos["uav_0"]["others_position"][1], ABSENT_POSITION)
            assert infos["uav_0"]["battery_present_uav_2"] == 0
            o = obs["uav_0"]
            m = env.n_pois
            assert not o[9 + 3 * m + 15:9 + 3 * m + 30].any()  # uav_2's block: zeros
            assert o[-1] == 0.0 and o[-2] == 1.0  # presence bits: uav_1 in, uav_2 out
    assert died is not None and died < 20
    assert steps == env.scenario.n_steps  # the others' rollout ran to the end
    assert env.world.battery.summary()["depleted"] == [2]
    assert sum(env.world.safety.stats.violations.values()) >= 1  # its fall below the reserve
    assert infos["uav_0"]["safety_total_violations_energy"] >= 1  # in the arrays view too
    if policy == "nmpc":
        assert problems == {a: (id(p.problem), id(getattr(p.problem, "solver", None)))
                            for a, p in team.policies.items()}  # not rebuilt
        assert all(p.failures == 0 for p in team.policies.values())
        assert len(team.policies["uav_0"].stats().solve_time) == steps


# ---------------------------------------------------------------------- configuration
@pytest.mark.parametrize("field, value, message", [
    ("capacity", float("nan"), "energy.capacity: must be a finite number > 0 (got nan)"),
    ("charge_rate", -1.0, "energy.charge_rate: must be > 0 (got -1.0)"),
    ("reserve", -0.5, "energy.reserve: must be >= 0 (got -0.5)"),
    ("uav_power", {"p_hover": 1.0, "c_v": -0.1},
     "energy.uav_power.c_v: must be >= 0 (got -0.1)"),
    ("initial", 70.0, "energy.initial: must be in (0, capacity 60.0] (got 70.0)"),
    ("stations", [{"position": [3.0, 1.0], "radius": 0.5}],
     "energy.stations.0.position: must lie inside the area [0, 2.5] x [0, 4.5]"),
    ("stations", [], "energy.stations: "),
    ("reserve", 0.5, "energy.reserve: must be > 0.6953"),
    ("return_speed", 0.9, "energy.return_speed: must be <= robots.0.v_xy_max 0.7 (got 0.9)"),
])
def test_bad_energy_config_is_refused_in_one_line(field, value, message):
    sc = _one_robot(**{field: value})
    with pytest.raises(ScenarioError) as err:
        load_scenario(sc)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(message), text


def test_the_batched_env_refuses_batteries_in_one_line():
    from heatmon_env.vector import BatchWorld

    with pytest.raises(ValueError, match=r"^energy: the batched env does not model batteries"):
        BatchWorld(load_scenario(CONFIG), 2)


@pytest.mark.parametrize("name", [n for n in list_configs() if n != CONFIG])
def test_observations_without_an_energy_section_keep_their_layout(name):
    sc = load_scenario(name)
    assert sc.energy is None and "energy" not in sc.model_dump()
    env = heatmon_env.parallel_env(sc)
    obs, infos = env.reset(seed=0)
    n, m = len(sc.robots), env.n_pois  # POI slots (with events: M_max)
    size = 9 + 3 * m + 15 * (n - 1) if sc.events is None else env._obs_plus.shape[1]
    for a in env.possible_agents:  # (POI events have their own layout, with nothing added)
        assert env.observation_space(a).shape == (size,)
        assert obs[a].shape == env.observation_space(a).shape
        assert not [k for k in infos[a] if "battery" in k or k.endswith("_energy")]
        assert "battery" not in env.structured_infos[a]
    assert env.world.battery is None


def test_with_batteries_the_observation_appends_energy_and_presence():
    env = heatmon_env.parallel_env(CONFIG)
    obs, _ = env.reset(seed=0)
    base = 9 + 3 * 5 + 15 * 2
    assert env.observation_space("uav_0").shape == (base + 3,)
    np.testing.assert_allclose(obs["uav_2"][base:], [30.0 / 60.0, 1.0, 1.0], atol=1e-6)
    no_batteries = load_scenario(CONFIG).model_dump()  # the same team and map, no batteries
    del no_batteries["energy"]
    plain = heatmon_env.parallel_env(no_batteries)
    plain_obs, _ = plain.reset(seed=0)
    np.testing.assert_array_equal(obs["uav_2"][:base], plain_obs["uav_2"])


# ---------------------------------------------------------------------- the row itself
def _row_function(pr: EnergyRowParams, a_max: float):
    import casadi as ca

    from heatmon_env.safety.energy_row import energy_row

    p, v, E = ca.SX.sym("p", 3), ca.SX.sym("v", 3), ca.SX.sym("E")
    g = pr.gamma
    a, b, h = energy_row(p, v, E, pr, a_max, lambda x: g * x**3)
    return ca.Function("row", [p, v, E], [a, b, h])


def _random_states(rng, sc, pr, count: int, speed: float):
    """States outside the station with h >= 0 and speeds up to ``speed``."""
    f = _row_function(pr, sc.robots[0].a_max)
    out = []
    while len(out) < count:
        p = np.r_[rng.uniform(0, 2.5), rng.uniform(0, 4.5), rng.uniform(0.3, 2.5)]
        if np.linalg.norm(p[:2] - pr.stations[0]) <= pr.radii[0]:
            continue
        d = rng.normal(size=3)
        v = d / np.linalg.norm(d) * rng.uniform(0, speed)
        E = rng.uniform(0.0, 40.0)
        a, b, h = (np.asarray(x, float).ravel() for x in f(p, v, E))
        if h[0] >= 0:
            out.append((p, v, E, a, b[0], h[0]))
    return f, out


def test_the_energy_row_is_feasible_in_the_box_inside_the_speed_envelope():
    sc = load_scenario(CONFIG)
    pr = EnergyRowParams.from_scenario(sc)
    a_max = sc.robots[0].a_max
    _, states = _random_states(np.random.default_rng(1), sc, pr, 1000,
                               speed_envelope(a_max, pr))
    # the least a^T u over the box |u_k| <= a_max is -a_max ||a||_1
    slack = [b + a_max * np.abs(a).sum() for _, _, _, a, b, _ in states]
    assert min(slack) >= 0.0


def test_the_energy_rows_h_dot_is_the_derivative_of_h():
    sc = load_scenario(CONFIG)
    pr = EnergyRowParams.from_scenario(sc)
    a_max = sc.robots[0].a_max
    rng = np.random.default_rng(2)
    f, states = _random_states(rng, sc, pr, 200, 1.0)
    eps, checked = 1e-6, 0
    for p, v, E, a, b, h in states:
        u = rng.uniform(-a_max, a_max, 3)
        e_dot = -(pr.p_hover + pr.c_v * v @ v)  # the drain, (P = p_hover + c_v ||v||^2)

        def h_at(s, p=p, v=v, E=E, u=u, e_dot=e_dot):
            return float(f(p + s * v + 0.5 * s * s * u, v + s * u, E + s * e_dot)[2])

        fd = (h_at(eps) - h_at(-eps)) / (2 * eps)
        kappa = pr.gamma * h**3
        rad, dl = pr.radii[0], 0.5 * pr.radii[0]
        d_s = np.hypot(np.linalg.norm(p[:2] - pr.stations[0]), dl) - np.hypot(rad, dl)
        if E - pr.reserve - pr.e_m * d_s > 1e-3:  # g > 0: h is smooth there
            checked += 1
            assert fd == pytest.approx(b - kappa - a @ u, rel=1e-4, abs=1e-4)
    assert checked > 50


def test_the_pettingzoo_api_holds_through_a_death():
    from pettingzoo.test import parallel_api_test

    env = heatmon_env.parallel_env(CONFIG, duration=1.0,
                                   **{"energy.cbf": False, "energy.initial": [60.0, 60.0, 0.2]})
    parallel_api_test(env, num_cycles=25)
    env.reset(seed=0)
    lengths = []
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
        lengths.append(len(env.agents))
    assert 2 in lengths  # uav_2 ran out, the two others went on


def test_batteries_compose_with_the_heat_consensus():
    # each agent's own heat estimate, and the batteries' block after it (tests/test_extensions.py
    # runs every pair of extensions)
    env = heatmon_env.parallel_env(CONFIG, duration=0.5, info_mode="structured",
                                   **{"communication.heat_map": "consensus"})
    obs, infos = env.reset(seed=0)
    assert env._comms.consensus and "battery" in infos["uav_0"]
    obs, *_, infos = env.step({})
    assert infos["uav_0"]["xi_error"].shape == (env.n_pois,)


@pytest.mark.parametrize("handover, message", [
    ({"low": 0.9, "full": 0.8}, "energy.handover.low: must be in [0, full 0.8)"),
    ({"full": 1.5}, "energy.handover.full: must be in (0, 1] (got 1.5)"),
    ({"low": float("nan")}, "energy.handover.low: must be a finite number"),
])
def test_the_hand_over_is_the_policies_and_refused_by_them_in_one_line(handover, message):
    from agents.charging import handover_settings

    sc = load_scenario(_one_robot(handover=handover))  # the world passes it through
    with pytest.raises(ValueError) as err:
        handover_settings(sc)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
