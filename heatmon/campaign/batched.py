"""A design's runs of one scenario family as the copies of one batched env.

The runs of one controller at one M differ only in their seed (the paired scenarios), so
they can run together: :func:`group_tasks` groups them (at most ``batch`` per group) and
:func:`run_batch` runs a group as the copies of one
:class:`heatmon_env.vector.BatchHeatMonitoringEnv`, each copy reset with its run's seed,
the level's policy acting on every copy at once (:class:`agents.ptf.batch.BatchPTF`,
:class:`agents.nmpc.batch.BatchNMPC`, hover), and returns one
:class:`~heatmon.campaign.RunResult` per run with the columns the per-run path
(:func:`heatmon.campaign.run_one`) gives: the same trajectories (the batched env's
compiled period is the world's, the batched policies are the per-agent ones), the same
metrics and counts. The times of a run (``wall_time``, ``cpu_time``, ``sim_wall_time``,
the solve times) are its share, 1 / B, of the group's.

A task runs by itself when the batch cannot take it: a policy other than ``nmpc``,
``ptf`` and ``hover`` (a learned level), a hook other than the default simulator and
metrics, ``--keep-trajectories`` (the file is the per-run path's ``Trajectory``), a
scenario the batched env refuses, an NMPC solver other than the compiled ``rti``. If a
group fails to build, a copy's numbers become non-finite or a copy's robots had a stall
detection (the escape and the detection rule of :mod:`agents.deadlock` are the per-agent
policies'), those runs are run again one by one, so each gets the per-run path's row or
error.
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
import socket
import time
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np

from agents.base import SolverStats
from heatmon_env import bezier
from heatmon_env.metrics import compute_metrics
from heatmon_env.scenario import load_scenario

from ._common import stable_hash
from .one import run_one
from .tasks import CampaignTask, RunResult
from .trust import DEFAULT_METRICS, DEFAULT_SIMULATE
from .values import result_values

__all__ = ["BATCHED_POLICIES", "batch_key", "group_tasks", "run_batch"]

log = logging.getLogger(__name__)

#: Policy specs whose level runs batched.
BATCHED_POLICIES = ("nmpc", "ptf", "hover")


def batch_key(task: CampaignTask) -> str | None:
    """The group a task may share a batched env with, or None when it runs by itself."""
    if (task.policy not in BATCHED_POLICIES or task.simulate != DEFAULT_SIMULATE
            or task.metrics != DEFAULT_METRICS or task.trajectory_path):
        return None
    return stable_hash({k: getattr(task, k) for k in (
        "controller", "policy", "policy_kwargs", "M", "duration", "radius", "scenario")})


def group_tasks(tasks: list[CampaignTask], batch: int) -> list[list[CampaignTask]]:
    """The tasks in groups of at most ``batch`` of one :func:`batch_key`, in the order of
    their first task; a task without a key (or ``batch`` <= 1) is a group of one."""
    if batch <= 1:
        return [[t] for t in tasks]
    groups: list[list[CampaignTask]] = []
    open_: dict[str, list[CampaignTask]] = {}
    for t in tasks:
        key = batch_key(t)
        if key is None:
            groups.append([t])
            continue
        g = open_.get(key)
        if g is None or len(g) >= batch:
            g = open_[key] = []
            groups.append(g)
        g.append(t)
    return groups


class _Hover:
    """The hover policy over arrays (:class:`agents.simple.HoverPolicy`)."""

    def __init__(self, action_mode: str = "velocity") -> None:
        from agents.simple import HoverPolicy

        self.action_mode = HoverPolicy(action_mode).action_mode  # checked there

    def reset(self, env: Any) -> None:
        self._hold = env.world.p.copy()
        self.B, self.N = env.world.B, env.world.n

    def act(self, t: float, p: Any, *_: Any) -> np.ndarray:
        if self.action_mode == "velocity":
            return np.zeros((self.B, self.N, 3))
        return bezier.hold(self._hold).reshape(self.B, self.N, 12)

    def stats(self, copy: int) -> list[SolverStats]:
        return [SolverStats() for _ in range(self.N)]

    def rerun(self, copy: int) -> bool:
        return False  # hovering has no stall detection


def _batch_policy(spec: str, kwargs: dict[str, Any]) -> Any:
    if spec == "ptf":
        from agents.ptf.batch import BatchPTF

        return BatchPTF(**kwargs)
    if spec == "nmpc":
        from agents.nmpc.batch import BatchNMPC

        return BatchNMPC(**kwargs)
    return _Hover(**kwargs)


@dataclass
class _CopyTrajectory:
    """What :func:`heatmon.campaign.values.result_values` reads of one copy's run."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    poi_xy: np.ndarray
    cost: np.ndarray
    interventions: np.ndarray
    qp_failures: np.ndarray
    violations: dict[str, np.ndarray]
    min_distance: dict[str, np.ndarray]
    policy_stats: dict[str, SolverStats]
    wall_time: float


