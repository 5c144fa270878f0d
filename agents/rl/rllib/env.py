"""The envs RLlib builds inside each env runner: the batched env, and the PettingZoo env.

:class:`HeatmonVectorEnv` is a ``gymnasium.vector.VectorEnv`` of ``B N`` slots over the
batched env (:mod:`heatmon_env.vector`; slot ``e N + j`` is agent ``j`` of copy ``e``), with
the actions normalised as SB3's batched path reads them
(:class:`agents.rl.batched.NormalizedActionVecEnv`). RLlib's single-agent env runner takes
it as it is (``gym_env_vectorize_mode="vector_entry_point"``): one shared policy for every
agent of every copy, one ``step`` per control period of all ``B`` copies.

:func:`pettingzoo_env` is the same scenario through RLlib's own
``ParallelPettingZooEnv`` wrapper (one copy, one dict entry per agent), the reference that
:mod:`bench.rllib_throughput` compares with.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import heatmon_env
from heatmon_env.scenario import load_scenario

from ..batched import NormalizedActionVecEnv

__all__ = ["ENV_KEYS", "HeatmonVectorEnv", "RLlibBatchedEnv", "make_vector_env",
           "pettingzoo_env"]

#: the keys of an env runner's ``env_config`` (RLlib adds ``num_envs`` itself)
ENV_KEYS = ("scenario", "action_mode", "action_hold", "time_feature", "poi_order", "overrides")


class HeatmonVectorEnv(gymnasium.vector.VectorEnv):
    """``B`` copies of a scenario as a vector env of ``B N`` single-agent slots.

    Parameters
    ----------
    scenario : str, Path, mapping or Scenario
        As for :func:`heatmon_env.vector_env`.
    n_copies : int
        B.
    action_mode : {"velocity", "bezier"}
    action_hold, time_feature, poi_order
        As for :class:`agents.rl.batched.NormalizedActionVecEnv`.
    overrides : mapping, optional
        Scenario fields to replace (``{"duration": 5.0}``).

    Notes
    -----
    Autoreset is gymnasium's ``NEXT_STEP``, the mode RLlib's env runners read: the period
    that ends the copies' episodes returns their final observations (``truncated``), and
    the next ``step`` returns the reset observations with reward 0, its actions ignored.
    Every copy starts at the same reset and has the same length (truncation only), so all
    copies end in the same period; the world does not advance in that ``step``.
    ``reset(seed=s)`` seeds copy ``e`` with ``s + e``.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, scenario: Any, n_copies: int, action_mode: str = "velocity",
                 action_hold: int = 1, time_feature: bool = True, poi_order: str = "env",
                 overrides: Mapping[str, Any] | None = None) -> None:
        if isinstance(n_copies, bool) or not isinstance(n_copies, (int, np.integer)) \
                or n_copies < 1:
            raise ValueError(f"n_copies: must be an integer >= 1, got {n_copies!r}")
        inner = heatmon_env.vector_env(scenario, int(n_copies), action_mode=action_mode,
                                       **dict(overrides or {}))
        self.venv = NormalizedActionVecEnv(inner, action_hold=action_hold,
                                           time_feature=time_feature, poi_order=poi_order)
        self.batch = self.venv.batch
        self.n_copies, self.n_agents = self.batch.n_copies, self.batch.n_agents
        self.num_envs = self.batch.num_slots
        self.single_observation_space = self.batch.observation_space
        self.single_action_space = self.venv.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._pending: np.ndarray | None = None  # reset observations of the next step
        self._zeros = np.zeros(self.num_envs, np.float32)
        self._false = np.zeros(self.num_envs, bool)
        #: slot decisions received, and those with an entry outside [-1, 1] (then clipped)
        self.slot_steps = 0
        self.actions_outside = 0

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every copy (copy ``e`` seeded ``seed + e``; of a list of seeds, the first)."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self.venv.seed(int(seed))
        self._pending = None
        return self.venv.reset(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        """One decision of every slot (``action_hold`` control periods of every copy)."""
        if self._pending is not None:  # NEXT_STEP autoreset: the new episodes' first obs
            obs, self._pending = self._pending, None
            return obs, self._zeros.copy(), self._false.copy(), self._false.copy(), {}
        a = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        self.slot_steps += self.num_envs
        self.actions_outside += int(np.count_nonzero((np.abs(a) > 1.0).any(axis=1)))
        self.venv.step_async(a)
        obs, rew, done, infos = self.venv.step_wait()
        if done.any():
            if not done.all():  # cannot happen: the copies share one clock
                raise RuntimeError("HeatmonVectorEnv: the copies' episodes ended in different"
                                   " periods")
            self._pending = obs
            obs = np.stack([info["terminal_observation"] for info in infos])
        return obs, rew.astype(np.float32), self._false.copy(), done.astype(bool), {}

    def close_extras(self, **kwargs: Any) -> None:
        venv = getattr(self, "venv", None)  # None when the constructor refused its input
        if venv is not None:
            venv.close()


def _settings(env_config: Mapping[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(env_config) - set(ENV_KEYS) - {"num_envs"})
    if unknown:
        raise ValueError(f"env_config: unknown keys {unknown}; allowed: {list(ENV_KEYS)}")
    if "scenario" not in env_config:
        raise ValueError("env_config: give 'scenario' (a packaged name, a YAML path or a"
                         " mapping)")
    return {k: env_config[k] for k in ENV_KEYS if k in env_config}


class RLlibBatchedEnv(HeatmonVectorEnv):
    """:class:`HeatmonVectorEnv` built from RLlib's ``env_config``: the class RLlib is
    given (``config.environment(RLlibBatchedEnv, env_config=...)``).

    ``env_config`` holds the :data:`ENV_KEYS` and ``num_envs`` (RLlib sets it to
    ``num_envs_per_env_runner``), which must be a multiple of the scenario's number of
    agents N: ``B = num_envs / N`` copies.

    RLlib seeds env runner ``i`` with ``seed + i``; ``reset(seed=s)`` seeds copy ``e`` with
    ``s B + e``, so the runners' copies draw disjoint seeds.
    """

    def __init__(self, env_config: Mapping[str, Any]) -> None:
        kw = _settings(env_config)
        n_slots = env_config.get("num_envs", 0)
        n = len(load_scenario(kw["scenario"], **dict(kw.get("overrides") or {})).robots)
        if not isinstance(n_slots, (int, np.integer)) or n_slots < n or n_slots % n:
            raise ValueError(f"num_envs_per_env_runner: must be a multiple of the scenario's"
                             f" {n} agents (B copies x {n}), got {n_slots!r}")
        super().__init__(kw.pop("scenario"), int(n_slots) // n, **kw)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        return super().reset(seed=None if seed is None else int(seed) * self.n_copies,
                             options=options)


def make_vector_env(env_config: Mapping[str, Any]) -> RLlibBatchedEnv:
    """An env creator for ``ray.tune.registry.register_env``: :class:`RLlibBatchedEnv`."""
    return RLlibBatchedEnv(env_config)


def pettingzoo_env(env_config: Mapping[str, Any]) -> Any:
    """RLlib's ``ParallelPettingZooEnv`` over ``heatmon_v0.parallel_env`` (one copy)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    kw = _settings(env_config)
    for key in ("action_hold", "time_feature", "poi_order"):
        if key in kw:
            raise ValueError(f"env_config: {key!r} is a setting of the batched env only")
    env = heatmon_env.heatmon_v0.parallel_env(kw["scenario"],
                                              action_mode=kw.get("action_mode", "velocity"),
                                              **dict(kw.get("overrides") or {}))
    return ParallelPettingZooEnv(env)
