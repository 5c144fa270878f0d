"""Behaviour of the decentralised Bezier NMPC (agents.nmpc) in closed loop and alone."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import heatmon_env
from agents import nmpc
from agents.base import SolverStats, make_policy
from heatmon_env import bezier

CFG = str(Path(__file__).resolve().parents[1] / "configs" / "{}.yaml")


def run(config: str, duration: float, policy: str = "nmpc", seed: int = 0, team=None, **kw):
    """Closed loop; returns the env, the team and the per-step arrays."""
    env = heatmon_env.parallel_env(CFG.format(config), duration=duration)
    team = team or make_policy(policy, env.possible_agents, **kw)
    if team.action_mode != env.action_mode:
        env = heatmon_env.parallel_env(CFG.format(config), duration=duration,
                                       action_mode=team.action_mode)
    obs, infos = env.reset(seed=seed)
    team.reset(env, seed=seed)
    pos, vel, theta, ctrl, cost = [env.world.team.p.copy()], [], [], [], 0.0
    while env.agents:
        obs, _rew, _term, _trunc, infos = env.step(team.act(obs, infos))
        w = env.world
        pos.append(w.team.p.copy())
        vel.append(w.team.v.copy())
        theta.append(w.team.theta.copy())
        ctrl.append(w.control_points.copy())
        cost += next(iter(infos.values()))["cost"]  # the team's heat cost of the period
    return env, team, {"p": np.array(pos), "v": np.array(vel), "theta": np.array(theta),
                       "cp": np.array(ctrl), "cost": cost}


def st_terms(pol) -> np.ndarray:
    """The cost terms the policy reported for its last solve."""
    return np.array([pol.stats().extra["cost_terms"][n][-1] for n in nmpc.COST_TERMS])


def coverage_entries(env, p: np.ndarray) -> np.ndarray:
    """How many times each POI became covered (a robot within the coverage radius)."""
    d = np.linalg.norm(p[:, :, None, :2] - env.world.poi_xy[None, None], axis=-1).min(axis=1)
    cov = d < env.scenario.coverage_radius
    return cov[0].astype(int) + (cov[1:] & ~cov[:-1]).sum(axis=0)


# ---------------------------------------------------------------------------- unit
def test_options_validated():
    with pytest.raises(ValueError, match="unknown option"):
        nmpc.NMPCPolicy(bogus=1)
    with pytest.raises(ValueError, match="max_iter"):
        nmpc.NMPCPolicy(max_iter=0)
    with pytest.raises(ValueError, match="solver"):
        nmpc.NMPCPolicy(solver="snopt")
    with pytest.raises(ValueError, match="hessian: must be 'exact' or 'gauss-newton'"):
        nmpc.NMPCPolicy(hessian="bfgs")
    with pytest.raises(ValueError, match="solver_options: must be a valid dictionary"):
        nmpc.NMPCPolicy(solver_options=["max_iter", 3])
    with pytest.raises(ValueError, match="solver_options: must hold plain values"):
        nmpc.NMPCPolicy(solver_options={"callback": object()})
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="nmpc.dt: must divide horizon 1.5, got 0.07"):
        nmpc.NMPCPolicy(dt=0.07).reset(env, "uav_0")
    with pytest.raises(ValueError, match=r"agent: must be one of \['uav_0'\], got 'uav_9'"):
        nmpc.NMPCPolicy().reset(env, "uav_9")


def test_scenario_settings_reach_the_solver():
    """hessian and solver_options set in the scenario (as YAML would) are the solver's;
    the policy's solver_options are merged into them, its other options replace them."""
    env = heatmon_env.parallel_env(
        CFG.format("single_uav"), duration=0.25,
        **{"robots.0.nmpc.hessian": "gauss-newton",
           "robots.0.nmpc.solver_options": {"max_iter": 1, "tol_pr": 1e-7}})
    obs, infos = env.reset(seed=0)
    pol = nmpc.NMPCPolicy(solver="sqp", solver_options={"tol_pr": 1e-5, "max_iter_ls": 4})
    pol.reset(env, "uav_0")
    st = pol.problem.structure
    assert st.hessian == "gauss-newton" and pol.config.hessian == "gauss-newton"
    plugin, opts = nmpc.solver_options(st)
    assert plugin == "sqpmethod"
    assert (opts["max_iter"], opts["tol_pr"], opts["max_iter_ls"]) == (1, 1e-5, 4)
    while env.agents:
        obs, _, _, _, infos = env.step({"uav_0": pol.act(obs["uav_0"], infos["uav_0"])})
    assert max(pol.stats().iterations) == 1  # the scenario's max_iter reached sqpmethod
    exact = nmpc.NMPCPolicy(solver="sqp", hessian="exact")
    exact.reset(env, "uav_0")
    assert exact.problem.structure.hessian == "exact" and exact.problem is not pol.problem


