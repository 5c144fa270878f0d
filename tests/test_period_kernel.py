"""The batched env's period kernel (vectors of copies) against the per-copy definitions."""

from __future__ import annotations

import ctypes
import platform

import numpy as np
import pytest

from heatmon_env.compiled import find_compiler
from heatmon_env.heat import heat_rate, rk4_step
from heatmon_env.parallel import HeatMonitoringEnv
from heatmon_env.period import _heat_step
from heatmon_env.scenario import ScenarioError, list_configs, load_scenario
from heatmon_env.vector import BatchHeatMonitoringEnv, lanes
from heatmon_env.vector import compiled_period as cp_mod
from heatmon_env.vector.period_kernel import PeriodKernel

CC = find_compiler()
pytestmark = [pytest.mark.skipif(CC is None, reason="no C compiler"),
              pytest.mark.skipif(platform.machine() not in cp_mod.X86_64,
                                 reason="the period kernel is generated for x86-64 only")]


def _random_inputs(venv: BatchHeatMonitoringEnv, rng: np.random.Generator) -> np.ndarray:
    """Period inputs of every copy: its POIs, gains and weights, random heats, positions
    over the area, velocities and control points (states the safety layer must handle)."""
    w = venv.world
    B, m, n = w.B, w.m, w.n
    area = np.array([venv.scenario.area.lx, venv.scenario.area.ly, 3.0])
    z = w._mapped.z.copy()
    z[:, :m] = rng.uniform(-1, 30, (B, m))
    z[:, m:m + 3 * n] = (rng.uniform(0, 1, (B, n, 3)) * area).reshape(B, -1)
    z[:, m + 3 * n:m + 6 * n] = rng.normal(0, 2, (B, 3 * n))
    z[:, m + 6 * n:m + 18 * n] = (rng.uniform(-0.1, 1.1, (B, n, 4, 3)) * area).reshape(B, -1)
    return z


@pytest.mark.parametrize("config", ["single_uav", "three_uav_kd1", "campaign_scenario"])
def test_kernel_is_the_per_copy_period(config):
    """Random states of 37 copies (not a multiple of the vector width): positions,
    velocities, distances and safety counters equal to the last bit; heats and cost
    within 1e-13 relative (the vector exp / tanh)."""
    venv = BatchHeatMonitoringEnv(config, 37)
    venv.seed(3)
    venv.reset()
    w = venv.world
    assert w.compiled_form == "kernel"
    fn, _ = cp_mod.compiled_period(w.scalar)
    mapped = cp_mod.MappedPeriod(fn, w.B)
    kern = w._mapped
    z = _random_inputs(venv, np.random.default_rng(1))
    mapped.z[:] = z
    mapped()
    m = w.m
    lib = kern.library
    best = lib.isa_index
    assert lib.isa == (lanes.TARGETS[best][0] or "base")
    try:  # every vector width this CPU runs (the widest first), not only the one chosen
        for lib.isa_index in range(best, len(lanes.TARGETS)):
            kern.z[:] = z
            kern.out[:] = np.nan
            kern()
            np.testing.assert_array_equal(kern.out[:, m + 1:], mapped.out[:, m + 1:],
                                          err_msg=lanes.TARGETS[lib.isa_index][0] or "base")
            np.testing.assert_allclose(kern.out[:, :m + 1], mapped.out[:, :m + 1],
                                       rtol=1e-13, atol=1e-13)
    finally:
        lib.isa_index = best


def test_scalar_math_kernel_is_bit_equal():
    """Without libmvec (the scalar exp / tanh lane by lane) every output is the per-copy
    period's to the last bit, heats included."""
    venv = BatchHeatMonitoringEnv("single_uav", 11)
    venv.seed(0)
    venv.reset()
    w = venv.world
    kern = PeriodKernel(w.scalar, w.B, CC, simd=False)
    assert not kern.library.simd
    fn, _ = cp_mod.compiled_period(w.scalar)
    mapped = cp_mod.MappedPeriod(fn, w.B)
    z = _random_inputs(venv, np.random.default_rng(2))
    kern.z[:] = z
    mapped.z[:] = z
    kern()
    mapped()
    np.testing.assert_array_equal(kern.out, mapped.out)


def test_kernel_not_generated_keeps_the_mapped_period(monkeypatch):
    """An SX operation the generator has no C form for: the per-copy period mapped over
    the copies (logged), the same trajectory."""
    def refuse(*args, **kwargs):
        raise NotImplementedError("lanes: CasADi operation 99 has no C form here")

    monkeypatch.setattr(lanes, "statements", refuse)
    venv = BatchHeatMonitoringEnv("single_uav", 3)
    assert venv.world.backend == "compiled" and venv.world.compiled_form == "mapped"
    monkeypatch.undo()
    ref = BatchHeatMonitoringEnv("single_uav", 3)
    assert ref.world.compiled_form == "kernel"
    acts = np.random.default_rng(0).uniform(-1, 1, (10, 3, 12)).astype(np.float32)
    for env in (venv, ref):
        env.seed(5)
        env.reset()
        for a in acts:
            env.step(a)
    np.testing.assert_array_equal(venv.world.p, ref.world.p)
    np.testing.assert_allclose(venv.world.xi, ref.world.xi, rtol=1e-12)


