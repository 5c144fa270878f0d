"""Reinforcement-learning plumbing: normalised actions, a Gymnasium view, SB3 vector envs.

Three pieces, each defined once and shared by training (:mod:`agents.rl.train`) and the
deployed controller (:mod:`agents.learned`):

* :class:`ActionMap` — the map from a normalised action in ``[-1, 1]^k`` to the env's
  action of one agent (a velocity command, or a Bezier reference whose free control
  points are offsets bounded by what the robot can reach in ``T_f``).
* :class:`NormalizedActionParallelEnv` — the PettingZoo parallel env with every agent's
  action space replaced by ``Box(-1, 1, (k,))`` through :class:`ActionMap`. It pickles as
  its constructor arguments (the env holds OSQP solvers, which do not pickle), so SuperSuit
  can copy it into worker processes.
* :func:`make_vec_env` — the PettingZoo -> SuperSuit -> stable-baselines3 pipeline of a
  shared-parameter policy: each (env copy, agent) pair is one slot of the vector env.
  :class:`SuperSuitVecEnv` is the single place where SuperSuit's vector env is adapted to
  SB3 (seeding through ``reset(seed=...)``, time-limit truncation flags).
* :class:`SingleAgentEnv` — a ``gymnasium.Env`` giving one agent's view, the other agents
  driven by a given :class:`agents.base.TeamPolicy` or holding their references; it
  passes gymnasium's and SB3's ``check_env``.

Rewards pass through every layer unchanged (SuperSuit stores them as float32).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from heatmon_env.parallel import HeatMonitoringEnv
from heatmon_env.scenario import Scenario, load_scenario

from .action_map import ACTION_MODES, ActionMap

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.vec_env import VecEnv

    from agents.base import TeamPolicy

__all__ = [
    "ACTION_MODES",
    "ActionMap",
    "NormalizedActionParallelEnv",
    "SingleAgentEnv",
    "SuperSuitVecEnv",
    "make_vec_env",
]

F = NDArray[np.float64]


def _rebuild(kwargs: dict[str, Any]) -> NormalizedActionParallelEnv:
    return NormalizedActionParallelEnv(**kwargs)


class NormalizedActionParallelEnv(BaseParallelWrapper):
    """The parallel env with normalised ``Box(-1, 1, (k,))`` actions (see :class:`ActionMap`).

    Observations, rewards, terminations and truncations are the env's, unchanged.

    Parameters
    ----------
    config : str, Path, dict or Scenario
        The scenario.
    action_mode : {"velocity", "bezier"}
        The env action mode the normalised actions are mapped to.
    render_mode : {None, "rgb_array", "human"}
    lean_infos : bool
        Keep only ``t`` and ``cost`` in the infos (cheaper to send between processes).
    **overrides
        Scenario overrides (``duration=30``).
    """

    def __init__(self, config: str | Path | dict | Scenario, action_mode: str = "velocity",
                 render_mode: str | None = None, lean_infos: bool = False,
                 **overrides: Any) -> None:
        scenario = load_scenario(config, **overrides)
        # lean: t and cost only, taken from the structured view without building the arrays
        super().__init__(HeatMonitoringEnv(
            scenario, render_mode=render_mode, action_mode=action_mode,
            info_mode="structured" if lean_infos else "arrays"))
        self._kwargs = {"config": scenario, "action_mode": action_mode,
                        "render_mode": render_mode, "lean_infos": lean_infos}
        self.render_mode = render_mode  # SuperSuit and SB3 read it
        self.metadata = self.env.metadata
        self.possible_agents = list(self.env.possible_agents)
        self.lean_infos = lean_infos
        self.action_maps = {ag: ActionMap.from_env(self.env, ag) for ag in self.possible_agents}
        self._index = {ag: j for j, ag in enumerate(self.possible_agents)}

    def __reduce__(self):
        return (_rebuild, (self._kwargs,))

    @property
    def agents(self) -> list[str]:  # type: ignore[override]
        return self.env.agents

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_maps[agent].space

    def map_actions(self, actions: dict[str, Any]) -> dict[str, NDArray[np.float32]]:
        """Env actions for the normalised ``actions`` from the current team state."""
        team = self.env.world.team
        return {ag: self.action_maps[ag](a, team.p[self._index[ag]], team.v[self._index[ag]])
                for ag, a in actions.items()}

    def _lean(self, infos: dict) -> dict:
        if not self.lean_infos:
            return infos
        return {ag: {"t": inf["t"], "cost": inf["cost"]} for ag, inf in infos.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._lean(infos)

    def step(self, actions: dict[str, Any]):
        obs, rew, term, trunc, infos = self.env.step(self.map_actions(actions))
        return obs, rew, term, trunc, self._lean(infos)


class SingleAgentEnv(gymnasium.Env):
    """One agent's view of the heat-monitoring env as a ``gymnasium.Env``.

    ## Model
    :class:`heatmon_env.parallel.HeatMonitoringEnv`; the controlled ``agent`` acts through
    :class:`ActionMap`, every other agent is driven by ``others`` (a
    :class:`agents.base.TeamPolicy` in the same env action mode) or, when ``others`` is
    None, holds its last reference (the env's rule for an agent giving no action).

    ## Spaces
    Observation: the agent's observation (bounded float32 ``Box``). Action:
    ``Box(-1, 1, (3,))`` (velocity) or ``Box(-1, 1, (6,))`` (Bezier offsets).

    ## Reward
    The env's shared reward for the agent, as a Python float, unchanged.

    ## Episode end
    ``terminated`` is always False; ``truncated`` at the scenario's duration.

    ## Arguments
    config : str, Path, dict or Scenario
    agent : str, optional
        The controlled agent (default: the first).
    others : TeamPolicy, optional
        Controller of the other agents (its ``action_mode`` must equal ``action_mode``).
    action_mode : {"velocity", "bezier"}
    render_mode : {None, "rgb_array", "human"}
    **overrides
        Scenario overrides.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, config: str | Path | dict | Scenario, agent: str | None = None,
                 others: TeamPolicy | None = None, action_mode: str = "velocity",
                 render_mode: str | None = None, **overrides: Any) -> None:
        self.par_env = NormalizedActionParallelEnv(config, action_mode=action_mode,
                                                   render_mode=render_mode, **overrides)
        names = self.par_env.possible_agents
        self.agent = names[0] if agent is None else agent
        if self.agent not in names:
            raise ValueError(f"agent: must be one of {names}, got {agent!r}")
        if others is not None and others.action_mode != action_mode:
            raise ValueError(f"others: policies act in {others.action_mode!r} mode, the env in"
                             f" {action_mode!r}")
        self.others = others
        self.render_mode = render_mode
        self.observation_space = self.par_env.observation_space(self.agent)
        self.action_space = self.par_env.action_space(self.agent)
        self._obs: dict = {}
        self._infos: dict = {}

    @property
    def env(self) -> HeatMonitoringEnv:
        """The underlying parallel env."""
        return self.par_env.env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._obs, self._infos = self.par_env.reset(seed=seed, options=options)
        if self.others is not None:
            self.others.reset(self.env, seed=seed)
        # a copy: the env may hand the same read-only arrays to every call (gymnasium's
        # checker requires new info data per call)
        return self._obs[self.agent], copy.deepcopy(self._infos[self.agent])

    def step(self, action: Any):
        env_actions = self.par_env.map_actions({self.agent: action})
        if self.others is not None:
            oth = [a for a in self.env.agents if a != self.agent]
            env_actions.update(self.others.act({a: self._obs[a] for a in oth},
                                               {a: self._infos[a] for a in oth}))
        self._obs, rew, term, trunc, self._infos = self.env.step(env_actions)
        a = self.agent
        return (self._obs[a], float(rew[a]), bool(term[a]), bool(trunc[a]),
                copy.deepcopy(self._infos[a]))

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()


