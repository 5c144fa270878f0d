"""RLlib (Ray) on the batched env: training past one machine (the ``rllib`` extra).

* :mod:`.env`: :class:`HeatmonVectorEnv`, the batched env as the ``gymnasium`` vector env
  RLlib's env runners step (``B`` copies per call), and :func:`pettingzoo_env`, the same
  scenario through RLlib's PettingZoo wrapper;
* :mod:`.train`: :func:`train_rllib` (PPO, one shared policy) and its settings.

This package is the only one that imports ``ray``; ``import agents.rl.rllib`` loads it only
when a name is first used. stable-baselines3's path (:mod:`agents.rl.train`) stays the
default on one machine.
"""

from importlib import import_module
from typing import Any

__all__ = ["HeatmonVectorEnv", "RLlibBatchedEnv", "RLlibTrainConfig", "make_rllib_config",
           "make_vector_env", "pettingzoo_env", "ppo_config", "train_rllib"]

_WHERE = {"HeatmonVectorEnv": ".env", "RLlibBatchedEnv": ".env",
          "make_vector_env": ".env", "pettingzoo_env": ".env",
          "RLlibTrainConfig": ".train", "make_rllib_config": ".train",
          "ppo_config": ".train", "train_rllib": ".train"}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(import_module(_WHERE[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
