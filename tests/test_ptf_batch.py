"""The batched PTF equals the per-agent PTF (agents/ptf/batch.py)."""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from agents.deadlock import DeadlockConfig, StallDetector, deadlock_config
from agents.deadlock_batch import BatchStallDetector
from agents.ptf import PTFPolicy
from agents.ptf.batch import BatchPTF
from heatmon_env.vector import BatchHeatMonitoringEnv

B = 3
CASES = [
    ("campaign_scenario", {"k": 100, "beta": 2.0885475648548275}),
    ("campaign_scenario", {"visit": "soft", "rise": "saturating", "w0": "heat", "k": 5}),
    ("campaign_scenario", {"rewards": "heat", "width": 1.0, "k": 3, "v_max": 1.2}),
    ("three_uav_kd1", {"repulsion": 0.8, "repulsion_width": 0.7, "k": 20,
                       "deadlock": {"mode": "detect", "window": 0.2, "speed": 0.3,
                                    "intent_speed": 0.05, "heading_angle": 180.0}}),
    ("three_uav_kd1", {"rewards": "heat", "heat_scale": 0.5, "deadlock": False, "z_ref": 1.5}),
]


def _infos(t, p, v, xi, poi, cp, agents):
    out = []
    for j, a in enumerate(agents):
        others = {b: {"position": p[i]} for i, b in enumerate(agents) if i != j}
        out.append({"t": t, "position": p[j], "velocity": v[j], "xi": xi, "poi_xy": poi,
                    "control_points": cp[j], "others": others,
                    "poi_active": np.ones(len(xi), bool)})
    return out


@pytest.mark.parametrize("config, kwargs", CASES)
def test_batched_ptf_equals_per_agent(config, kwargs):
    benv = BatchHeatMonitoringEnv(config, B, "velocity")
    benv.seed(11)
    benv.reset()
    agents = list(benv.template.possible_agents)
    n, m = benv.n_agents, benv.world.m
    singles = []
    env = heatmon_env.parallel_env(config, action_mode="velocity")
    for e in range(B):  # the per-agent policies of copy e, on the PettingZoo env of its seed
        env.reset(seed=11 + e)
        assert np.array_equal(env.unwrapped.world.poi_xy, benv.world.poi_xy[e])
        pols = [PTFPolicy(**kwargs) for _ in agents]
        for a, pol in zip(agents, pols):
            pol.reset(env, a)
        singles.append(pols)
    batch = BatchPTF(**kwargs)
    batch.reset(benv)
    rng = np.random.default_rng(3)
    w = benv.world
    poi = w.poi_xy.copy()
    p, v = w.p.copy(), w.v.copy()
    xi, cp = w.xi.copy(), w.control_points.copy()
    lx, ly = benv.scenario.area.lx, benv.scenario.area.ly
    for k in range(60):
        t = 0.05 * k
        if k % 3 == 0:  # random states, some robots parked on a POI, some slow
            p = np.concatenate([rng.uniform([0, 0], [lx, ly], (B, n, 2)),
                                rng.uniform(0.5, 2.0, (B, n, 1))], axis=-1)
            on = rng.random((B, n)) < 0.5
            pick = poi[np.arange(B)[:, None], rng.integers(0, m, (B, n))]
            p[..., :2] = np.where(on[..., None], pick + rng.normal(0, 0.1, (B, n, 2)),
                                  p[..., :2])
            v = rng.normal(0, 0.3, (B, n, 3)) * (rng.random((B, n, 1)) < 0.5)
            xi = xi + rng.uniform(0, 0.5, (B, m))
            cp = p[:, :, None, :] + rng.normal(0, 0.5, (B, n, 4, 3))
        out = batch.act(t, p, v, xi, poi, cp)
        for e in range(B):
            for j, info in enumerate(_infos(t, p[e], v[e], xi[e], poi[e], cp[e], agents)):
                ref = singles[e][j].act(None, info)
                np.testing.assert_allclose(out[e, j], ref, rtol=0, atol=1e-12)
    for e in range(B):
        got = batch.stats(e)
        for j, pol in enumerate(singles[e]):
            want = pol.stats()
            assert got[j].steps == want.steps
            np.testing.assert_allclose(got[j].extra["rewards"], want.extra["rewards"], atol=1e-12)
            for key in ("saturated_fraction", "v_cap", "deadlock", "deadlock_detections"):
                assert got[j].extra[key] == want.extra[key], key


def test_batched_stall_detector_equals_scalar():
    cfg = DeadlockConfig(window=0.3, speed=0.2, min_rise=0.01)
    rng = np.random.default_rng(0)
    batch = BatchStallDetector(cfg, (4,))
    single = [StallDetector(cfg.speed, cfg.window, cfg.min_rise, cfg.intent_speed)
              for _ in range(4)]
    hits = 0
    for k in range(400):
        speed = rng.uniform(0, 0.25, 4)
        cost = np.abs(rng.normal(5, 1, 4)) + 0.01 * k
        intent = rng.uniform(0, 1, 4)
        got = batch.update(0.05 * k, speed, cost, intent)
        want = [d.update(0.05 * k, s, c, i) for d, s, c, i in zip(single, speed, cost, intent)]
        assert got.tolist() == want
        hits += int(got.sum())
    assert hits > 5
    assert batch.detections.tolist() == [d.detections for d in single]
    assert batch.run.tolist() == [d.run for d in single]


def test_batched_ptf_flags_a_copy_with_a_stall_for_its_own_run():
    det = BatchStallDetector(deadlock_config(True, "test"), (2, 1))
    assert not det.detected(0) and not det.detected(1)
    for k in range(80):  # copy 0 stalls (slow, cost rising); copy 1 flies
        det.update(0.05 * k, np.array([[0.0], [1.0]]), np.array([[1.0 + k], [1.0 + k]]),
                   np.array([[1.0], [1.0]]))
    assert det.detected(0) and not det.detected(1)
    assert BatchPTF(deadlock=True).config.deadlock.mode == "escape"  # accepted, not refused
