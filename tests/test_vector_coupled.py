"""The batch decides the safety QP's undecided parts itself (DAQP), as the world does (OSQP)."""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from heatmon_env.compiled import find_compiler
from heatmon_env.scenario import load_scenario
from heatmon_env.vector import BatchHeatMonitoringEnv
from heatmon_env.vector.coupled import CoupledFallback
from heatmon_env.world import World


def test_undecided_parts_stay_in_the_batch_with_the_worlds_trajectory():
    """Random Bezier actions of 64 copies of three_uav_kd1: in three periods (steps 15-17)
    copy 24's split collision rows leave its robots' parts infeasible and the coupled QP
    decides (17 physics steps); the batch solves them itself (no scalar period) and the
    copy keeps the PettingZoo env's trajectory (which solved them by OSQP) to 1e-9, as
    does a copy without them."""
    if find_compiler() is None:
        pytest.skip("no C compiler")
    B, seed, steps = 64, 0, 18
    venv = BatchHeatMonitoringEnv("three_uav_kd1", B, duration=5.0)
    venv.seed(seed)
    venv.reset()
    checked = (24, 0)
    pzs = [heatmon_env.parallel_env("three_uav_kd1", duration=5.0) for _ in checked]
    for e, pz in zip(checked, pzs):
        pz.reset(seed=seed + e)
    rng = np.random.default_rng(0)
    sp = venv.action_space
    for _ in range(steps):
        acts = rng.uniform(sp.low, sp.high, size=(B * 3, sp.shape[0])).astype(np.float32)
        venv.step(acts)
        for e, pz in zip(checked, pzs):
            pz.step({a: acts[3 * e + j] for j, a in enumerate(pz.possible_agents)})
    w = venv.world
    assert w.coupled_periods >= 3 and w.scalar_periods == 0
    assert w._coupled.coupled_solves > 0
    coupled = sum(pz.world.safety.stats.coupled_solves for pz in pzs)
    assert coupled == w._coupled.coupled_solves  # the same QPs, decided the same way
    for e, pz in zip(checked, pzs):
        np.testing.assert_allclose(w.p[e], pz.world.team.p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(w.v[e], pz.world.team.v, rtol=0, atol=1e-9)
        np.testing.assert_allclose(w.xi[e], pz.world.xi, rtol=1e-9, atol=1e-9)


def test_infeasible_coupled_qp_is_left_to_the_scalar_world():
    """Rows no input in the box satisfies: no part, no coupled solution; nothing written."""
    w = World(load_scenario("three_uav_kd1"))
    cf = CoupledFallback(w.safety)
    nc = w.safety.table.n_cbf
    A = np.zeros((nc + 1, 3))
    A[:, 0] = 1.0
    b = np.full(nc + 1, -1e3)  # x_0 <= -1000: outside every box
    u_nom = np.zeros((w.n, 3))
    u = u_nom.copy()
    assert not cf.decide(A, b, u_nom, u, np.array([0]))
    np.testing.assert_array_equal(u, u_nom)
    assert cf.infeasible == 2 and cf.part_solves == 1 and cf.coupled_solves == 1


def test_feasible_part_is_the_projection():
    """A part with one binding row: DAQP gives the exact projection on the half-space."""
    w = World(load_scenario("three_uav_kd1"))
    cf = CoupledFallback(w.safety)
    nc = w.safety.table.n_cbf
    rows = np.flatnonzero(cf._row_robot == 0)
    A = np.zeros((nc + 1, 3))
    b = np.full(nc + 1, 1e30)
    A[rows[0]] = [1.0, 1.0, 0.0]
    b[rows[0]] = 0.0  # x + y <= 0
    u_nom = np.zeros((w.n, 3))
    u_nom[0] = [1.0, 1.0, 0.5]
    u = u_nom.copy()
    assert cf.decide(A, b, u_nom, u, np.array([0]))
    np.testing.assert_allclose(u[0], [0.0, 0.0, 0.5], atol=1e-12)
    np.testing.assert_array_equal(u[1:], u_nom[1:])
