"""The warm start's compiled scoring (``agents.nmpc.score``) equals numpy's, bit for bit.

``nmpc_score`` replaces :func:`agents.nmpc.warm_start.best_candidate` around the mapped
``fg`` in the NMPC's act: the same clip, cost, largest violation (NaN propagated), score
and first least, so the chosen starting point, its slack and every score are the numpy
ones exactly, for candidates inside, outside and at the edge of the bounds.
"""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from agents import nmpc
from agents.nmpc.calls import BufferedCall
from agents.nmpc.warm_start import N_CANDIDATES, best_candidate, candidates


@pytest.fixture(scope="module")
def reset_policy():
    env = heatmon_env.parallel_env("three_uav_kd1", duration=1.0)
    obs, infos = env.reset(seed=0)
    pol = nmpc.NMPCPolicy()
    pol.reset(env, "uav_1")
    for _ in range(3):  # a few periods: the others' curves and the heats move
        pol_act = pol.act(obs["uav_1"], infos["uav_1"])
        acts = {a: pol_act if a == "uav_1" else np.tile(infos[a]["position"], 4)
                for a in env.agents}
        obs, _r, _te, _tr, infos = env.step(acts)
    if not pol.problem.compiled:
        pytest.skip("no C compiler: the scoring runs in numpy only")
    return pol, infos["uav_1"]


def _both(pol, cands, p):
    pr = pol.problem
    score = pol._call(pr, "score")
    score.args[0][...] = cands
    score.args[1][...] = p
    score()
    x_c, s_c = score.res[0].copy(), score.res[1].copy()
    ref = BufferedCall(pr.scorer)
    x_n, s_n = best_candidate(pr.formulation, ref, cands.copy(), p)
    return x_c, s_c, x_n, s_n


def test_compiled_scoring_equals_best_candidate_bit_for_bit(reset_policy):
    pol, info = reset_policy
    pr = pol.problem
    st, form = pr.structure, pr.formulation
    p, prev = pol.parameters(info)
    shifted = pol._warm_start.shift(st, prev)
    rng = np.random.default_rng(5)
    base = candidates(st, form, shifted, p)
    trials = [base, base[::-1].copy()]
    for scale in (0.1, 3.0, 40.0):  # inside, around and far outside the bounds
        trials.append(base + rng.normal(0.0, scale, base.shape))
    for cands in trials:
        x_c, s_c, x_n, s_n = _both(pol, cands, p)
        np.testing.assert_array_equal(s_c, s_n)
        np.testing.assert_array_equal(x_c, x_n)
        assert x_c[-1] >= 0.0  # the slack starts at the chosen candidate's violation


def test_compiled_scoring_counts_non_finite_candidates_as_worst(reset_policy):
    pol, info = reset_policy
    pr = pol.problem
    p, prev = pol.parameters(info)
    cands = candidates(pr.structure, pr.formulation, pol._warm_start.shift(pr.structure, prev), p)
    cands[0, 0] = np.nan
    cands[2, -1] = np.inf
    x_c, s_c, x_n, s_n = _both(pol, cands, p)
    np.testing.assert_array_equal(s_c, s_n)
    np.testing.assert_array_equal(x_c, x_n)
    assert s_c[0] == np.inf and np.isfinite(s_c[1])
    assert s_c.shape == (N_CANDIDATES,)