def test_first_solve_continuity_and_limits():
    """c0, c1, c2 follow (18)-(20) and the predicted motion respects (9)-(11)."""
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=1.0)
    pol = nmpc.NMPCPolicy(solver="sqp", stats="full")
    obs, infos = env.reset(seed=0)
    pol.reset(env, "uav_0")
    info = infos["uav_0"]
    cp = pol.act(obs["uav_0"], info).reshape(4, 3)
    tf = env.scenario.horizon
    prev = info["control_points"]
    np.testing.assert_allclose(cp[0], info["position"])  # (18)
    np.testing.assert_allclose(cp[1], info["position"] + tf / 3 * info["velocity"])  # (19)
    a_prev = bezier.acceleration(prev, env.scenario.control_dt, tf)
    np.testing.assert_allclose(bezier.acceleration(cp, 0.0, tf), a_prev, atol=1e-9)  # (20)
    t = np.arange(1, 31) * 0.05
    p, v, a = (f(cp, t, tf) for f in (bezier.position, bezier.velocity, bezier.acceleration))
    tol = 1e-4
    assert np.abs(v[:, :2]).max() <= 0.7 + tol and np.abs(a).max() <= 2.0 + tol
    assert (p >= -tol).all() and (p[:, 0] <= 2.5 + tol).all() and (p[:, 1] <= 4.5 + tol).all()
    # it moves towards the heat: the curve's end point leaves the start, and the predicted
    # heat cost (and the whole cost) is below that of the curve that stops
    assert np.linalg.norm(cp[3, :2] - cp[0, :2]) > 0.05
    p, _prev = pol.parameters(info)
    terms = np.asarray(pol.problem.terms(np.r_[cp[3], 0.0], p)).ravel()
    stop = np.asarray(pol.problem.terms(np.r_[cp[2], 0.0], p)).ravel()  # c3 = c2
    assert terms[0] < stop[0] and terms.sum() < stop.sum()
    np.testing.assert_allclose(st_terms(pol), terms, rtol=1e-12)
    st = pol.stats()
    assert st.solves == 1 and st.failures == 0 and st.extra["success"] == [True]
    assert set(st.extra["cost_terms"]) == set(nmpc.COST_TERMS)
    assert SolverStats.from_dict(json.loads(json.dumps(st.as_dict()))) == st  # JSON round trip


def test_problem_is_cached_across_episodes_and_agents():
    env = heatmon_env.parallel_env(CFG.format("three_uav_kd1"), duration=0.2)
    team = make_policy("nmpc", env.possible_agents, solver="sqp")
    env.reset(seed=0)
    team.reset(env, seed=0)
    probs = {id(p.problem) for p in team.policies.values()}
    assert len(probs) == 1  # same structure -> one problem
    first = next(iter(team.policies.values())).problem
    env.reset(seed=1)
    team.reset(env, seed=1)
    assert next(iter(team.policies.values())).problem is first


def test_random_pois_only_change_parameters():
    """campaign scenario: a new episode's POIs are parameters, the NLP is reused."""
    env = heatmon_env.parallel_env(CFG.format("campaign_scenario"), duration=0.5)
    pol = nmpc.NMPCPolicy(solver="sqp")
    sols = []
    for seed in (0, 1):
        obs, infos = env.reset(seed=seed)
        pol.reset(env, "uav_0")
        prob = pol.problem
        while env.agents:
            a = pol.act(obs["uav_0"], infos["uav_0"])
            obs, _, _, _, infos = env.step({"uav_0": a})
        sols.append(a)
        assert pol.problem is prob
        assert pol.stats().failures == 0
    assert not np.allclose(sols[0], sols[1])


