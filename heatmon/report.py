"""What a finished run writes: ``metrics.json`` (:func:`metrics_report`) and its folder
(:func:`write_run`: trajectory, metrics and the paper's figures)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from heatmon_env.atomic import write_text
from heatmon_env.metrics import CoverageMetrics

from .stalls import visit_counts
from .trajectory import Trajectory, jsonable, trajectory_metrics

__all__ = ["draw_figures", "metrics_report", "write_run"]


def _summary(values: Any) -> Any:
    """Long numeric lists summarised (count, mean, std, min, max); the rest kept."""
    if isinstance(values, dict):
        return {k: _summary(v) for k, v in values.items()}
    if isinstance(values, (list, tuple, np.ndarray)):
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            if len(values) > 20 and all(isinstance(v, str) for v in values):
                names, counts = np.unique(np.asarray(values, dtype=str), return_counts=True)
                return {"count": len(values), "values": dict(zip(names.tolist(),
                                                                  counts.tolist()))}
            return jsonable(values)
        if arr.ndim == 1 and arr.size > 20:
            fin = arr[np.isfinite(arr)]
            if fin.size == 0:
                return {"count": int(arr.size)}
            return {"count": int(arr.size), "mean": float(fin.mean()), "std": float(fin.std()),
                    "min": float(fin.min()), "max": float(fin.max())}
    return jsonable(values)


def metrics_report(traj: Trajectory,
                   metrics: CoverageMetrics | None = None) -> dict[str, Any]:
    """The content of ``metrics.json``: coverage metrics, solver and safety stats, run info."""
    m = trajectory_metrics(traj) if metrics is None else metrics
    cbf = {kind: float(np.nanmin(h)) if h.size and np.any(np.isfinite(h)) else None
           for kind, h in traj.cbf_min.items()}
    return jsonable({
        "policy": traj.policy,
        "scenario": traj.scenario,
        "seed": traj.seed,
        "agents": traj.agents,
        "duration": float(traj.t[-1] - traj.t[0]) if traj.t.size else 0.0,
        "steps": traj.n_steps,
        "interrupted": traj.interrupted,
        "wall_time": traj.wall_time,
        "coverage_radius": m.radius,
        "T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o, "V": m.V, "A": m.A,
        "T_n_i": m.T_n_i, "T_f_max_i": m.T_f_max_i, "T_f_i": m.T_f_i,
        "visits_i": visit_counts(traj, m.radius),  # entries into each POI's disc rho
        "V_robot": m.V_robot, "L_min": m.L_min, "T_min": m.T_min,
        "path_order": m.path_order,
        "cost_integral": float(np.sum(traj.cost)),
        "final_heats": traj.xi[-1] if traj.xi.size else [],
        "solver": _summary({a: st.as_dict() for a, st in traj.policy_stats.items()}),
        "safety": {"totals": traj.safety_totals,
                   "interventions": traj.interventions.sum(axis=0),
                   "qp_failures": int(np.sum(traj.qp_failures)),
                   "cbf_min": cbf,
                   # measured from true distances, apart from what the QP reported
                   "violations": {kd: int(np.sum(v)) for kd, v in traj.violations.items()},
                   "min_distance": {kd: float(np.nanmin(d)) if np.any(np.isfinite(d)) else None
                                    for kd, d in traj.min_distance.items()},
                   "safety_distance": traj.safety_distance},
    })


def write_run(traj: Trajectory, out: Path, animate: bool = False, figures: bool = True,
              save: bool = True) -> dict[str, Any]:
    """Write ``trajectory.npz``, ``metrics.json`` and the figures of one run into ``out``.

    ``figures=False`` writes the numbers only (``heatmon plot`` draws the figures later from
    ``trajectory.npz``, the same pixels); ``save=False`` when ``trajectory.npz`` already holds
    this run (:func:`heatmon.rollout.simulate` wrote it as its last checkpoint).
    """
    out.mkdir(parents=True, exist_ok=True)
    if save:
        traj.save(out / "trajectory.npz")
    m = trajectory_metrics(traj)
    report = metrics_report(traj, m)
    # the numbers first: an interrupt while the figures are drawn loses only figures
    _write_json(out / "metrics.json", report)
    if figures and traj.n_samples > 1:
        report["figures"] = draw_figures(traj, out, m, animate=animate)
        _write_json(out / "metrics.json", report)
    return report


def draw_figures(traj: Trajectory, out: Path, metrics: CoverageMetrics | None = None,
                 animate: bool = False) -> list[str]:
    """Draw the run's figures into ``out`` (matplotlib is imported here, only when drawn);
    the names of the files written."""
    from .plots import animate as make_gif
    from .plots import plot_rollout

    if traj.n_samples <= 1:
        return []
    m = trajectory_metrics(traj) if metrics is None else metrics
    names = [p.name for p in plot_rollout(traj, m, out)]
    if animate:
        gif = make_gif(traj, out / "animation.gif")
        if gif is not None:
            names.append(gif.name)
    return names


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """By replacement: a reader never sees half a file."""
    write_text(path, json.dumps(data, indent=2))

