"""The PTF baseline's options as a validated model (:class:`PTFConfig`)."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..deadlock import DeadlockConfig

__all__ = ["CAP_FACTOR", "PTFConfig"]

# the NMPC bounds each planar component of a UAV's velocity by v_xy_max, so its largest
# planar speed is sqrt(2) v_xy_max; the paper's PTF saturates the norm with a limit it
# calls more permissive than that, so the cap is at least this factor times v_xy_max
CAP_FACTOR = math.sqrt(2.0)


def _positive_finite(value: Any) -> float | None:
    """``float(value)`` when it is a finite number > 0 (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) and value > 0 else None


class PTFConfig(BaseModel):
    """Options of :class:`agents.ptf.PTFPolicy`; every number must be finite.

    See the policy's docstring for what each does. ``radius`` and ``z_ref`` default
    (None) to the scenario's coverage radius and the robot's start height; ``v_max``, the
    cap on the norm of the planar command, to the NMPC's largest planar speed
    (``sqrt(2) v_xy_max`` for a UAV, whose NMPC bounds each component by ``v_xy_max``;
    ``v_max`` for a UGV). A cap below that is refused by :meth:`cap` unless
    ``allow_tight_cap`` is true (to reproduce the earlier variant, capped at 0.6 m/s).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    k: float = Field(default=100.0, gt=0, description="velocity gain [m^2/s per unit reward]")
    width: float | list[float] = Field(default=0.5, description="RBF standard deviations s_i [m]")
    rise: Literal["linear", "saturating"] = "linear"
    alpha: float = Field(default=0.05, ge=0, description="reward rise rate while unvisited")
    beta: float = Field(default=0.5, ge=0, description="reward fall rate while visited [1/s]")
    w_max: float = Field(default=1.0, gt=0, description="ceiling, heat scale, initial reward")
    w_min: float = Field(default=-0.3, description="level the rewards fall to; < w_max")
    w0: float | Literal["heat"] | None = Field(default=None, description="initial rewards")
    visit: Literal["hard", "soft"] = "hard"
    rewards: Literal["internal", "heat"] = "internal"
    heat_scale: float | None = Field(default=None, gt=0, description="heats as rewards: scale")
    radius: float | None = Field(default=None, ge=0, description="coverage radius rho [m]")
    v_max: float | None = Field(default=None, gt=0, description="cap on ||v_xy|| [m/s]")
    allow_tight_cap: bool = Field(default=False, description="allow v_max < the NMPC's"
                                  " largest planar speed (the earlier variant)")
    k_z: float = Field(default=1.0, ge=0, description="height-hold gain [1/s]")
    z_ref: float | None = Field(default=None, description="height to hold [m]")
    repulsion: float = Field(default=0.5, ge=0, description="k_rep, repulsion weight")
    repulsion_width: float = Field(default=0.5, gt=0, description="s_rep [m]")
    deadlock: DeadlockConfig = Field(default_factory=DeadlockConfig,
                                     description="stall detection and escape")

    @field_validator("deadlock", mode="before")
    @classmethod
    def _deadlock(cls, v: Any) -> Any:
        if isinstance(v, bool):  # True: escape, False: off
            return {"mode": "escape" if v else "off"}
        return {} if v is None else v

    @field_validator("width", mode="before")
    @classmethod
    def _width(cls, v: Any) -> float | list[float]:
        if isinstance(v, (list, tuple)):
            out = [_positive_finite(e) for e in v]
            if out and None not in out:
                return out
        elif _positive_finite(v) is not None:
            return float(v)
        raise ValueError(f"must be a finite number > 0 or a non-empty list of them, got {v!r}")

    @field_validator("w0", mode="before")
    @classmethod
    def _w0(cls, v: Any) -> float | str | None:
        if v is None or v == "heat":
            return v
        if not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
        raise ValueError(f"must be a finite number, 'heat' or None, got {v!r}")

    def cap(self, v_xy_max: float, uav: bool = True) -> float:
        """The norm cap for a robot of planar limit ``v_xy_max``, checked.

        Parameters
        ----------
        v_xy_max : float
            The robot's planar speed limit (a UAV's per-component limit, a UGV's speed).
        uav : bool
            A UAV: its NMPC bounds each component, so its largest planar speed is
            ``sqrt(2) v_xy_max``; a UGV's is ``v_xy_max``.

        Returns
        -------
        float
            ``v_max``, or that largest planar speed when ``v_max`` is None.

        Raises
        ------
        ValueError
            ``v_max`` below the largest planar speed while ``allow_tight_cap`` is false.
        """
        floor = float(v_xy_max) * (CAP_FACTOR if uav else 1.0)
        if self.v_max is None:
            return floor
        if self.v_max < floor * (1 - 1e-9) and not self.allow_tight_cap:
            raise ValueError(
                f"v_max: must be >= the NMPC's largest planar speed {floor:.4g} m/s"
                f" ({'sqrt(2) x ' if uav else ''}v_xy_max = {v_xy_max:g}): the paper's PTF"
                f" limit is more permissive than the NMPC's, got {self.v_max:g}; pass"
                " allow_tight_cap=True to reproduce a tighter variant")
        return float(self.v_max)

    @model_validator(mode="after")
    def _w_min_below_w_max(self) -> PTFConfig:
        if self.w_min >= self.w_max:
            raise ValueError(f"w_min: must be < w_max = {self.w_max}, got {self.w_min}")
        return self
