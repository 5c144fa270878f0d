"""The PettingZoo environment: API checkers, determinism, spaces, rewards, rendering."""

import glob

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import heatmon_env
from heatmon_env import ScenarioError

CONFIGS = sorted(glob.glob("configs/*.yaml"))
CONFIGS = [c for c in CONFIGS if "campaign.yaml" not in c and "ptf_tuned" not in c]


@pytest.mark.parametrize("path", CONFIGS)
def test_parallel_api(path):
    env = heatmon_env.parallel_env(path, duration=1.0)
    parallel_api_test(env, num_cycles=25)
    # the same space object on every call
    a = env.possible_agents[0]
    assert env.observation_space(a) is env.observation_space(a)
    assert env.action_space(a) is env.action_space(a)


@pytest.mark.parametrize("path", CONFIGS)
def test_parallel_seed(path):
    parallel_seed_test(lambda: heatmon_env.parallel_env(path, duration=1.0))


def rollout(path, seed, steps, action_seed=0, **kw):
    env = heatmon_env.parallel_env(path, **kw)
    obs, _ = env.reset(seed=seed)
    for a in env.possible_agents:
        env.action_space(a).seed(action_seed + env.possible_agents.index(a))
    out = [np.concatenate([obs[a] for a in env.agents])]
    rewards = []
    for _ in range(steps):
        acts = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        out.append(np.concatenate([obs[a] for a in env.possible_agents if a in obs]))
        rewards.append(list(rew.values()))
    return np.array(out), np.array(rewards), env


@pytest.mark.parametrize("path", ["configs/campaign_scenario.yaml", "configs/uav_ugv.yaml",
                                  "configs/three_uav_kd1.yaml"])
def test_multistep_determinism(path):
    """Same seed, same actions -> the same trajectory over many steps, not just one."""
    o1, r1, _ = rollout(path, seed=7, steps=60)
    o2, r2, _ = rollout(path, seed=7, steps=60)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, _, _ = rollout(path, seed=8, steps=60, action_seed=1)
    assert not np.array_equal(o1, o3)


def test_random_pois_depend_on_seed_only():
    e = heatmon_env.parallel_env("configs/campaign_scenario.yaml")
    e.reset(seed=3)
    a = e.world.poi_xy.copy(), e.world.xi0.copy()
    e.reset(seed=4)
    e.reset(seed=3)
    np.testing.assert_array_equal(a[0], e.world.poi_xy)
    np.testing.assert_array_equal(a[1], e.world.xi0)
    assert np.all((a[0] >= 1.0) & (a[0] <= 5.0)) and np.all((a[1] >= 0) & (a[1] <= 10))


def test_observations_in_space_and_layout():
    env = heatmon_env.parallel_env("configs/three_uav_kd1.yaml", duration=2.0)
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
    np.testing.assert_allclose(other[0, :3], info["others"]["uav_0"]["position"]
                               - info["position"], atol=1e-6)
    for _ in range(10):
        obs, *_ = env.step({ag: env.action_space(ag).sample() for ag in env.agents})
        assert all(env.observation_space(ag).contains(obs[ag]) for ag in obs)
    s = env.state()
    assert env.state_space.contains(s)


def test_reward_is_shared_negative_heat_cost():
    env = heatmon_env.parallel_env("configs/three_uav_kd1.yaml", duration=1.0)
    env.reset(seed=0)
    xi_before = env.world.xi.copy()
    act = {a: np.tile(env.world.team.p[i], 4).astype(np.float32)
           for i, a in enumerate(env.agents)}
    obs, rew, term, trunc, infos = env.step(act)
    values = set(rew.values())
    assert len(values) == 1
    r = values.pop()
    assert isinstance(r, float) and r < 0
    assert r == pytest.approx(-infos["uav_0"]["cost"])
    xi_after = env.world.xi
    approx = 0.5 * (xi_before @ xi_before + xi_after @ xi_after) * 0.05
    assert -r == pytest.approx(approx, rel=1e-3)


def test_truncation_and_agents_removed():
    env = heatmon_env.parallel_env("configs/single_uav.yaml", duration=0.5)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        obs, rew, term, trunc, info = env.step({a: env.action_space(a).sample()
                                                for a in env.agents})
        steps += 1
        assert not any(term.values())
        assert all(isinstance(v, bool) for v in trunc.values())
    assert steps == 10 and all(trunc.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_velocity_action_mode_moves_robot():
    env = heatmon_env.parallel_env("configs/single_uav.yaml", action_mode="velocity",
                                   duration=5.0)
    env.reset(seed=0)
    sp = env.action_space("uav_0")
    assert sp.shape == (3,) and sp.high[0] == pytest.approx(0.7)
    for _ in range(40):
        *_, infos = env.step({"uav_0": np.array([0.0, 0.5, 0.0], np.float32)})
    v = infos["uav_0"]["velocity"]
    assert v[1] == pytest.approx(0.5, abs=1e-3) and abs(v[0]) < 1e-3


def test_render_rgb_array_and_none():
    env = heatmon_env.parallel_env("configs/single_uav_nofly.yaml", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # something is drawn
    env.close()
    env = heatmon_env.parallel_env("configs/single_uav.yaml")
    env.reset(seed=0)
    assert env.render() is None and env._fig is None


def test_aec_env():
    from pettingzoo.test import api_test

    api_test(heatmon_env.env("configs/uav_ugv.yaml", duration=0.5), num_cycles=10)


def test_bad_modes_raise():
    with pytest.raises(ValueError, match="render_mode"):
        heatmon_env.parallel_env("configs/single_uav.yaml", render_mode="screen")
    with pytest.raises(ValueError, match="action_mode"):
        heatmon_env.parallel_env("configs/single_uav.yaml", action_mode="torque")
    with pytest.raises(ScenarioError, match="duration"):
        heatmon_env.parallel_env("configs/single_uav.yaml", duration=-1)
