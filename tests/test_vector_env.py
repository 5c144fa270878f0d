"""The batched env (heatmon_env.vector): per copy it is the PettingZoo env."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import heatmon_env
from heatmon_env.compiled import find_compiler
from heatmon_env.heat import heat_rate
from heatmon_env.scenario import ScenarioError, list_configs, load_scenario
from heatmon_env.vector import BatchHeatMonitoringEnv
from heatmon_env.vector.barriers import BatchBarriers
from heatmon_env.vector.compiled_period import MappedPeriod
from heatmon_env.vector.coupled import CoupledFallback
from heatmon_env.vector.period_kernel import PeriodKernel
from heatmon_env.world import World

# communication other than the ideal ground station; POIs that come and go; batteries
REFUSED = {"three_uav_consensus", "single_uav_events", "three_uav_battery"}


def _with_safety(name: str) -> bool:
    try:
        sc = load_scenario(name)
    except ScenarioError:  # a packaged file that is no scenario (a campaign design)
        return False
    return any(r.safety.enabled for r in sc.robots)


CONFIGS = [c for c in list_configs() if _with_safety(c) and c not in REFUSED]


def _compare(config: str, mode: str, n_copies: int = 2, steps: int = 200, seed: int = 10,
             duration: float = 5.0, backend: str = "auto") -> BatchHeatMonitoringEnv:
    """Run both envs with the same seeds and actions; assert equal trajectories.

    ``duration`` 5 s = 100 periods: the 200 steps cross one automatic reset."""
    venv = BatchHeatMonitoringEnv(config, n_copies, action_mode=mode, duration=duration,
                                  backend=backend)
    venv.seed(seed)
    obs = venv.reset()
    n = venv.n_agents
    pzs = [heatmon_env.parallel_env(config, action_mode=mode, duration=duration,
                                    info_mode="structured") for _ in range(n_copies)]
    for e, pz in enumerate(pzs):
        o, _ = pz.reset(seed=seed + e)
        np.testing.assert_array_equal(obs[e * n:(e + 1) * n],
                                      np.stack([o[a] for a in pz.possible_agents]))
    rng = np.random.default_rng(0)
    sp = venv.action_space
    resets = 0
    for _ in range(steps):
        acts = rng.uniform(sp.low, sp.high, size=(n_copies * n, sp.shape[0])).astype(np.float32)
        obs, rew, done, infos = venv.step(acts)
        for e, pz in enumerate(pzs):
            if not pz.agents:
                pz.reset()
            names = pz.possible_agents
            o, r, _, tr, inf = pz.step({a: acts[e * n + j] for j, a in enumerate(names)})
            s = slice(e * n, (e + 1) * n)
            assert rew[e * n] == pytest.approx(np.float32(r[names[0]]), rel=1e-6, abs=1e-9)
            if tr[names[0]]:
                assert done[s].all()
                resets += 1
                term = np.stack([infos[e * n + j]["terminal_observation"] for j in range(n)])
                np.testing.assert_allclose(term, np.stack([o[a] for a in names]), atol=1e-5)
                tot = inf[names[0]]["safety"]["totals"]
                assert infos[e * n]["safety"]["violations"] == tot["violations"]
                for kd, d in tot["min_distance"].items():
                    assert infos[e * n]["safety"]["min_distance"][kd] == pytest.approx(d, abs=1e-9)
                np.testing.assert_array_equal(infos[e * n]["safety"]["interventions"],
                                              pz.world.safety.stats.per_robot_interventions)
            else:
                assert not done[s].any()
                w = pz.world
                np.testing.assert_allclose(venv.world.p[e], w.team.p, rtol=0, atol=1e-9)
                np.testing.assert_allclose(venv.world.v[e], w.team.v, rtol=0, atol=1e-9)
                np.testing.assert_allclose(venv.world.xi[e], w.xi, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(obs[s], np.stack([o[a] for a in names]), atol=1e-5)
                sm = inf[names[0]]["safety"]
                for kd, d in sm["min_distance"].items():
                    assert venv.last_min_distance[kd][e] == pytest.approx(d, abs=1e-9)
                    assert venv.last_violations[kd][e] == sm["violations"][kd]
    assert resets == n_copies * (steps // venv.scenario.n_steps)
    return venv


@pytest.mark.parametrize("config", CONFIGS)
def test_same_trajectory_as_pettingzoo_bezier(config):
    """Every packaged config with a safety layer (random POIs included), 200 steps,
    2 copies seeded s and s + 1, one automatic reset: states to 1e-9."""
    _compare(config, "bezier")


@pytest.mark.parametrize("config", ["single_uav_nofly", "three_uav_kd1", "campaign_scenario"])
def test_same_trajectory_as_pettingzoo_velocity(config):
    _compare(config, "velocity", steps=120)


def test_random_pois_differ_per_copy_and_follow_the_seed():
    venv = BatchHeatMonitoringEnv("campaign_scenario", 3)
    venv.seed(5)
    venv.reset()
    w = venv.world
    assert not np.allclose(w.poi_xy[0], w.poi_xy[1])
    for e in range(3):
        pz = heatmon_env.parallel_env("campaign_scenario")
        pz.reset(seed=5 + e)
        np.testing.assert_array_equal(w.poi_xy[e], pz.world.poi_xy)
        np.testing.assert_array_equal(w.xi0[e], pz.world.xi0)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_scalar_path_taken_and_counted(monkeypatch, backend):
    """Copies whose QP the batch cannot certify are redone by the scalar world: the
    trajectory stays the PettingZoo env's, and the periods are counted."""
    if backend == "compiled" and find_compiler() is None:
        pytest.skip("no C compiler")
    orig = BatchBarriers.filter
    calls = {"n": 0}
    w = World(load_scenario("three_uav_kd1"))
    found_at = w.m + 1 + 6 * w.n + 2 * len(w.monitor.kinds)  # `found` of the period's output

    def flaky_call_of(orig_call):  # either compiled form of the period
        def flaky_call(self):
            orig_call(self)
            calls["n"] += 1
            if calls["n"] % 3 == 0:
                self.out[-1, found_at] = 0.0  # pretend the last copy needs OSQP
        return flaky_call

    def flaky(self, p, v, u_nom):
        u, found, solve, changed, h = orig(self, p, v, u_nom)
        calls["n"] += 1
        if calls["n"] % 7 == 0:
            found = found.copy()
            found[-1] = False  # pretend the last copy needs OSQP
        return u, found, solve, changed, h

    monkeypatch.setattr(BatchBarriers, "filter", flaky)
    for cls in (MappedPeriod, PeriodKernel):
        monkeypatch.setattr(cls, "__call__", flaky_call_of(cls.__call__))
    monkeypatch.setattr(CoupledFallback, "decide", lambda self, *a: False)  # nor by DAQP
    venv = _compare("three_uav_kd1", "bezier", steps=40, backend=backend)
    assert venv.world.backend == backend
    # compiled: a flagged copy is redone step by step in the batch first (counted there
    # when none of its steps needs a solve), the scalar world only when DAQP fails too
    assert venv.world.scalar_periods > 0
    assert venv.world.batch_periods + venv.world.scalar_periods == 2 * 40


