"""Closed-loop rollouts: :func:`simulate` runs one episode of a policy and logs it.

Examples
--------
>>> traj = simulate("single_uav", "ptf", duration=5.0, seed=0)  # doctest: +SKIP
>>> traj.p.shape                                                  # doctest: +SKIP
(101, 1, 3)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import TeamPolicy, make_policy
from heatmon_env import bezier
from heatmon_env.info import SafetyInfo
from heatmon_env.heatmon_v0 import parallel_env
from heatmon_env.scenario import Scenario, load_scenario

from .trajectory import Trajectory

__all__ = ["NonFiniteResultError", "simulate"]

F = NDArray[np.float64]


class NonFiniteResultError(ValueError):
    """A rollout produced a NaN or infinite heat, cost or reward (the scenario's numbers are
    out of what the world resolves): the run stops there instead of reporting NaN metrics."""


def _check_finite(w: Any, cost: float, reward: float) -> None:
    """Raise :class:`NonFiniteResultError` naming the first non-finite quantity."""
    bad = next((what for what, ok in (("heats", np.isfinite(w.xi).all()),
                                      ("cost", np.isfinite(cost)),
                                      ("reward", np.isfinite(reward)),
                                      ("positions", np.isfinite(w.team.p).all())) if not ok),
               None)
    if bad is not None:
        raise NonFiniteResultError(
            f"rollout: the {bad} became non-finite at t = {w.t:g} s (step {w.steps}); the"
            " scenario's numbers are beyond what the simulation resolves")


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
        self.min_distance: dict[str, F] = {}
        self.violations: dict[str, NDArray[np.int64]] = {}
        self.poi_track = np.zeros((0, 0, 2))  # with POI events: (K, M_max, 2), (K, M_max)
        self.poi_id = np.zeros((0, 0), np.int64)
        self.size = k
        self.count = 0

    def record(self, env, p_ref: F, cost: float, reward: float, safety: SafetyInfo) -> None:
        w = env.world
        k = self.count
        self.t[k] = w.t
        self.p[k] = w.team.p
        self.v[k] = w.team.v
        self.p_ref[k] = p_ref
        self.xi[k] = w.xi
        if w.schedule is not None:
            if self.poi_id.size == 0:
                self.poi_track = np.zeros((self.size, w.m, 2))
                self.poi_id = np.full((self.size, w.m), -1, np.int64)
            self.poi_track[k], self.poi_id[k] = w.poi_xy, w.poi_ids
        self.cost[k] = cost
        self.reward[k] = reward
        self.control_points[k] = w.control_points
        self.interventions[k] = safety["interventions"]
        self.qp_failures[k] = safety["qp_failures"]
        for kind, h in safety["cbf_min"].items():
            buf = self.cbf_min.get(kind)
            if buf is None:
                buf = self.cbf_min[kind] = np.full((self.size, len(h)), np.nan)
            buf[k] = h
        for kind, d in safety["min_distance"].items():
            if kind not in self.min_distance:
                self.min_distance[kind] = np.full(self.size, np.nan)
                self.violations[kind] = np.zeros(self.size, dtype=np.int64)
            self.min_distance[kind][k] = d
            self.violations[kind][k] = safety["violations"].get(kind, 0)
        self.count += 1

def _resolve_team(policy: Any, agents: list[str], policy_kwargs: dict | None):
    if isinstance(policy, TeamPolicy):
        return policy, getattr(policy, "spec", type(next(iter(policy.policies.values()))).__name__)
    if isinstance(policy, str):
        return make_policy(policy, agents, **(policy_kwargs or {})), policy
    raise TypeError(f"policy: must be a spec string (nmpc, ptf, hover, random, learned:PATH) or a"
                    f" TeamPolicy, got {type(policy).__name__}")


def simulate(
    config: str | Path | dict | Scenario,
    policy: Any,
    *,
    duration: float | None = None,
    seed: int = 0,
    progress: bool = False,
    checkpoint: str | Path | None = None,
    checkpoint_every: int = 200,
    policy_kwargs: dict | None = None,
    stop: Callable[[], bool] | None = None,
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
        at the end, so a killed run loses little. Each write replaces the file (never
        half a file); the ones made during the run are marked ``interrupted``, so only
        the last write of a complete run says ``interrupted=False``.
    checkpoint_every : int
        Steps between checkpoints (>= 1).
    policy_kwargs : dict, optional
        Constructor arguments of each agent's policy (spec strings only).
    stop : callable, optional
        Asked between steps; when it returns True the run ends there as if interrupted
        (the CLI passes its Ctrl-C flag: solvers such as Ipopt swallow a KeyboardInterrupt
        raised inside a solve, so a signal handler only sets a flag).
    **overrides
        Scenario fields to replace (dotted for nested ones), as for ``parallel_env``.

    Returns
    -------
    Trajectory
        ``interrupted=True`` when a KeyboardInterrupt stopped the run: the samples up to the
        last completed step are kept.
    """
    from tqdm.auto import tqdm

    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every: must be >= 1, got {checkpoint_every}")
    if duration is not None:
        overrides["duration"] = float(duration)
    sc = load_scenario(config, **overrides)
    team, spec = _resolve_team(policy, list(sc.agent_names), policy_kwargs)
    env = parallel_env(sc, action_mode=team.action_mode, info_mode="structured")
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    team.reset(env, seed=seed)
    w = env.world
    log = _Log(sc.n_steps + 1, w.n, w.m)
    log.record(env, w.team.p.copy(), 0.0, 0.0, next(iter(infos.values()))["safety"])
    layout = w.barrier_layout()
    interrupted = False
    error: str | None = None

    def build(partial: bool = False) -> Trajectory:
        # ``partial``: a checkpoint taken mid-run says interrupted, so a file left by a
        # killed process is never taken for a complete run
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
            min_distance={kd: b[:k].copy() for kd, b in log.min_distance.items()},
            violations={kd: b[:k].copy() for kd, b in log.violations.items()},
            safety_distance=float(sc.safety_distance),
            agents=list(env.possible_agents), scenario=sc.name, seed=seed, policy=str(spec),
            wall_time=time.perf_counter() - t0, policy_stats=stats,
            safety_totals=w.safety.stats.as_dict(), interrupted=interrupted or partial,
            error=error,
            coverage_radius=float(sc.coverage_radius), control_dt=float(sc.control_dt),
            horizon=float(sc.horizon), scenario_config=sc.model_dump(mode="json"),
            poi_track=log.poi_track[:k].copy(), poi_id=log.poi_id[:k].copy(),
        )

    bar = tqdm(total=sc.n_steps, disable=not progress, desc=f"{spec} {sc.name}", unit="step")
    try:
        while env.agents:
            if stop is not None and stop():
                raise KeyboardInterrupt
            actions = team.act(obs, infos)
            obs, rewards, _, _, infos = env.step(actions)
            p_ref = bezier.position(w.control_points, sc.control_dt, w.horizon)
            log.control_points[log.count - 1] = w.control_points  # issued at t_{k-1}
            info = next(iter(infos.values()))
            reward = next(iter(rewards.values()))
            log.record(env, p_ref, info["cost"], reward, info["safety"])
            _check_finite(w, info["cost"], reward)
            bar.update(1)
            if checkpoint is not None and w.steps % checkpoint_every == 0 and env.agents:
                build(partial=True).save(checkpoint)
    except KeyboardInterrupt:
        interrupted = True
    except Exception as err:  # keep what was simulated, then let the error surface
        interrupted = True
        error = f"{type(err).__name__}: {err}"
        if checkpoint is not None:
            build().save(checkpoint)
        raise
    finally:
        bar.close()
    traj = build()
    if checkpoint is not None:
        traj.save(checkpoint)
    env.close()
    return traj


