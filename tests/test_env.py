"""The PettingZoo environment: API checkers, determinism, spaces, rewards, rendering.

Scenarios are named by their packaged config, so the tests run from any directory.
"""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from short_scenarios import short

import heatmon_env
from heatmon_env import ScenarioError
from heatmon_env.scenario import list_configs

CONFIGS = list_configs()


def short_env(path, **kw):
    """The config over 1 s; its POI events (if any) moved into that second in proportion."""
    return heatmon_env.parallel_env(short(path, 1.0), **kw)


@pytest.mark.parametrize("path", CONFIGS)
def test_parallel_api(path):
    env = short_env(path)
    parallel_api_test(env, num_cycles=25)
    # the same space object on every call
    a = env.possible_agents[0]
    assert env.observation_space(a) is env.observation_space(a)
    assert env.action_space(a) is env.action_space(a)


@pytest.mark.parametrize("path", CONFIGS)
def test_parallel_seed(path):
    parallel_seed_test(lambda: short_env(path))


def rollout(path, seed, steps, action_seed=0, **kw):
    env = heatmon_env.parallel_env(path, **kw)
    obs, _ = env.reset(seed=seed)
    for a in env.possible_agents:
        env.action_space(a).seed(action_seed + env.possible_agents.index(a))
    out = [np.concatenate([obs[a] for a in env.agents])]
    rewards = []
    for _ in range(steps):
        acts = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, *_ = env.step(acts)
        out.append(np.concatenate([obs[a] for a in env.possible_agents if a in obs]))
        rewards.append(list(rew.values()))
    return np.array(out), np.array(rewards), env


@pytest.mark.parametrize("path", ["campaign_scenario", "uav_ugv", "three_uav_kd1"])
def test_multistep_determinism(path):
    """Same seed, same actions -> the same trajectory over many steps, not just one."""
    o1, r1, _ = rollout(path, seed=7, steps=60)
    o2, r2, _ = rollout(path, seed=7, steps=60)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, _, _ = rollout(path, seed=8, steps=60, action_seed=1)
    assert not np.array_equal(o1, o3)


def test_random_pois_depend_on_seed_only():
    e = heatmon_env.parallel_env("campaign_scenario")
    e.reset(seed=3)
    a = e.world.poi_xy.copy(), e.world.xi0.copy()
    e.reset(seed=4)
    assert not np.array_equal(a[0], e.world.poi_xy)
    e.reset(seed=3)
    np.testing.assert_array_equal(a[0], e.world.poi_xy)
    np.testing.assert_array_equal(a[1], e.world.xi0)
    gen = e.scenario.pois.random
    (x0, x1), (y0, y1) = gen.region
    assert np.all((a[0][:, 0] >= x0) & (a[0][:, 0] <= x1))
    assert np.all((a[0][:, 1] >= y0) & (a[0][:, 1] <= y1))
    assert np.all((a[1] >= gen.xi0[0]) & (a[1] <= gen.xi0[1]))


def test_observations_in_space_and_layout():
    env = heatmon_env.parallel_env("three_uav_kd1", duration=2.0)
    obs, infos = env.reset(seed=0)
    a = "uav_1"
    o = obs[a]
    assert o.dtype == np.float32 and env.observation_space(a).contains(o)
    assert np.all(np.isfinite(env.observation_space(a).low))
    assert np.all(np.isfinite(env.observation_space(a).high))
    m, n = env.n_pois, env.n_agents
    assert o.shape == (9 + 3 * m + 15 * (n - 1),)
    info = infos[a]
    np.testing.assert_allclose(o[:3], info["position"], rtol=1e-6)
    poi = o[9:9 + 3 * m].reshape(m, 3)
    np.testing.assert_allclose(poi[:, :2], info["poi_xy"] - info["position"][:2], rtol=1e-6)
    np.testing.assert_allclose(poi[:, 2], info["xi"], rtol=1e-6)
    other = o[9 + 3 * m:].reshape(n - 1, 15)
    np.testing.assert_allclose(other[0, :3], info["others_position"][0]  # uav_0, first
                               - info["position"], atol=1e-6)
    for _ in range(10):
        obs, *_ = env.step({ag: env.action_space(ag).sample() for ag in env.agents})
        assert all(env.observation_space(ag).contains(obs[ag]) for ag in obs)
    s = env.state()
    assert env.state_space.contains(s)


@pytest.mark.parametrize("scale", [1.0, 0.01])
def test_reward_is_shared_negative_heat_cost(scale):
    env = heatmon_env.parallel_env("three_uav_kd1", duration=1.0, reward_scale=scale)
    env.reset(seed=0)
    xi_before = env.world.xi.copy()
    act = {a: np.tile(env.world.team.p[i], 4).astype(np.float32)
           for i, a in enumerate(env.agents)}
    _, rew, _, _, infos = env.step(act)
    values = set(rew.values())
    assert len(values) == 1
    r = values.pop()
    cost = infos["uav_0"]["cost"]  # unscaled
    assert isinstance(r, float) and r < 0
    assert r == pytest.approx(-scale * cost, rel=1e-12)
    # the cost is the period's integral of xi^T H xi (H = I here): trapezoid of its ends
    xi_after = env.world.xi
    approx = 0.5 * (xi_before @ xi_before + xi_after @ xi_after) * env.scenario.control_dt
    assert cost == pytest.approx(approx, rel=1e-3)


