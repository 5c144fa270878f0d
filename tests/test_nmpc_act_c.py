"""The compiled act (``agents.nmpc.act_c``) equals the numpy path bit for bit.

``nmpc_act`` fills the parameters, picks the start (scoring the candidates every
``MULTISTART_PERIOD`` periods), solves and assembles the curve in one C call. Two teams in
lockstep, one acting through it and one through the numpy path (``parameters``,
``initial_guess``, the real-time iteration, the curve's assembly), issue the same curves,
bit for bit, with the same iterations and statuses, for every kind of structure the
compiled act bakes in: three UAVs with the previous-curve cost (17), no acceleration
continuity (20), a UGV (planar, d = 2), POIs that come and go, and a communication
network (infos built at once).
"""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from agents.base import make_policy

CASES = {
    "three_uav_kd1": ("three_uav_kd1", {}),
    "no_acc_continuity": ("single_uav", {"robots.0.nmpc.acc_continuity": False,
                                         "robots.0.nmpc.k_u": 0.1, "robots.0.nmpc.k_r": 0.05}),
    "ugv": ("uav_ugv", {}),
    "poi_events": ("single_uav_events", {  # every event inside the short episode
        "events.add.0.t": 1.0, "events.move.0.t": 0.3, "events.move.0.path.0.t": 1.2,
        "events.move.0.path.1.t": 2.0, "events.remove.0.t": 1.6}),
    "consensus": ("three_uav_consensus", {}),
}


def _team(config, over, duration, fused):
    env = heatmon_env.parallel_env(config, duration=duration, **over)
    team = make_policy("nmpc", env.possible_agents, stats="full")
    obs, infos = env.reset(seed=3)
    team.reset(env, seed=3)
    pols = list(team.policies.values())
    if not pols[0].problem.compiled:
        pytest.skip("no C compiler: the act runs in numpy only")
    assert all(p._act_call is not None for p in pols)
    if not fused:
        for p in pols:
            p._act_call = None  # the numpy path
    return env, team, obs, infos


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_act_issues_the_numpy_paths_curves(case):
    config, over = CASES[case]
    runs = [_team(config, over, 2.5, fused) for fused in (True, False)]
    periods = 0
    while runs[0][0].agents:
        acts = []
        for k, (env, team, obs, infos) in enumerate(runs):
            a = team.act(obs, infos)
            obs, _r, _te, _tr, infos = env.step(a)
            runs[k] = (env, team, obs, infos)
            acts.append(a)
        for ag in acts[0]:
            np.testing.assert_array_equal(acts[0][ag], acts[1][ag], err_msg=f"{ag} {periods}")
        periods += 1
    assert periods >= 40
    for ag in runs[0][1].policies:
        s0, s1 = (r[1].policies[ag].stats() for r in runs)
        assert s0.iterations == s1.iterations and s0.status == s1.status
        assert s0.extra["candidate_scores"] == s1.extra["candidate_scores"]
        assert s0.extra["cost_terms"] == s1.extra["cost_terms"]
        assert sum(s is not None for s in s0.extra["candidate_scores"]) >= periods // 4


def test_failed_compiled_solve_takes_the_fallback_from_the_same_start():
    _env, team, obs, infos = _team("single_uav", {}, 0.5, True)
    pol = next(iter(team.policies.values()))
    given = []

    def fallback(pr, x0, p):  # records what the numpy path's fallback is given; fails too
        given.append((x0.copy(), p.copy()))
        return ({"x": np.full(x0.size, np.nan), "lam_x": x0 * 0, "lam_g": pol._lam_g * 0},
                {"success": False, "return_status": "forced"})

    pol._rti_fallback = fallback
    info = dict(infos[pol.agent])
    assert np.isfinite(pol.act(obs[pol.agent], info)).all() and not given
    info["velocity"] = np.array([np.nan, 0.0, 0.0])  # the solve cannot succeed
    out = pol.act(obs[pol.agent], info)
    s = pol.stats()
    assert s.failures == 1 and s.status[-1] == "forced" and len(given) == 1
    _x0, p = given[0]
    sl = pol.problem.formulation.slices
    assert np.isnan(p[sl["v0"]][0]) and p[sl["p0"]].tolist() == info["position"].tolist()
    prev = np.asarray(info["control_points"], float)[:, :3]
    np.testing.assert_array_equal(out.reshape(4, 3), pol._warm_start.shift(
        pol.problem.structure, prev))  # the previous curve re-issued one period later
