"""The centralised NMPC (agents.central): the team's cost, a solve, bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from agents.base import make_policy
from agents.central import CentralNMPC
from agents.nmpc.formulation import formulate
from heatmon.rollout import simulate
from heatmon_env import bezier
from heatmon_env.heatmon_v0 import parallel_env
from heatmon_env.scenario import load_scenario


def _team(config: str = "three_uav_kd1", **options):
    sc = load_scenario(config)
    env = parallel_env(sc, action_mode="bezier", info_mode="structured")
    _, infos = env.reset(seed=0)
    team = make_policy("central", list(sc.agent_names), **options)
    team.reset(env, seed=0)
    return env, infos, team


def test_make_policy_builds_one_team_policy():
    _, infos, team = _team()
    assert isinstance(team, CentralNMPC) and team.action_mode == "bezier"
    acts = team.act({a: None for a in infos}, infos)
    assert sorted(acts) == sorted(infos) and all(a.shape == (12,) for a in acts.values())
    assert team.failures == 0


def test_team_cost_is_the_sum_of_the_agents_costs():
    """The team's cost at its solution equals the decentralised costs (7) of the agents, each
    evaluated with the others' curves of that solution (same time base), plus the slack."""
    env, infos, team = _team()
    for _ in range(3):  # a few periods in: moving robots, curves issued
        acts = team.act({a: None for a in infos}, infos)
        _, _, _, _, infos = env.step(acts)
    p, prevs = team.parameters(infos)
    x0 = team.initial_guess(prevs, p)
    pr = team.problem
    form = pr.formulation
    res = pr.solver(x0=x0, p=p, lbx=form.lbx, ubx=form.ubx, lbg=form.lbg, ubg=form.ubg)
    assert pr.solver.stats()["return_status"] == "Solve_Succeeded"
    x = np.asarray(res["x"]).ravel()
    team_f = float(res["f"])
    g = np.asarray(res["g"]).ravel()
    assert np.all(g >= form.lbg - 1e-6) and np.all(g <= form.ubg + 1e-6)  # feasible
    curves = [team.curve(j, x, p) for j in range(len(team.agents))]
    total = 0.0
    for j, st in enumerate(form.structures):
        dform = formulate(st)
        sl = dform.slices
        q = np.zeros(dform.n_p)
        for name in ("p0", "v0", "a0", "theta0", "prev"):
            q[sl[name]] = p[form.slices[f"{j}.{name}"]]
        for name in ("xi0", "poi", "gains", "h"):
            q[sl[name]] = p[form.slices[name]]
        tau = np.arange(2 * st.n_f + 1) * st.dt / 2.0
        basis = bezier.bernstein(tau / st.horizon)  # the joint curves: no period offset
        others = [basis @ curves[r][:, :2] for r in range(len(curves)) if r != j]
        q[sl["others"]] = np.stack(others, axis=1).ravel()
        xj = np.r_[x[form.x_slices[j]], 0.0]  # its own free points, no slack
        terms = np.asarray(ca.Function("t", [dform.x, dform.p], [dform.terms])(xj, q)).ravel()
        total += float(np.sum(terms))
    slack = float(np.asarray(pr.terms(x, p)).ravel()[-1])
    assert total > 10.0  # a real cost, the heat term of three agents
    assert team_f == pytest.approx(total + slack, rel=1e-9)
    # the heat term is the same prediction for every agent: it weighs N times
    per_agent = np.asarray(pr.agent_terms(x, p))
    np.testing.assert_allclose(per_agent[0], per_agent[0, 0], rtol=1e-12)


def test_a_short_rollout_solves_every_period():
    traj = simulate("three_uav_kd1", "central", duration=1.0)
    st = traj.policy_stats["uav_0"]
    assert st.solves == 20 and st.failures == 0
    assert traj.policy_stats["uav_2"].solves == 20  # every agent reports the team's solves
    assert st.extra["central"] is True
    assert float(np.max(np.linalg.norm(traj.p[-1] - traj.p[0], axis=-1))) > 0.05  # they move


@pytest.mark.parametrize("options, says", [
    ({"solver": "rti"}, "CentralNMPC: solver: must be one of ['sqp', 'ipopt']"),
    ({"k_v": -1.0}, "CentralNMPC: k_v: must be greater than or equal to 0"),
    ({"k_z": float("nan")}, "CentralNMPC: k_z:"),
    ({"horizn": 3.0}, "CentralNMPC: horizn: unknown option"),
    ({"jit": True}, "CentralNMPC: jit: must be false"),
    ({"solver_options": {"max_iter": 3}}, "CentralNMPC: solver_options: not taken"),
])
def test_bad_options_are_refused_in_one_line(options, says):
    with pytest.raises(ValueError) as err:
        make_policy("central", ["uav_0"], **options)
    assert says in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_teams_the_joint_problem_cannot_hold_are_refused():
    # V-B: the UGV predicts at 0.1 s, the UAV at 0.05 s
    with pytest.raises(ValueError, match=r"central: nmpc\.dt: every agent must predict on one"):
        _team("uav_ugv")
    # the experiment's planar half-spaces (21) separate an agent from shared curves
    with pytest.raises(ValueError, match=r"central: nmpc\.buffered_halfspace: must be false"):
        _team("two_uav_experiment")
    with pytest.raises(ValueError, match=r"agents: must be the scenario's"):
        sc = load_scenario("three_uav_kd1")
        env = parallel_env(sc, action_mode="bezier", info_mode="structured")
        env.reset(seed=0)
        make_policy("central", ["uav_0"]).reset(env, seed=0)
