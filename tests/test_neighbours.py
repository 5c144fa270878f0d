"""The neighbour test and the neighbour period of large UAV teams.

A collision row the test leaves out must hold for every input in the box at every physics
step of the period (so the QP's solution is unchanged); the neighbour period must give
the fused period's trajectory where both run, and keep the safety promise.
"""

from __future__ import annotations

import numpy as np
import pytest

from heatmon_env.config_files import packaged_config, read_yaml_mapping
from heatmon_env.robots import Team, double_integrator
from heatmon_env.safety.neighbours import NeighbourTest
from heatmon_env.safety.rows import BarrierRows, braking_row
from heatmon_env.safety.stress import PATTERNS, run_scenario
from heatmon_env.scenario import ScenarioError, load_scenario
from heatmon_env.vector.barriers import EXACT_ROWS, BatchBarriers
from heatmon_env.world import World


def _team(starts: list[list[float]], side: float = 10.0, **safety) -> dict:
    """``three_uav_kd1`` with one UAV per start on a ``side`` x ``side`` area."""
    d = read_yaml_mapping(packaged_config("three_uav_kd1", ScenarioError), ScenarioError)
    robot = d["robots"][0]
    robot = {**robot, "safety": {**robot["safety"], **safety}}
    d.update(area={"lx": side, "ly": side, "lz": 3.0},
             pois={"positions": [[side / 4, side / 4], [0.75 * side, 0.6 * side]], "xi0": 5.0},
             robots=[{**robot, "name": f"uav_{j}", "start": s} for j, s in enumerate(starts)])
    return d


def _random_starts(rng: np.random.Generator, n: int, side: float, gap: float) -> list:
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = np.r_[rng.uniform(0.6, side - 0.6, 2), rng.uniform(0.6, 2.4)]
        if all(np.linalg.norm(p - q) >= gap for q in pts):
            pts.append(p)
    return [q.tolist() for q in pts]


@pytest.mark.parametrize("class_k, side", [("cubic", 6.0), ("linear", 30.0)])
def test_rows_left_out_hold_on_the_whole_box_over_the_period(class_k, side):
    rng = np.random.default_rng(3)
    n = 12
    sc = load_scenario(_team(_random_starts(rng, n, side, 0.5), side=side, class_k=class_k))
    team = Team(sc)
    t = BarrierRows.from_scenario(sc, team)
    test = NeighbourTest(t, team.limits.a_max, sc.n_substeps * sc.physics_dt)
    a_max = team.limits.a_max[:, None]
    left_out = kept = 0
    for _ in range(40):
        p = np.r_[rng.uniform(0.5, side - 0.5, (2, n)), rng.uniform(0.5, 2.5, (1, n))].T
        v = rng.normal(size=(n, 3)) * rng.uniform(0.0, 1.5)
        keep = test.keep(p, v)
        out = test.rows[~keep[test.rows]]
        left_out += out.size
        kept += int(keep[test.rows].sum())
        j, k = test.j[~keep[test.rows]], test.k[~keep[test.rows]]
        for _ in range(sc.n_substeps):  # any inputs in the box, held over each step
            dp, dv = (p[j] - p[k]).T, (v[j] - v[k]).T
            a, b, h = braking_row(dp, dv, test.alpha[~keep[test.rows]],
                                  test.share[~keep[test.rows]], t.d_safe,
                                  test.gamma[~keep[test.rows]], class_k == "cubic", t.dt)
            worst = np.abs(a).T @ np.ones(3) * a_max[j, 0]  # max over the box of a^T x
            assert np.all(worst < b) and np.all(h > 0)
            u = rng.uniform(-1.0, 1.0, (n, 3)) * a_max
            p, v, _ = double_integrator(p, v, u, sc.physics_dt)
    assert left_out > 200 and kept > 50  # both cases met


