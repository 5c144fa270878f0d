"""The two records that cross the process boundary: a task (one run) and its result row.

:class:`CampaignTask` is what :func:`build_tasks` makes and a worker receives;
:class:`RunResult` is what :func:`heatmon.campaign.run_one` returns and the store writes,
one SQLite column per field. Both are dataclasses of JSON-able values, so they pickle to
worker processes and dask workers.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import inside, stable_hash
from .design import CampaignDesign

__all__ = ["SAFETY_KINDS", "CampaignTask", "RunResult", "build_tasks", "paired_seed", "run_id"]

# the kinds of safe-set violation the environment measures (heatmon_env.safety.monitor),
# one pair of RunResult columns each: violations_KIND, min_distance_KIND
SAFETY_KINDS = ("collision", "boundary", "no_fly")


@dataclass(frozen=True)
class CampaignTask:
    """Everything one run needs: :func:`heatmon.campaign.run_one` is a pure function of it.

    Attributes
    ----------
    run_id : str
        ``CONTROLLER-M{M}-r{replicate:03d}``, the primary key of the store.
    task_hash : str
        Hash of every field below except ``trajectory_path``: a finished row whose hash
        differs belongs to another task and is rerun.
    controller : str
        Level of the controller factor.
    policy : str
        Policy spec for :func:`agents.base.make_policy`.
    policy_kwargs : dict
        Constructor arguments of each agent's policy.
    M, replicate : int
        Level of the POI factor and replicate index.
    seed : int
        :func:`paired_seed` of ``(base_seed, M, replicate)``, shared by every controller.
    duration : float
        Simulated time T [s].
    radius : float
        Coverage radius rho of the metrics [m].
    scenario : dict
        The full validated scenario mapping with ``pois.random.count = M``.
    simulate, metrics : str
        ``module:function`` of the simulator and of the metrics.
    trajectory_path : str or None
        Where the run writes its trajectory (``--keep-trajectories``), else None.
    """

    run_id: str
    task_hash: str
    controller: str
    policy: str
    policy_kwargs: dict[str, Any]
    M: int
    replicate: int
    seed: int
    duration: float
    radius: float
    scenario: dict[str, Any]
    simulate: str
    metrics: str
    trajectory_path: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """A plain dict of every field (deep copy)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CampaignTask:
        """The inverse of :meth:`as_dict`."""
        return cls(**data)


