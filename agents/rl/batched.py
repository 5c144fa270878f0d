"""Training on the batched env (:mod:`heatmon_env.vector`): no SuperSuit, no worker processes.

``heatmon_env.vector_env`` (B copies, slot ``e N + j`` = agent ``j`` of copy ``e``) ->
:class:`NormalizedActionVecEnv` (actions in ``[-1, 1]^k`` read by each slot's
:class:`~agents.rl.action_map.ActionMap`, optionally held for several control periods) ->
``VecMonitor``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

import heatmon_env
from heatmon_env import bezier
from heatmon_env.scenario import Scenario

from .action_map import ACTION_MODES, ActionMap
from .observation import POI_ORDERS, learner_view

__all__ = ["NormalizedActionVecEnv", "make_batched_vec_env"]


class NormalizedActionVecEnv(VecEnvWrapper):
    """Normalised actions for the batched env, and an optional decision period.

    Every slot's action ``a`` in ``[-1, 1]^k`` is read as :class:`ActionMap` reads it
    (velocity: ``a * v_lim``; Bezier: ``c_0 = p``, ``c_1 = p + (T_f/3) v``, ``c_2, c_3``
    offsets bounded by ``v_lim T_f``), vectorised over the slots, with each agent's limits.

    Parameters
    ----------
    venv : heatmon_env.vector.sb3.HeatMonitoringVecEnv
    action_hold : int
        Control periods per decision: the action is applied (re-read from the current
        state) for ``action_hold`` periods and the rewards are summed. The episode length
        must be a multiple of it, so every copy's episode ends on a decision.
    time_feature : bool
        Keep the observation's ``t / T`` entry; False sets it to 0 in every observation the
        learner sees (:func:`agents.rl.observation.drop_time_feature`), the env's layout
        unchanged.
    poi_order : {"env", "heat"}
        ``"heat"`` puts the POI blocks of every observation the learner sees in decreasing
        order of heat (:func:`agents.rl.observation.sort_pois_by_heat`).
    """

    def __init__(self, venv: VecEnv, action_hold: int = 1, time_feature: bool = True,
                 poi_order: str = "env") -> None:
        batch = venv.batch
        mode = batch.action_mode
        if mode not in ACTION_MODES:
            raise ValueError(f"action_mode: must be one of {ACTION_MODES}, got {mode!r}")
        self.batch = batch
        self.action_hold = int(action_hold)
        self.time_feature = bool(time_feature)
        if poi_order not in POI_ORDERS:
            raise ValueError(f"poi_order: must be one of {POI_ORDERS}, got {poi_order!r}")
        self.poi_order = poi_order
        n_steps = batch.scenario.n_steps
        if self.action_hold < 1 or n_steps % self.action_hold:
            raise ValueError(f"action_hold: must be >= 1 and divide the episode's {n_steps}"
                             f" control periods, got {action_hold}")
        pz = batch.template
        self.action_maps = {ag: ActionMap.from_env(pz, ag) for ag in pz.possible_agents}
        self._v_lim = np.array([m.v_lim for m in self.action_maps.values()])  # (N, 3)
        self.horizon = batch.world.horizon
        k = 3 if mode == "velocity" else 6
        super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, (k,), np.float32))
        self._actions: np.ndarray | None = None

    def env_actions(self, actions: np.ndarray) -> np.ndarray:
        """The batched env's actions (B N, 3 or 12) from normalised ones (B N, k)."""
        b = self.batch
        B, n = b.n_copies, b.n_agents
        a = np.clip(np.asarray(actions, dtype=float).reshape(B, n, -1), -1.0, 1.0)
        if b.action_mode == "velocity":
            return (a * self._v_lim).astype(np.float32).reshape(B * n, 3)
        p, v = b.world.p, b.world.v
        reach = self._v_lim * self.horizon
        fixed = bezier.continuity_points(p, v, self.horizon)  # (18)-(19), (B, N, 2, 3)
        cp = np.concatenate([fixed, (p + a[..., :3] * reach)[:, :, None],
                             (p + a[..., 3:] * reach)[:, :, None]], axis=2)
        return cp.astype(np.float32).reshape(B * n, 12)

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return learner_view(obs, time_feature=self.time_feature, poi_order=self.poi_order,
                            n_pois=self.batch.world.m)

    def reset(self) -> np.ndarray:
        return self._obs(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        total = np.zeros(self.num_envs, np.float32)
        for _ in range(self.action_hold):
            obs, rew, done, infos = self.venv.step(self.env_actions(self._actions))
            total += rew
            if done.any():  # every copy ends on a decision (n_steps % action_hold == 0)
                break
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self._obs(info["terminal_observation"])
        return self._obs(obs), total, done, infos


def make_batched_vec_env(config: str | Path | dict | Scenario, n_copies: int,
                         action_mode: str = "velocity", action_hold: int = 1,
                         monitor: bool = True, time_feature: bool = True,
                         poi_order: str = "env", **overrides: Any) -> VecEnv:
    """The SB3 vector env of a shared-parameter policy on the batched env.

    Slot ``e N + j`` is agent ``j`` of copy ``e``; ``venv.seed(s)`` before ``reset()``
    seeds copy ``e`` with ``s + e``.
    """
    venv: VecEnv = NormalizedActionVecEnv(
        heatmon_env.vector_env(config, int(n_copies), action_mode=action_mode, **overrides),
        action_hold=action_hold, time_feature=time_feature, poi_order=poi_order)
    if monitor:
        venv = VecMonitor(venv)
    return venv
