"""Closed-loop rollouts of a policy in a scenario, and the ``heatmon rollout`` / ``compare`` CLI.

:func:`simulate` runs one episode and logs it as a :class:`Trajectory` (saved as one
``.npz``). The CLI writes, per run, ``trajectory.npz``, ``metrics.json`` and the figures
of :mod:`heatmon_env.plots`; ``compare`` runs several policies on the same scenario and
seed and writes a side-by-side table (Markdown and CSV) and overlay figures.

Examples
--------
>>> traj = simulate("configs/single_uav.yaml", "ptf", duration=5.0, seed=0)  # doctest: +SKIP
>>> traj.p.shape                                                              # doctest: +SKIP
(101, 1, 3)

Command line::

    heatmon rollout --config configs/single_uav.yaml --policy ptf --duration 60 --out runs/ptf
    heatmon compare --config configs/single_uav.yaml --policies nmpc,ptf --out runs/cmp
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import bezier
from .metrics import compute_metrics
from .scenario import Scenario, load_scenario

__all__ = ["Trajectory", "simulate", "trajectory_metrics", "register", "run_rollout",
           "run_compare"]

F = NDArray[np.float64]

# arrays of a Trajectory, with their documented shapes
_ARRAYS = ("t", "p", "v", "p_ref", "xi", "cost", "reward", "poi_xy", "control_points",
           "interventions", "qp_failures")


def _jsonable(x: Any) -> Any:
    """Numbers, arrays, dicts and lists made JSON-serialisable (NaN/inf become None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, (int, str)):
        return x
    return str(x)


@dataclass
class Trajectory:
    """The log of one closed-loop episode, sampled every control period.

    ``K`` = number of control steps + 1 (``t = 0`` included), ``N`` robots, ``M`` POIs.

    Attributes
    ----------
    t : (K,) sample times [s].
    p, v : (K, N, 3) robot positions and velocities (UGV: point P, z = 0).
    p_ref : (K, N, 3) reference position at each sample: the curve issued at the previous
        step evaluated at ``control_dt`` (at ``t = 0`` the held start position).
    xi : (K, M) POI heats.
    cost : (K,) integral of ``xi^T H xi`` over the period ending at ``t_k`` (0 at ``t = 0``).
    reward : (K,) shared reward of the step ending at ``t_k`` (0 at ``t = 0``).
    poi_xy : (M, 2) POI centres.
    control_points : (K, N, 4, 3) curve issued at ``t_k`` (held start at ``t = 0``; the
        last row repeats the last issued curve, as no curve is issued at the end).
    interventions : (K, N) physics steps of the period whose input the safety QP changed.
    qp_failures : (K,) failed safety QPs in the period.
    cbf_min : dict kind -> (K, rows) minimum barrier value over the period per barrier
        row (NaN at ``t = 0``); kinds ``collision``, ``boundary``, ``no_fly`` as present.
    cbf_robot, cbf_other : dict kind -> (rows,) robot and other robot / axis / zone of
        each barrier row.
    agents, scenario, seed, policy : run identity; ``scenario_config`` the validated
        scenario as a dict (reproducible).
    wall_time : float, seconds of simulation; ``policy_stats`` from
        :meth:`agents.base.TeamPolicy.stats`; ``safety_totals`` the safety layer's
        counters; ``interrupted`` True when the run stopped early (Ctrl-C).
    """

    t: F
    p: F
    v: F
    p_ref: F
    xi: F
    cost: F
    reward: F
    poi_xy: F
    control_points: F
    interventions: NDArray[np.int64]
    qp_failures: NDArray[np.int64]
    cbf_min: dict[str, F] = field(default_factory=dict)
    cbf_robot: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    cbf_other: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    agents: list[str] = field(default_factory=list)
    scenario: str = ""
    seed: int | None = None
    policy: str = ""
    wall_time: float = 0.0
    policy_stats: dict[str, Any] = field(default_factory=dict)
    safety_totals: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False
    coverage_radius: float = 0.0
    control_dt: float = 0.0
    horizon: float = 0.0
    scenario_config: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ shapes
    @property
    def n_samples(self) -> int:
        """K, the number of samples."""
        return int(self.t.shape[0])

    @property
    def n_steps(self) -> int:
        """Control steps simulated (K - 1)."""
        return self.n_samples - 1

    # ------------------------------------------------------------------ io
    def save(self, path: "str | Path") -> Path:
        """Write the trajectory to ``path`` (``.npz``; metadata as JSON inside)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data: dict[str, Any] = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        for kind, arr in self.cbf_min.items():
            data[f"cbf_min__{kind}"] = np.asarray(arr)
            data[f"cbf_robot__{kind}"] = np.asarray(self.cbf_robot.get(kind, []), dtype=np.int64)
            data[f"cbf_other__{kind}"] = np.asarray(self.cbf_other.get(kind, []), dtype=np.int64)
        meta = {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _ARRAYS and f.name not in ("cbf_min", "cbf_robot", "cbf_other")}
        data["meta_json"] = np.array(json.dumps(_jsonable(meta)))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **data)
        tmp.replace(path)  # atomic: a killed run never leaves a half-written file
        return path

    @classmethod
    def load(cls, path: "str | Path") -> "Trajectory":
        """Read a trajectory written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _ARRAYS}
            cbf_min, cbf_robot, cbf_other = {}, {}, {}
            for key in z.files:
                if key.startswith("cbf_min__"):
                    kind = key.split("__", 1)[1]
                    cbf_min[kind] = z[key]
                    cbf_robot[kind] = z[f"cbf_robot__{kind}"]
                    cbf_other[kind] = z[f"cbf_other__{kind}"]
            meta = json.loads(str(z["meta_json"]))
        names = {f.name for f in fields(cls)}
        meta = {k: v for k, v in meta.items() if k in names}
        return cls(**arrays, cbf_min=cbf_min, cbf_robot=cbf_robot, cbf_other=cbf_other, **meta)

    def metrics(self, radius: float | None = None) -> dict[str, Any]:
        """:func:`heatmon_env.metrics.compute_metrics` of this trajectory."""
        return trajectory_metrics(self, radius)