def test_ugv_team_runs_on_the_scalar_path():
    venv = _compare("uav_ugv", "bezier", steps=30, duration=1.0)
    assert venv.world.batch_periods == 0 and venv.world.scalar_periods == 2 * 30


def test_refused_settings():
    with pytest.raises(ValueError, match="communication"):
        BatchHeatMonitoringEnv("three_uav_consensus", 2)
    with pytest.raises(ValueError, match="action spaces differ"):
        BatchHeatMonitoringEnv("uav_ugv", 2, action_mode="velocity")
    venv = BatchHeatMonitoringEnv("single_uav", 2)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 11)))
    bad = np.zeros((2, 12))
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"actions\[1\]"):
        venv.step(bad)


def test_heat_rate_takes_batch_axes():
    rng = np.random.default_rng(1)
    B, M, N = 4, 5, 3
    xi, poi, rob = rng.uniform(0, 5, (B, M)), rng.uniform(0, 3, (B, M, 2)), rng.uniform(0, 3, (B, N, 2))
    g = dict(k_r=1.0, k_d=0.5, k_sigma=0.3, sigma_min=0.1, sigma_max=0.5,
             l_max=rng.uniform(2, 4, (B, M)))
    out = heat_rate(xi, poi, rob, **g)
    for e in range(B):
        ge = {**g, "l_max": g["l_max"][e]}
        np.testing.assert_allclose(out[e], heat_rate(xi[e], poi[e], rob[e], **ge), rtol=1e-14)


def test_sb3_vecenv_slots_spaces_and_seeds():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor

    v = heatmon_env.vector_env("three_uav_kd1", 3, action_mode="velocity", duration=1.0)
    assert isinstance(v, VecEnv) and v.num_envs == 9
    pz = heatmon_env.parallel_env("three_uav_kd1", action_mode="velocity", duration=1.0)
    assert v.observation_space == pz.observation_space("uav_0")
    assert v.action_space == pz.action_space("uav_0")
    assert v.seed(4)[:4] == [4, 4, 4, 5]
    obs = v.reset()
    o, _ = pz.reset(seed=5)
    np.testing.assert_array_equal(obs[3:6], np.stack([o[a] for a in pz.possible_agents]))
    m = VecMonitor(v)
    m.reset()
    for _ in range(20):  # 1 s = 20 periods: one episode per copy
        _, r, d, infos = m.step(np.zeros((9, 3), np.float32))
    assert d.all() and all("episode" in i and i["TimeLimit.truncated"] for i in infos)


def test_import_loads_no_rl_library():
    code = ("import sys, heatmon_env; "
            "bad = [m for m in ('stable_baselines3', 'torch', 'pandas', 'agents', 'heatmon')"
            " if m in sys.modules]; print(bad); assert not bad")
    subprocess.run([sys.executable, "-c", code], check=True)
