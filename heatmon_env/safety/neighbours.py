"""Which robot pairs can interact within one control period: the neighbour test.

A relative collision row (:func:`.rows.braking_row`) of a UAV pair far apart holds for
every input in the box (25): it cannot bind, so the QP's solution is the same with or
without it. :class:`NeighbourTest` proves this for a whole control period from the state
at its start, and the pairs so proven contribute no row during that period (their rows
are not evaluated). The bound (``docs/model.md``, "Neighbour test"):

with ``T = n_sub dt``, ``c_j = sqrt(3) a_max,j`` (the largest input norm after (25)),
each robot moves at most ``r_j = |v_j| T + c_j T^2 / 2`` and keeps ``|v_j(t)| <= |v_j| +
c_j T`` over the period. The row of robot j against k is left out when, with

    d = ||p_j - p_k|| - r_j - r_k,   V = |v_j| + |v_k| + (c_j + c_k) T,
    q = sqrt(2 alpha (d - D)),       h = q - V,

``d > D``, ``h > 0`` and

    share * (min(kappa(h), h / (dt (3 + alpha dt / q))) - alpha V / q) >= 1.001 ||box_j|| + 1e-6,

(``alpha``, ``share``, ``kappa`` those of the row; the cap is absent for ``dt = 0``).
Every term is a lower bound, at every physics step of the period, of the row's right-hand
side divided by ``||p_j - p_k||``, while its left-hand side ``-dp^T x`` is at most
``||dp|| ||box_j||`` in the box: the row holds with a normalised slack of at least
``0.001 ||box_j||`` for every input, so it cannot change the QP's solution, and the
safety constraint of the pair holds over the period (``h >= q - V > 0``). Other rows
(boundaries, zones, the paper's collision rows, rows with a UGV) are always kept.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .rows import BarrierRows

__all__ = ["NeighbourTest"]

F = NDArray[np.float64]
SLACK_REL, SLACK_ABS = 1.001, 1e-6  #: the required slack over the box's largest input


class NeighbourTest:
    """The relative collision rows that may bind during a control period.

    Parameters
    ----------
    table : BarrierRows
        The scenario's rows.
    a_max : ndarray, shape (N,)
        Each robot's input bound per component (25) (every input is saturated to it).
    period : float
        The control period ``n_sub dt`` over which the test holds.
    """

    def __init__(self, table: BarrierRows, a_max: F, period: float) -> None:
        t = table
        self.n_cbf = t.n_cbf
        sel = [(i, j, k) for i, (kd, j, k) in enumerate(t.rows)
               if kd == "col" and t.relative[j] and t.is_uav[j] and t.is_uav[k]]
        i, j, k = (np.array(c, int) for c in zip(*sel)) if sel else (np.zeros(0, int),) * 3
        self.rows, self.j, self.k = i, j, k  #: the rows the test may leave out
        self.alpha = t.alpha[j] + np.where(t.relative[k], t.alpha[k], 0.0)
        self.share = t.alpha[j] / np.where(self.alpha > 0, self.alpha, 1.0)
        self.gamma, self.cubic = t.gamma_b[j], t.cubic[j]
        box = np.zeros(len(t.is_uav))
        for r in t.robots:
            box[r] = np.linalg.norm(t.box[t.variables(int(r))])
        self.need = SLACK_REL * box[j] + SLACK_ABS  #: the slack each row must have
        self.c = np.sqrt(3.0) * np.asarray(a_max, float)
        self.T, self.dt, self.D = float(period), float(t.dt), float(t.d_safe)

    def keep(self, p: F, v: F) -> NDArray[np.bool_]:
        """Which rows are evaluated this period (all but the rows proven slack).

        Parameters
        ----------
        p, v : ndarray, shape (..., N, 3)
            States at the period's start (leading axes: copies).

        Returns
        -------
        ndarray of bool, shape (..., n_cbf)
        """
        lead = p.shape[:-2]
        out = np.ones(lead + (self.n_cbf,), bool)
        if not self.rows.size:
            return out
        T, dt = self.T, self.dt
        speed = np.sqrt(np.einsum("...c,...c->...", v, v))  # (..., N)
        reach = speed * T + 0.5 * self.c * T * T
        vmax = speed + self.c * T
        j, k = self.j, self.k
        dp = p[..., j, :] - p[..., k, :]
        d = np.sqrt(np.einsum("...c,...c->...", dp, dp)) - reach[..., j] - reach[..., k]
        V = vmax[..., j] + vmax[..., k]
        al = self.alpha
        q = np.sqrt(2.0 * al * np.maximum(d - self.D, 0.0))
        h = q - V
        hp = np.maximum(h, 0.0)
        kap = self.gamma * np.where(self.cubic, hp**3, hp)
        qs = np.where(q > 0, q, 1.0)
        if dt > 0:
            kap = np.minimum(kap, hp / (dt * (3.0 + al * dt / qs)))
        lower = self.share * (kap - al * V / qs)
        slack = (d > self.D) & (h > 0) & (lower >= self.need)
        out[..., self.rows] = ~slack
        return out
