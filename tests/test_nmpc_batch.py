"""The NMPC batched over the copies of a batched env equals the per-agent NMPC
(agents/nmpc/batch.py)."""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from agents.nmpc import NMPCPolicy
from agents.nmpc.batch import BatchNMPC
from heatmon_env.vector import BatchHeatMonitoringEnv


@pytest.mark.parametrize("config, copies, steps", [("campaign_scenario", 3, 30),
                                                   ("three_uav_kd1", 2, 6)])
def test_batched_nmpc_equals_per_agent(config, copies, steps):
    benv = BatchHeatMonitoringEnv(config, copies, "bezier")
    benv.seed(11)
    benv.reset()
    agents = list(benv.template.possible_agents)
    env = heatmon_env.parallel_env(config, action_mode="bezier")
    singles = []
    for e in range(copies):  # copy e's per-agent policies, reset on the env of its seed
        env.reset(seed=11 + e)
        pols = [NMPCPolicy() for _ in agents]
        for a, pol in zip(agents, pols):
            pol.reset(env, a)
        singles.append(pols)
    batch = BatchNMPC()
    batch.reset(benv)
    w = benv.world
    for k in range(steps):  # past a candidate scoring (every 4th solve) and the shifts
        t = k * benv.scenario.control_dt
        out = batch.act(t, w.p, w.v, w.xi, w.poi_xy, w.control_points)
        for e in range(copies):
            for j, a in enumerate(agents):
                others = {b: {"position": w.p[e, i], "control_points": w.control_points[e, i]}
                          for i, b in enumerate(agents) if i != j}
                info = {"t": t, "position": w.p[e, j], "velocity": w.v[e, j], "theta": 0.0,
                        "xi": w.xi[e], "poi_xy": w.poi_xy[e], "others": others,
                        "control_points": w.control_points[e, j],
                        "poi_active": np.ones(w.m, bool)}
                np.testing.assert_array_equal(out[e, j], singles[e][j].act(None, info))
        benv.step(out.reshape(copies * len(agents), 12))
    for e in range(copies):
        for got, pol in zip(batch.stats(e), singles[e]):
            want = pol.stats()
            assert (got.steps, got.failures, got.iterations) == (want.steps, want.failures,
                                                                 want.iterations)
            assert got.extra["deadlock"] == want.extra["deadlock"]
            assert got.extra["rti_fallbacks"] == want.extra["rti_fallbacks"]


def test_batched_nmpc_refuses_what_it_does_not_batch():
    benv = BatchHeatMonitoringEnv("campaign_scenario", 1, "bezier")
    with pytest.raises(ValueError, match="solver"):
        BatchNMPC(solver="sqp").reset(benv)
    pol = BatchNMPC(deadlock=True)  # the escape: detected in the batch, a stall run alone
    pol.reset(benv)
    assert not pol.rerun(0)
