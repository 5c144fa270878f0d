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
trust as you would trust code. ``trust`` is a real boolean (``"no"`` is refused, not
true), and a campaign design cannot set it (:mod:`heatmon.campaign.controllers`).

Crafted folders: ``train_config.json`` is validated by :class:`ModelConfig` (algorithm,
action mode, observation shape, action maps, ``action_hold >= 1``...), and a damaged
``model.zip``, a network that does not fit the shapes the file states, or observation
statistics of another shape are refused in one line naming the file.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from heatmon_env.info import AgentInfo

from .base import Policy, register_policy
from .rl.action_map import ActionMap
from .rl.obs_normalization import OBS_NORMALIZATION, ObsNormalization
from .rl.observation import POI_START, learner_view
from .rl.tokens import TokenLayout, env_shape, heat_view
from .validation import validate_options

__all__ = ["LearnedPolicy", "ModelConfig", "UntrustedModelError"]

#: network outputs per action mode (velocity: v; bezier: c_2, c_3 offsets)
ACTION_DIMS = {"velocity": 3, "bezier": 6}


class UntrustedModelError(ValueError):
    """Loading this model folder would run code from it (a pickle) and it was not trusted."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class ActionMapConfig(_Strict):
    """One agent's :class:`~agents.rl.action_map.ActionMap` as ``train_config.json`` holds it."""

    mode: Literal["velocity", "bezier"]
    v_lim: Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]
    horizon: float = Field(gt=0)


class SetLayoutConfig(_Strict):
    """The set layout of a set-network or family model (:class:`agents.rl.tokens.TokenLayout`)."""

    m_max: int = Field(ge=1)
    n_max: int = Field(ge=1)


class ModelConfig(_Strict):
    """The part of a model folder's ``train_config.json`` that loading reads, validated.

    The file holds more (the training settings under ``"train"``, the scenario, the
    measured throughput...), kept as written. ``set_layout`` marks a model of
    :mod:`agents.rl.family` (observations in a :class:`agents.rl.tokens.TokenLayout`;
    ``policy`` ``"set"``: the set network, ``"mlp"``: the sorted MLP on that layout, reading
    only the ``top_k`` hottest POI tokens when ``top_k`` is given).
    """

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)

    algo: Literal["ppo", "sac"]
    action_mode: Literal["velocity", "bezier"]
    observation_shape: Annotated[list[Annotated[int, Field(gt=POI_START)]],
                                 Field(min_length=1, max_length=1)]
    action_maps: dict[str, ActionMapConfig] = Field(min_length=1)
    norm_obs: bool = True
    action_hold: int = Field(default=1, ge=1)
    time_feature: bool = True
    poi_order: Literal["env", "heat", "set"] = "env"
    n_pois: int = Field(default=0, ge=0)
    policy: Literal["mlp", "set"] = "mlp"
    set_layout: SetLayoutConfig | None = None
    set_width: int | None = Field(default=None, ge=1)
    net_arch: list[Annotated[int, Field(ge=1)]] | None = None
    top_k: int | None = Field(default=None, ge=1)

    @model_validator(mode="after")
    def _consistent(self) -> ModelConfig:
        modes = {m.mode for m in self.action_maps.values()}
        if modes != {self.action_mode}:
            raise ValueError(f"action_maps: every map must be in action_mode"
                             f" {self.action_mode!r}, got {sorted(modes)}")
        if self.set_layout is not None or self.policy == "set":
            from .rl.tokens import TokenLayout

            if self.set_layout is None or (self.policy == "set") != (self.poi_order == "set"):
                raise ValueError("set_layout: a set model needs set_layout and poi_order"
                                 " 'set' (a sorted MLP on the layout: poi_order 'heat')")
            lay = self.set_layout
            if self.top_k is not None and (self.policy != "mlp" or self.top_k > lay.m_max):
                raise ValueError(f"top_k: needs policy 'mlp' and must be in [1, {lay.m_max}]"
                                 f" (set_layout.m_max), got {self.top_k}")
            size = TokenLayout(self.top_k or lay.m_max, lay.n_max).size
            if self.observation_shape != [size]:
                raise ValueError(f"observation_shape: must be [{size}] for set_layout"
                                 f" {self.set_layout.model_dump()}, got {self.observation_shape}")
            return self
        if self.top_k is not None:
            raise ValueError("top_k: needs set_layout (a family model's sorted MLP)")
        room = (self.observation_shape[0] - POI_START) // 3
        if self.poi_order == "heat" and not 1 <= self.n_pois <= room:
            raise ValueError(f"n_pois: must be in [1, {room}] with poi_order 'heat' for an"
                             f" observation of {self.observation_shape[0]} entries, got"
                             f" {self.n_pois}")
        return self


