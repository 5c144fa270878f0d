"""The settings of one training run as one typed object (``heatmon train``).

:class:`TrainConfig` holds every setting of :func:`agents.rl.train.train`; the command's
flags and the presets (:mod:`agents.rl.presets`) fill it, and ``train_config.json`` in
the output folder holds its dump under ``"train"`` (with the scenario written out in
full, so the file alone rebuilds the run: ``heatmon train --from DIR/train_config.json``).
A value out of range is refused in one line naming the field and the range
(:func:`make_config`), NaN and inf included. ``family`` (:class:`FamilyConfig`) turns
on the training of one model for several POI counts (:mod:`agents.rl.family`).
"""

from __future__ import annotations

import json
import math
import numbers
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, model_validator

__all__ = ["FamilyConfig", "TrainConfig", "make_config", "read_config"]


def _is_int(v: Any) -> bool:
    """A whole number (``2e5`` included; not a boolean, not NaN)."""
    return (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
            and float(v).is_integer())


def _count(lo: int) -> Any:
    def check(v: Any) -> int:
        if not (_is_int(v) and v >= lo):
            raise ValueError(f"must be an integer >= {lo}, got {v!r}")
        return int(v)

    return BeforeValidator(check)


def _real(rng: str, ok: Any) -> Any:
    def check(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not ok(float(v)):
            raise ValueError(f"must be a finite number {rng}, got {v!r}")
        return float(v)

    return BeforeValidator(check)


def _widths(v: Any) -> list[int]:
    if not (isinstance(v, (list, tuple)) and len(v) >= 1
            and all(_is_int(w) and w >= 1 for w in v)):
        raise ValueError(f"must be hidden layer widths, integers >= 1, got {v!r}")
    return [int(w) for w in v]


def _counts(v: Any) -> list[int]:
    if not (isinstance(v, (list, tuple)) and len(v) >= 1
            and all(_is_int(w) and 1 <= w <= 64 for w in v)):
        raise ValueError(f"must be a non-empty list of POI counts in [1, 64], got {v!r}")
    return [int(w) for w in v]


Count0 = Annotated[int, _count(0)]
Count1 = Annotated[int, _count(1)]
Positive = Annotated[float, _real("> 0", lambda x: 0 < x < math.inf)]
Seconds = Annotated[float, _real("> 0 [s]", lambda x: 0 < x < math.inf)]
NonNegative = Annotated[float, _real(">= 0", lambda x: 0 <= x < math.inf)]
Gamma = Annotated[float, _real("in (0, 1]", lambda x: 0 < x <= 1)]
Widths = Annotated[list[int], BeforeValidator(_widths)]
Counts = Annotated[list[int], BeforeValidator(_counts)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=False)


class FamilyConfig(_Strict):
    """One model for several POI counts (:func:`agents.rl.family.train_family`).

    ``counts``: the ``pois.random.count`` of the training members, ``copies`` batched-env
    copies each; ``eval_counts``: the M of the model-selection episodes
    (``eval_episodes`` each, every ``eval_every`` decisions); ``cpu_limit`` [s]: the
    budget in CPU time of the training process; ``n_epochs``: PPO epochs per update;
    ``width``: the set network's embedding width; ``extra``: scenarios with their own POIs
    (packaged names, files or mappings; same team size as the main scenario) trained on
    beside the counts, ``copies`` copies each, and part of the model selection;
    ``eval_duration`` [s]: the length of the model-selection episodes (default: each
    scenario's own); ``top_k``: the sorted MLP reads only the ``top_k`` hottest POI tokens
    (:func:`agents.rl.tokens.heat_view`; ``policy="mlp"`` only).
    """

    counts: Counts = [3, 4, 5, 6, 7, 8, 9]
    eval_counts: Counts = [5, 7, 9]
    copies: Count1 = 16
    cpu_limit: Seconds = 1800.0
    eval_every: Count1 = 200_000
    eval_episodes: Count1 = 6
    n_epochs: Count1 = 5
    width: Count1 = 64
    extra: list[str | dict[str, Any]] = []
    eval_duration: Seconds | None = None
    top_k: Count1 | None = None


class TrainConfig(_Strict):
    """Every setting of a training run; see :func:`agents.rl.train.train` for each one.

    ``config`` is the scenario: a packaged name, a file path, or the scenario as a
    mapping (what ``train_config.json`` stores). ``n_envs``, ``n_steps`` and
    ``batch_size`` left ``None`` take the defaults of the chosen path.
    """

    config: str | dict[str, Any]
    algo: Literal["ppo", "sac"] = "ppo"
    timesteps: Count1 = 100_000
    seed: Count0 = 0
    out: str = "models/policy"
    policy: Literal["mlp", "set"] = "mlp"
    family: FamilyConfig | None = None
    n_envs: Count1 | None = None
    duration: Seconds | None = None
    action_mode: Literal["velocity", "bezier"] = "velocity"
    log_dir: str | None = None
    norm_reward: bool = True
    subprocess: bool | None = None
    n_steps: Count1 | None = None
    batch_size: Count1 | None = None
    learning_rate: Positive = 3e-4
    gamma: Gamma = 0.99
    eval_freq: Count1 = 50_000
    n_eval_episodes: Count1 = 2
    checkpoint_freq: Count1 = 100_000
    progress_bar: bool = True
    torch_threads: Count1 = 1
    time_limit: Seconds | None = None
    overrides: dict[str, Any] = {}
    vector: bool = True
    action_hold: Count1 = 1
    net_arch: Widths | None = None
    norm_obs: bool = True
    references: list[str] | None = ["nmpc", "ptf", "hover"]
    reference_kwargs: dict[str, dict[str, Any]] | None = None
    time_feature: bool = True
    poi_order: Literal["env", "heat"] = "env"
    heat_eval_episodes: Count0 = 0
    heat_eval_freq: Count1 | None = None
    heat_eval_seed: Count0 | None = None
    keep: Literal["last", "best"] = "last"
    ent_coef: NonNegative = 0.0

    @model_validator(mode="after")
    def _consistent(self) -> TrainConfig:
        if not self.vector and self.action_hold != 1:
            raise ValueError("action_hold: needs the batched env (vector=True)")
        if not self.vector and (not self.time_feature or self.heat_eval_episodes
                                or self.poi_order != "env"):
            raise ValueError("time_feature=False, poi_order and heat_eval_episodes: need the"
                             " batched env (vector=True)")
        if self.keep == "best" and not self.heat_eval_episodes and self.family is None:
            raise ValueError(f"keep: must be 'last' or 'best' (with heat_eval_episodes > 0),"
                             f" got {self.keep!r}")
        if (self.policy == "set" or self.family is not None) and (
                self.algo != "ppo" or not self.vector or self.action_mode != "velocity"):
            raise ValueError("policy: the set network and family training need algo 'ppo',"
                             " the batched env and action_mode 'velocity'")
        if self.family is not None and self.family.top_k is not None and self.policy != "mlp":
            raise ValueError(f"family.top_k: needs policy 'mlp' (the sorted view), got policy"
                             f" {self.policy!r}")
        return self


def _message(exc: ValidationError) -> str:
    """The first error as ``field: must be ..., got ...`` (one line)."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return f"{loc}: unknown setting; allowed: {', '.join(TrainConfig.model_fields)}"
    if err["type"] != "value_error":
        msg = f"{msg.replace('Input should be', 'must be', 1)}, got {err['input']!r}"
    return f"{loc}: {msg}" if loc else msg


def make_config(**settings: Any) -> TrainConfig:
    """A validated :class:`TrainConfig`, or a one-line ``ValueError`` naming the field."""
    for key in ("config", "out", "log_dir"):  # paths given as Path objects
        if isinstance(settings.get(key), Path):
            settings[key] = str(settings[key])
    if "overrides" in settings and settings["overrides"] is None:
        settings["overrides"] = {}
    if hasattr(settings.get("config"), "model_dump"):  # a Scenario
        settings["config"] = settings["config"].model_dump(mode="json")
    if isinstance(settings.get("references"), tuple):
        settings["references"] = list(settings["references"])
    try:
        return TrainConfig.model_validate(settings)
    except ValidationError as exc:
        raise ValueError(_message(exc)) from None


def read_config(path: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` stored in a ``train_config.json`` (its ``"train"`` entry)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"--from: {p} is not a readable JSON file ({err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("train"), dict):
        msg = f"--from: {p} holds no 'train' settings (written by heatmon train)"
        raise ValueError(msg)  # noqa: TRY004 - a bad file, reported as the loader does
    return make_config(**data["train"])