def test_heat_prediction_matches_environment():
    """The NLP's heat cost equals an RK4 integration of heat_rate along the own curve."""
    from heatmon_env.heat import heat_rate, rk4_step

    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=1.0)
    pol = nmpc.NMPCPolicy(solver="sqp")
    obs, infos = env.reset(seed=0)
    pol.reset(env, "uav_0")
    info = infos["uav_0"]
    pol.act(obs["uav_0"], info)
    x = np.array([1.8, 1.2, 1.0, 0.0])
    p, _prev = pol.parameters(info)
    cp = pol.control_points(x, p)
    terms = np.asarray(pol.problem.terms(x, p)).ravel()
    hp = env.world.heat_params
    xi = np.asarray(info["xi"], float)
    tf, dt = env.scenario.horizon, 0.05
    cost = 0.0
    for k in range(30):
        def f(xi_, stage, k=k):
            t = (k + stage / 2) * dt
            return heat_rate(xi_, info["poi_xy"], bezier.position(cp, t, tf)[None, :2], **hp)
        xi = rk4_step(f, xi, dt)
        cost += xi @ xi
    assert terms[0] == pytest.approx(cost, rel=1e-9)


def test_failure_fallback_is_continuous_and_counted():
    """A failing solve returns the previous curve re-issued one period later."""
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.5)
    pol = nmpc.NMPCPolicy(solver="sqp")
    obs, infos = env.reset(seed=0)
    pol.reset(env, "uav_0")
    for _ in range(3):
        obs, _, _, _, infos = env.step({"uav_0": pol.act(obs["uav_0"], infos["uav_0"])})
    pol.call_solver = lambda x0, p: ({"x": np.full_like(x0, np.nan)}, {"success": True})
    info = infos["uav_0"]
    cp = pol.act(obs["uav_0"], info).reshape(4, 3)
    expect = bezier.resample(info["control_points"], 0.05, 1.5)
    np.testing.assert_allclose(cp, expect)
    st = pol.stats()
    assert st.failures == 1 and st.extra["success"][-1] is False


def test_jit_falls_back_without_compiler(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.1, **{"pois.xi0": 4.0})
    nmpc.clear_cache()
    pol = nmpc.NMPCPolicy(solver="sqp", jit=True, derivatives="casadi")
    obs, infos = env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="jit"):
        pol.reset(env, "uav_0")
    pol.act(obs["uav_0"], infos["uav_0"])
    st = pol.stats()
    assert st.extra["jit"] is False and st.failures == 0
    nmpc.clear_cache()


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_jit_compiles_outside_the_working_directory_and_reuses_its_cache(
        monkeypatch, tmp_path):
    """A small problem compiled (-O0) gives the interpreted problem's actions exactly; the
    compiler runs once, in a temporary folder, and the process never changes directory."""
    log = tmp_path / "cc.log"
    cc = tmp_path / "cc"
    cc.write_text(f'#!/bin/sh\necho "$PWD" >> {log}\nexec {shutil.which("gcc")} "$@"\n')
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("HEATMON_JIT_OPT", "-O0")
    monkeypatch.setenv("HEATMON_CACHE", str(tmp_path / "cache"))

    def no_chdir(path):
        raise AssertionError(f"os.chdir({path!r}) called")

    monkeypatch.setattr(os, "chdir", no_chdir)
    cwd = os.getcwd()
    small = {"pois.positions": [[1.0, 1.0]], "pois.xi0": 4.0}
    env = heatmon_env.parallel_env(CFG.format("single_uav"), duration=0.25, horizon=0.25,
                                   **small)
    acts = {}
    for jit in (False, True, True):
        nmpc.clear_cache()
        pol = nmpc.NMPCPolicy(solver="sqp", jit=jit, derivatives="casadi")
        obs, infos = env.reset(seed=0)
        pol.reset(env, "uav_0")
        out = []
        while env.agents:
            out.append(pol.act(obs["uav_0"], infos["uav_0"]))
            obs, _, _, _, infos = env.step({"uav_0": out[-1]})
        assert pol.stats().extra["jit"] is jit and pol.stats().failures == 0
        acts.setdefault(jit, []).append(np.array(out))
    nmpc.clear_cache()
    np.testing.assert_array_equal(acts[True][0], acts[False][0])
    np.testing.assert_array_equal(acts[True][1], acts[False][0])
    runs = log.read_text().split()
    assert len(runs) == 1  # the second build loads the cached library
    assert Path(runs[0]) != Path(cwd) and not Path(runs[0]).exists()  # a removed temp folder
    assert os.getcwd() == cwd
    assert [f.suffix for f in (tmp_path / "cache" / "nmpc").iterdir()] == [".so"]


def test_ipopt_option_solves():
    _env, team, _out = run("single_uav", 0.5, solver="ipopt")
    st = team.stats()["uav_0"]
    assert st.extra["solver"] == "ipopt" and st.failures == 0 and st.solves == 10
    assert max(st.iterations) < 100


