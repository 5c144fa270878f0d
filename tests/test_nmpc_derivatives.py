"""The NMPC's derivative sweep, its compiled library, the real-time iteration, NMPCConfig."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import heatmon_env
from agents import nmpc
from agents.nmpc import compiled, solvers
from agents.nmpc.compiled import nlp_library
from agents.nmpc.derivatives import nlp_functions
from agents.nmpc.rti import QP_OK
from agents.nmpc.config import NMPCConfig
from heatmon_env.scenario import load_scenario

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
CFG = str(CONFIGS / "{}.yaml")
HAVE_CC = shutil.which("gcc") is not None or shutil.which("cc") is not None


def ten_uavs() -> dict:
    """N = 10 UAVs, M = 3 random POIs, on the campaign map."""
    base = load_scenario(CONFIGS / "campaign_scenario.yaml").model_dump()
    robot = base["robots"][0]
    base["robots"] = [{**json.loads(json.dumps(robot)), "name": f"uav_{j}",
                       "start": [0.5 + 0.5 * j, 0.5, 1.0]} for j in range(10)]
    base["pois"]["random"]["count"] = 3
    base["safety_distance"] = 0.4
    return base


# (config, agent, overrides): every kind of structure
STRUCTURES = {
    "uav": ("single_uav", "uav_0", {}),
    "uav_no_20": ("single_uav", "uav_0", {"robots.0.nmpc.acc_continuity": False,
                                           "robots.0.nmpc.k_u": 0.1, "robots.0.nmpc.k_r": 0.05}),
    "ugv": ("uav_ugv", "ugv_0", {}),
    "three_uav": ("three_uav_kd1", "uav_1", {}),
    "planar_21": ("two_uav_experiment", "uav_0", {}),
    "spatial_21": ("two_uav_experiment", "uav_1", {"robots.1.nmpc.planar_halfspace": False}),
    "ten_uav_21": (None, "uav_3", {"robots.3.nmpc.buffered_halfspace": True}),
}


def policy_at(key: str, solver: str = "sqp", seed: int = 0):
    """A reset policy of structure ``key``, its parameters after a few closed-loop steps."""
    config, agent, over = STRUCTURES[key]
    env = heatmon_env.parallel_env(ten_uavs() if config is None else CFG.format(config),
                                   duration=1.0, **over)
    _obs, infos = env.reset(seed=seed)
    pol = nmpc.NMPCPolicy(solver=solver)
    pol.reset(env, agent)
    return env, pol, infos


def casadi_derivatives(form) -> ca.Function:
    """CasADi's own derivatives of the symbolic (unrolled) NLP."""
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", form.g.numel())
    hess = ca.hessian(lam_f * form.f + ca.dot(lam_g, form.g), form.x)[0]
    return ca.Function("ref", [form.x, form.p, lam_f, lam_g],
                       [form.f, ca.gradient(form.f, form.x), form.g, ca.jacobian(form.g, form.x),
                        hess, form.terms])


