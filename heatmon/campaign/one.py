"""One run of a campaign: :func:`run_one`, a pure function of its task."""

from __future__ import annotations

import datetime as _dt
import importlib
import os
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from heatmon_env.atomic import replacing

from .tasks import CampaignTask, RunResult
from .values import result_values

__all__ = ["run_one"]


def _resolve(target: str) -> Callable:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _save_trajectory(traj: Any, path: Path) -> None:
    if hasattr(traj, "save"):  # heatmon.trajectory.Trajectory: atomic npz, Trajectory.load
        traj.save(path)
        return
    with replacing(path) as tmp:
        np.savez_compressed(tmp, t=np.asarray(traj.t, float), p=np.asarray(traj.p, float),
                            v=np.asarray(traj.v, float), xi=np.asarray(traj.xi, float),
                            poi_xy=np.asarray(traj.poi_xy, float))


def run_one(task: CampaignTask | Mapping[str, Any]) -> RunResult:
    """Run one campaign task; return its result row (never raises for a failed run).

    A pure function of ``task`` (see :func:`heatmon.campaign.build_tasks`): it builds the
    scenario from the task's mapping, the team policy from the spec and kwargs, simulates
    ``duration`` s with ``seed`` through ``task.simulate`` and computes the Sec. VII metrics
    (SPEC decision 9) with ``task.metrics``. An exception in the run is recorded in the
    row's ``error``; the campaign goes on.

    Parameters
    ----------
    task : CampaignTask or mapping
        The run (a mapping is read with :meth:`CampaignTask.from_dict`). Its ``simulate``
        and ``metrics`` are imported as given: :func:`run_campaign` checks them against
        the allow-list before any task is made.

    Raises
    ------
    KeyboardInterrupt
        When Ctrl-C stopped the simulation (the run is not a result; the campaign stops).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    if not isinstance(task, CampaignTask):
        task = CampaignTask.from_dict(dict(task))
    row = RunResult.for_task(task, host=socket.gethostname(), pid=os.getpid())
    try:
        simulate = _resolve(task.simulate)
        compute_metrics = _resolve(task.metrics)
        kwargs = {"policy_kwargs": task.policy_kwargs} if task.policy_kwargs else {}
        traj = simulate(task.scenario, task.policy, duration=task.duration, seed=task.seed,
                        progress=False, **kwargs)
        if getattr(traj, "interrupted", False):
            if getattr(traj, "error", None) is None:  # Ctrl-C: stop, this run is no result
                raise KeyboardInterrupt
            raise RuntimeError(f"run stopped before the end: {traj.error}")
        values = result_values(traj, task, compute_metrics)
        if task.trajectory_path:
            _save_trajectory(traj, Path(task.trajectory_path))
        for k, val in values.items():
            setattr(row, k, val)
    except Exception as err:  # noqa: BLE001 - a failed run is a row, not the end
        tb = traceback.format_exc(limit=6)
        row.error = f"{type(err).__name__}: {err}\n{tb}"[-4000:]
    row.wall_time = time.perf_counter() - t0
    row.cpu_time = time.process_time() - c0
    row.finished_at = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return row
