"""Held-out evaluation during training, in the heat cost, with reference controllers.

The evaluation env has ``n`` copies of the training scenario; every evaluation reseeds it
with the same seed ``s`` (copy ``e`` plays the episode of ``reset(seed=s + e)``) and runs
the deterministic policy for exactly one episode per copy. The env's reward is
``-reward_scale * int xi^T H xi dt`` per control period (rewards of held periods summed),
shared by all agents, so an episode's heat cost is its return divided by
``-reward_scale`` (:func:`heat_cost_of_return`).

:func:`reference_costs` runs other controllers (``nmpc``, ``ptf``, ``hover``: any
:func:`agents.base.make_policy` spec) on the PettingZoo env with the same seeds and
episode length, as ``heatmon rollout`` runs them; :func:`learning_curve` draws the
evaluations with those costs as horizontal lines.
"""

from __future__ import annotations

import importlib
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heatmon_env.atomic import replacing, write_text
from heatmon_env.scenario import Scenario

from .run_support import save_curve, save_model

__all__ = ["DEFAULT_REFERENCES", "evaluate_heat_cost", "heat_cost_eval_callback",
           "heat_cost_of_return", "learning_curve", "reference_costs", "write_references"]

log = logging.getLogger(__name__)

DEFAULT_REFERENCES = ("nmpc", "ptf", "hover")
EVALUATIONS = "evaluations.npz"


def heat_cost_of_return(returns: Any, reward_scale: float) -> np.ndarray:
    """Episode heat cost ``int xi^T H xi dt`` from the episode return of the env's reward."""
    return -np.asarray(returns, dtype=float) / float(reward_scale)


def reference_costs(scenario: Scenario, seeds: Sequence[int],
                    specs: Sequence[str] = DEFAULT_REFERENCES,
                    kwargs: Mapping[str, Mapping[str, Any]] | None = None,
                    progress: bool = False) -> dict[str, list[float]]:
    """Heat cost of one episode per seed of each controller, on the PettingZoo env.

    Parameters
    ----------
    scenario : Scenario
        The episodes' scenario (its ``duration`` is the episode length).
    seeds : sequence of int
        ``env.reset(seed=s)`` and ``team.reset(env, seed=s)`` per episode.
    specs : sequence of str
        :func:`agents.base.make_policy` specs.
    kwargs : mapping, optional
        Constructor arguments per spec (e.g. ``{"ptf": {"beta": 4}}``).
    progress : bool
        A tqdm bar over the control periods of all episodes.
    """
    from tqdm.auto import tqdm

    # the policies register by import (whatever entry points the installation has)
    for module in ("agents.nmpc", "agents.ptf", "agents.simple"):
        importlib.import_module(module)
    from agents.base import make_policy
    from heatmon_env.heatmon_v0 import parallel_env

    kwargs = kwargs or {}
    out: dict[str, list[float]] = {}
    bar = tqdm(total=len(specs) * len(seeds) * scenario.n_steps, disable=not progress,
               desc="references", unit="step", mininterval=2.0)
    try:
        for spec in specs:
            team = make_policy(spec, list(scenario.agent_names), **dict(kwargs.get(spec, {})))
            env = parallel_env(scenario, action_mode=team.action_mode)
            costs = []
            for s in seeds:
                obs, infos = env.reset(seed=int(s))
                team.reset(env, seed=int(s))
                cost = 0.0
                while env.agents:
                    obs, _, _, _, infos = env.step(team.act(obs, infos))
                    cost += float(next(iter(infos.values()))["cost"])
                    bar.update(1)
                costs.append(cost)
            env.close()
            out[spec] = costs
            log.info("reference %s: heat cost %.4g (mean over seeds %s)", spec,
                     float(np.mean(costs)), list(seeds))
    finally:
        bar.close()
    return out


