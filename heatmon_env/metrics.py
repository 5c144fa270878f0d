"""Coverage metrics of Sec. V and VII (SPEC decision 9), as pure vectorised functions.

For POI ``i`` of ``M`` and a trajectory sampled at times ``t_0 < ... < t_{K-1}``
(``T = t_{K-1} - t_0``), POI ``i`` is *covered* at sample ``k`` when the nearest robot
is within the coverage radius ``rho`` (planar distance ``l_bar_i <= rho``).

Interval accounting
-------------------
The covered indicator is taken piecewise constant with its switches half-way between
samples: sample ``k`` stands for the time between the midpoints to its neighbours,
of weight ``w_0 = (t_1 - t_0) / 2``, ``w_k = (t_{k+1} - t_{k-1}) / 2``,
``w_{K-1} = (t_{K-1} - t_{K-2}) / 2``. The weights sum to ``T``, so a robot parked on
a POI gives exactly ``T_n(i) = T`` and one that never comes near exactly
``T_f(i) = T``. With a uniform step ``dt`` this is "number of samples x dt" with the
two end samples counted half. Covered time up to ``t_k`` is then the trapezoidal
integral of the indicator, and an uncovered interval runs from the midpoint after
the last covered sample to the midpoint before the next covered one (or to the ends
of the record).

Metrics (Sec. VII)
------------------
* ``T_f`` = mean_i of the longest uncovered interval of POI i [s];
* ``T_n`` = mean_i of T_n(i) / T, T_n(i) the time POI i is covered;
* ``T_o`` = || 1_M / M - T_n(i) / T ||_2 (coverage homogeneity);
* ``V``   = time mean of ||v_xy|| [m/s] (same weights), averaged over robots for N > 1;
* ``A``   = time mean of ||a_xy|| [m/s^2], the smoothness of the executed velocity (the
  paper's "smoother velocities"; lower is smoother): with the finite-difference
  acceleration ``a_k = (v_{k+1} - v_k) / (t_{k+1} - t_k)`` held over each sample
  interval, ``A = (1/T) sum_k ||v_xy(t_{k+1}) - v_xy(t_k)||``, the total variation of
  the planar velocity per unit time, averaged over robots. It depends on the sampling
  of the record (the env's trajectories are sampled at the control period); compare
  runs sampled alike;
* ``T_n_star(t) = (t - t_0) max(0, 1/M - T_min / T)``, ``T_min = L_min / V`` with
  ``L_min`` the shortest open path through the POIs (Sec. V-A, Fig. 4d). The paper's
  "norm of the mean planar velocity" is read as the mean planar *speed* V (the mean
  velocity vector of a periodic tour is close to zero); the coefficient is clipped at
  0 when T_min > T / M (and is 0 when V = 0); the unclipped slope
  is returned as ``T_n_star_rate``. With T = 150 s (the paper's) the slope is positive
  for the Sec. V-A layout; short runs may clip it.

With several robots ``T_n(i) / T`` may sum to more than 1 over the POIs (two robots
covering two POIs at once); the metrics keep the paper's single-robot definitions.

Degenerate records: with ``K = 1`` (``T = 0``) the normalised covered fraction of a
POI is 1 if it is covered at the only sample and 0 otherwise, every interval is 0
and V is the speed at that sample, A is 0; ``T_n_star`` is 0. No output is ever NaN.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CoverageMetrics", "CoverageSeries", "compute_metrics", "coverage_runs", "covered",
           "sample_weights", "shortest_open_path"]

F = NDArray[np.float64]

EXACT_PATH_LIMIT = 12  # Held-Karp up to this many POIs (2^12 * 12^2 operations)


@dataclass(frozen=True)
class CoverageSeries:
    """Time series behind the coverage metrics (one row per sample).

    Attributes
    ----------
    t : (K,) sample times [s].
    T_n_i : (K, M) cumulative covered time of each POI [s].
    T_f_max_i : (K, M) running maximum of each POI's uncovered interval, the ongoing one
        included [s].
    """

    t: F
    T_n_i: F
    T_f_max_i: F


@dataclass(frozen=True)
class CoverageMetrics:
    """The Sec. VII coverage metrics of one trajectory (SPEC decision 9).

    Attributes
    ----------
    T_f : float
        Mean over POIs of the longest uncovered interval [s].
    T_n : float
        Mean covered fraction T_n(i)/T.
    T_o : float
        ``||1_M / M - T_n(i)/T||_2`` (lower is more homogeneous).
    V : float
        Time-mean planar speed, averaged over robots [m/s].
    A : float
        Time-mean planar acceleration magnitude ``(1/T) sum_k ||v_{k+1} - v_k||``,
        averaged over robots [m/s^2] (lower is smoother; 0 when T = 0).
    T : float
        Duration [s].
    T_n_i : (M,) covered fraction of each POI.
    T_f_max_i : (M,) longest uncovered interval of each POI / T.
    T_f_i : (M,) the same in seconds.
    V_robot : (N,) per-robot time-mean planar speed [m/s].
    T_n_star : (K,) the ideal covered time ``T_n*(t)`` [s].
    T_n_star_rate : float
        Its slope before clipping, ``1/M - T_min/T``.
    T_min : float or None
        ``L_min / V`` [s] (None when V = 0).
    L_min : float
        Shortest open path through all POIs [m].
    path_order : list of int
        The POI order of that path.
    radius : float
        Coverage radius rho [m].
    series : CoverageSeries
    """

    T_f: float
    T_n: float
    T_o: float
    V: float
    A: float
    T: float
    T_n_i: F
    T_f_max_i: F
    T_f_i: F
    V_robot: F
    T_n_star: F
    T_n_star_rate: float
    T_min: float | None
    L_min: float
    path_order: list[int]
    radius: float
    series: CoverageSeries

    def as_dict(self) -> dict[str, Any]:
        """Every field as a dict (``series`` as a nested dict); arrays kept as arrays."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["series"] = {f.name: getattr(self.series, f.name) for f in fields(self.series)}
        return out


