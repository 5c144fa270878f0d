"""PPO with RLlib on the batched env: one shared policy, ``B`` copies per env runner.

:func:`ppo_config` builds RLlib's ``PPOConfig`` (new API stack) whose env runners each
create :class:`~agents.rl.rllib.env.HeatmonVectorEnv` (``B N`` slots); :func:`train_rllib`
runs it for a number of iterations on the Ray cluster the process is connected to (or a
local one it starts and stops), and writes a checkpoint and a summary.

Several machines: start Ray on one (``ray start --head``), join the others
(``ray start --address=HEAD:6379``), install heatmon with the ``rllib`` extra on every
machine, then call :func:`train_rllib` with ``address="auto"`` on the head (``heatmon
train --engine rllib --address auto``): the env runners are spread over the cluster's CPUs.
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from heatmon_env.scenario import load_scenario

from .env import HeatmonVectorEnv, RLlibBatchedEnv

__all__ = ["RLlibTrainConfig", "make_rllib_config", "ppo_config", "train_rllib"]

log = logging.getLogger(__name__)


class RLlibTrainConfig(BaseModel):
    """Settings of :func:`train_rllib` (every number checked, NaN and inf refused).

    ``train_batch`` (env steps per iteration, one per agent per decision) is
    ``rollout_length * n_copies * N * max(1, num_env_runners)``.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    scenario: str | dict[str, Any] = Field(description="packaged name, YAML path or mapping")
    action_mode: Literal["velocity", "bezier"] = "velocity"
    action_hold: int = Field(1, ge=1, description="control periods per decision")
    duration: float | None = Field(None, gt=0, description="training episode length [s]")
    overrides: dict[str, Any] = Field(default_factory=dict, description="scenario fields")
    n_copies: int = Field(64, ge=1, description="B: scenario copies in each env runner")
    num_env_runners: int = Field(2, ge=0, description="0: sample in the driver process")
    rollout_length: int = Field(32, ge=1, description="decisions per slot per iteration")
    iterations: int = Field(10, ge=1)
    seed: int = Field(0, ge=0)
    lr: float = Field(3e-4, gt=0, le=1)
    gamma: float = Field(0.99, gt=0, le=1)
    minibatch_size: int = Field(256, ge=1)
    num_epochs: int = Field(5, ge=1)
    net_arch: list[int] = Field(default_factory=lambda: [64, 64], min_length=1)
    norm_obs: bool = Field(True, description="RLlib's MeanStdFilter on the observations")
    address: str | None = Field(None, description="Ray cluster ('auto', 'HOST:6379');"
                                                  " None: the connected or a new local one")
    out: str | None = Field(None, description="folder for the checkpoint and summary")

    def n_agents(self) -> int:
        """N, the scenario's number of robots (with the overrides)."""
        return len(load_scenario(self.scenario, **self.field_overrides()).robots)

    def field_overrides(self) -> dict[str, Any]:
        over = dict(self.overrides)
        if self.duration is not None:
            over["duration"] = self.duration
        return over

    def train_batch(self) -> int:
        return self.rollout_length * self.n_copies * self.n_agents() * max(1,
                                                                           self.num_env_runners)


def make_rllib_config(**settings: Any) -> RLlibTrainConfig:
    """A validated :class:`RLlibTrainConfig`, or a one-line ``ValueError`` naming the field."""
    try:
        return RLlibTrainConfig.model_validate(settings)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        if err["type"] == "extra_forbidden":
            raise ValueError(f"{loc}: unknown setting; allowed:"
                             f" {', '.join(RLlibTrainConfig.model_fields)}") from None
        msg = err["msg"].removeprefix("Value error, ").replace("Input should be", "must be", 1)
        raise ValueError(f"{loc}: {msg}, got {err.get('input')!r}") from None


def _obs_filter(env: Any, spaces: Any, device: Any) -> Any:
    """The env-to-module connector of ``norm_obs`` (module level: pickled by reference)."""
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    return MeanStdFilter(multi_agent=False)