def evaluate_heat_cost(predict: Any, eval_env: Any, seed: int, n_decisions: int,
                       n_agents: int, reward_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(returns, heat costs) of one episode per copy of ``eval_env`` under ``predict``.

    ``eval_env`` is an SB3 vector env of normalised actions (slot ``e N + j`` agent ``j`` of
    copy ``e``) whose episodes last ``n_decisions`` steps; it is reseeded with ``seed``.
    ``predict(obs) -> actions``. The reward is the env's (not normalised).
    """
    eval_env.seed(int(seed))
    obs = eval_env.reset()
    total = np.zeros(eval_env.num_envs)
    done = np.zeros(eval_env.num_envs, bool)
    for _ in range(int(n_decisions)):
        obs, rew, done, _ = eval_env.step(predict(obs))
        total += rew
    if not np.all(done):
        raise RuntimeError("evaluation: the episodes did not end together")
    returns = total.reshape(-1, int(n_agents))[:, 0]  # the reward is shared by the agents
    return returns, heat_cost_of_return(returns, reward_scale)


def heat_cost_eval_callback(eval_env: Any, seed: int, eval_freq: int, n_decisions: int,
                            n_agents: int, reward_scale: float, log_path: Path,
                            save_best: bool = True):
    """An SB3 callback: every ``eval_freq`` env steps (all slots), the deterministic policy
    on ``eval_env`` (a ``VecNormalize`` whose statistics are synced from the training
    env's); logs ``eval/mean_reward`` and ``eval/mean_heat_cost`` to TensorBoard, appends
    to ``log_path/evaluations.npz`` (``timesteps, results`` (returns), ``costs``) and
    saves the lowest-cost model to ``log_path/best_model.zip``."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import sync_envs_normalization

    class HeatCostEval(BaseCallback):
        def _init_callback(self) -> None:
            log_path.mkdir(parents=True, exist_ok=True)
            self.steps: list[int] = []
            self.returns: list[np.ndarray] = []
            self.costs: list[np.ndarray] = []
            self.best = np.inf
            self.next_at = int(eval_freq)

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_at:
                return True
            while self.next_at <= self.num_timesteps:
                self.next_at += int(eval_freq)
            sync_envs_normalization(self.training_env, eval_env)
            ret, cost = evaluate_heat_cost(
                lambda o: self.model.predict(o, deterministic=True)[0], eval_env, seed,
                n_decisions, n_agents, reward_scale)
            self.steps.append(int(self.num_timesteps))
            self.returns.append(ret)
            self.costs.append(cost)
            with replacing(log_path / EVALUATIONS) as tmp:
                np.savez(tmp, timesteps=np.array(self.steps), results=np.array(self.returns),
                         costs=np.array(self.costs))
            self.logger.record("eval/mean_reward", float(ret.mean()))
            self.logger.record("eval/mean_heat_cost", float(cost.mean()))
            self.logger.dump(self.num_timesteps)
            if save_best and cost.mean() < self.best:
                self.best = float(cost.mean())
                save_model(self.model, log_path / "best_model.zip")
            return True

    return HeatCostEval()


def learning_curve(evaluations: str | Path, path: str | Path,
                   references: Mapping[str, Sequence[float]] | None = None) -> Path | None:
    """Plot the evaluations' heat cost (mean, min .. max over the episodes) against the env
    steps, the references' mean costs as horizontal lines; None (nothing written) when
    there is no evaluation yet. A log y axis when the costs span more than a decade."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    evaluations = Path(evaluations)
    if not evaluations.exists():
        return None
    with np.load(evaluations) as d:
        steps = d["timesteps"]
        costs = d["costs"] if "costs" in d.files else None
    if steps.size == 0 or costs is None:
        return None
    fig = Figure(figsize=(6.4, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    mean, lo, hi = costs.mean(axis=1), costs.min(axis=1), costs.max(axis=1)
    ax.plot(steps, mean, marker="o", color="k", label="learned (deterministic)")
    ax.fill_between(steps, lo, hi, color="k", alpha=0.15, label="min .. max over episodes")
    values = [*mean]
    for (name, c), color in zip((references or {}).items(), ("C0", "C1", "C2", "C3", "C4")):
        ax.axhline(float(np.mean(c)), ls="--", color=color, label=f"{name} ({np.mean(c):.3g})")
        values.append(float(np.mean(c)))
    v = np.asarray(values)
    if np.all(v > 0) and v.max() / v.min() > 10:
        ax.set_yscale("log")
    ax.set_xlabel("env steps (all slots)")
    ax.set_ylabel(r"episode heat cost $\int \xi^T H \xi\, dt$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_curve(fig, path)


def write_references(path: Path, seeds: Sequence[int], costs: Mapping[str, Sequence[float]],
                     duration: float) -> None:
    """``references.json``: the seeds, the episode length and each reference's costs."""
    write_text(path, json.dumps({"seeds": [int(s) for s in seeds], "duration": duration,
                                 "costs": {k: list(map(float, v)) for k, v in costs.items()}},
                                indent=1))