@pytest.mark.parametrize("key", list(STRUCTURES))
def test_sweep_derivatives_equal_casadis_own(key):
    """f, grad f, g, J, the Lagrangian's Hessian and the cost terms of the sweep are
    CasADi's derivatives of the unrolled NLP, to 1e-9, at random points."""
    _env, pol, infos = policy_at(key)
    st, form = pol.problem.structure, pol.problem.formulation
    p, _prev = pol.parameters(infos[pol.agent])
    sym = nlp_functions(st, form)
    ref = casadi_derivatives(form)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = np.r_[rng.uniform(form.lbx[:-1], form.ubx[:-1]), rng.uniform(0, 0.1)]
        lam_f, lam_g = rng.uniform(0.5, 2.0), rng.normal(size=form.lbg.size)
        want = [np.asarray(v) for v in ref(x, p, lam_f, lam_g)]
        f, gf, g, jac = (np.asarray(v) for v in sym["jac_fg"](x, p))
        got = [f, gf, g, jac, np.asarray(sym["hess_lag"](x, p, lam_f, lam_g)),
               np.asarray(sym["terms"](x, p))]
        for name, a, b in zip(("f", "grad_f", "g", "jac_g", "hess", "terms"), got, want):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * (1 + np.abs(b).max()),
                                       err_msg=f"{key}: {name}")
        derivs = [np.asarray(v) for v in sym["derivs"](x, p, lam_f, lam_g)]
        for a, b in zip(derivs, want[:5]):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * (1 + np.abs(b).max()))
        tri = np.asarray(sym["hess_lag_triu"](x, p, lam_f, lam_g))
        np.testing.assert_allclose(tri, np.triu(want[4]), rtol=1e-9, atol=1e-6)
        fg = [np.asarray(v) for v in sym["fg"](x, p)]
        np.testing.assert_allclose(fg[0], want[0], rtol=1e-12)
        np.testing.assert_allclose(np.asarray(sym["f"](x, p)), want[0], rtol=1e-12)
        np.testing.assert_allclose(np.asarray(sym["g"](x, p)), want[2], rtol=1e-12, atol=1e-12)


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_compiled_library_equals_the_interpreted_functions_and_is_cached(monkeypatch, tmp_path):
    """The compiled sweep gives the interpreted functions' values; the compiled real-time
    iteration the Python one's; a second build loads the cached library."""
    monkeypatch.setenv("HEATMON_CACHE", str(tmp_path))
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.25, horizon=0.5,
                                   **{"pois.positions": [[1.0, 1.0], [2.0, 3.5]]})
    _obs, infos = env.reset(seed=0)
    nmpc.clear_cache()
    pol = nmpc.NMPCPolicy(solver="rti")
    pol.reset(env, "uav_0")
    assert pol.problem.compiled and pol.stats().extra["compiled"]
    st, form = pol.problem.structure, pol.problem.formulation
    p, _prev = pol.parameters(infos["uav_0"])
    lib, interp = pol.problem.functions, nlp_library(st, form, compiled=False)
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = np.r_[rng.uniform(form.lbx[:-1], form.ubx[:-1]), 0.0]
        lam_g = rng.normal(size=form.lbg.size)
        for name, args in (("fg", (x, p)), ("jac_fg", (x, p)), ("terms", (x, p)),
                           ("hess_lag", (x, p, 1.0, lam_g)), ("derivs", (x, p, 1.0, lam_g))):
            a, b = lib[name](*args), interp[name](*args)
            for u, v in zip(a if isinstance(a, tuple) else [a], b if isinstance(b, tuple) else [b]):
                np.testing.assert_allclose(np.asarray(u), np.asarray(v), rtol=1e-12, atol=1e-12)
        for k in (1, 3):
            c_out = [np.asarray(v).ravel() for v in lib["rti"](x, p, np.zeros_like(lam_g), k)]
            p_out = interp["rti"](x, p, np.zeros_like(lam_g), k)
            assert c_out[3][0] in QP_OK and p_out[3][0] in QP_OK
            np.testing.assert_allclose(c_out[0], p_out[0], rtol=1e-6, atol=1e-6)
            assert c_out[3][1] == p_out[3][1]  # iterations done
    assert [f.suffix for f in (tmp_path / "nmpc").iterdir()] == [".so"]

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(subprocess, "Popen", no_compile)
    nmpc.clear_cache()
    again = nmpc.NMPCPolicy(solver="sqp")
    again.reset(env, "uav_0")
    assert again.problem.compiled and again.problem.functions.library == lib.library
    nmpc.clear_cache()


def test_missing_compiler_falls_back_to_the_interpreted_functions(monkeypatch):
    """Without a compiler: one warning, and the same solvers run interpreted."""
    monkeypatch.setattr(solvers, "find_compiler", lambda: None)
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.2, horizon=0.5)
    nmpc.clear_cache()
    for solver in ("rti", "sqp"):
        pol = nmpc.NMPCPolicy(solver=solver)
        obs, infos = env.reset(seed=0)
        if solver == "rti":
            with pytest.warns(RuntimeWarning, match="no C compiler"):
                pol.reset(env, "uav_0")
        else:
            pol.reset(env, "uav_0")  # the same NLP's functions: no second warning
        while env.agents:
            obs, _, _, _, infos = env.step({"uav_0": pol.act(obs["uav_0"], infos["uav_0"])})
        st = pol.stats()
        assert st.extra["compiled"] is False and st.failures == 0 and st.solves == 4
    nmpc.clear_cache()


