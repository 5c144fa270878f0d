"""Held-out evaluation by the task's cost: the integral of ``xi^T H xi`` per episode.

:func:`heat_cost` runs a deterministic policy on ``n`` copies of the batched env
(``heatmon_env.vector``), copy ``e`` seeded ``seed + e``, over whole episodes of the
evaluation length, and sums ``batch.last_cost`` (the integral of ``xi^T H xi`` over each
control period, before the reward scale). :func:`heat_eval_callback` does it during
training on seeds the training never uses, with the observation statistics of that
moment (frozen), and keeps the model of the lowest mean cost in ``best/``
(``model.zip`` and ``obs_normalization.npz``); its log is ``heat_eval.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env.atomic import write_text
from heatmon_env.scenario import Scenario

from .obs_normalization import OBS_NORMALIZATION, ObsNormalization
from .run_support import save_curve, save_model

__all__ = ["HeatEvalLog", "heat_cost", "heat_cost_curve", "heat_eval_callback"]

Act = Callable[[NDArray[np.float32]], NDArray[np.float32]]


def heat_cost(act: Act, scenario: Scenario | str | Path, n_episodes: int, seed: int, *,
              action_mode: str = "velocity", action_hold: int = 1,
              time_feature: bool = True, duration: float | None = None,
              poi_order: str = "env") -> NDArray[np.float64]:
    """The integral of ``xi^T H xi`` over one episode of each of ``n_episodes`` copies.

    Parameters
    ----------
    act : callable
        ``act(obs) -> actions``: normalised actions in ``[-1, 1]^k`` for every slot,
        called once per decision (every ``action_hold`` control periods).
    scenario : Scenario, str or Path
    n_episodes, seed : int
        Copy ``e`` is reset with ``seed + e``.
    action_mode, action_hold, time_feature, poi_order
        As in training (:class:`agents.rl.batched.NormalizedActionVecEnv`).
    duration : float, optional
        Episode length [s] (default: the scenario's).

    Returns
    -------
    ndarray, shape (n_episodes,)
    """
    from .batched import make_batched_vec_env

    ov = {} if duration is None else {"duration": float(duration)}
    venv = make_batched_vec_env(scenario, int(n_episodes), action_mode, action_hold=1,
                                monitor=False, time_feature=time_feature,
                                poi_order=poi_order, **ov)
    batch = venv.batch
    try:
        venv.seed(int(seed))
        obs = venv.reset()
        cost = np.zeros(int(n_episodes))
        a = None
        for k in range(batch.scenario.n_steps):
            if k % int(action_hold) == 0:
                a = act(obs)
            obs, _, done, _ = venv.step(a)
            cost += batch.last_cost
    finally:
        venv.close()
    if not done.all():
        raise RuntimeError("heat_cost: an evaluation episode did not end with the others")
    return cost


@dataclass
class HeatEvalLog:
    """Evaluations during training: env steps, mean and per-episode cost, wall time."""

    steps: list[int] = field(default_factory=list)
    mean: list[float] = field(default_factory=list)
    costs: list[list[float]] = field(default_factory=list)
    wall_s: list[float] = field(default_factory=list)
    best_steps: int | None = None
    best_mean: float | None = None
    n_episodes: int = 0
    seed: int = 0
    duration: float | None = None

    def save(self, path: Path) -> None:
        write_text(path, json.dumps(self.__dict__, indent=1))


def heat_eval_callback(scenario: Scenario, save_dir: Path, *, eval_freq: int,
                       n_episodes: int, seed: int, action_mode: str, action_hold: int,
                       time_feature: bool, duration: float | None,
                       poi_order: str = "env") -> Any:
    """An SB3 callback: every ``eval_freq`` calls (env steps per slot) the held-out heat
    cost of the deterministic policy; the best model goes to ``save_dir/best``."""
    from stable_baselines3.common.callbacks import BaseCallback

    log = HeatEvalLog(n_episodes=int(n_episodes), seed=int(seed), duration=duration)
    best_dir = Path(save_dir) / "best"

    class HeatEval(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            best_dir.mkdir(parents=True, exist_ok=True)

        def _evaluate(self) -> None:
            vn = self.model.get_vec_normalize_env()
            norm = ObsNormalization.from_vecnormalize(vn) if vn is not None and vn.norm_obs \
                else None

            def act(obs: NDArray[np.float32]) -> NDArray[np.float32]:
                o = norm(obs) if norm is not None else obs
                return self.model.predict(o, deterministic=True)[0]

            cost = heat_cost(act, scenario, n_episodes, seed, action_mode=action_mode,
                             action_hold=action_hold, time_feature=time_feature,
                             duration=duration, poi_order=poi_order)
            mean = float(cost.mean())
            log.steps.append(int(self.num_timesteps))
            log.mean.append(mean)
            log.costs.append(cost.tolist())
            log.wall_s.append(time.perf_counter() - self.t0)
            if log.best_mean is None or mean < log.best_mean:
                log.best_mean, log.best_steps = mean, int(self.num_timesteps)
                save_model(self.model, best_dir / "model.zip")
                if norm is not None:
                    norm.save(best_dir / OBS_NORMALIZATION)
            log.save(Path(save_dir) / "heat_eval.json")
            self.logger.record("eval/heat_cost_mean", mean)

        def _on_step(self) -> bool:
            if self.n_calls % max(1, int(eval_freq)) == 0:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if not log.steps or log.steps[-1] != int(self.num_timesteps):
                self._evaluate()

    cb = HeatEval()
    cb.log = log
    return cb


def heat_cost_curve(log: HeatEvalLog, action_hold: int, path: str | Path) -> Path | None:
    """Plot the held-out mean heat cost (and its spread) against the control periods of
    training; None (and nothing written) when there is no evaluation."""
    import matplotlib.pyplot as plt

    if not log.steps:
        return None
    steps = np.asarray(log.steps) * int(action_hold)
    costs = np.asarray(log.costs)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, log.mean, marker="o", label=f"mean over {log.n_episodes} held-out episodes")
    ax.fill_between(steps, costs.min(axis=1), costs.max(axis=1), alpha=0.25, label="min .. max")
    ax.set_yscale("log")
    ax.set_xlabel("env steps (control periods, all copies)")
    ax.set_ylabel("∫ξᵀHξ dt per episode (deterministic)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_curve(fig, path)
