"""The solver's starting point: initial-guess candidates and their scoring.

Every :data:`MULTISTART_PERIOD` solves (and after a failure) a few candidates are scored
with the NLP's own cost plus the slack penalty, in one vectorised call (compiled: the
whole scoring in one C function, :mod:`agents.nmpc.score`): the previous
curve re-issued one period later (the receding-horizon warm start), a curve that stops,
and curves heading at full speed for the POIs of largest ``H_i xi_i^2``. In between, the
shifted previous curve alone starts the solver. The heat model (6) with its
nearest-robot term makes the cost nearly flat far from every POI, so a local solver
started from hovering alone can stay there (``docs/nmpc.md``, "initial guess").
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier

from .calls import BufferedCall
from .formulation import SLACK_L1, SLACK_L2, Formulation
from .structure import ProblemStructure

__all__ = ["MULTISTART_PERIOD", "N_CANDIDATES", "WarmStart", "candidate_scorer", "candidates"]

F = NDArray[np.float64]

#: Initial guesses scored at once: the shifted curve, a stop, and the hottest POIs.
N_CANDIDATES = 4
#: The candidates are scored every this many solves (and after a failure).
MULTISTART_PERIOD = 4


def candidate_scorer(form: Formulation) -> ca.Function:
    """``(x[n_x, K], p) -> (f[1, K], g[n_g, K])`` for :data:`N_CANDIDATES` guesses at once."""
    return ca.Function("nmpc_fg", [form.x, form.p], [form.f, form.g]).map(N_CANDIDATES)


def _free(st: ProblemStructure, cp: F) -> F:
    """The decision vector of control points ``cp`` (4, d), slack 0."""
    rows = st.free_rows
    out = np.zeros(len(rows) * cp.shape[1] + 1)
    out[:-1] = cp[rows[0]] if len(rows) == 1 else cp[list(rows)].ravel()
    return out


def candidates(st: ProblemStructure, form: Formulation, shifted: F, p: F,
               out: F | None = None) -> F:
    """The :data:`N_CANDIDATES` initial guesses (unclipped decision vectors), one per row.

    Parameters
    ----------
    shifted : ndarray, shape (4, d)
        The previous curve re-issued one control period later.
    p : ndarray
        The parameters of this solve.
    out : ndarray, shape (N_CANDIDATES, n_x), optional
        Written in place (the scorer's bound input) and returned.
    """
    sl = form.slices
    if out is None:
        out = np.zeros((N_CANDIDATES, st.n_free + 1))
    out[:, -1] = 0.0
    out[0] = _free(st, shifted)
    # c0, c1 (and c2 under (20)) are fixed: bezier.continuity_points (18)-(20)
    c0 = p[sl["p0"]]
    c1 = c0 + st.horizon / 3.0 * p[sl["v0"]]
    reach = st.horizon * st.planar_speed / 3.0  # |c3 - c2| giving the end speed v_max
    d = st.d
    if st.acc_continuity:
        c2 = 2.0 * c1 - c0 + st.horizon**2 / 6.0 * p[sl["a0"]]
        out[1, :d] = c2  # a stop
    else:
        out[1, :d] = c1
        out[1, d:2 * d] = c1
    xi = p[sl["xi0"]]
    poi = p[sl["poi"]].reshape(st.m, 2)
    k = 2
    for i in np.argsort(-(p[sl["h"]] * xi**2))[: N_CANDIDATES - 2]:
        target = c0.copy()
        target[:2] = poi[i]
        if d == 3:
            target[2] = st.z_d
        if st.acc_continuity:
            u = target - c2
            out[k, :d] = c2 + reach * u / max(np.linalg.norm(u), 1e-9)
        else:
            u = target - c1
            u = u / max(np.linalg.norm(u), 1e-9)
            out[k, :d] = c1 + reach * u
            out[k, d:2 * d] = c1 + 2 * reach * u
        k += 1
    out[k:] = out[0]  # fewer POIs than candidate slots
    return out


def best_candidate(form: Formulation, scorer: ca.Function | BufferedCall, cands: F,
                   p: F) -> tuple[F, F]:
    """The candidate of least cost plus slack penalty, its slack set to its violation, and
    every candidate's score.

    ``cands`` holds one candidate per row. ``scorer`` is :func:`candidate_scorer`'s
    function, or a :class:`BufferedCall` of it (evaluated on its bound arrays, without
    conversions; ``cands`` may be its bound input).
    """
    if isinstance(scorer, BufferedCall):
        xs = scorer.args[0]  # (K, n_x)
        if xs is not cands:
            xs[...] = cands
        np.minimum(np.maximum(xs, form.lbx, out=xs), form.ubx, out=xs)  # clip
        scorer.args[1][...] = p
        scorer()
        f, g = scorer.res[0].ravel(), scorer.res[1]  # (K,), (K, n_g)
    else:
        xs = np.clip(np.asarray(cands, float), form.lbx, form.ubx)
        f, g = scorer(xs.T, p)
        f = np.asarray(f).ravel()
        g = np.asarray(g).T
    viol = np.maximum(np.maximum(form.lbg - g, g - form.ubg), 0.0).max(axis=1)
    score = f + SLACK_L1 * viol + SLACK_L2 * viol**2
    score[~np.isfinite(score)] = np.inf
    k = int(np.argmin(score))
    x0 = xs[k].copy()
    x0[-1] = viol[k]
    return x0, score


class WarmStart:
    """The initial-guess rule of one agent over an episode (see the module doc)."""

    def __init__(self) -> None:
        self.calls = 0
        self.scores: F | None = None  # the candidates' scores of the last call, if scored
        self._shift: F | None = None
        self._horizon: tuple[float, float] | None = None

    def reset(self) -> None:
        """Start a new episode: the next call scores the candidates."""
        self.calls = 0
        self.scores = None

    def shift(self, st: ProblemStructure, prev: F) -> F:
        """``bezier.resample(prev, control_dt, T_f)``, a linear map computed once."""
        key = (st.control_dt, st.horizon)
        if self._horizon != key:
            self._shift = bezier.resample(np.eye(4), st.control_dt, st.horizon)  # (4, 4)
            self._horizon = key
        return self._shift @ prev

    def __call__(self, st: ProblemStructure, form: Formulation,
                 scorer: ca.Function | BufferedCall, prev: F, p: F,
                 last_ok: bool = True, score: BufferedCall | None = None) -> F:
        """The starting point of the next solve.

        Parameters
        ----------
        prev : ndarray, shape (4, d)
            The own curve being executed (issued one control period ago).
        p : ndarray
            The parameters of this solve.
        last_ok : bool
            Whether the previous solve succeeded (a failure forces the scoring).
        score : BufferedCall, optional
            The compiled ``nmpc_score`` (:mod:`agents.nmpc.score`): the whole of
            :func:`best_candidate` in one C call, with the same result; ``scorer`` is then
            not used.
        """
        self.calls += 1
        shifted = self.shift(st, prev)
        if (self.calls - 1) % MULTISTART_PERIOD and last_ok:
            self.scores = None
            x0 = _free(st, shifted)
            return np.minimum(np.maximum(x0, form.lbx, out=x0), form.ubx, out=x0)  # clip
        if score is not None:
            candidates(st, form, shifted, p, score.args[0])
            score.args[1][...] = p
            score()
            self.scores = score.res[1].copy()
            return score.res[0].copy()
        buf = scorer.args[0] if isinstance(scorer, BufferedCall) else None
        x0, self.scores = best_candidate(form, scorer, candidates(st, form, shifted, p, buf), p)
        return x0