class _Arguments(_Strict):
    """The constructor's arguments: ``trust`` a real boolean (``"no"`` is not False)."""

    path: str | Path
    device: str = Field(pattern=r"^(cpu|cuda(:[0-9]+)?|mps)$")
    trust: bool = False


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def _read_train_config(path: Path) -> dict[str, Any]:
    """``train_config.json`` of a model folder, validated (:class:`ModelConfig`)."""
    if not path.is_file():
        raise FileNotFoundError(f"path: {path} is missing (written by heatmon train)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"path: {path} is not readable JSON ({_first_line(err)})") from None
    if not isinstance(data, dict):
        raise ValueError(f"path: {path} must hold a JSON object, got {type(data).__name__}")
    validate_options(ModelConfig, f"path: {path}", data)
    return data


def _load_normalization(path: Path, shape: tuple[int, ...]) -> ObsNormalization:
    """``obs_normalization.npz``, checked against the observation the model was trained on."""
    try:
        if not zipfile.is_zipfile(path):
            raise ValueError("not an .npz archive")
        norm = ObsNormalization.load(path)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise ValueError(f"path: {path} is not readable ({_first_line(err)})") from None
    mean, var = np.asarray(norm.mean), np.asarray(norm.var)
    if mean.shape != shape or var.shape != shape:
        raise ValueError(f"path: {path} holds statistics of shape {mean.shape}, the model"
                         f" observes {shape}")
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)
            and np.isfinite(norm.clip_obs) and norm.clip_obs > 0
            and np.isfinite(norm.epsilon) and norm.epsilon > 0):
        raise ValueError(f"path: {path}: mean and var must be finite (var >= 0), clip_obs and"
                         " epsilon finite and > 0")
    return norm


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

    try:
        with zipfile.ZipFile(model_path) as z:
            data = json.loads(z.read("data"))
        if not isinstance(data, dict):
            raise ValueError("its 'data' entry is not a JSON object")
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise ValueError(f"path: {model_path} is not a readable SB3 model"
                         f" ({_first_line(err)})") from None
    serialized = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    k = ACTION_DIMS[train_config["action_mode"]]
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
    if train_config.get("policy") == "set":  # the extractor's class, rebuilt from JSON
        from .rl.set_policy import set_policy_kwargs
        from .rl.tokens import TokenLayout

        lay = train_config["set_layout"]
        known["policy_kwargs"] = set_policy_kwargs(
            TokenLayout(lay["m_max"], lay["n_max"]), train_config.get("net_arch"),
            train_config.get("set_width") or 64)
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
    trust_arguments = ("trust",)  # never from a campaign design

    def __init__(self, path: str | Path, device: str = "cpu", trust: bool = False) -> None:
        from stable_baselines3 import PPO, SAC

        validate_options(_Arguments, "LearnedPolicy",
                         {"path": path, "device": device, "trust": trust})
        self.path, model_path = _resolve(path)
        self.train_config: dict[str, Any] = _read_train_config(self.path / "train_config.json")
        cfg = ModelConfig.model_validate(self.train_config)
        custom = None if trust else _safe_objects(model_path, self.train_config)
        cls = {"ppo": PPO, "sac": SAC}[cfg.algo]
        try:
            self.model = cls.load(model_path, device=device, custom_objects=custom)
        except Exception as err:  # noqa: BLE001 - a damaged or foreign file: say which
            raise ValueError(
                f"path: {model_path} does not load as the {cfg.algo} model train_config.json"
                f" describes (observation {tuple(cfg.observation_shape)}, action"
                f" ({ACTION_DIMS[cfg.action_mode]},)): {_first_line(err)}") from None
        self.action_mode = cfg.action_mode
        self.obs_shape = tuple(cfg.observation_shape)
        k = ACTION_DIMS[cfg.action_mode]
        spaces = (tuple(self.model.observation_space.shape or ()),
                  tuple(self.model.action_space.shape or ()))
        if spaces != (self.obs_shape, (k,)):  # a trusted load takes the pickled spaces
            raise ValueError(f"path: {model_path} observes {spaces[0]} and acts in {spaces[1]},"
                             f" train_config.json says {self.obs_shape} and ({k},)")
        self._maps = {ag: ActionMap(m.mode, m.v_lim, m.horizon)
                      for ag, m in cfg.action_maps.items()}
        self._default_map = next(iter(self._maps.values()))
        self.n_pois = cfg.n_pois  # for poi_order "heat"
        self._layout = None if cfg.set_layout is None else TokenLayout(
            cfg.set_layout.m_max, cfg.set_layout.n_max)
        self._env_shape: tuple[int, int, bool] | None = None  # (M, N, mask) of a set model
        self._norm: ObsNormalization | None = None
        npz_path, vn_path = self.path / OBS_NORMALIZATION, self.path / "vecnormalize.pkl"
        if not cfg.norm_obs:
            pass  # trained on raw observations: no statistics to load
        elif npz_path.is_file():
            self._norm = _load_normalization(npz_path, self.obs_shape)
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
        else:
            raise ValueError(f"path: {self.path} has neither {OBS_NORMALIZATION} nor"
                             " vecnormalize.pkl, and train_config.json says norm_obs")
        self._map = self._default_map
        # decisions every action_hold control periods, as in training (the normalised
        # action held and re-read from the current state, agents.rl.batched)
        self.action_hold = cfg.action_hold
        self._held: NDArray[np.float32] | None = None
        self._calls = 0
        self.agent: str | None = None

    def reset(self, env: Any, agent: str, seed: int | None = None) -> None:
        super().reset(env, agent, seed)
        shape = env.observation_space(agent).shape
        if self._layout is not None:  # any M and N the layout holds
            m, n = int(env.unwrapped.scenario.poi_slots), len(env.possible_agents)
            if m > self._layout.m_max or n > self._layout.n_max:
                raise ValueError(f"observation: the env has {m} POIs and {n} agents, the"
                                 f" model at {self.path} holds at most"
                                 f" {self._layout.m_max} and {self._layout.n_max}")
            self._env_shape = (m, n, env_shape(int(shape[0]), m, n))
        elif tuple(shape) != self.obs_shape:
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
        if self._layout is not None:
            if self._env_shape is None:
                raise ValueError("observation: call reset(env, agent) first (a set model"
                                 " reads M and N from the env)")
            m, n, mask = self._env_shape
            observation = self._layout.convert(observation, m, n, mask, time_feature=False)
            if cfg.get("poi_order") == "heat":
                observation = heat_view(observation, self._layout, cfg.get("top_k"))
            return observation if self._norm is None else self._norm(observation)
        observation = learner_view(observation, time_feature=cfg.get("time_feature", True),
                                   poi_order=cfg.get("poi_order", "env"),
                                   n_pois=self.n_pois)
        if self._norm is None:
            return np.asarray(observation, dtype=np.float32)
        return self._norm(observation)

    def batch_actions(self, observations: Any, n_pois: int, n_agents: int,
                      poi_mask: bool = False) -> NDArray[np.float32]:
        """Deterministic normalised actions ``(K, k)`` for env observations ``(K, D)`` of a
        scenario with ``n_pois`` POI slots and ``n_agents`` agents (a set or family model:
        any M and N its layout holds; e.g. for an evaluation on the batched env)."""
        if self._layout is None:
            raise ValueError(f"path: {self.path} is not a set or family model")
        self._env_shape = (int(n_pois), int(n_agents), bool(poi_mask))
        return self.normalized_action(observations)

    def normalized_action(self, observation: Any) -> NDArray[np.float32]:
        """The deterministic network action in ``[-1, 1]^k``."""
        a, _ = self.model.predict(self.normalize(observation), deterministic=True)
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)

    def act(self, observation: np.ndarray, info: AgentInfo) -> np.ndarray:
        if self._held is None or self._calls % self.action_hold == 0:
            self._held = self.normalized_action(observation)
        self._calls += 1
        return self._map(self._held, info["position"], info["velocity"])