def test_truncation_and_agents_removed():
    env = heatmon_env.parallel_env("single_uav", duration=0.5)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
        steps += 1
        assert not any(term.values())
        assert all(isinstance(v, bool) for v in trunc.values())
    assert steps == env.scenario.n_steps == round(0.5 / env.scenario.control_dt)
    assert all(trunc.values()) and env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})  # nothing left to step, as PettingZoo's envs
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"uav_0": env.action_space("uav_0").sample()})


def test_velocity_action_mode_moves_robot():
    env = heatmon_env.parallel_env("single_uav", action_mode="velocity", duration=5.0)
    env.reset(seed=0)
    sp = env.action_space("uav_0")
    uav = env.scenario.robots[0]
    assert sp.shape == (3,)
    np.testing.assert_allclose(sp.high, [uav.v_xy_max, uav.v_xy_max, uav.v_z_max], rtol=1e-6)
    np.testing.assert_array_equal(sp.low, -sp.high)
    speed = 0.7 * uav.v_xy_max
    for _ in range(40):
        *_, infos = env.step({"uav_0": np.array([0.0, speed, 0.0], np.float32)})
    v = infos["uav_0"]["velocity"]
    assert v[1] == pytest.approx(speed, abs=1e-3) and abs(v[0]) < 1e-3


def test_aec_env():
    from pettingzoo.test import api_test

    api_test(heatmon_env.env("uav_ugv", duration=0.5), num_cycles=10)


def test_bad_modes_raise():
    with pytest.raises(ValueError, match="render_mode"):
        heatmon_env.parallel_env("single_uav", render_mode="screen")
    with pytest.raises(ValueError, match="action_mode"):
        heatmon_env.parallel_env("single_uav", action_mode="torque")
    with pytest.raises(ScenarioError, match="duration"):
        heatmon_env.parallel_env("single_uav", duration=-1)


def test_versioned_module_follows_pettingzoo():
    from heatmon_env import heatmon_v0

    par = heatmon_v0.parallel_env("single_uav", duration=0.5)
    assert isinstance(par, heatmon_v0.HeatMonitoringEnv)
    assert par.metadata["name"] == heatmon_v0.__name__.rsplit(".", 1)[1] == "heatmon_v0"
    aec = heatmon_v0.env("single_uav", duration=0.5)
    assert aec.metadata["name"] == "heatmon_v0"
    aec.reset(seed=0)
    assert aec.agents == ["uav_0"] and aec.agent_selection == "uav_0"
    obs, _, _, _, info = aec.last()
    assert aec.observation_space("uav_0").contains(obs) and info["t"] == 0.0
    assert heatmon_env.parallel_env is heatmon_v0.parallel_env
    assert heatmon_env.env is heatmon_v0.env


def test_env_options_are_keyword_only_and_overrides_explicit():
    with pytest.raises(TypeError):
        heatmon_env.parallel_env("single_uav", "rgb_array")  # render_mode by position
    a = heatmon_env.parallel_env("three_uav_kd1", overrides={"heat.k_d": 0.0, "duration": 30.0})
    b = heatmon_env.parallel_env("three_uav_kd1", duration=30.0, **{"heat.k_d": 0.0})
    c = heatmon_env.parallel_env("three_uav_kd1", overrides={"heat.k_d": 0.0}, duration=30.0)
    assert a.scenario == b.scenario == c.scenario
    assert a.scenario.heat.k_d == 0.0 and a.scenario.n_steps == round(30.0 / 0.05)
    base = heatmon_env.parallel_env("three_uav_kd1")
    assert base.scenario.heat.k_d != 0.0  # the override did change something
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.state(), b.state())


def test_unknown_keyword_is_refused_naming_both_kinds():
    with pytest.raises(ScenarioError, match=r"render_mod: neither an env option \(render_mode,"
                                            r" action_mode, invalid_action, info_mode, max_cycles,"
                                            r" overrides, backend\) nor a"
                                            r" scenario field"):
        heatmon_env.parallel_env("single_uav", render_mod="human")
    with pytest.raises(ScenarioError, match=r"colour: unknown key"):
        heatmon_env.parallel_env("single_uav", overrides={"colour": "red"})
    with pytest.raises(ScenarioError, match=r"heat\.k_dd: unknown key"):
        heatmon_env.parallel_env("single_uav", **{"heat.k_dd": 0.0})
    with pytest.raises(ScenarioError, match="duration: given both"):
        heatmon_env.parallel_env("single_uav", overrides={"duration": 1.0}, duration=2.0)


def test_config_names_and_paths_from_another_directory(tmp_path, monkeypatch):
    from pathlib import Path

    checkout = Path(__file__).resolve().parent.parent
    monkeypatch.chdir(tmp_path)
    by_name = heatmon_env.parallel_env("single_uav")
    by_path = heatmon_env.parallel_env(checkout / "configs" / "single_uav.yaml")  # the symlink
    assert by_name.scenario == by_path.scenario
    with pytest.raises(ScenarioError, match=r"no packaged scenario named 'singel_uav'; "
                                            r"available: .*single_uav"):
        heatmon_env.parallel_env("singel_uav")
