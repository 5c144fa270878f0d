"""The structure of one agent's NMPC problem: everything that fixes the NLP's symbols.

A :class:`ProblemStructure` is built from the scenario, the agent's robot and its
:class:`agents.nmpc.config.NMPCConfig`; it is the key of the problem cache, so agents
(and episodes) with equal structures share one built problem and differ only in the
parameters (state, heats, POI centres, the others' curves).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pydantic import ValidationError

from heatmon_env.scenario import Scenario
from heatmon_env.scenario_checks import format_error

from .config import NMPCConfig

__all__ = ["DEFAULT_HESSIAN", "ProblemStructure", "nmpc_config", "options_key",
           "problem_structure"]

#: Hessian of the Lagrangian per solver when the settings leave ``hessian`` unset.
DEFAULT_HESSIAN = {"ipopt": "exact", "sqp": "exact", "rti": "exact"}


@dataclass(frozen=True)
class ProblemStructure:
    """Everything that fixes the NLP's symbolic structure (hashable: the cache key).

    Attributes
    ----------
    kind : {"uav", "ugv"}
    m : int
        POIs ``M`` (``M_max`` slots with events: absent ones weigh 0 through ``h``).
    n_others : int
        Other agents, whose shared curves enter as parameters.
    n_f : int
        Prediction steps ``N_f = T_f / dt``.
    dt : float
        Prediction step [s].
    horizon : float
        ``T_f`` [s].
    control_dt : float
        Control period [s]: the others' curves (and the own previous one) were issued
        this long before the current solve.
    area : tuple of 3 floats
        ``(l_x, l_y, l_z)``.
    limits : tuple of floats
        UAV ``(a_max, v_xy_max, v_z_max)``; UGV ``(v_max, omega_max)``.
    gains : tuple of floats
        UAV ``K_1`` (3), ``K_2`` (3); UGV ``(k_1, k_2, b)``.
    k_v, k_u, k_omega, k_r, k_z, z_d : float
        Cost weights of (15), (16)/(31), (17), (28) and the nominal height.
    acc_continuity, buffered_halfspace, planar_halfspace : bool
        (20) on; (21) on; (21) in the plane only.
    r_s : float
        Safety radius of (21) [m].
    solver : {"sqp", "rti", "ipopt"}
    max_iter : int
    jit : bool
    hessian : {"exact", "gauss-newton"}
    solver_options : str
        The extra CasADi solver options as JSON with sorted keys (hashable and
        canonical); :attr:`extra_solver_options` gives the dict.
    derivatives : {"compiled", "casadi"}
        The NLP's derivatives from the compiled sweep (:mod:`~agents.nmpc.derivatives`)
        or from CasADi's differentiation of the symbolic NLP.
    """

    kind: str
    m: int
    n_others: int
    n_f: int
    dt: float
    horizon: float
    control_dt: float
    area: tuple[float, float, float]
    limits: tuple[float, ...]
    gains: tuple[float, ...]
    k_v: float
    k_u: float
    k_omega: float
    k_r: float
    k_z: float
    z_d: float
    acc_continuity: bool
    buffered_halfspace: bool
    planar_halfspace: bool
    r_s: float
    solver: str
    max_iter: int
    jit: bool
    hessian: str = "exact"
    solver_options: str = "{}"
    derivatives: str = "compiled"

    @property
    def uav(self) -> bool:
        """Whether the agent is a UAV (else a UGV)."""
        return self.kind == "uav"

    @property
    def d(self) -> int:
        """Spatial dimension of the curve: 3 for a UAV, 2 for a UGV (``z = 0``)."""
        return 3 if self.uav else 2

    @property
    def free_rows(self) -> tuple[int, ...]:
        """Indices of the free control points: ``c_3``, or ``c_2, c_3`` without (20)."""
        return (3,) if self.acc_continuity else (2, 3)

    @property
    def n_free(self) -> int:
        """Free control-point coordinates (the decision variables besides the slack)."""
        return self.d * len(self.free_rows)

    @property
    def planar_speed(self) -> float:
        """The speed limit in the plane: ``v_xy_max`` (UAV) or ``v_max`` (UGV)."""
        return self.limits[1] if self.uav else self.limits[0]

    @property
    def extra_solver_options(self) -> dict[str, Any]:
        """The solver options given in the settings, as a dict."""
        return json.loads(self.solver_options)


def options_key(options: Mapping[str, Any]) -> str:
    """Solver options as canonical JSON (sorted keys), the form the cache key holds.

    Raises
    ------
    ValueError
        If a value is not a plain YAML/JSON value (number, string, boolean, list or
        mapping of them).
    """
    try:
        return json.dumps(dict(options), sort_keys=True)
    except TypeError as err:
        raise ValueError(f"solver_options: must hold plain values (numbers, strings, booleans,"
                         f" lists, mappings of them): {err}") from None


def nmpc_config(base: NMPCConfig, overrides: Mapping[str, Any]) -> NMPCConfig:
    """The agent's scenario settings with a policy's options on top.

    Every field of ``overrides`` replaces the scenario's, except ``solver_options``,
    which is merged into the scenario's (the override's keys win).

    Raises
    ------
    ValueError
        One line, when the merged settings are not valid (e.g. the scenario's solver
        options are not options of the solver the override chooses).
    """
    data = base.model_dump()
    over = dict(overrides)
    if "solver_options" in over:
        over["solver_options"] = {**data["solver_options"], **(over["solver_options"] or {})}
    try:
        return NMPCConfig.model_validate({**data, **over})
    except ValidationError as err:  # e.g. solver options of another solver than the merged
        raise ValueError(f"nmpc: {format_error(err)}") from None


def problem_structure(scenario: Scenario, agent: str, config: NMPCConfig) -> ProblemStructure:
    """The problem structure of ``agent`` in ``scenario`` with the settings ``config``.

    Raises
    ------
    ValueError
        If ``agent`` is not one of the scenario's agents, the prediction step does not
        divide the horizon, or ``solver="rti"`` comes with ``derivatives="casadi"``.
    """
    names = list(scenario.agent_names)
    if agent not in names:
        raise ValueError(f"agent: must be one of {names}, got {agent!r}")
    robot = scenario.robots[names.index(agent)]
    dt = config.dt or scenario.control_dt
    n_f = round(scenario.horizon / dt)
    if n_f < 1 or abs(n_f * dt - scenario.horizon) > 1e-9:
        raise ValueError(f"nmpc.dt: must divide horizon {scenario.horizon}, got {dt}")
    if config.solver == "rti" and config.derivatives != "compiled":
        raise ValueError("solver: 'rti' needs derivatives='compiled' (its iteration is the "
                         "compiled sweep's)")
    uav = robot.kind == "uav"
    if uav:
        limits = (robot.a_max, robot.v_xy_max, robot.v_z_max)
        k1 = np.broadcast_to(np.asarray(robot.K1, float), (3,))
        k2 = np.broadcast_to(np.asarray(robot.K2, float), (3,))
        gains = tuple(float(g) for g in np.r_[k1, k2])
    else:
        limits = (robot.v_max, robot.omega_max)
        gains = (robot.k1, robot.k2, robot.b)
    z_d = config.z_d if config.z_d is not None else (robot.start[2] if uav else 0.0)
    area = scenario.area
    return ProblemStructure(
        kind=robot.kind, m=scenario.poi_slots, n_others=len(names) - 1, n_f=n_f,
        dt=float(dt), horizon=float(scenario.horizon), control_dt=float(scenario.control_dt),
        area=(area.lx, area.ly, area.lz), limits=tuple(map(float, limits)), gains=gains,
        k_v=config.k_v, k_u=config.k_u, k_omega=config.k_omega, k_r=config.k_r,
        k_z=config.k_z, z_d=float(z_d), acc_continuity=config.acc_continuity,
        buffered_halfspace=config.buffered_halfspace,
        planar_halfspace=config.planar_halfspace, r_s=config.r_s, solver=config.solver,
        max_iter=config.max_iter, jit=config.jit,
        hessian=config.hessian or DEFAULT_HESSIAN[config.solver],
        solver_options=options_key(config.solver_options), derivatives=config.derivatives,
    )
