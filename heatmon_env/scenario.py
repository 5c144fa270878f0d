"""Scenario schema: a validated description of one monitoring problem.

A scenario is loaded by :func:`load_scenario` from a packaged config's name
(``"single_uav"``; :func:`list_configs` names them all), a YAML file, or a mapping. Every
field is checked; a bad value raises :class:`ScenarioError` naming the field and the
allowed range in one line, e.g. ``heat.sigma_min: must be > 0 (got -0.1)``.

What is checked (each model's docstring gives its fields' ranges):

* every number is finite (NaN and inf are refused) and in its range
  (:mod:`heatmon_env.scenario_parts` has the number types; the upper bounds of lengths,
  speeds, accelerations, gains and times are the stated limits of
  :mod:`heatmon_env.limits`);
* sizes and cost (:mod:`heatmon_env.scenario_limits`): at most 256 robots, 1024 POI slots,
  256 no-fly zones, 2 x 10^7 control periods per episode, 1000 physics steps per control
  period and 100,000 robot-POI terms per period; the heats' RK4 step stable at
  ``physics_dt`` (``N physics_dt / (2 pi sigma_min^2) <= 2``); the worst period's reward a
  finite float32 and the worst episode's cost a finite float64;
* times: ``physics_dt`` divides ``control_dt``; ``horizon`` and ``duration`` are at
  least one control period, ``duration`` at most 10^6 s, and the heats' bounds over the
  episode (:func:`heatmon_env.heat.heat_bounds`) fit float32;
* lengths: per-POI values (heat gains, ``pois.xi0``) scalar or one per POI, ``K1``/``K2``
  scalar or one per axis, POI positions and zone centres ``[x, y]``, starts of 3;
* places: POIs and random-POI regions inside the area, POIs outside the no-fly zones
  (unless a zone ``covers_pois``); robot starts inside the area (and inside their
  ``safety.boundary_margin`` when the boundary barrier is on), outside every no-fly zone
  and, for a pair of which one robot has the collision barrier on, at least
  ``safety_distance`` apart;
* safety (:mod:`heatmon_env.scenario_safety`): a UAV's ``gamma_braking`` and physics step
  within the limits its ``a_max`` sets, its ``gamma1`` with the paper's second-order walls or
  zones at most what its ``a_max`` can brake on the map, a UGV's ``omega_max`` within its arc
  margin;
* files (:mod:`heatmon_env.config_files`): missing files, directories, non-UTF-8 text,
  YAML syntax errors (with the line), duplicate keys, alias bombs and deep nesting,
  integers too long to convert, empty files and a top level that is no mapping.

Layout (the packaged ``single_uav`` is a complete example)::

    name: single_uav
    area: {lx: 2.5, ly: 4.5, lz: 3.0}
    control_dt: 0.05          # control period Delta t [s]
    physics_dt: 0.005         # physics / QP step dt [s]; must divide control_dt
    horizon: 1.5              # Bezier horizon T_f [s], shared by all agents
    duration: 150.0           # episode length T [s]
    coverage_radius: 0.5      # rho, for the metrics
    pois:
      positions: [[x, y], ...]            # explicit, or
      random: {count: 5, region: [[1, 5], [1, 5]], xi0: [0, 10]}
      xi0: 5.0                            # scalar or one per POI (explicit positions)
    heat: {k_r: 1, k_d: 1, k_sigma: 0.314, sigma_min: 0.1, sigma_max: 0.5, H: 1.0}
    robots:
      - {name: uav_0, kind: uav, start: [x, y, z], ...}
    no_fly_zones: [{center: [x, y], radius: d}]
    events: {max_pois: 6, add: [...], remove: [...], move: [...]}   # optional,
                                          # heatmon_env.scenario_events
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Field,
    create_model,
    ValidationError,
    field_validator,
    model_validator,
)

from .config_files import (
    apply_overrides,
    config_names,
    is_config_name,
    packaged_config,
    read_yaml_mapping,
)
from .limits import (
    MAX_ACCEL,
    MAX_GAIN,
    MAX_ROBOTS,
    MAX_SPEED,
    MAX_TIME,
    MAX_TURN_RATE,
    MAX_ZONES,
)
from .scenario_checks import (
    check_heat,
    check_heat_bounds,
    check_pois,
    check_robots,
    check_times,
    format_error,
)
from .ext.events.schema import Events
from .ext.registry import EXTENSIONS, schema_module
from .scenario_limits import check_costs, check_heat_step, check_reward_range, initial_heats
from .scenario_parts import (
    Area,
    HeatGains,
    Length,
    NoFlyZone,
    POIs,
    Positive,
    RandomPOIs,
    SafetyConfig,
    Vec,
    _scalar_or_list,
    _Strict,
    bounded,
)
from .scenario_safety import check_barriers

__all__ = [
    "Area",
    "Events",
    "HeatGains",
    "NoFlyZone",
    "POIs",
    "RandomPOIs",
    "SafetyConfig",
    "Scenario",
    "ScenarioError",
    "UAVConfig",
    "UGVConfig",
    "list_configs",
    "load_scenario",
    "read_yaml_mapping",
    "resolve_pois",
]


class ScenarioError(ValueError):
    """A scenario field is missing, of the wrong type, or out of its allowed range."""


Speed = bounded(0.0, MAX_SPEED, open_low=True)  # [m/s]
Accel = bounded(0.0, MAX_ACCEL, open_low=True)  # [m/s^2]
TurnRate = bounded(0.0, MAX_TURN_RATE, open_low=True)  # [rad/s]
Gain = bounded(0.0, MAX_GAIN, open_low=True)
GainOrList = _scalar_or_list(Gain)
Time = bounded(0.0, MAX_TIME, open_low=True)  # [s]


class _RobotBase(_Strict):
    name: str | None = None
    start: Vec
    safety: SafetyConfig = SafetyConfig()
    #: the agent's NMPC settings: passed through unread (``agents.nmpc.config`` validates
    #: them when an NMPC acts for the robot)
    nmpc: dict[str, Any] = Field(default_factory=dict)


class UAVConfig(_RobotBase):
    """Quadrotor: double integrator (26) with tracking law (27).

    ``start`` ``[x, y, z]`` inside the area; ``a_max`` in (0, 10^4] m/s²; ``v_xy_max,
    v_z_max`` in (0, 1000] m/s; the diagonal gains ``K1, K2`` in (0, 10^6], a scalar (every
    axis) or one per axis ``[x, y, z]`` (the upper bounds: :mod:`heatmon_env.limits`).
    """

    kind: Literal["uav"]
    a_max: Accel = Field(default=2.0, description="|a_x,y,z| bound (25)")
    v_xy_max: Speed = 0.7
    v_z_max: Speed = 1.0
    K1: GainOrList = 50.0
    K2: GainOrList = 10.0

    @field_validator("K1", "K2")
    @classmethod
    def _gain(cls, v: float | list[float]) -> float | list[float]:
        if isinstance(v, list) and len(v) not in (1, 3):
            raise ValueError(
                f"must be a scalar or one value per axis [x, y, z] (length 1 or 3), got {v}")
        return v

    @field_validator("start")
    @classmethod
    def _start(cls, v: Vec) -> Vec:
        if len(v) != 3:
            raise ValueError(f"a UAV start is [x, y, z], got {v}")
        return v


class UGVConfig(_RobotBase):
    """Unicycle (29) with input/output linearisation about P (30).

    ``start`` ``[x_P, y_P, theta]`` with P inside the area; ``v_max`` in (0, 1000] m/s,
    ``omega_max`` in (0, 1000] rad/s, ``k1, k2`` in (0, 10^6], ``b`` in (0, 10^5] m.
    """

    kind: Literal["ugv"]
    v_max: Speed = 0.5
    omega_max: TurnRate = 1.5
    k1: Gain = 2.0
    k2: Gain = 2.0
    b: Length = Field(default=0.35, description="offset of P ahead of the wheel axis")

    @field_validator("start")
    @classmethod
    def _start(cls, v: Vec) -> Vec:
        if len(v) != 3:
            raise ValueError(f"a UGV start is [x_P, y_P, theta], got {v}")
        return v


class _WorldScenario(_Strict):
    """A validated monitoring scenario. Build it with :func:`load_scenario`.

    Times in seconds, each a finite number > 0 and at most 10^6: ``physics_dt`` divides
    ``control_dt``; ``horizon`` (T_f) and ``duration`` (T) are at least ``control_dt``.
    ``coverage_radius`` and ``safety_distance`` in (0, 10^5] m, ``reward_scale`` > 0 (and
    bounded by the float32 reward). One to 256 robots, names unique; at most 256 no-fly
    zones. The cross-field checks are listed in the module docstring.
    """

    name: str = "scenario"
    area: Area
    control_dt: Time = 0.05
    physics_dt: Time = 0.005
    horizon: Time = Field(default=1.5, description="T_f")
    duration: Positive = 150.0
    coverage_radius: Length = 0.5
    safety_distance: Length = Field(default=0.5, description="robot-robot minimum distance")
    reward_scale: Positive = 1.0
    pois: POIs
    heat: HeatGains = HeatGains()
    robots: list[Annotated[UAVConfig | UGVConfig, Field(discriminator="kind")]] = Field(
        min_length=1, max_length=MAX_ROBOTS
    )
    no_fly_zones: list[NoFlyZone] = Field(default_factory=list, max_length=MAX_ZONES)
    # the extensions' sections (communication, events, energy, ...) are added from the
    # registry below (heatmon_env.ext.registry); each folder's schema.py defines its own

    @model_validator(mode="after")
    def _check(self) -> _WorldScenario:
        check_times(self.control_dt, self.physics_dt, self.horizon, self.duration)
        ev = getattr(self, "events", None)
        check_costs(self.n_steps, self.n_substeps, self.poi_slots, len(self.robots),
                    ev is not None and ev.max_pois is not None, ev is not None)
        check_heat(self.heat, self.pois, self.poi_slots)
        check_heat_bounds(self.heat, self.pois, self.duration)
        added = [a.xi0 for a in ev.add] if ev else []  # initial heats of the adds
        check_heat_step(self.heat, len(self.robots), self.physics_dt)
        check_reward_range(self.heat, initial_heats(self.pois, added),
                           self.poi_slots, self.reward_scale, self.control_dt, self.duration)
        check_pois(self.pois, self.area, self.no_fly_zones)
        for j, r in enumerate(self.robots):
            if r.name is None:
                r.name = f"{r.kind}_{j}"
        check_robots(self.robots, self.area, self.no_fly_zones, self.safety_distance)
        check_barriers(self.robots, self.area, self.no_fly_zones, self.physics_dt,
                       self.safety_distance)
        for section in EXTENSIONS:  # each extension's cross-field checks
            schema_module(section).check(self)
        return self

    # ------------------------------------------------------------------ helpers
    @property
    def n_substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_dt / self.physics_dt)

    @property
    def poi_slots(self) -> int:
        """POI slots of the world and the observation: ``M``, or ``M_max`` with events."""
        ev = getattr(self, "events", None)
        if ev is None:
            return self.pois.count
        return ev.max_pois if ev.max_pois is not None else self.pois.count + len(ev.add)

    @property
    def n_steps(self) -> int:
        """Control periods per episode."""
        return round(self.duration / self.control_dt)

    @property
    def agent_names(self) -> list[str]:
        """Robot names, scenario order (the PettingZoo agents)."""
        return [r.name for r in self.robots]


Scenario = create_model(  # the world's fields, then one section per registered extension
    "Scenario", __base__=_WorldScenario, __module__=__name__, __doc__=_WorldScenario.__doc__,
    **{section: schema_module(section).FIELD for section in EXTENSIONS})


def list_configs() -> list[str]:
    """Names of the packaged scenario configs, each loadable by :func:`load_scenario`.

    The packaged folder also holds campaign designs (``campaign``, ``campaign_*`` with a
    ``controllers`` list) and policy settings (``ptf_tuned``): a scenario is a file with
    ``robots``.
    """
    return [n for n in config_names()
            if "robots" in read_yaml_mapping(packaged_config(n, ScenarioError), ScenarioError)]


def load_scenario(config: str | Path | Mapping[str, Any] | Scenario,
                  **overrides: Any) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    config : str, Path, mapping or Scenario
        A packaged config's name (a bare ``"single_uav"``: no ``/``, no suffix; see
        :func:`list_configs`), a YAML file path, a mapping with the layout of the module
        docstring, or a scenario (copied).
    **overrides
        Fields to replace, dotted for nested ones (``heat.k_d=0``, ``duration=10``).

    Raises
    ------
    ScenarioError
        Naming every bad field with its allowed range; for an unknown name, one line
        listing the packaged configs.
    """
    if isinstance(config, Scenario):
        data = config.model_dump()
    elif is_config_name(config):
        path = packaged_config(config, ScenarioError, list_configs(), what="scenario")
        data = read_yaml_mapping(path, ScenarioError)
    elif isinstance(config, (str, Path)):
        data = read_yaml_mapping(config, ScenarioError)
    elif isinstance(config, Mapping):
        data = copy.deepcopy(dict(config))
    else:
        raise ScenarioError(
            f"config: expected a name, a path, a mapping or a Scenario, got {type(config)}")
    apply_overrides(data, overrides, ScenarioError)
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_error(err)) from None


def resolve_pois(
    scenario: Scenario, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """POI centres ``(M, 2)`` and initial heats ``(M,)`` of one episode.

    Explicit POIs are returned as given; a random generator draws from ``rng``.
    """
    p = scenario.pois
    if p.positions is not None:
        xy = np.asarray(p.positions, dtype=float)
        xi0 = np.broadcast_to(np.asarray(p.xi0, dtype=float), (len(xy),)).copy()
        return xy, xi0
    (x0, x1), (y0, y1) = p.random.region
    m = p.random.count
    xy = np.column_stack([rng.uniform(x0, x1, m), rng.uniform(y0, y1, m)])
    xi0 = rng.uniform(p.random.xi0[0], p.random.xi0[1], m)
    return xy, xi0
