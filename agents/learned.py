"""A policy trained by ``heatmon train``, deployed as a :class:`agents.base.Policy`.

Model folders and code: stable-baselines3 stores parts of a model (its spaces, schedules,
policy class) as cloudpickle inside ``model.zip``, and ``VecNormalize`` saves its statistics
as a pickle (``vecnormalize.pkl``); unpickling runs whatever code the file holds. By
default :class:`LearnedPolicy` unpickles nothing: it rebuilds those parts from
``train_config.json`` (plain JSON), loads the network weights with torch's
``weights_only`` loader, and reads the observation statistics from
``obs_normalization.npz`` (``allow_pickle=False``). A folder that needs unpickling (an
unknown serialized entry, or only ``vecnormalize.pkl``) is refused unless ``trust=True``
(``--policy-arg trust=true`` on the command line): pass it only for folders you made or
trust as you would trust code.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env.info import AgentInfo

from .base import Policy, register_policy
from .rl.action_map import ActionMap
from .rl.obs_normalization import OBS_NORMALIZATION, ObsNormalization
from .rl.observation import learner_view

__all__ = ["LearnedPolicy", "UntrustedModelError"]


class UntrustedModelError(ValueError):
    """Loading this model folder would run code from it (a pickle) and it was not trusted."""


def _safe_objects(model_path: Path, train_config: dict[str, Any]) -> dict[str, Any]:
    """Replacements for every cloudpickled entry of an SB3 ``model.zip``, from plain JSON.

    Raises
    ------
    UntrustedModelError
        An entry this function cannot rebuild (it would have to be unpickled).
    """
    import gymnasium
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    with zipfile.ZipFile(model_path) as z:
        data = json.loads(z.read("data"))
    serialized = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    k = {"velocity": 3, "bezier": 6}[train_config["action_mode"]]
    shape = tuple(train_config["observation_shape"])

    def constant(_progress: float) -> float:  # schedules are unused at inference
        return 0.0

    known: dict[str, Any] = {
        "policy_class": {"ppo": ActorCriticPolicy, "sac": SACPolicy}[train_config["algo"]],
        "observation_space": gymnasium.spaces.Box(-np.inf, np.inf, shape, np.float32),
        "action_space": gymnasium.spaces.Box(-1.0, 1.0, (k,), np.float32),
        "lr_schedule": constant, "clip_range": constant, "clip_range_vf": None,
        "_last_obs": None, "_last_episode_starts": None, "_last_original_obs": None,
        "ep_info_buffer": None, "ep_success_buffer": None, "rollout_buffer_class": None,
        "replay_buffer_class": None, "target_entropy": None,
    }
    unknown = sorted(serialized - set(known))
    if unknown:
        raise UntrustedModelError(
            f"path: {model_path} holds pickled entries {unknown} that load only by running"
            " code; pass trust=True (--policy-arg trust=true) if you trust this folder")
    return {key: known[key] for key in serialized}


def _resolve(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    if p.is_dir():
        d, model = p, p / "model.zip"
    elif p.suffix == ".zip":
        d, model = p.parent, p
    else:
        d, model = p.parent, p.with_suffix(".zip")
    if not model.is_file():
        raise FileNotFoundError(f"path: no trained model at {model} (give a directory holding"
                                " model.zip, or the model.zip itself)")
    return d, model


@register_policy("learned")
class LearnedPolicy(Policy):
    """A shared-parameter SB3 policy (PPO or SAC) trained by :func:`agents.rl.train.train`.

    ## Model
    A multilayer perceptron ``pi(o)`` trained on the env's reward; one set of parameters
    for every agent.

    ## Actions
    Input: the agent's env observation, normalised with the training run's
    ``VecNormalize`` statistics (``vecnormalize.pkl``, frozen). Output: the deterministic
    action in ``[-1, 1]^k`` mapped to the env action by the same
    :class:`agents.rl.action_map.ActionMap` as in training; ``action_mode`` is the env action mode
    of the training run (``"velocity"`` or ``"bezier"``).

    ## Cost
    The discounted sum of the env's reward ``-reward_scale * int xi^T H xi dt`` (the
    stage cost of (7)), learned from experience; no model is used at run time.

    ## Episode handling
    An MLP, with one piece of state: a model trained with ``action_hold = K``
    (``train_config.json``) decides every K control periods, from the episode's first,
    and holds its normalised action in between, re-read from the current state, as in
    training. ``reset`` restarts that count, binds the env and the agent and checks that
    the env's observation size and action mode (``env.unwrapped.action_mode``) match the
    ones trained on.

    ## Arguments
    path : str or Path
        The training output directory, or its ``model.zip`` (``vecnormalize.pkl`` and
        ``train_config.json`` are read from the same directory); the ``PATH`` of the
        spec ``learned:PATH``.
    device : str
        Torch device (default ``"cpu"``).
    trust : bool
        Allow unpickling (runs code from the folder): needed only for folders with
        pickled entries the loader cannot rebuild, or with ``vecnormalize.pkl`` but no
        ``obs_normalization.npz`` (see the module docstring). Default False.
    """

    spec_argument = "path"  # make_policy("learned:PATH", ...)

    def __init__(self, path: str | Path, device: str = "cpu", trust: bool = False) -> None:
        from stable_baselines3 import PPO, SAC

        self.path, model_path = _resolve(path)
        cfg_path = self.path / "train_config.json"
        if not cfg_path.is_file():
            raise FileNotFoundError(f"path: {cfg_path} is missing (written by heatmon train)")
        self.train_config: dict[str, Any] = json.loads(cfg_path.read_text())
        algo = self.train_config["algo"]
        cls = {"ppo": PPO, "sac": SAC}.get(algo)
        if cls is None:
            raise ValueError(f"train_config.json: algo must be 'ppo' or 'sac', got {algo!r}")
        custom = None if trust else _safe_objects(model_path, self.train_config)
        self.model = cls.load(model_path, device=device, custom_objects=custom)
        self.action_mode = self.train_config["action_mode"]
        self._maps = {ag: ActionMap.from_dict(d)
                      for ag, d in self.train_config["action_maps"].items()}
        self._default_map = next(iter(self._maps.values()))
        self.obs_shape = tuple(self.train_config["observation_shape"])
        self.n_pois = int(self.train_config.get("n_pois", 0))  # for poi_order "heat"
        self._norm: ObsNormalization | None = None
        npz_path, vn_path = self.path / OBS_NORMALIZATION, self.path / "vecnormalize.pkl"
        if not self.train_config.get("norm_obs", True):
            pass  # trained on raw observations: no statistics to load
        elif npz_path.is_file():
            self._norm = ObsNormalization.load(npz_path)
        elif vn_path.is_file():
            if not trust:
                raise UntrustedModelError(
                    f"path: {vn_path} is a pickle (loading it runs code) and the folder has no"
                    f" {OBS_NORMALIZATION}; pass trust=True (--policy-arg trust=true) if you"
                    " trust this folder")
            with open(vn_path, "rb") as f:
                vn = pickle.load(f)  # noqa: S301 - trusted by the caller
            if vn.norm_obs:
                self._norm = ObsNormalization.from_vecnormalize(vn)
        self._map = self._default_map
        # decisions every action_hold control periods, as in training (the normalised
        # action held and re-read from the current state, agents.rl.batched)
        self.action_hold = int(self.train_config.get("action_hold", 1))
        self._held: NDArray[np.float32] | None = None
        self._calls = 0
        self.agent: str | None = None

    def reset(self, env: Any, agent: str, seed: int | None = None) -> None:
        super().reset(env, agent, seed)
        shape = env.observation_space(agent).shape
        if tuple(shape) != self.obs_shape:
            raise ValueError(f"observation: the env gives shape {tuple(shape)}, the model at"
                             f" {self.path} was trained on {self.obs_shape} (same number of"
                             " POIs and agents needed)")
        if env.unwrapped.action_mode != self.action_mode:
            raise ValueError(f"action_mode: the env is in {env.unwrapped.action_mode!r} mode,"
                             f" the model acts in {self.action_mode!r}")
        # the agent's own limits in this env (the map of the training scenario otherwise)
        self._map = ActionMap.from_env(env, agent)
        self._held, self._calls = None, 0

    def normalize(self, observation: Any) -> NDArray[np.float32]:
        """The observation as the network saw it in training (``t / T`` dropped and the
        POIs sorted if they were, then VecNormalize's statistics, frozen)."""
        cfg = self.train_config
        observation = learner_view(observation, time_feature=cfg.get("time_feature", True),
                                   poi_order=cfg.get("poi_order", "env"),
                                   n_pois=self.n_pois)
        if self._norm is None:
            return np.asarray(observation, dtype=np.float32)
        return self._norm(observation)

    def normalized_action(self, observation: Any) -> NDArray[np.float32]:
        """The deterministic network action in ``[-1, 1]^k``."""
        a, _ = self.model.predict(self.normalize(observation), deterministic=True)
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)

    def act(self, observation: np.ndarray, info: AgentInfo) -> np.ndarray:
        if self._held is None or self._calls % self.action_hold == 0:
            self._held = self.normalized_action(observation)
        self._calls += 1
        return self._map(self._held, info["position"], info["velocity"])