def test_close_pairs_are_kept():
    sc = load_scenario(_team([[1.0, 1.0, 1.0], [1.6, 1.0, 1.0], [8.0, 8.0, 1.0]]))
    team = Team(sc)
    test = NeighbourTest(BarrierRows.from_scenario(sc, team), team.limits.a_max, sc.control_dt)
    p = np.array([r.start for r in sc.robots], float)
    keep = test.keep(p, np.zeros((3, 3)))
    pairs = {(int(j), int(k)) for i, j, k in zip(test.rows, test.j, test.k) if keep[i]}
    assert pairs == {(0, 1), (1, 0)}
    fast = test.keep(p, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-6.0, -6.0, 0.0]]))
    assert fast[test.rows].sum() > 2  # a fast robot reaches the others' range


def _converge(world: World, rng: np.random.Generator) -> np.ndarray:
    """Control points that send every robot across the team's centre."""
    c = world.team.p.mean(axis=0)
    target = 2 * c - world.team.p + rng.normal(scale=0.2, size=world.team.p.shape)
    s = np.linspace(0, 1, 4)[None, :, None]
    return world.team.p[:, None, :] * (1 - s) + target[:, None, :] * s


def test_neighbour_period_is_the_fused_period():
    starts = [[2.0, 2.0, 1.0], [3.0, 2.2, 1.0], [2.4, 3.1, 1.0]]
    sc = load_scenario(_team(starts, side=5.0))
    fused, sparse = World(sc, backend="vm"), World(sc, backend="vm", sparse_after=0)
    assert (fused.backend, sparse.backend) == ("vm", "neighbour")
    for w in (fused, sparse):
        w.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(40):
        cp = _converge(fused, rng)
        a, b = fused.step(cp), sparse.step(cp)
        np.testing.assert_allclose(sparse.team.p, fused.team.p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sparse.xi, fused.xi, rtol=1e-9, atol=1e-9)
        assert a.interventions.tolist() == b.interventions.tolist()
        for kd in a.cbf_min:
            finite = np.isfinite(b.cbf_min[kd])
            np.testing.assert_allclose(b.cbf_min[kd][finite], a.cbf_min[kd][finite], atol=1e-9)
            assert np.all(a.cbf_min[kd][~finite] > 0)  # left out: out of range
    sf, ss = fused.safety.stats, sparse.safety.stats
    assert ss.as_dict() == sf.as_dict()
    assert sf.interventions > 50 and sf.min_distance["collision"] < 0.6  # the rows acted


def test_parts_with_many_rows_are_the_scalar_filters_solution():
    rng = np.random.default_rng(5)
    n = EXACT_ROWS + 2  # more general rows per robot than are solved on all rows
    sc = load_scenario(_team(_random_starts(rng, n, 2.5, 0.45), side=2.5))
    w = World(sc)
    w.reset(rng)
    sf = w.safety
    bar = BatchBarriers(sf.table)
    solved = 0
    for _ in range(30):
        w.team.v[:] = rng.normal(scale=0.6, size=(n, 3))
        u_nom = rng.uniform(-4.0, 4.0, (n, 3))
        u, found, solve, _, _ = bar.filter(w.team.p[None], w.team.v[None], u_nom[None])
        u_ref, _ = sf.filter_rows(u_nom)
        if found[0]:
            np.testing.assert_allclose(u[0], u_ref, atol=1e-6)
            solved += int(solve[0])
    assert solved >= 10


def test_no_violation_on_the_neighbour_period():
    out = [run_scenario(seed, 20, pattern=PATTERNS[seed % len(PATTERNS)], fused=True,
                        sparse_after=0, size=(2.0, 3.5), p_ugv=0.0, n_range=(3, 4))
           for seed in range(2000, 2006)]
    assert all(not any(r.violations.values()) for r in out), [r.violations for r in out]
    assert sum(r.interventions for r in out) > 0
    assert min(r.min_distance["collision"] / r.safety_distance for r in out) < 1.3
