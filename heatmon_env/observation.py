"""Where each entry of an agent's observation comes from (the env's gather indices).

Every agent's observation is one gather ``src[plus] - src[minus]`` from the world's
source vector; :func:`observation_index` gives the indices for N agents and M POIs (M
slots, each with a mask bit, when the scenario has POI events).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["observation_index"]


def observation_index(n: int, m: int, mask: bool = False
                      ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Gather indices of every agent's observation (layout in the docstring of
    :class:`heatmon_env.parallel.HeatMonitoringEnv`).

    Observations are ``src[plus] - src[minus]`` with ``src = [p (3 N), v (3 N),
    cos theta (N), sin theta (N), t / T, mu (2 M), xi (M), control points (12 N), 0]``
    and, with ``mask`` (events), the POI mask ``(M)`` after the 0.
    """
    P, V, C, S, T = 0, 3 * n, 6 * n, 7 * n, 8 * n
    MU = 8 * n + 1
    XI = MU + 2 * m
    CP = XI + m
    Z = CP + 12 * n
    plus, minus = [], []
    for j in range(n):
        pl = [P + 3 * j + d for d in range(3)] + [V + 3 * j + d for d in range(3)]
        pl += [C + j, S + j, T]
        mi = [Z] * 9
        for i in range(m):
            pl += [MU + 2 * i, MU + 2 * i + 1, XI + i] + [Z + 1 + i] * mask
            mi += [P + 3 * j, P + 3 * j + 1, Z] + [Z] * mask
        for r in range(n):
            if r == j:
                continue
            pl += [P + 3 * r + d for d in range(3)]
            mi += [P + 3 * j + d for d in range(3)]
            pl += [CP + 12 * r + 3 * c + d for c in range(4) for d in range(3)]
            mi += [P + 3 * j + d for c in range(4) for d in range(3)]
        plus.append(pl)
        minus.append(mi)
    return np.array(plus, int), np.array(minus, int)
