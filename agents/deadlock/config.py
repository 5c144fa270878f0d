"""The settings of the deadlock detection and escape (:mod:`agents.deadlock`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..validation import validate_options

__all__ = ["DeadlockConfig", "deadlock_config"]


class DeadlockConfig(BaseModel):
    """Settings of the deadlock detection and escape; every number must be finite.

    ``mode``: ``"off"`` (nothing), ``"detect"`` (count stalls, change nothing) or
    ``"escape"`` (count and escape; the default: it fires on no packaged paper config, so
    their runs are bit-identical to ``"detect"``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    mode: Literal["off", "detect", "escape"] = "escape"
    speed: float = Field(default=0.05, gt=0, description="stall: ||v_xy|| below it [m/s]")
    window: float = Field(default=3.0, gt=0, description="stall: for this long [s]")
    min_rise: float = Field(default=0.0, ge=0, description="stall: relative rise of the cost")
    require_intent: bool = Field(
        default=True, description="stall: only while the controller asks for motion")
    intent_speed: float = Field(default=0.1, gt=0, description="stall: the mean speed of"
                                " the issued curve above it [m/s]")
    heading_angle: float = Field(default=60.0, gt=0, le=180,
                                 description="stall: the cost of the POIs within this angle"
                                 " of the issued curve's direction rises too [deg]")
    persist: int = Field(default=2, ge=1, description="escape: only when the stall lasts"
                         " this many consecutive windows")
    escape_time: float = Field(default=20.0, gt=0, description="longest escape window [s]")
    escape_weight: float = Field(default=0.0, ge=0, lt=1,
                                 description="scale of the non-target POIs during an escape")
    blocked_margin: float = Field(default=0.2, gt=0,
                                  description="blocked: within it of the nearest reachable"
                                  " distance [m]")


def deadlock_config(value: DeadlockConfig | Mapping[str, Any] | bool | None,
                    owner: str) -> DeadlockConfig:
    """A :class:`DeadlockConfig` from a config, a mapping, a bool (escape / off) or None.

    Raises
    ------
    ValueError
        One line naming the bad field and its range, e.g. ``NMPCPolicy: deadlock.window:
        must be greater than 0, got -1``.
    """
    if value is None:
        return DeadlockConfig()
    if isinstance(value, DeadlockConfig):
        return value
    if isinstance(value, bool):
        return DeadlockConfig(mode="escape" if value else "off")
    if not isinstance(value, Mapping):
        raise ValueError(f"{owner}: deadlock: must be a mapping of DeadlockConfig fields, a"
                         f" bool or None, got {value!r}")
    return validate_options(_Settings, owner, {"deadlock": value}).deadlock


class _Settings(BaseModel):
    """The ``deadlock`` option of a policy (its errors then read ``deadlock.FIELD``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    deadlock: DeadlockConfig