def trajectory_metrics(traj: Trajectory, radius: float | None = None) -> dict[str, Any]:
    """Coverage metrics of a trajectory with the scenario's coverage radius by default."""
    rho = traj.coverage_radius if radius is None else radius
    return compute_metrics(traj.t, traj.p[:, :, :2], traj.v[:, :, :2], traj.poi_xy, rho)


# ---------------------------------------------------------------------- simulation
class _Log:
    """Preallocated buffers of a rollout."""

    def __init__(self, k: int, n: int, m: int) -> None:
        self.t = np.zeros(k)
        self.p = np.zeros((k, n, 3))
        self.v = np.zeros((k, n, 3))
        self.p_ref = np.zeros((k, n, 3))
        self.xi = np.zeros((k, m))
        self.cost = np.zeros(k)
        self.reward = np.zeros(k)
        self.control_points = np.zeros((k, n, 4, 3))
        self.interventions = np.zeros((k, n), dtype=np.int64)
        self.qp_failures = np.zeros(k, dtype=np.int64)
        self.cbf_min: dict[str, F] = {}
        self.size = k
        self.count = 0

    def record(self, env, p_ref: F, cost: float, reward: float, safety: dict | None) -> None:
        w = env.world
        k = self.count
        self.t[k] = w.t
        self.p[k] = w.team.p
        self.v[k] = w.team.v
        self.p_ref[k] = p_ref
        self.xi[k] = w.xi
        self.cost[k] = cost
        self.reward[k] = reward
        self.control_points[k] = w.control_points
        if safety is not None:
            self.interventions[k] = safety["interventions"]
            self.qp_failures[k] = safety["qp_failures"]
            for kind, h in safety["cbf_min"].items():
                buf = self.cbf_min.get(kind)
                if buf is None:
                    buf = self.cbf_min[kind] = np.full((self.size, len(h)), np.nan)
                buf[k] = h
        self.count += 1


def _resolve_team(policy: Any, agents: list[str], policy_kwargs: dict | None):
    from agents.base import TeamPolicy, make_policy

    if isinstance(policy, TeamPolicy):
        return policy, getattr(policy, "spec", type(next(iter(policy.policies.values()))).__name__)
    if isinstance(policy, str):
        return make_policy(policy, agents, **(policy_kwargs or {})), policy
    raise TypeError(f"policy: must be a spec string (nmpc, ptf, hover, random, learned:PATH) or a"
                    f" TeamPolicy, got {type(policy).__name__}")