def ppo_config(cfg: RLlibTrainConfig) -> Any:
    """RLlib's ``PPOConfig`` for ``cfg`` (new API stack, torch, one local learner)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    n = cfg.n_agents()
    for w in cfg.net_arch:
        if w < 1:
            raise ValueError(f"net_arch: every width must be >= 1, got {cfg.net_arch}")
    env_config = {"scenario": cfg.scenario, "action_mode": cfg.action_mode,
                  "action_hold": cfg.action_hold, "overrides": cfg.field_overrides()}
    batch = cfg.train_batch()
    runners: dict[str, Any] = {}
    if cfg.norm_obs:
        runners["env_to_module_connector"] = _obs_filter
    return (PPOConfig()
            .environment(RLlibBatchedEnv, env_config=env_config)
            .framework("torch")
            .env_runners(num_env_runners=cfg.num_env_runners,
                         num_envs_per_env_runner=cfg.n_copies * n,
                         gym_env_vectorize_mode="vector_entry_point",
                         rollout_fragment_length=cfg.rollout_length, **runners)
            .learners(num_learners=0)
            .training(lr=cfg.lr, gamma=cfg.gamma, train_batch_size_per_learner=batch,
                      minibatch_size=min(cfg.minibatch_size, batch), num_epochs=cfg.num_epochs)
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(cfg.net_arch),
                                                       fcnet_activation="tanh"))
            .debugging(seed=cfg.seed, log_level="WARN"))


def _finite(tree: Any) -> dict[str, float]:
    """The float leaves of RLlib's (nested) learner results, flattened with ``/``."""
    out: dict[str, float] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}/{k}" if prefix else str(k))
        elif isinstance(node, (int, float, np.floating, np.integer)) and not isinstance(node,
                                                                                        bool):
            out[prefix] = float(node)
        elif hasattr(node, "item") and getattr(node, "ndim", 1) == 0:
            out[prefix] = float(node.item())

    walk(tree, "")
    return out


def _runner_counts(runner: Any) -> dict[str, Any] | None:
    """An env runner's process and its env's counters (run inside the runner)."""
    import os

    import ray

    env = getattr(runner, "env", None)
    vec = getattr(env, "unwrapped", None)
    if not isinstance(vec, HeatmonVectorEnv):
        return None
    return {"pid": os.getpid(), "node": ray.util.get_node_ip_address(),
            "slots": vec.num_envs, "slot_steps": vec.slot_steps,
            "actions_outside": vec.actions_outside}


def train_rllib(cfg: RLlibTrainConfig | dict[str, Any]) -> dict[str, Any]:
    """Train PPO for ``cfg.iterations`` iterations; the summary of every iteration.

    Parameters
    ----------
    cfg : RLlibTrainConfig or mapping

    Returns
    -------
    dict
        ``iterations``: per iteration ``env_steps_sampled`` (one per agent per decision),
        ``episode_return_mean`` (per slot, NaN before the first episode ends) and
        ``learner`` (the shared policy's losses and statistics); ``env_runners``: per
        runner its ``pid``, ``node``, ``slots`` and its env's ``slot_steps`` (decisions
        received, warm-up included) and ``actions_outside`` (actions with an entry outside
        ``[-1, 1]``, which RLlib's connectors should never send); ``train_batch``,
        ``cpu_time_s`` (this process), ``checkpoint`` (a folder, or None without ``out``).
        With ``out``, also written to ``out/rllib_train.json``.
    """
    import ray

    cfg = cfg if isinstance(cfg, RLlibTrainConfig) else make_rllib_config(**cfg)
    started = not ray.is_initialized()
    if started:  # a local cluster, or the one at cfg.address; stopped again at the end
        ray.init(address=cfg.address, include_dashboard=False, log_to_driver=False)
    elif cfg.address is not None:
        log.warning("address %s ignored: this process is already connected to Ray",
                    cfg.address)
    algo = ppo_config(cfg).build_algo()
    cpu0 = time.process_time()
    rows: list[dict[str, Any]] = []
    try:
        for it in range(cfg.iterations):
            res = algo.train()
            runners = res.get("env_runners", {})
            ret = runners.get("episode_return_mean", math.nan)
            rows.append({"iteration": it + 1,
                         "env_steps_sampled": int(runners.get("num_env_steps_sampled", 0)),
                         "episode_return_mean": float(ret),
                         "learner": _finite(res.get("learners", {}).get("default_policy", {}))})
            log.info("iteration %d: %d env steps, return %.4g", it + 1,
                     rows[-1]["env_steps_sampled"], rows[-1]["episode_return_mean"])
        counts = algo.env_runner_group.foreach_env_runner(
            _runner_counts, local_env_runner=cfg.num_env_runners == 0)
        summary: dict[str, Any] = {"config": cfg.model_dump(), "train_batch": cfg.train_batch(),
                                   "iterations": rows,
                                   "env_runners": [c for c in counts if c is not None],
                                   "cpu_time_s": time.process_time() - cpu0,
                                   "checkpoint": None}
        if cfg.out is not None:
            out = Path(cfg.out)
            out.mkdir(parents=True, exist_ok=True)
            summary["checkpoint"] = str(algo.save_to_path(str((out / "checkpoint").resolve())))
            (out / "rllib_train.json").write_text(json.dumps(summary, indent=2, default=str))
        return summary
    finally:
        algo.stop()
        if started:
            ray.shutdown()