def _simulate(tasks: list[CampaignTask]) -> tuple[list[_CopyTrajectory | None], float]:
    """Every task of one group as a copy; None for a copy to run again by itself (its
    numbers became non-finite, or a stall was detected)."""
    from heatmon_env.vector import BatchHeatMonitoringEnv

    t0 = time.perf_counter()
    task = tasks[0]
    sc = load_scenario(task.scenario, duration=float(task.duration))
    pol = _batch_policy(task.policy, task.policy_kwargs)
    B = len(tasks)
    # scalar math in the kernel: the per-run path's rows to the last bit, on every CPU
    env = BatchHeatMonitoringEnv(sc, B, pol.action_mode, backend="compiled", vector_math=False)
    w = env.world
    # copy e drawn from its run's seed, as HeatMonitoringEnv.reset(seed=...) draws it
    w.reset(np.arange(B), [gymnasium.utils.seeding.np_random(t.seed)[0] for t in tasks])
    pol.reset(env)
    agents = list(env.template.possible_agents)
    spaces = [env.template.action_space(a) for a in agents]
    lo = np.array([s.low for s in spaces], float)
    hi = np.array([s.high for s in spaces], float)
    K, n = sc.n_steps, w.n
    kinds = list(w.monitor.kinds)
    t = np.zeros(K + 1)
    P, V = np.zeros((K + 1, B, n, 3)), np.zeros((K + 1, B, n, 3))
    cost = np.zeros((K + 1, B))
    inter = np.zeros((K + 1, B, n), np.int64)
    qpf = np.zeros((K + 1, B), np.int64)
    viol = {kd: np.zeros((K + 1, B), np.int64) for kd in kinds}
    mind = {kd: np.zeros((K + 1, B)) for kd in kinds}
    P[0], V[0] = w.p, w.v
    for kd in kinds:  # the start state's measurement, as the reset info has it
        viol[kd][0], mind[kd][0] = w.violations[kd], w.min_distance[kd]
    bad = np.zeros(B, bool)
    dt = sc.control_dt
    for k in range(K):
        a = pol.act(int(w.steps[0]) * dt, w.p, w.v, w.xi, w.poi_xy, w.control_points)
        if pol.action_mode == "bezier":  # clipped to the Box as the env clips it
            cp = np.minimum(np.maximum(a, lo), hi).reshape(B, n, 4, 3)
        else:
            cp = bezier.constant_velocity(w.p, np.clip(a, lo, hi), w.horizon)
        res = w.step(cp)
        t[k + 1] = int(w.steps[0]) * dt
        P[k + 1], V[k + 1] = w.p, w.v
        cost[k + 1] = res["cost"]
        inter[k + 1], qpf[k + 1] = res["interventions"], res["qp_failures"]
        for kd in kinds:
            viol[kd][k + 1], mind[kd][k + 1] = res["violations"][kd], res["min_distance"][kd]
        bad |= ~np.isfinite(w.xi).all(axis=1)  # the heats are not recorded
    # the recorded positions, costs and rewards checked once (as after every step)
    bad |= ~(np.isfinite(cost).all(axis=0) & np.isfinite(sc.reward_scale * cost).all(axis=0)
             & np.isfinite(P).all(axis=(0, 2, 3)))
    wall = time.perf_counter() - t0
    out: list[_CopyTrajectory | None] = []
    for e in range(B):
        if bad[e] or pol.rerun(e):
            out.append(None)
            continue
        out.append(_CopyTrajectory(
            t=t, p=P[:, e], v=V[:, e], poi_xy=w.poi_xy[e].copy(), cost=cost[:, e],
            interventions=inter[:, e], qp_failures=qpf[:, e],
            violations={kd: viol[kd][:, e] for kd in kinds},
            min_distance={kd: mind[kd][:, e] for kd in kinds},
            policy_stats=dict(zip(agents, pol.stats(e))), wall_time=wall / B))
    return out, wall


def run_batch(tasks: list[CampaignTask]) -> list[RunResult]:
    """Run one group of :func:`group_tasks` (module docstring); one row per task, in order.

    Never raises for a failed run: a group that cannot run batched, and a copy whose
    numbers became non-finite or whose robots stalled, are run by :func:`heatmon.campaign.run_one` one by one.

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C (the runs are no results; the campaign stops).
    """
    tasks = [t if isinstance(t, CampaignTask) else CampaignTask.from_dict(dict(t))
             for t in tasks]
    if len(tasks) == 1 or batch_key(tasks[0]) is None:
        return [run_one(t) for t in tasks]
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        trajs, _ = _simulate(tasks)
    except Exception as err:  # noqa: BLE001 - the per-run path gives each run its row
        log.info("batch of %d runs (%s): %s: %s; running them one by one", len(tasks),
                 tasks[0].run_id, type(err).__name__, err)
        return [run_one(t) for t in tasks]
    rows: list[RunResult | None] = []
    host, pid = socket.gethostname(), os.getpid()
    for task, traj in zip(tasks, trajs):
        if traj is None:
            rows.append(None)
            continue
        row = RunResult.for_task(task, host=host, pid=pid)
        try:
            for k, val in result_values(traj, task, compute_metrics).items():
                setattr(row, k, val)
        except Exception as err:  # noqa: BLE001 - a failed run is a row, not the end
            row.error = f"{type(err).__name__}: {err}"[-4000:]
        rows.append(row)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    done = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    share = sum(r is not None for r in rows)
    out = []
    for task, row in zip(tasks, rows):
        if row is None:  # non-finite or a stall: the per-run path gives its row or error
            out.append(run_one(task))
            continue
        row.wall_time, row.cpu_time, row.finished_at = wall / share, cpu / share, done
        out.append(row)
    return out