def sample_weights(t: ArrayLike) -> F:
    """Time each sample stands for (half-way to its neighbours); sums to ``t[-1] - t[0]``.

    Parameters
    ----------
    t : array_like, shape (K,)
        Strictly increasing sample times.

    Returns
    -------
    ndarray, shape (K,)
    """
    t = np.asarray(t, float)
    if t.size < 2:
        return np.zeros(t.size)
    dt = np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w


def covered(robot_xy: ArrayLike, poi_xy: ArrayLike, radius: float) -> NDArray[np.bool_]:
    """Whether each POI has a robot within ``radius`` at each sample.

    Parameters
    ----------
    robot_xy : array_like, shape (K, N, 2)
    poi_xy : array_like, shape (M, 2)
    radius : float

    Returns
    -------
    ndarray of bool, shape (K, M)
        ``l_bar_i <= radius`` with ``l_bar_i`` the distance to the nearest robot.
    """
    r = np.asarray(robot_xy, float)
    q = np.asarray(poi_xy, float)
    d2 = np.sum((r[:, :, None, :] - q[None, None, :, :]) ** 2, axis=-1)  # (K, N, M)
    return np.min(d2, axis=1) <= radius**2


def _path_length(d: F, order: list[int]) -> float:
    return float(sum(d[a, b] for a, b in itertools.pairwise(order)))


def _held_karp(d: F) -> tuple[float, list[int]]:
    """Exact shortest Hamiltonian path (free start and end) by dynamic programming.

    The subsets are taken one size at a time, all of a size in one array operation:
    ``cost[S, e] = min_p cost[S - e, p] + d[p, e]``, the first minimising ``p`` the parent,
    the same sums and the same choices as one subset at a time (the path included).
    """
    m = d.shape[0]
    full = 1 << m
    cost = np.full((full, m), np.inf)
    parent = np.full((full, m), -1, dtype=np.int64)
    bits = 1 << np.arange(m)
    cost[bits, np.arange(m)] = 0.0
    masks = np.arange(full)
    size = sum((masks >> i) & 1 for i in range(m))  # subset sizes
    for k in range(2, m + 1):
        s = masks[size == k]  # (S,)
        prev = s[:, None] & ~bits[None, :]  # (S, E): S without its end e
        cand = cost[prev] + d.T[None, :, :]  # (S, E, P): cost[S - e, p] + d[p, e]
        best = np.argmin(cand, axis=2)  # the first p of least cost
        cbest = np.take_along_axis(cand, best[..., None], axis=2)[..., 0]
        member = (s[:, None] & bits[None, :]) != 0
        cost[s] = np.where(member, cbest, np.inf)
        parent[s] = np.where(member, best, -1)
    last = int(np.argmin(cost[full - 1]))
    length = float(cost[full - 1, last])
    order = [last]
    s = full - 1
    while parent[s, order[-1]] >= 0:
        p = int(parent[s, order[-1]])
        s &= ~(1 << order[-1])
        order.append(p)
    return length, order[::-1]