def run(config: str, duration: float, **options):
    env = heatmon_env.parallel_env(CFG.format(config), duration=duration)
    team = nmpc_team(env, **options)
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    acts, cost = [], 0.0
    while env.agents:
        a = team.act(obs, infos)
        acts.append(np.array([a[k] for k in sorted(a)]))
        obs, _, _, _, infos = env.step(a)
        cost += next(iter(infos.values()))["cost"]
    return np.array(acts), cost, team.stats()


def nmpc_team(env, **options):
    from agents.base import make_policy

    return make_policy("nmpc", env.possible_agents, **options)


@pytest.mark.parametrize("config", ["single_uav", "uav_ugv"])
def test_compiled_sqp_repeats_casadis_closed_loop(config):
    """sqp with the compiled derivatives takes the same actions as sqpmethod differentiating
    the symbolic NLP; rti reaches the same heat cost, without failures."""
    ref, ref_cost, _ = run(config, 2.0, solver="sqp", derivatives="casadi")
    new, _cost, _ = run(config, 2.0, solver="sqp")
    np.testing.assert_allclose(new, ref, atol=1e-6)
    _rti, rti_cost, stats = run(config, 2.0, solver="rti")
    assert all(s.failures == 0 and s.extra["rti_fallbacks"] == 0 for s in stats.values())
    assert rti_cost == pytest.approx(ref_cost, rel=0.03)


def test_rti_qp_failure_falls_back_to_sqp_and_is_counted():
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.25)
    obs, infos = env.reset(seed=0)
    pol = nmpc.NMPCPolicy(solver="rti")
    pol.reset(env, "uav_0")
    ref = nmpc.NMPCPolicy(solver="sqp")
    ref.reset(env, "uav_0")
    # the act's compiled iteration reports a failed QP (as DAQP's exit flag -1 would)
    pol._rti_compiled = lambda x0, p: (x0, x0 * 0, pol._lam_g, False, "rti_qp_failed: -1", 1)
    assert pol._problem()._solver is None  # the fallback is made when first needed
    a, b = pol.act(obs["uav_0"], infos["uav_0"]), ref.act(obs["uav_0"], infos["uav_0"])
    np.testing.assert_allclose(a, b, atol=1e-9)
    st = pol.stats()
    assert st.failures == 0 and st.extra["rti_fallbacks"] == 1
    assert st.status[-1].startswith("rti_fallback")


def test_rti_iterations_reach_the_solver():
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.25)
    obs, infos = env.reset(seed=0)
    for k in (1, 3):
        pol = nmpc.NMPCPolicy(solver="rti", rti_iterations=k)
        pol.reset(env, "uav_0")
        pol.act(obs["uav_0"], infos["uav_0"])
        assert 1 <= pol.stats().iterations[-1] <= k


def test_nmpc_config_refuses_non_finite_numbers_and_checks_rti_settings():
    for field in ("k_v", "k_u", "k_omega", "k_r", "k_z", "z_d", "r_s", "dt"):
        for bad in (math.inf, -math.inf, math.nan):
            with pytest.raises(ValueError, match=field):
                NMPCConfig(**{field: bad})
    with pytest.raises(ValueError, match="rti_iterations"):
        NMPCConfig(rti_iterations=0)
    with pytest.raises(ValueError, match="derivatives"):
        NMPCConfig(derivatives="finite-differences")
    cfg = NMPCConfig(solver="rti", rti_iterations=2)
    assert (cfg.solver, cfg.rti_iterations, cfg.derivatives) == ("rti", 2, "compiled")
    with pytest.raises(ValueError, match="rti_iterations"):
        nmpc.NMPCPolicy(rti_iterations=0)
