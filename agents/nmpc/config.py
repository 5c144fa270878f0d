"""The NMPC's settings (Sec. III-E): :class:`NMPCConfig`, and an agent's from its scenario.

A scenario may keep each robot's settings in its ``nmpc:`` section; the world passes that
section through unread and :func:`scenario_settings` validates it here, when an NMPC acts
for the robot, with the checks that need the scenario (the prediction step at most the
horizon, the nominal height inside the robot's altitude layer with the energy row).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from heatmon_env.ext.energy.schema import uav_layers
from heatmon_env.scenario import Scenario
from heatmon_env.scenario_checks import error_line
from heatmon_env.scenario_parts import _Strict
from heatmon_env.scenario_solver import check_solver_options

__all__ = ["NMPCConfig", "check_scenario", "located_error", "scenario_settings"]


class NMPCConfig(_Strict):
    """Settings of an agent's NMPC (Sec. III-E).

    Every float is finite (``_Strict`` refuses NaN and inf).
    """

    dt: float | None = Field(default=None, gt=0, description="prediction step; default control_dt")
    k_v: float = Field(default=0.2, ge=0)
    k_u: float = Field(default=0.0, ge=0)
    k_omega: float = Field(default=0.0, ge=0)
    k_r: float = Field(default=0.0, ge=0)
    k_z: float = Field(default=1.0, ge=0)
    z_d: float | None = Field(default=None, description="nominal flight height; default start z")
    acc_continuity: bool = True
    buffered_halfspace: bool = False
    planar_halfspace: bool = False
    r_s: float = Field(default=0.3, gt=0)
    solver: Literal["ipopt", "sqp", "rti"] = Field(
        default="rti", description="rti: fixed SQP iterations per period (fastest); sqp: "
        "CasADi sqpmethod + qpOASES to convergence; ipopt: Ipopt + MUMPS")
    rti_iterations: int = Field(default=1, ge=1, description="rti: SQP iterations per period")
    derivatives: Literal["compiled", "casadi"] = Field(
        default="compiled", description="compiled sweep, or CasADi's AD of the symbolic NLP")
    max_iter: int = Field(default=100, ge=1)
    jit: bool = False  # derivatives="casadi" only: compile the whole solver's functions
    hessian: Literal["exact", "gauss-newton"] | None = None  # None: the solver's default
    solver_options: dict[str, Any] = {}  # merged into CasADi's; ipopt.* keys go to Ipopt

    @model_validator(mode="after")
    def _solver_options(self) -> NMPCConfig:
        # an allow-list: no option that names a program, a file or a library (scenario_solver)
        self.solver_options = check_solver_options(self.solver_options, self.solver)
        return self


def located_error(err: ValidationError, prefix: tuple[Any, ...]) -> str:
    """The errors in one line, each field named from the scenario's top."""
    lines = [error_line({**e, "loc": (*prefix, *e["loc"])}) for e in err.errors()]
    return lines[0] if len(lines) == 1 else (
        f"invalid NMPC settings: {len(lines)} errors: " + "; ".join(lines))


def scenario_settings(scenario: Scenario, j: int) -> NMPCConfig:
    """Robot ``j``'s NMPC settings from its scenario's ``nmpc:`` section, checked.

    Raises
    ------
    ValueError
        One line naming the field from the scenario's top (``robots.0.nmpc.k_v: ...``).
    """
    r = scenario.robots[j]
    try:
        cfg = NMPCConfig.model_validate(dict(r.nmpc))
    except ValidationError as err:
        raise ValueError(located_error(err, ("robots", j, "nmpc"))) from None
    dt = cfg.dt or scenario.control_dt
    if dt > scenario.horizon:
        raise ValueError(f"robots.{j}.nmpc.dt: must be <= horizon {scenario.horizon}, got {dt}")
    e = getattr(scenario, "energy", None)
    if e is not None and e.cbf and r.kind == "uav" and cfg.z_d is not None:
        lo, hi = uav_layers(e, scenario.area, scenario.robots, scenario.safety_distance)[j]
        if not lo - 1e-9 <= cfg.z_d <= hi + 1e-9:
            raise ValueError(f"robots.{j}.nmpc.z_d: must lie in its altitude layer [{lo:.4g},"
                             f" {hi:.4g}] with energy.cbf (energy.layers), got {cfg.z_d}")
    return cfg


def check_scenario(scenario: Scenario) -> None:
    """Every robot's NMPC settings checked (:func:`scenario_settings`), before anything runs."""
    for j in range(len(scenario.robots)):
        scenario_settings(scenario, j)