def _heuristic_path(d: F) -> tuple[float, list[int]]:
    """Nearest neighbour from every start, improved by 2-opt on the open path."""
    m = d.shape[0]
    best: tuple[float, list[int]] = (np.inf, [])
    for start in range(m):
        order = [start]
        left = set(range(m)) - {start}
        while left:
            nxt = min(left, key=lambda j: d[order[-1], j])
            order.append(nxt)
            left.remove(nxt)
        improved = True
        while improved:
            improved = False
            for a, b in itertools.combinations(range(m), 2):
                if b - a < 1:
                    continue
                new = order[:a] + order[a:b + 1][::-1] + order[b + 1:]
                if _path_length(d, new) < _path_length(d, order) - 1e-12:
                    order, improved = new, True
        length = _path_length(d, order)
        if length < best[0]:
            best = (length, order)
    return best


def shortest_open_path(poi_xy: ArrayLike, exact_limit: int = EXACT_PATH_LIMIT
                       ) -> tuple[float, list[int]]:
    """Length and visit order of the shortest open path through all POIs (L_min).

    The path is made of straight segments, starts and ends at any POI, and visits each
    once: a travelling-salesman path without return. Exact (Held-Karp dynamic
    programming) for ``M <= exact_limit``; beyond, nearest neighbour + 2-opt with a
    warning (an upper bound of L_min).

    Parameters
    ----------
    poi_xy : array_like, shape (M, 2)
    exact_limit : int
        Largest M solved exactly.

    Returns
    -------
    length : float
        ``L_min`` [m] (0 for M <= 1).
    order : list of int
        POI indices in visit order.
    """
    q = np.asarray(poi_xy, float).reshape(-1, 2)
    m = q.shape[0]
    if m == 0:
        return 0.0, []
    if m == 1:
        return 0.0, [0]
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    if m <= exact_limit:
        return _held_karp(d)
    warnings.warn(f"shortest_open_path: M = {m} > {exact_limit}, using a heuristic"
                  " (nearest neighbour + 2-opt); L_min is an upper bound", stacklevel=2)
    return _heuristic_path(d)


def _check(t: F, robot_xy: F, robot_vxy: F, poi_xy: F, radius: float) -> None:
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"t: must have shape (K,) with K >= 1, got {t.shape}")
    k = t.size
    if robot_xy.ndim != 3 or robot_xy.shape[0] != k or robot_xy.shape[2] != 2 \
            or robot_xy.shape[1] < 1:
        raise ValueError(f"robot_xy: must have shape (K={k}, N>=1, 2), got {robot_xy.shape}")
    if robot_vxy.shape != robot_xy.shape:
        raise ValueError(f"robot_vxy: must have the shape of robot_xy {robot_xy.shape},"
                         f" got {robot_vxy.shape}")
    if poi_xy.ndim != 2 or poi_xy.shape[1] != 2 or poi_xy.shape[0] < 1:
        raise ValueError(f"poi_xy: must have shape (M>=1, 2), got {poi_xy.shape}")
    if not np.isfinite(radius) or radius < 0:
        raise ValueError(f"radius: must be a finite number >= 0, got {radius}")
    if k > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t: must be strictly increasing")


