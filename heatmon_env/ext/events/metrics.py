"""Coverage metrics when POIs come and go: each POI counted over the time it exists.

The Sec. VII metrics (:mod:`heatmon_env.metrics`) with every per-POI quantity taken over
the POI's *lifetime*: the samples at which it exists (from the step it appears to the
step before it is removed; ``L_i`` is the time between the first and the last of them).
For POI i, with ``c_i`` its covered indicator against its own (possibly moving) position:

* ``T_n(i) / L_i`` its covered fraction of its lifetime, ``T_f(i)`` its longest uncovered
  interval within its lifetime (``T_f_max_i = T_f(i) / L_i``); the interval accounting of
  :func:`heatmon_env.metrics.coverage_runs` on its sub-record, so a POI's metrics equal
  those of :func:`~heatmon_env.metrics.compute_metrics` on the record cut to its lifetime;
* ``T_n``, ``T_f``: means over the POIs that exist at some sample;
* ``T_o = || s - T_n(i)/L_i ||_2`` with ``s_i = (1 / L_i) int_{life_i} dt / M(t)`` the fair
  share of POI i when ``M(t)`` POIs exist at t (``1/M`` when nothing changes);
* ``V``, ``A`` over the whole record (robots exist throughout);
* ``L_min``, ``path_order``, ``T_n_star`` for the POIs of the first sample at their
  positions then (the ideal covered time of a fixed set is not defined for a changing one).

Without events the metrics are exactly those of ``compute_metrics``
(``alive`` all True and positions constant).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...metrics import CoverageMetrics, CoverageSeries, compute_metrics, coverage_runs

__all__ = ["compute_lifetime_metrics"]

F = NDArray[np.float64]


def compute_lifetime_metrics(t: ArrayLike, robot_xy: ArrayLike, robot_vxy: ArrayLike,
                             poi_xy: ArrayLike, alive: ArrayLike,
                             radius: float) -> CoverageMetrics:
    """Coverage metrics with each POI counted over its lifetime (module docstring).

    Parameters
    ----------
    t : (K,) sample times [s]; robot_xy, robot_vxy : (K, N, 2).
    poi_xy : (K, P, 2)
        Every POI's position at every sample (its value where the POI is absent is
        unused).
    alive : (K, P) bool
        Whether each POI exists at each sample; each POI's samples are contiguous. POIs
        that never exist in the record are left out of every output.
    radius : float
        Coverage radius rho [m].

    Returns
    -------
    CoverageMetrics
        ``T_n_i``, ``T_f_i``, ``T_f_max_i`` per POI that exists (id order); ``series`` per
        POI: covered time and running longest uncovered interval since it appeared (0
        before, frozen after its removal).
    """
    t = np.asarray(t, float).reshape(-1)
    poi_xy = np.asarray(poi_xy, float)
    alive = np.asarray(alive, bool)
    k = t.size
    if poi_xy.ndim != 3 or poi_xy.shape[0] != k or poi_xy.shape[2] != 2:
        raise ValueError(f"poi_xy: must have shape (K={k}, P, 2), got {poi_xy.shape}")
    if alive.shape != poi_xy.shape[:2]:
        raise ValueError(f"alive: must have shape {poi_xy.shape[:2]}, got {alive.shape}")
    keep = np.flatnonzero(alive.any(axis=0))
    if keep.size == 0:
        raise ValueError("alive: no POI exists at any sample")
    first = alive[0] if alive[0].any() else alive[np.argmax(alive.any(axis=1))]
    base = compute_metrics(t, robot_xy, robot_vxy, poi_xy[0][first], radius)
    r = np.asarray(robot_xy, float)
    n_alive = np.maximum(alive.sum(axis=1), 1)
    p = keep.size
    t_n, t_f, life, share = np.zeros(p), np.zeros(p), np.zeros(p), np.zeros(p)
    cum = np.zeros((k, p))
    runs = np.zeros((k, p))
    for q, i in enumerate(keep):
        idx = np.flatnonzero(alive[:, i])
        if np.any(np.diff(idx) != 1):
            raise ValueError(f"alive: POI {i} must exist over one contiguous run of samples")
        ti = t[idx]
        d2 = np.sum((r[idx] - poi_xy[idx, i][:, None, :]) ** 2, axis=-1)  # (K_i, N)
        c = (np.min(d2, axis=1) <= radius**2).astype(float)[:, None]
        cum_i, run_i = coverage_runs(ti, c)
        life[q] = ti[-1] - ti[0]
        inv = 1.0 / n_alive[idx]
        if life[q] > 0:
            t_n[q] = cum_i[-1, 0] / life[q]
            t_f[q] = run_i[-1, 0]
            share[q] = float(np.sum(0.5 * (inv[:-1] + inv[1:]) * np.diff(ti))) / life[q]
        else:
            t_n[q], share[q] = c[-1, 0], inv[0]
        cum[idx, q], runs[idx, q] = cum_i[:, 0], run_i[:, 0]
        cum[idx[-1] + 1:, q], runs[idx[-1] + 1:, q] = cum_i[-1, 0], run_i[-1, 0]
    t_f_norm = np.divide(t_f, life, out=np.zeros(p), where=life > 0)
    return dataclasses.replace(
        base, T_f=float(np.mean(t_f)), T_n=float(np.mean(t_n)),
        T_o=float(np.linalg.norm(share - t_n)), T_n_i=t_n, T_f_max_i=t_f_norm, T_f_i=t_f,
        series=CoverageSeries(t=t.copy(), T_n_i=cum, T_f_max_i=runs))
