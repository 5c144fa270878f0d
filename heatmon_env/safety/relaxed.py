"""The input of least violation, for a step at which no input satisfies every barrier row.

Each row is feasible alone inside the box (``docs/model.md``), but the pairwise braking
barriers do not compose: a robot pinned between a wall and another robot, or between two
robots, cannot take its share of both pairs, and when the other robot is already on the
pair's joint braking curve not even the coupled QP (the pair's rows summed) has a
solution. Braking each robot on its own velocity then ignores the pair. Instead the team
takes the input that maximises the smallest normalised slack of the coupled rows,

    max_{x, t} t   s.t.   (b_r - a_r^T x) / ||a_r|| >= t,   -box <= x <= box,

one LP (HiGHS): no input violates the worst row by less. Infeasibility is usually
marginal (a slack of -1e-3 m/s^2 where it starts), so the barriers keep falling at about
the rate their class-K terms allow and most such states are left again without a
violation; ``docs/decisions.md`` ("Safety layer") has the measurements.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["least_violation"]

F = NDArray[np.float64]


def least_violation(a: F, b: F, box: F) -> F | None:
    """The input in the box that maximises the smallest normalised slack of ``a x <= b``.

    Parameters
    ----------
    a : ndarray, shape (rows, n_var)
    b : ndarray, shape (rows,)
        Rows with a non-finite ``b`` (robots out of the team) or a zero ``a_r`` are left
        out.
    box : ndarray, shape (n_var,)
        The bound (25) of each variable.

    Returns
    -------
    ndarray of shape (n_var,), or None when the LP fails.
    """
    from scipy.optimize import linprog  # here: scipy.optimize's import is most of a run's start

    n = a.shape[1]
    norm = np.sqrt(np.einsum("ij,ij->i", a, a))
    keep = (norm > 1e-12) & np.isfinite(b)
    an, bn = a[keep] / norm[keep, None], b[keep] / norm[keep]
    cost = np.r_[np.zeros(n), -1.0]  # maximise t
    a_ub = np.hstack([an, np.ones((an.shape[0], 1))])  # a_r x / |a_r| + t <= b_r / |a_r|
    bounds = [(-float(u), float(u)) for u in box] + [(None, None)]
    res = linprog(cost, A_ub=a_ub, b_ub=bn, bounds=bounds, method="highs")
    if res.status != 0 or res.x is None or not np.all(np.isfinite(res.x)):
        return None
    return np.clip(res.x[:n], -box, box)