def _sb3_vec_env_base():
    from stable_baselines3.common.vec_env import VecEnv

    return VecEnv


class SuperSuitVecEnv(_sb3_vec_env_base()):
    """stable-baselines3 ``VecEnv`` over SuperSuit's concatenated gymnasium vector env.

    The one adapter between SuperSuit and SB3, replacing SuperSuit's own SB3 wrapper:

    * ``seed(s)`` records ``s`` and the next ``reset()`` passes it as ``reset(seed=s)``
      (SuperSuit gives env copy ``i`` the seed ``s + i``; SB3's ``seed()`` call on the
      concatenated env would fail otherwise);
    * a slot whose episode ends by truncation gets ``info["TimeLimit.truncated"] = True``
      so SB3 bootstraps its value instead of treating it as terminal;
    * ``render_mode`` is read from the env (SuperSuit needs it set).

    Parameters
    ----------
    venv : gymnasium.vector.VectorEnv
        The output of ``supersuit.concat_vec_envs_v1(..., base_class="gymnasium")``.
    seed : int, optional
        Seeds the generator that draws a seed when ``seed()`` is called without one
        (the global NumPy generator is never used); None: fresh entropy.
    """

    def __init__(self, venv: Any, seed: int | None = None) -> None:
        self.venv = venv
        self._next_seed: int | None = None
        self._rng = np.random.default_rng(seed)
        super().__init__(venv.num_envs, venv.observation_space, venv.action_space)

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seeds of the env copies for the next ``reset()``: ``seed + i`` for copy ``i``."""
        if seed is None:  # room for the + i of every copy below the uint32 limit
            seed = int(self._rng.integers(0, np.iinfo(np.uint32).max - 1_000_000))
        self._next_seed = int(seed)
        return [self._next_seed + i for i in range(self.num_envs)]

    def reset(self):
        seed, self._next_seed = self._next_seed, None
        obs, infos = self.venv.reset(seed=seed)
        self.reset_infos = list(infos)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rews, terms, truncs, infos = self.venv.step_wait()
        dones = np.logical_or(terms, truncs)
        infos = list(infos)
        for i in np.flatnonzero(dones):
            infos[i] = dict(infos[i])
            infos[i]["TimeLimit.truncated"] = bool(truncs[i] and not terms[i])
        return obs, np.asarray(rews, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [self.venv.render_mode] * self.num_envs
        raise AttributeError(f"{attr_name!r} is not available through SuperSuit's vector env")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"{attr_name!r} cannot be set through SuperSuit's vector env")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise AttributeError(f"{method_name!r} cannot be called through SuperSuit's vector env")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs

    def render(self, mode: str | None = None):
        return self.venv.render()


def make_vec_env(config: str | Path | dict | Scenario, n_envs: int = 1,
                 action_mode: str = "velocity", subprocess: bool = False,
                 monitor: bool = True, **overrides: Any) -> VecEnv:
    """The SB3 vector env of a shared-parameter policy over all agents.

    PettingZoo env -> :class:`NormalizedActionParallelEnv` (actions in ``[-1, 1]``) ->
    ``supersuit.pettingzoo_env_to_vec_env_v1`` (one slot per agent) ->
    ``supersuit.concat_vec_envs_v1`` (``n_envs`` copies) -> :class:`SuperSuitVecEnv` ->
    ``VecMonitor`` (episode returns of the env's reward). Slot ``e * N + j`` is agent ``j``
    of copy ``e``; seed it with ``venv.seed(s)`` before ``reset()`` (copy ``e`` gets
    ``s + e``).

    Parameters
    ----------
    config : str, Path, dict or Scenario
    n_envs : int
        Env copies (``>= 1``).
    action_mode : {"velocity", "bezier"}
    subprocess : bool
        One worker process per copy (else all in this process).
    monitor : bool
        Wrap in ``VecMonitor``.
    **overrides
        Scenario overrides.
    """
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor

    if int(n_envs) < 1:
        raise ValueError(f"n_envs: must be >= 1, got {n_envs}")
    par = NormalizedActionParallelEnv(config, action_mode=action_mode, lean_infos=True,
                                      **overrides)
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    # num_cpus = n_envs: one copy per worker, so the per-worker seeds s + i never collide
    vec = ss.concat_vec_envs_v1(vec, int(n_envs), num_cpus=int(n_envs) if subprocess else 0,
                                base_class="gymnasium")
    venv: VecEnv = SuperSuitVecEnv(vec)
    if monitor:
        venv = VecMonitor(venv)
    return venv