def coverage_runs(t: F, c: F) -> tuple[F, F]:
    """Cumulative covered time and running longest uncovered interval (module docstring).

    Parameters
    ----------
    t : (K,) sample times; c : (K, M) covered indicator (0/1).

    Returns
    -------
    cum_cov, run_max : (K, M) [s]
    """
    k, m = c.shape
    u = 1.0 - c
    dt = np.diff(t)[:, None]
    # cumulative covered / uncovered time: trapezoid of the midpoint-switching indicator
    cum_cov = np.zeros((k, m))
    cum_unc = np.zeros((k, m))
    if k > 1:
        cum_cov[1:] = np.cumsum(0.5 * (c[:-1] + c[1:]) * dt, axis=0)
        cum_unc[1:] = np.cumsum(0.5 * (u[:-1] + u[1:]) * dt, axis=0)
    # uncovered time since the last covered sample before k: the ongoing run when k is
    # uncovered, the run that just ended when k is covered (0 if k - 1 was covered too)
    idx = np.arange(k)[:, None]
    last_cov = np.maximum.accumulate(np.where(c > 0, idx, 0), axis=0)  # (K, M), <= k
    prev_cov = np.zeros((k, m), dtype=np.int64)
    prev_cov[1:] = last_cov[:-1]
    run = cum_unc - np.take_along_axis(cum_unc, prev_cov, axis=0)
    return cum_cov, np.maximum.accumulate(run, axis=0)


def compute_metrics(t: ArrayLike, robot_xy: ArrayLike, robot_vxy: ArrayLike,
                    poi_xy: ArrayLike, radius: float) -> CoverageMetrics:
    """Coverage metrics of a trajectory (SPEC decision 9; see the module docstring).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times [s], strictly increasing.
    robot_xy : array_like, shape (K, N, 2)
        Planar robot positions (UGV: point P).
    robot_vxy : array_like, shape (K, N, 2)
        Planar robot velocities.
    poi_xy : array_like, shape (M, 2)
        POI centres.
    radius : float
        Coverage radius rho [m] (0.4 m in Sec. VII, sigma_max in Sec. V).

    Returns
    -------
    CoverageMetrics
    """
    t = np.asarray(t, float).reshape(-1)
    robot_xy = np.asarray(robot_xy, float)
    robot_vxy = np.asarray(robot_vxy, float)
    poi_xy = np.asarray(poi_xy, float)
    radius = float(radius)
    _check(t, robot_xy, robot_vxy, poi_xy, radius)
    k = robot_xy.shape[0]
    m = poi_xy.shape[0]
    T = float(t[-1] - t[0])
    c = covered(robot_xy, poi_xy, radius).astype(float)  # (K, M)
    cum_cov, run_max = coverage_runs(t, c)
    speed = np.linalg.norm(robot_vxy, axis=-1)  # (K, N)
    if T > 0:
        w = sample_weights(t)
        t_n_i = cum_cov[-1] / T
        t_f_i = run_max[-1]
        t_f_norm = t_f_i / T
        v_robot = w @ speed / T
    else:
        t_n_i = c[-1].copy()
        t_f_i = np.zeros(m)
        t_f_norm = np.zeros(m)
        v_robot = speed[-1].copy()
    V = float(np.mean(v_robot))
    if T > 0:
        a_robot = np.sum(np.linalg.norm(np.diff(robot_vxy, axis=0), axis=-1), axis=0) / T
    else:
        a_robot = np.zeros(robot_xy.shape[1])
    A = float(np.mean(a_robot))
    l_min, order = shortest_open_path(poi_xy)
    if l_min == 0.0:  # one POI (or all at one place): no travel needed
        t_min = 0.0
    else:
        t_min = l_min / V if V > 0 else float("inf")
    rate = (1.0 / m - t_min / T) if (T > 0 and np.isfinite(t_min)) else 0.0
    coef = max(0.0, rate)
    t_n_star = (t - t[0]) * coef
    return CoverageMetrics(
        T_f=float(np.mean(t_f_i)),
        T_n=float(np.mean(t_n_i)),
        T_o=float(np.linalg.norm(np.full(m, 1.0 / m) - t_n_i)),
        V=V,
        A=A,
        T=T,
        T_n_i=t_n_i,
        T_f_max_i=t_f_norm,
        T_f_i=t_f_i,
        V_robot=v_robot,
        T_n_star=t_n_star,
        T_n_star_rate=float(rate),
        T_min=float(t_min) if np.isfinite(t_min) else None,
        L_min=float(l_min),
        path_order=[int(i) for i in order],
        radius=radius,
        series=CoverageSeries(t=t.copy(), T_n_i=cum_cov, T_f_max_i=run_max),
    )
