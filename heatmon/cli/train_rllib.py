"""``heatmon train --engine rllib``: PPO with RLlib (Ray) on the batched env.

The options shared with the SB3 path mean the same (``--n-envs``: copies in each env
runner, ``--n-steps``: decisions per slot per iteration, ``--batch-size``: the minibatch);
``--timesteps`` is rounded up to whole iterations. The outputs are RLlib's checkpoint and
``rllib_train.json`` in ``--out``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
from typing import Any

from .common import UsageError, parse_pairs

__all__ = ["add_arguments", "run_rllib"]

#: the SB3 path's options that RLlib's path does not read (refused, not ignored)
_SB3_ONLY = ("algo", "policy", "preset", "from_file", "vector", "time_feature", "poi_order",
             "norm_reward", "log_dir", "eval_freq", "eval_episodes", "heat_eval_episodes",
             "heat_eval_freq", "keep", "references", "reference_arg", "checkpoint_freq",
             "time_limit")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``--engine``, ``--env-runners`` and ``--address`` of ``heatmon train``."""
    p.add_argument("--engine", choices=("sb3", "rllib"), default="sb3",
                   help="stable-baselines3 on this machine (default), or RLlib's PPO on a Ray"
                        " cluster (the rllib extra; docs/learned.md)")
    p.add_argument("--env-runners", type=int, default=None, metavar="K",
                   help="RLlib: env-runner processes, each with --n-envs copies (default 2)")
    p.add_argument("--address", default=None,
                   help="RLlib: the Ray cluster to join ('auto' on a machine of it, or"
                        " HEAD:6379); default a local one for this run")


def run_rllib(args: argparse.Namespace) -> int:
    """Train with RLlib from ``heatmon train``'s arguments; one line of results."""
    given = [k for k in _SB3_ONLY if getattr(args, k, None) not in (None, False, [])]
    if given:
        flags = ", ".join("--" + ("from" if k == "from_file" else k.replace("_", "-"))
                          for k in given)
        raise UsageError(f"--engine rllib: {flags} not supported (SB3 path only)")
    if args.config is None or args.timesteps is None:
        raise UsageError("--engine rllib: give --config and --timesteps")
    if importlib.util.find_spec("ray") is None:  # the extra, checked before any work
        raise UsageError("--engine rllib: needs the rllib extra: pip install 'heatmon[rllib]'")
    from agents.rl.rllib.train import make_rllib_config, train_rllib

    settings: dict[str, Any] = {
        "scenario": args.config, "seed": args.seed, "action_mode": args.action_mode,
        "action_hold": args.action_hold, "duration": args.duration, "gamma": args.gamma,
        "n_copies": args.n_envs, "num_env_runners": args.env_runners,
        "rollout_length": args.n_steps, "minibatch_size": args.batch_size,
        "net_arch": args.net_arch, "norm_obs": args.norm_obs, "address": args.address,
        "out": args.out or "runs/rllib",
        "overrides": parse_pairs(args.set, "--set") if args.set else None}
    settings = {k: v for k, v in settings.items() if v is not None}
    try:
        cfg = make_rllib_config(**settings)
        cfg = cfg.model_copy(update={"iterations": max(1, math.ceil(args.timesteps
                                                                    / cfg.train_batch()))})
    except ValueError as err:
        raise UsageError(str(err)) from None
    summary = train_rllib(cfg)
    last = summary["iterations"][-1]
    steps = sum(it["env_steps_sampled"] for it in summary["iterations"])
    print(f"saved {summary['checkpoint']} (RLlib PPO, {len(summary['iterations'])} iterations,"
          f" {steps} env steps on {len(summary['env_runners'])} env runners); last episode"
          f" return mean {last['episode_return_mean']:.4g}")
    return 0