# ---------------------------------------------------------------------------- closed loop
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_single_uav_60s_covers_every_poi_twice_within_limits(solver):
    env, team, out = run("single_uav", 60.0, solver=solver)
    entries = coverage_entries(env, out["p"])
    assert (entries >= 2).all(), entries
    v, tol = out["v"], 0.05
    assert np.abs(v[:, 0, :2]).max() <= 0.7 + tol  # |v_x|, |v_y| <= v_xy_max
    acc = np.diff(out["v"][:, 0], axis=0) / 0.05
    assert np.abs(acc).max() <= 2.0 + 1e-6  # period-mean of |a_k| <= a_max
    st = team.stats()["uav_0"]
    assert st.failures <= 0.02 * st.solves
    # lower heat cost than hovering at the start
    _, _, hover = run("single_uav", 60.0, policy="hover")
    assert out["cost"] < hover["cost"]


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_three_uav_static_deployment(solver):
    env, _team, out = run("three_uav_static", 30.0, solver=solver)
    poi = env.world.poi_xy
    final = out["p"][-1, :, :2]
    d = np.linalg.norm(final[:, None] - poi[None], axis=-1)  # (N, M)
    nearest = d.argmin(axis=1)
    assert len(set(nearest.tolist())) == 3, nearest  # distinct POIs
    assert d.min(axis=1).max() < 0.1, d
    assert np.abs(env.world.xi).max() < 0.05, env.world.xi
    # settled: the last second stays within 0.1 m
    assert np.linalg.norm(out["p"][-20:, :, :2] - final, axis=-1).max() < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_three_uav_kd1_no_collision_every_poi_visited(solver):
    env, team, out = run("three_uav_kd1", 30.0, solver=solver)
    p = out["p"]
    dmin = min(np.linalg.norm(p[:, i] - p[:, j], axis=-1).min()
               for i in range(3) for j in range(i + 1, 3))
    assert dmin > 0.9 * env.scenario.safety_distance, dmin
    assert (coverage_entries(env, p) >= 1).all()
    for st in team.stats().values():
        assert st.failures <= 0.02 * st.solves


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_uav_ugv_both_move_and_ugv_limits(solver):
    env, team, out = run("uav_ugv", 30.0, solver=solver)
    p = out["p"]
    travel = np.linalg.norm(np.diff(p[:, :, :2], axis=0), axis=-1).sum(axis=0)
    assert (travel > 1.0).all(), travel
    ugv = env.world.team.ugv[0]
    # executed linear and angular velocity of the unicycle, from P's motion and heading
    th = out["theta"][:, ugv]
    omega = np.diff(np.unwrap(th)) / 0.05
    vP = out["v"][:, ugv, :2]
    v_lin = vP[:, 0] * np.cos(th) + vP[:, 1] * np.sin(th)  # v = v_P . heading
    assert np.abs(v_lin).max() <= 0.5 + 1e-6
    assert np.abs(omega).max() <= 1.5 + 1e-6
    assert out["p"][:, ugv, 2].max() == 0.0 and np.allclose(out["cp"][:, ugv, :, 2], 0.0)
    st = team.stats()
    assert all(s.failures <= 0.05 * s.solves for s in st.values())


class _Flaky(nmpc.NMPCPolicy):
    """Every other solve runs with an iteration limit of one."""

    def reset(self, env, agent, seed=None):
        super().reset(env, agent, seed)
        self._good = self.problem
        self._bad = nmpc.build_problem(dataclasses.replace(self.problem.structure, max_iter=1))
        self._n = 0

    def call_solver(self, x0, p):
        self._n += 1
        self.problem = self._bad if self._n % 2 == 0 else self._good
        try:
            return super().call_solver(x0, p)
        finally:
            self.problem = self._good


@pytest.mark.slow
def test_injected_failures_are_counted_and_rollout_finishes():
    from agents.base import TeamPolicy

    team = TeamPolicy(lambda a: _Flaky(solver="ipopt"), ["uav_0"])
    _env, team, out = run("single_uav", 5.0, team=team)
    st = team.stats()["uav_0"]
    assert st.solves == 100
    assert 10 <= st.failures <= 50  # most of the 50 limited solves, none of the others
    assert all(st.extra["success"][0::2])
    assert np.isfinite(out["p"]).all()