def simulate(
    config: "str | Path | dict | Scenario",
    policy: Any,
    *,
    duration: float | None = None,
    seed: int = 0,
    progress: bool = False,
    checkpoint: "str | Path | None" = None,
    checkpoint_every: int = 200,
    policy_kwargs: dict | None = None,
    **overrides: Any,
) -> Trajectory:
    """Run one closed-loop episode and log it.

    Parameters
    ----------
    config : str, Path, dict or Scenario
        The scenario.
    policy : str or agents.base.TeamPolicy
        A spec (``nmpc``, ``ptf``, ``hover``, ``random``, ``learned:PATH``) or a team policy
        whose ``action_mode`` selects the env's action mode.
    duration : float, optional
        Episode length T [s] (the scenario's by default).
    seed : int
        Seed of ``env.reset`` (random POIs) and of ``team.reset`` (random policies): the
        same seed gives the same trajectory.
    progress : bool
        Show a tqdm progress bar.
    checkpoint : path, optional
        Write the partial trajectory there every ``checkpoint_every`` steps, on Ctrl-C and
        at the end, so a killed run loses little.
    checkpoint_every : int
        Steps between checkpoints (>= 1).
    policy_kwargs : dict, optional
        Constructor arguments of each agent's policy (spec strings only).
    **overrides
        Scenario fields to replace (dotted for nested ones), as for ``parallel_env``.

    Returns
    -------
    Trajectory
        ``interrupted=True`` when a KeyboardInterrupt stopped the run: the samples up to the
        last completed step are kept.
    """
    from tqdm.auto import tqdm

    from .env import parallel_env

    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every: must be >= 1, got {checkpoint_every}")
    if duration is not None:
        overrides["duration"] = float(duration)
    sc = load_scenario(config, **overrides)
    team, spec = _resolve_team(policy, list(sc.agent_names), policy_kwargs)
    env = parallel_env(sc, action_mode=team.action_mode)
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    team.reset(env, seed=seed)
    w = env.world
    log = _Log(sc.n_steps + 1, w.n, w.m)
    log.record(env, w.team.p.copy(), 0.0, 0.0, None)
    layout = w.barrier_layout()
    interrupted = False

    def build() -> Trajectory:
        k = log.count
        cut = {kind: buf[:k].copy() for kind, buf in log.cbf_min.items()}
        stats = team.stats()
        return Trajectory(
            t=log.t[:k].copy(), p=log.p[:k].copy(), v=log.v[:k].copy(),
            p_ref=log.p_ref[:k].copy(), xi=log.xi[:k].copy(), cost=log.cost[:k].copy(),
            reward=log.reward[:k].copy(), poi_xy=w.poi_xy.copy(),
            control_points=log.control_points[:k].copy(),
            interventions=log.interventions[:k].copy(), qp_failures=log.qp_failures[:k].copy(),
            cbf_min=cut,
            cbf_robot={kd: layout[kd]["robot"] for kd in cut if kd in layout},
            cbf_other={kd: layout[kd]["other"] for kd in cut if kd in layout},
            agents=list(env.possible_agents), scenario=sc.name, seed=seed, policy=str(spec),
            wall_time=time.perf_counter() - t0, policy_stats=stats,
            safety_totals=w.safety.stats.as_dict(), interrupted=interrupted,
            coverage_radius=float(sc.coverage_radius), control_dt=float(sc.control_dt),
            horizon=float(sc.horizon), scenario_config=sc.model_dump(mode="json"),
        )

    bar = tqdm(total=sc.n_steps, disable=not progress, desc=f"{spec} {sc.name}", unit="step")
    try:
        while env.agents:
            actions = team.act(obs, infos)
            obs, rewards, _, _, infos = env.step(actions)
            p_ref = bezier.position(w.control_points, sc.control_dt, w.horizon)
            info = next(iter(infos.values()))
            log.record(env, p_ref, info["cost"], next(iter(rewards.values())), info["safety"])
            bar.update(1)
            if checkpoint is not None and w.steps % checkpoint_every == 0 and env.agents:
                build().save(checkpoint)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    traj = build()
    if checkpoint is not None:
        traj.save(checkpoint)
    env.close()
    return traj
