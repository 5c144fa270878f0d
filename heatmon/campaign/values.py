"""The result columns of a finished run, read from its trajectory (:func:`result_values`).

Shared by the per-run path (:func:`heatmon.campaign.run_one`) and the batched one
(:mod:`heatmon.campaign.batched`), so both give the same columns from the same samples.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from agents.base import SolverStats

from ._common import METRICS, json_default
from .tasks import SAFETY_KINDS, CampaignTask

__all__ = ["result_values"]

log = logging.getLogger(__name__)


def _solver_stats(policy_stats: Mapping[str, SolverStats]) -> dict[str, Any]:
    """Mean/median/max solve wall time [s], solve and failure counts over all agents of a run.

    Reads the typed :class:`agents.base.SolverStats` of each agent: ``solve_time`` only (the
    CPU times are a separate list and never mixed in), ``solves`` as the count. Scalars of
    each agent's stats and of its ``extra`` go to ``stats_json``, with the means of its
    per-solve lists (``AGENT.solve_cpu_time_mean``, ``AGENT.iterations_mean``).
    """
    times = np.asarray([t for st in policy_stats.values() for t in st.solve_time], float)
    times = times[np.isfinite(times)]
    solves = sum(st.solves for st in policy_stats.values())
    scalars: dict[str, Any] = {}
    for agent, st in policy_stats.items():
        for key, val in {**st.as_dict(), **st.extra}.items():
            if isinstance(val, (bool, int, float, str)) or val is None:
                scalars[f"{agent}.{key}"] = val
        for key in ("solve_cpu_time", "iterations"):
            vals = np.asarray(getattr(st, key), float)
            if vals.size:
                scalars[f"{agent}.{key}_mean"] = float(vals.mean())
    return {
        "solve_time_mean": float(times.mean()) if times.size else None,
        "solve_time_median": float(np.median(times)) if times.size else None,
        "solve_time_max": float(times.max()) if times.size else None,
        "solve_count": int(solves),
        "solver_failures": sum(st.failures for st in policy_stats.values()) if solves else None,
        "stats_json": json.dumps(scalars, default=json_default, sort_keys=True),
    }


def _safety_values(traj: Any) -> dict[str, Any]:
    """The safe-set columns of a run from the trajectory's typed measurements.

    ``Trajectory.violations`` (kind -> violations per period) and
    ``Trajectory.min_distance`` (kind -> smallest true distance per period [m]), measured
    from the states whatever the QP reported. A trajectory without them (a custom
    simulator) leaves every column None: not measured, which is not "no violation".
    """
    violations = getattr(traj, "violations", None)
    min_distance = getattr(traj, "min_distance", None)
    if not isinstance(violations, Mapping) or not isinstance(min_distance, Mapping):
        return {}
    values: dict[str, Any] = {"safety_violations": 0}
    for kind, per_period in violations.items():
        n = int(np.sum(np.asarray(per_period, np.int64)))
        values["safety_violations"] += n
        if kind in SAFETY_KINDS:
            values[f"violations_{kind}"] = n
        else:  # counted in the total; a kind this release has no column for
            log.warning("safe-set violations of unknown kind %r: %d (in the total only)",
                        kind, n)
    for kind, per_period in min_distance.items():
        d = np.asarray(per_period, float)
        d = d[np.isfinite(d)]
        if kind in SAFETY_KINDS and d.size:
            values[f"min_distance_{kind}"] = float(d.min())
    return values


def _lifetime_metrics(traj: Any, task: CampaignTask) -> Any:
    """Metrics of a run whose POIs came and went (:mod:`heatmon_env.metrics_events`)."""
    from heatmon_env.events import identity_view
    from heatmon_env.metrics_events import compute_lifetime_metrics

    from .trust import DEFAULT_METRICS

    if task.metrics != DEFAULT_METRICS:
        raise ValueError(f"metrics: {task.metrics} cannot count POIs over their lifetimes;"
                         f" scenarios with POI events use {DEFAULT_METRICS}'s lifetime form")
    xy, alive = identity_view(traj.poi_track, traj.poi_id)
    return compute_lifetime_metrics(traj.t, traj.p[..., :2], traj.v[..., :2], xy, alive,
                                    task.radius)


def result_values(traj: Any, task: CampaignTask, compute_metrics: Callable) -> dict[str, Any]:
    """The result columns of a finished run from its trajectory (metrics, solver, safety).

    ``traj`` needs ``t, p, v, poi_xy`` and reads ``policy_stats``, ``interventions``,
    ``qp_failures``, ``cost``, ``wall_time``, ``violations``, ``min_distance`` and
    ``poi_id`` when present (:class:`heatmon.trajectory.Trajectory` has them all); the
    per-run and the batched paths (:mod:`heatmon.campaign.batched`) both use it.
    """
    p = np.asarray(traj.p, float)
    v = np.asarray(traj.v, float)
    if np.asarray(getattr(traj, "poi_id", ())).size:  # POI events: each POI's lifetime
        metrics = _lifetime_metrics(traj, task)
    else:
        metrics = compute_metrics(np.asarray(traj.t, float), p[..., :2], v[..., :2],
                                  np.asarray(traj.poi_xy, float), task.radius)
    values: dict[str, Any] = {k: float(getattr(metrics, k)) for k in METRICS}
    values.update(_solver_stats(getattr(traj, "policy_stats", None) or {}))
    inter = np.asarray(getattr(traj, "interventions", np.zeros((0, 1))), float)
    qpf = np.asarray(getattr(traj, "qp_failures", np.zeros(0)), float)
    speed = np.linalg.norm(v[..., :2], axis=-1)
    values.update(
        safety_interventions=int(inter.sum()) if inter.size else 0,
        safety_intervention_rate=float(np.mean(inter > 0)) if inter.size else 0.0,
        qp_failures=int(qpf.sum()) if qpf.size else 0,
        v_xy_peak=float(speed.max()) if speed.size else None,
        cost=float(np.sum(np.asarray(getattr(traj, "cost", [0.0]), float))),
        sim_wall_time=float(getattr(traj, "wall_time", np.nan)),
    )
    values.update(_safety_values(traj))
    return values