def _heat_configs() -> dict[tuple, list[str]]:
    """Packaged scenarios grouped by their heats' shape (m, n, dt)."""
    out: dict[tuple, list[str]] = {}
    for c in list_configs():
        try:
            sc = load_scenario(c)
        except ScenarioError:  # a packaged file that is no scenario (a campaign design)
            continue
        w = HeatMonitoringEnv(sc).world
        out.setdefault((w.m, w.n, w.dt), []).append(c)
    return out


HEAT_SHAPES = _heat_configs()


@pytest.mark.parametrize("shape", sorted(HEAT_SHAPES), ids=str)
def test_generated_heat_step_is_the_numpy_definition(shape):
    """One RK4 step of the heats generated on vectors of copies, for every packaged
    scenario's gains and random heats and positions: ``heat_rate`` + ``rk4_step`` (the
    numpy definition) to 1e-12 relative, and CasADi's evaluation of the same function."""
    m, n, dt = shape
    f = _heat_step(m, n, dt)
    dims = [f.nnz_in(i) for i in range(f.n_in())]
    offs = np.r_[0, np.cumsum(dims)]

    def body(vw: int) -> list[str]:
        rd = [lambda q, i=i: f"LOAD(z + ({offs[i]} + {q})*bp + e0)" for i in range(f.n_in())]
        st = lanes.statements(f, rd, [lambda q: f"o[{q}]"], "    ")
        return [f"  for (long e0 = 0; e0 < bp; e0 += {vw}) {{", f"    V o[{m + 1}];", *st,
                f"    for (int i = 0; i < {m + 1}; ++i) STORE(out + i*bp + e0, o[i]);", "  }"]

    lib = lanes.build("test_heat_step", body, "const double* restrict z, double* restrict out,"
                      " long bp", "z, out, bp", 3, CC)
    rng = np.random.default_rng(0)
    for config in HEAT_SHAPES[shape]:
        sc = load_scenario(config)
        world = HeatMonitoringEnv(sc).world
        B = 64
        Z = np.zeros((offs[-1], B))
        ref = np.zeros((m + 1, B))
        for e in range(B):
            world.reset(np.random.default_rng(e))  # the episode's POIs and gains (6, m), as the world sets them
            poi, g = world.poi_xy, world.gains
            xi = rng.uniform(-1, 40, m)
            pts = rng.uniform(0, 1, (3, n, 2)) * [sc.area.lx, sc.area.ly]  # start, mid, end
            hw = rng.uniform(0, 2, m)
            Z[:, e] = np.concatenate([xi, [0.0], np.hstack([pts[0].T, pts[1].T]).T.ravel(),
                                      np.hstack([pts[1].T, pts[2].T]).T.ravel(), poi.ravel(),
                                      g.T.ravel(), hw])
            gains = dict(zip(("k_r", "k_d", "k_sigma", "sigma_min", "sigma_max", "l_max"), g))
            x1 = rk4_step(lambda x, s, poi=poi, pts=pts, gains=gains:
                          heat_rate(x, poi, pts[s], **gains), xi, dt)
            ref[:m, e] = x1
            ref[m, e] = 0.5 * dt * (np.sum(hw * xi**2) + np.sum(hw * x1**2))
        out = np.zeros((m + 1, B))
        lib(Z.ctypes.data_as(ctypes.c_void_p).value, out.ctypes.data, B)
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12, err_msg=config)
        cas = np.hstack([np.asarray(f(*[Z[offs[i]:offs[i + 1], e].reshape(f.size_in(i),
                                                                          order="F")
                                        for i in range(6)])) for e in range(B)])
        np.testing.assert_allclose(out, cas, rtol=1e-13, atol=1e-13, err_msg=config)


@pytest.mark.parametrize("dim, n_rows", [(3, 1), (3, 2), (3, 3), (2, 2)])
def test_first_candidate_certified_is_the_exact_part(dim, n_rows):
    """Where the clipped point alone is certified, the part's exact solution (all
    candidates) has found 1 and that point: the kernel skips the other candidates of a
    vector of copies only then. Random rows, boxes and nominals, half of them violated."""
    from heatmon_env.safety.exact_qp import _local_qp, first_candidate

    rng = np.random.default_rng(dim * 10 + n_rows)
    full, first = _local_qp(dim, n_rows), first_candidate(dim, n_rows)
    hits = misses = 0
    for _ in range(400):
        a = rng.normal(size=(n_rows, dim))
        x0 = rng.normal(0, 2, dim)
        b = a @ x0 + rng.normal(0, 1, n_rows)  # about half the rows violated at x0
        U = rng.uniform(0.5, 3, dim)
        L = -rng.uniform(0.5, 3, dim)
        ok, x = (np.asarray(o).ravel() for o in first(a, b, U, L, x0))
        found, x_all = (np.asarray(o).ravel() for o in full(a, b, U, L, x0))
        if ok[0] == 1.0:
            hits += 1
            assert found[0] == 1.0
            np.testing.assert_array_equal(x, x_all)  # -0 == 0: a sign of zero only
        else:
            misses += 1
    assert hits > 20 and misses > 20