def test_buffered_halfspace_constraint_holds():
    """(21): the predicted positions stay r_s behind the moving bisector plane."""
    env = heatmon_env.parallel_env(CFG.format("two_uav_experiment"), duration=0.5,
                                   **{"robots.1.start": [1.0, 2.0, 1.0]})
    team = make_policy("nmpc", env.possible_agents, solver="sqp", stats="full")
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    tf, dtc = env.scenario.horizon, env.scenario.control_dt
    t = np.arange(1, 31) * 0.05
    for _ in range(5):
        acts = team.act(obs, infos)
        for ag, a in acts.items():
            info = infos[ag]
            r_s = team.policies[ag].config.r_s
            cp = a.reshape(4, 3)
            (other_cp,) = info["others_control_points"]  # the one other UAV's curve
            p_r = bezier.position(other_cp, t + dtc, tf)[:, :2]
            p_i0 = info["position"][:2]
            p_ri = p_r - p_i0
            p = bezier.position(cp, t, tf)[:, :2]
            lhs = np.einsum("kd,kd->k", p - (p_r + p_i0) / 2, p_ri) + r_s * np.linalg.norm(
                p_ri, axis=1)
            slack = team.policies[ag].stats().extra["cost_terms"]["slack"][-1]
            assert lhs.max() <= 1e-4 + (slack > 0) * 1e-2, (ag, lhs.max())
        obs, _, _, _, infos = env.step(acts)
    assert all(s.failures == 0 for s in team.stats().values())


def test_stats_levels_change_only_the_statistics():
    """``stats="full"`` adds the cost terms and candidate scores; the curves are the same."""
    with pytest.raises(ValueError, match=r"^NMPCPolicy: stats: must be one of lean, full,"
                       r" got 'all'$"):
        nmpc.NMPCPolicy(stats="all")
    runs = {level: run("three_uav_kd1", 1.0, stats=level) for level in ("lean", "full")}
    for key in ("p", "v", "cp"):
        np.testing.assert_array_equal(runs["lean"][2][key], runs["full"][2][key])
    lean = runs["lean"][1].stats()["uav_0"]
    full = runs["full"][1].stats()["uav_0"]
    assert lean.extra["stats_level"] == "lean" and "cost_terms" not in lean.extra
    assert "candidate_scores" not in lean.extra and lean.solves == full.solves == 20
    terms = full.extra["cost_terms"]
    assert set(terms) == set(nmpc.COST_TERMS) and all(len(v) == 20 for v in terms.values())
    assert all(t >= 0.0 for v in terms.values() for t in v)
    scores = full.extra["candidate_scores"]
    # scored every MULTISTART_PERIOD solves (no failure forces more), None in between
    scored = [k for k, s in enumerate(scores) if s is not None]
    assert scored == list(range(0, 20, nmpc.MULTISTART_PERIOD))
    assert all(len(scores[k]) == nmpc.N_CANDIDATES for k in scored)
    assert SolverStats.from_dict(json.loads(json.dumps(full.as_dict()))) == full


def test_the_rti_builds_its_symbolic_cost_and_its_fallback_on_first_use():
    import casadi as ca

    from agents.nmpc import NMPCPolicy, clear_cache

    clear_cache()  # a problem of its own, untouched by the other tests
    env = heatmon_env.parallel_env("single_uav", action_mode="bezier", info_mode="structured")
    _, infos = env.reset(seed=0)
    pol = NMPCPolicy()
    pol.reset(env, "uav_0")
    pr, form = pol.problem, pol.problem.formulation
    assert pr._solver is None and form._cost is None  # nothing the real-time iteration reads
    p = pol.parameters(infos["uav_0"])[0].copy()
    x = np.r_[0.5 * form.ubx[:-1], 0.1]
    # the symbolic cost, built now, is the compiled sweep's term by term
    sym = np.asarray(ca.Function("t", [form.x, form.p], [form.terms])(x, p)).ravel()
    np.testing.assert_allclose(sym, np.asarray(pr.terms(x, p)).ravel(), rtol=1e-9, atol=1e-9)
    assert sym.size == len(nmpc.COST_TERMS) and form._cost is not None
    solver = pr.solver  # the full sqp solve, made once on its first use
    assert pr.solver is solver and "x0" in solver.name_in()
    trusted = NMPCPolicy(trust=True, solver_options={"verbose_init": False})
    trusted.reset(env, "uav_0")  # options given: built in reset, so a bad one fails there
    assert trusted.problem._solver is not None
