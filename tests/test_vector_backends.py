"""The batched env's backends: the compiled period and the numpy path agree; without a
C compiler the batch falls back to numpy, says so and still gives the same trajectory."""

from __future__ import annotations

import copy
import logging
import subprocess

import numpy as np
import pytest

from heatmon_env.compiled import find_compiler
from heatmon_env.vector import BatchHeatMonitoringEnv, compiled_period

HAVE_CC = find_compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")


def _run(config: str, backend: str, steps: int, n_copies: int = 3, seed: int = 4,
         duration: float = 5.0) -> tuple[BatchHeatMonitoringEnv, list[tuple]]:
    """``steps`` periods of random Bezier actions (the same for every backend)."""
    venv = BatchHeatMonitoringEnv(config, n_copies, duration=duration, backend=backend)
    venv.seed(seed)
    venv.reset()
    rng = np.random.default_rng(1)
    sp = venv.action_space
    w = venv.world
    trace = []
    for _ in range(steps):
        acts = rng.uniform(sp.low, sp.high, size=(venv.num_slots, sp.shape[0]))
        obs, _, done, _ = venv.step(acts.astype(np.float32))
        trace.append((w.p.copy(), w.v.copy(), w.xi.copy(), venv.last_cost.copy(), obs, done,
                      {kd: c.copy() for kd, c in venv.last_violations.items()},
                      {kd: d.copy() for kd, d in venv.last_min_distance.items()},
                      w.interventions.copy()))
    return venv, trace


def _assert_same(a: list[tuple], b: list[tuple]) -> None:
    for ta, tb in zip(a, b, strict=True):
        for k in range(3):  # p, v, xi
            np.testing.assert_allclose(ta[k], tb[k], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ta[3], tb[3], rtol=1e-9, atol=1e-12)  # cost
        np.testing.assert_allclose(ta[4], tb[4], atol=1e-5)  # float32 observations
        np.testing.assert_array_equal(ta[5], tb[5])
        assert ta[6].keys() == tb[6].keys()
        for kd in ta[6]:
            np.testing.assert_array_equal(ta[6][kd], tb[6][kd])
            np.testing.assert_allclose(ta[7][kd], tb[7][kd], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(ta[8], tb[8])


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("config", ["three_uav_kd1", "campaign_scenario"])
def test_compiled_and_numpy_backends_agree(config):
    """200 periods (two episodes, one automatic reset), 3 copies: states to 1e-9,
    violations, interventions and the scalar-path periods the same."""
    comp, tc = _run(config, "compiled", 200)
    nump, tn = _run(config, "numpy", 200)
    assert comp.world.backend == "compiled" and nump.world.backend == "numpy"
    _assert_same(tc, tn)
    assert comp.world.scalar_periods == nump.world.scalar_periods
    # copy-steps with a solve (compiled) against robot-steps solved (numpy)
    assert 0 < comp.world.compiled_solves <= nump.world.barriers.batch_solves


def test_no_compiler_falls_back_to_numpy_and_says_so(monkeypatch, caplog):
    monkeypatch.setattr(compiled_period, "find_compiler", lambda: None)
    with caplog.at_level(logging.WARNING, logger="heatmon_env.vector.batch"):
        venv, trace = _run("three_uav_kd1", "auto", 30, n_copies=2)
    w = venv.world
    assert w.backend == "numpy" and "no C compiler" in w.fallback
    assert any("numpy backend" in r.getMessage() for r in caplog.records)
    assert w.batch_periods + w.scalar_periods == 2 * 30
    _, ref = _run("three_uav_kd1", "numpy", 30, n_copies=2)
    _assert_same(trace, ref)
    with pytest.raises(RuntimeError, match="no C compiler"):
        BatchHeatMonitoringEnv("three_uav_kd1", 2, backend="compiled")


def test_failed_compile_falls_back_to_numpy(monkeypatch, tmp_path):
    monkeypatch.setenv("HEATMON_CACHE", str(tmp_path))  # nothing cached: it must compile
    monkeypatch.setattr(compiled_period, "find_compiler", lambda: "/nonexistent/cc")

    def broken(*args, **kwargs):
        raise RuntimeError("cc failed: error")

    monkeypatch.setattr(compiled_period, "compile_library", broken)
    venv = BatchHeatMonitoringEnv("single_uav", 2)
    assert venv.world.backend == "numpy" and "compiling the period failed" in venv.world.fallback
    with pytest.raises(ValueError, match="backend"):
        BatchHeatMonitoringEnv("single_uav", 2, backend="fortran")


@needs_cc
def test_compiled_period_is_cached(monkeypatch):
    """A second batch of the same scenario loads the library: the compiler is not run."""
    first = BatchHeatMonitoringEnv("single_uav", 2, backend="compiled")

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(subprocess, "Popen", no_compile)
    again = BatchHeatMonitoringEnv("single_uav", 5, backend="compiled")
    assert first.world.backend == again.world.backend == "compiled"


@needs_cc
def test_copied_compiled_batch_continues_the_same():
    """A deep copy (pickling) of a compiled batch keeps its inputs bound to its own call."""
    venv, _ = _run("single_uav", "compiled", 5, n_copies=2)
    twin = copy.deepcopy(venv)
    acts = np.full((venv.num_slots, venv.action_space.shape[0]), 0.3, np.float32)
    for _ in range(3):
        venv.step(acts)
        twin.step(acts)
    np.testing.assert_array_equal(twin.world.p, venv.world.p)
    np.testing.assert_array_equal(twin.world.xi, venv.world.xi)
    assert not np.shares_memory(twin.world._mapped.z, venv.world._mapped.z)
