"""Visits and stalls of a logged run: how often each POI is reached, how long robots stand.

Used by ``metrics.json`` (``visits_i``) and the deadlock study (``docs/extensions.md``).
"""

from __future__ import annotations

import numpy as np

from heatmon_env.metrics import covered

from .trajectory import Trajectory

__all__ = ["longest_stall", "visit_counts"]


def visit_counts(traj: Trajectory, radius: float | None = None) -> list[int]:
    """Visits per POI: entries of some robot into its coverage disc.

    A visit is a sample at which POI i is covered (a robot within the coverage radius
    rho, the scenario's by default) after a sample at which it was not; a POI covered at
    the first sample counts one visit there.
    """
    rho = traj.coverage_radius if radius is None else float(radius)
    if traj.n_samples == 0:
        return [0] * len(traj.poi_xy)
    cov = covered(traj.p[:, :, :2], traj.poi_xy, rho).astype(np.int8)
    entries = np.sum(np.diff(cov, axis=0) == 1, axis=0) + cov[0]
    return [int(e) for e in entries]


def longest_stall(traj: Trajectory, speed: float) -> list[float]:
    """Per robot, the longest time [s] its planar speed ``||v_xy||`` stayed below ``speed``.

    Measured between the first and the last sample of each run of slow samples.
    """
    out = []
    v = np.linalg.norm(traj.v[:, :, :2], axis=-1) if traj.n_samples else np.zeros((0, 0))
    for j in range(v.shape[1]):
        slow = np.concatenate([[False], v[:, j] < speed, [False]])
        edges = np.flatnonzero(np.diff(slow.astype(np.int8)))
        starts, ends = edges[::2], edges[1::2] - 1  # sample indices of each run
        out.append(float(np.max(traj.t[ends] - traj.t[starts])) if starts.size else 0.0)
    return out
