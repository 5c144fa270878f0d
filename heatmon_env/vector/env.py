"""The batched environment: B copies of one scenario, one slot per agent per copy.

:class:`BatchHeatMonitoringEnv` is, per copy, :class:`heatmon_env.parallel.HeatMonitoringEnv`
(same spaces, observations, rewards, truncation), with arrays in place of dicts: slot
``e N + j`` is agent ``j`` of copy ``e``. It needs no RL library; :mod:`.sb3` adapts it to
stable-baselines3's ``VecEnv``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from .. import bezier
from ..observation import clip_to_box
from ..parallel import Config, HeatMonitoringEnv
from .batch import BatchWorld

__all__ = ["BatchHeatMonitoringEnv"]

log = logging.getLogger(__name__)

F = NDArray[np.float64]


class BatchHeatMonitoringEnv:
    """B copies of the PettingZoo env advanced together (module docstring).

    Parameters
    ----------
    config : str, Path, mapping or Scenario
        As for :func:`heatmon_env.parallel_env`.
    n_copies : int
        B.
    action_mode : {"bezier", "velocity"}
        The PettingZoo env's; every agent must have the same action space.
    overrides : mapping, optional
    backend : {"auto", "compiled", "numpy"}
        How :class:`BatchWorld` runs the batch (``"auto"``: compiled to C when a compiler
        is available, else numpy; the same results).
    threads : int
        Threads of the compiled backend.
    vector_math : bool
        The compiled kernel's vector math functions (fast; the heats within ~1e-13 of the
        PettingZoo env's); False: bit for bit the PettingZoo env's trajectories
        (:class:`BatchWorld`).
    **field_overrides
        Scenario fields to replace, as for :func:`heatmon_env.parallel_env`.

    Notes
    -----
    ``seed(s)`` then ``reset()`` seeds copy ``e`` with ``s + e`` (its POIs and heats are
    drawn as ``HeatMonitoringEnv.reset(seed=s + e)`` draws them); a copy whose episode is
    truncated resets itself at once, continuing its own generator (as ``reset()`` without
    a seed does). Only the ground-station heat map over the ideal network is supported
    (the paper's setting): other ``communication`` settings are refused, and so are
    scenarios with POI ``events``.
    """

    def __init__(self, config: Config, n_copies: int, action_mode: str = "bezier",
                 overrides: Mapping[str, Any] | None = None, *, backend: str = "auto",
                 threads: int = 1, vector_math: bool = True, **field_overrides: Any) -> None:
        self.template = HeatMonitoringEnv(config, action_mode=action_mode, overrides=overrides,
                                          **field_overrides)
        pz = self.template
        if pz.scenario.events is not None:
            raise ValueError("events: the batched env does not support POIs that come and go;"
                             " use heatmon_env.parallel_env")
        if getattr(pz.scenario, "noise", None) is not None:
            raise ValueError("noise: the batched env does not model measurement noise; use"
                             " heatmon_env.parallel_env")
        if pz._comms.active:
            raise ValueError("communication: the batched env supports the ground-station heat"
                             " map over the ideal network only")
        self.scenario = pz.scenario
        self.action_mode = action_mode
        agents = pz.possible_agents
        self.observation_space = pz.observation_space(agents[0])
        self.action_space = pz.action_space(agents[0])
        for ag in agents[1:]:
            if pz.action_space(ag) != self.action_space:
                raise ValueError(f"action_mode {action_mode!r}: the agents' action spaces"
                                 " differ; one set of parameters needs one space")
        self.world = BatchWorld(self.scenario, n_copies, backend, threads,
                                vector_math=vector_math)
        self.n_copies, self.n_agents = self.world.B, self.world.n
        self.num_slots = self.n_copies * self.n_agents
        self._plus, self._minus = pz._obs_plus, pz._obs_minus
        self._obs_lo, self._obs_hi = pz._obs_lo, pz._obs_hi
        self._b_lo, self._b_hi = pz._bezier_bounds
        self._v_lo = np.array([pz.action_space(a).low for a in agents])  # (N, 3) velocity mode
        self._v_hi = np.array([pz.action_space(a).high for a in agents])
        self._seed: int | None = None
        self._rngs: list[np.random.Generator] | None = None
        self._seeder = np.random.default_rng()  # seeds for seed(None): never the global RNG
        #: this period's (B,) smallest distance and violations per measured kind
        self.last_min_distance: dict[str, F] = {}
        self.last_violations: dict[str, NDArray[np.int64]] = {}
        #: this period's (B,) integral of xi^T H xi (the reward before scaling, float64)
        self.last_cost = np.zeros(self.n_copies)
        #: per slot, this episode's observations with an entry clipped to the Box
        self.observation_clips = np.zeros(self.num_slots, np.int64)

    # ------------------------------------------------------------------ API
    def seed(self, seed: int | None = None) -> list[int]:
        """Seeds of the next :meth:`reset`: copy ``e`` gets ``seed + e``."""
        if seed is None:
            seed = int(self._seeder.integers(0, 2**31 - 1))
        self._seed = int(seed)
        return [self._seed + e for e in range(self.n_copies)]

    def reset(self) -> NDArray[np.float32]:
        """Reset every copy; observations (B N, obs_dim)."""
        if self._seed is not None or self._rngs is None:
            s = self._seed
            self._rngs = [gymnasium.utils.seeding.np_random(None if s is None else s + e)[0]
                          for e in range(self.n_copies)]
            self._seed = None
        self.world.reset(np.arange(self.n_copies), self._rngs)
        self.observation_clips[:] = 0
        obs, clipped = self._observe()
        self.observation_clips += clipped
        return obs

    def step(self, actions: NDArray) -> tuple[NDArray[np.float32], NDArray[np.float32],
                                             NDArray[np.bool_], list[dict[str, Any]]]:
        """One control period of every copy.

        Parameters
        ----------
        actions : array_like, shape (B N, k)
            Slot ``e N + j``: agent ``j`` of copy ``e``, in the env's action space (finite
            values outside are clipped, as the PettingZoo env clips them).

        Returns
        -------
        obs : ndarray, shape (B N, obs_dim)
            After a copy's last period: its reset observation (the final one is in
            ``infos[slot]["terminal_observation"]``).
        rewards : ndarray, shape (B N,)
            ``-reward_scale * integral of xi^T H xi`` of the copy's period, every agent.
        dones : ndarray of bool, shape (B N,)
            Truncation (there is no termination).
        infos : list of dict
            Per slot; at a copy's end ``terminal_observation``, ``TimeLimit.truncated``,
            ``observation_clips`` (its episode's observations with a clipped entry, as the
            PettingZoo env counts them) and ``safety`` (its episode's ``min_distance`` and
            ``violations`` per kind, as in ``infos[agent]["safety"]["totals"]`` of the
            PettingZoo env); in a period with a
            violation of the safe set ``safety`` holds the period's.
        """
        w = self.world
        cp = self._control_points(np.asarray(actions))
        res = w.step(cp)
        self.last_min_distance, self.last_violations = res["min_distance"], res["violations"]
        self.last_cost = res["cost"]
        rew = (-self.scenario.reward_scale * res["cost"]).astype(np.float32)
        rewards = np.repeat(rew, self.n_agents)
        done_c = w.steps >= self.scenario.n_steps
        obs, clipped = self._observe()
        self.observation_clips += clipped
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_slots)]
        bad = np.zeros(self.n_copies, bool)
        for kd, nv in res["violations"].items():
            bad |= nv > 0
        for e in np.flatnonzero(bad & ~done_c):
            period = {"min_distance": {kd: float(d[e]) for kd, d in res["min_distance"].items()},
                      "violations": {kd: int(c[e]) for kd, c in res["violations"].items()}}
            for j in range(self.n_agents):
                infos[e * self.n_agents + j]["safety"] = period
        done = np.flatnonzero(done_c)
        if done.size:
            for e in done:
                totals = {"min_distance": {kd: float(d[e]) for kd, d in w.min_distance.items()},
                          "violations": {kd: int(c[e]) for kd, c in w.violations.items()},
                          "interventions": w.interventions[e].copy(),
                          "qp_failures": int(w.qp_failures[e])}
                for j in range(self.n_agents):
                    s = e * self.n_agents + j
                    infos[s].update({"terminal_observation": obs[s].copy(),
                                     "TimeLimit.truncated": True, "safety": totals,
                                     "observation_clips": int(self.observation_clips[s])})
            w.reset(done, self._rngs)
            obs, clipped = self._observe()
            slots = (done[:, None] * self.n_agents + np.arange(self.n_agents)).ravel()
            self.observation_clips[slots] = clipped[slots]  # the new episodes' first
        return obs, rewards, np.repeat(done_c, self.n_agents), infos

    # ------------------------------------------------------------------ views
    def _control_points(self, actions: NDArray) -> F:
        """Every robot's new curve (B, N, 4, 3) from the slots' actions."""
        B, n = self.n_copies, self.n_agents
        k = 12 if self.action_mode == "bezier" else 3
        if actions.shape not in ((B * n, k), (B * n, 4, 3)) or actions.dtype.kind not in "iuf":
            raise ValueError(f"actions: expected a numeric array of shape {(B * n, k)},"
                             f" got {actions.dtype} {actions.shape}")
        a = actions.reshape(B, n, k).astype(float)
        if not np.isfinite(a).all():
            slot = int(np.flatnonzero(~np.isfinite(a).reshape(B * n, k).all(axis=1))[0])
            raise ValueError(f"actions[{slot}] (copy {slot // n}, agent {slot % n}): not finite")
        if self.action_mode == "bezier":
            return np.minimum(np.maximum(a, self._b_lo), self._b_hi).reshape(B, n, 4, 3)
        a = np.clip(a, self._v_lo, self._v_hi)
        return bezier.constant_velocity(self.world.p, a, self.world.horizon)

    def observe(self) -> NDArray[np.float32]:
        """Every slot's observation, the PettingZoo env's layout, (B N, obs_dim)."""
        return self._observe()[0]

    def _observe(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """:meth:`observe`, and per slot whether an entry was clipped to the Box."""
        w, sc = self.world, self.scenario
        B = self.n_copies
        tfrac = np.minimum(w.steps * sc.control_dt / sc.duration, 1.0)
        src = np.concatenate([w.p.reshape(B, -1), w.v.reshape(B, -1), np.cos(w.theta),
                              np.sin(w.theta), tfrac[:, None], w.poi_xy.reshape(B, -1), w.xi,
                              w.control_points.reshape(B, -1), np.zeros((B, 1))], axis=1)
        obs = (src[:, self._plus] - src[:, self._minus]).astype(np.float32)
        obs = obs.reshape(B * self.n_agents, -1)
        return obs, clip_to_box(obs, self._obs_lo, self._obs_hi)