@dataclass
class RunResult:
    """The result row of one run, one column of table ``runs`` per field.

    Fields without a value are NULL in the store: the metrics and solver columns of an
    errored run, the solve times of a policy that solves nothing.

    Attributes
    ----------
    run_id, task_hash, controller, policy, M, replicate, seed, duration
        Copied from the :class:`CampaignTask`.
    T_f, T_n, T_o, V : float or None
        The Sec. VII metrics (SPEC decision 9).
    A : float or None
        Smoothness: time-mean planar acceleration magnitude [m/s^2]
        (``heatmon_env.metrics.CoverageMetrics.A``; NULL in stores of earlier releases).
    solve_time_mean, solve_time_median, solve_time_max : float or None
        Per-solve wall time [s] over every agent's ``SolverStats.solve_time`` (never its
        CPU times); None when the policy solved nothing.
    solve_count : int or None
        Sum of the agents' ``SolverStats.solves``.
    solver_failures : int or None
        Sum of the agents' ``SolverStats.failures``; None when nothing was solved.
    safety_interventions : int or None
        Physics steps whose input the CBF-QP changed.
    safety_intervention_rate : float or None
        Fraction of control periods with an intervention.
    qp_failures : int or None
        Failed safety QPs.
    safety_violations : int or None
        Violations of the safe set over the run, all kinds: (physics step, element) pairs
        in violation, measured from the true states whatever the QP reported
        (``Trajectory.violations``, :mod:`heatmon_env.safety.monitor`). None when the
        simulator measures none (a custom ``simulate`` hook).
    violations_collision, violations_boundary, violations_no_fly : int or None
        The same per kind (:data:`SAFETY_KINDS`): robot pairs closer than the safety
        distance, robots outside the area, robots inside a no-fly zone; None for a kind
        the scenario has not (one robot: no pairs; no zones).
    min_distance_collision : float or None
        Closest approach of two robots over the run [m] (a violation below the scenario's
        ``safety_distance``).
    min_distance_boundary, min_distance_no_fly : float or None
        Smallest signed distance of a robot to the area's faces / a zone's edge [m],
        negative outside the area / inside the zone.
    v_xy_peak : float or None
        Largest planar speed [m/s].
    cost : float or None
        Integral of xi^T H xi over the run.
    sim_wall_time, wall_time, cpu_time : float or None
        Seconds in the simulation, wall and CPU seconds of the whole run.
    host : str or None
    pid : int or None
    finished_at : str or None
        Where (host, worker pid) and when (UTC, ISO 8601) the run finished.
    error : str or None
        None, or the exception and the tail of its traceback for a failed run.
    stats_json : str or None
        JSON object of the scalar values of each agent's ``SolverStats`` and its
        ``extra``, keyed ``AGENT.KEY`` (``uav_0.solves``, ``uav_0.solver``...).
    """

    run_id: str
    task_hash: str
    controller: str
    policy: str
    M: int
    replicate: int
    seed: int
    duration: float
    T_f: float | None = None
    T_n: float | None = None
    T_o: float | None = None
    V: float | None = None
    A: float | None = None
    solve_time_mean: float | None = None
    solve_time_median: float | None = None
    solve_time_max: float | None = None
    solve_count: int | None = None
    solver_failures: int | None = None
    safety_interventions: int | None = None
    safety_intervention_rate: float | None = None
    qp_failures: int | None = None
    safety_violations: int | None = None
    violations_collision: int | None = None
    violations_boundary: int | None = None
    violations_no_fly: int | None = None
    min_distance_collision: float | None = None
    min_distance_boundary: float | None = None
    min_distance_no_fly: float | None = None
    v_xy_peak: float | None = None
    cost: float | None = None
    sim_wall_time: float | None = None
    wall_time: float | None = None
    cpu_time: float | None = None
    host: str | None = None
    pid: int | None = None
    finished_at: str | None = None
    error: str | None = None
    stats_json: str | None = None

    @property
    def ok(self) -> bool:
        """The run finished without error."""
        return self.error is None

    @property
    def stats(self) -> dict[str, Any]:
        """``stats_json`` parsed (empty for an errored run)."""
        return json.loads(self.stats_json) if self.stats_json else {}

    def as_dict(self) -> dict[str, Any]:
        """A plain dict of every field, in column order."""
        return dataclasses.asdict(self)

    @classmethod
    def for_task(cls, task: CampaignTask, **values: Any) -> RunResult:
        """A row of ``task`` with the identifying columns filled in."""
        ident = {f: getattr(task, f) for f in ("run_id", "task_hash", "controller", "policy",
                                                "M", "replicate", "seed", "duration")}
        return cls(**ident, **values)


def paired_seed(base_seed: int, m: int, replicate: int) -> int:
    """Seed of replicate ``replicate`` of level ``M = m``, shared by every controller.

    ``SeedSequence([base_seed, m, replicate])`` gives independent, reproducible streams for
    every (M, r) cell without collisions between levels.
    """
    return int(np.random.SeedSequence([base_seed, m, replicate]).generate_state(1)[0])


def run_id(controller: str, m: int, replicate: int) -> str:
    """``CONTROLLER-M{m}-r{replicate:03d}``."""
    return f"{controller}-M{m}-r{replicate:03d}"


def build_tasks(design: CampaignDesign, out: str | Path | None = None,
                keep_trajectories: bool = False) -> list[CampaignTask]:
    """One :class:`CampaignTask` per run, in the order (replicate, M, controller).

    With ``keep_trajectories`` and ``out``, each task writes its trajectory to
    ``out/trajectories/RUN_ID.npz``.

    Raises
    ------
    CampaignError
        When a trajectory path would resolve outside ``out`` (a symbolic link out of the
        folder; the controller names themselves are validated by the design).
    """
    tasks = []
    for r in range(design.replicates):
        for m in design.M:
            seed = paired_seed(design.base_seed, m, r)
            scenario = copy.deepcopy(design.scenario)
            scenario["pois"]["random"]["count"] = m
            scenario["duration"] = design.duration
            for c in design.controllers:
                rid = run_id(c.name, m, r)
                fields = {
                    "run_id": rid, "controller": c.name, "policy": c.policy_for(m),
                    "policy_kwargs": copy.deepcopy(c.kwargs), "M": m, "replicate": r,
                    "seed": seed, "duration": design.duration, "radius": design.radius,
                    "scenario": copy.deepcopy(scenario), "simulate": design.simulate,
                    "metrics": design.metrics,
                }
                path = None
                if keep_trajectories and out is not None:
                    folder = Path(out) / "trajectories"
                    path = str(inside(out, folder / f"{rid}.npz", "trajectory file"))
                tasks.append(CampaignTask(task_hash=stable_hash(fields), trajectory_path=path,
                                          **fields))
    return tasks
