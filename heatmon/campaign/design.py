"""The campaign design: a strict pydantic model of ``configs/campaign.yaml``.

Layout of the file (every key optional except ``scenario``)::

    name: sec7_campaign
    description: free text (not part of the fingerprint)
    scenario: campaign_scenario.yaml      # a scenario file (next to this file) or mapping
    controllers:                          # levels of the controller factor
      - nmpc                              # a policy spec, or
      - {name: ptf, policy: ptf, kwargs: {...}, kwargs_file: ptf_tuned.yaml}
      - {name: learned, policy: "learned:models/ppo_M{M}"}   # {M}: one model per M level
    M: [5, 7, 9]                          # levels of the number of POIs
    replicates: 30                        # paired scenarios per M level
    duration: 150.0                       # T of every run [s] (default: the scenario's)
    base_seed: 7
    radius: 0.4                           # coverage radius rho [m] (default: the scenario's)
    simulate: heatmon.rollout:simulate    # module:function of the simulator (allow-listed)
    metrics: heatmon_env.metrics:compute_metrics

A bare name (``campaign``, ``campaign_scenario``) is a packaged config and resolves from any
working directory; a relative path (``scenario``, ``kwargs_file``) is looked up next to the
design file, then in the working directory. :func:`load_design`
turns every validation error into one :class:`CampaignError` line naming the field and its
allowed range, e.g. ``replicates: must be >= 1 (got 0)``.

Trust boundaries (:mod:`heatmon.campaign.trust`). A design file is data: it runs no code
the user has not trusted. ``simulate`` and ``metrics`` are limited to an allow-list
(:func:`check_hooks`: the defaults plus the modules the caller names with
``allowed_hooks``, the CLI's ``--allow-hook MODULE``), checked before anything is
imported. The design's name and the controllers' names become run ids and file names, so
they must match :data:`NAME_PATTERN` (letters, digits, ``_``, ``.``, ``-``; no path
separator, no ``..``). Every controller's policy and ``kwargs`` are checked at load
(:mod:`heatmon.campaign.controllers`), a ``trust`` among them refused, and every number
is finite.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from heatmon_env.limits import MAX_POIS
from heatmon_env.scenario_parts import short_repr

from ._common import CampaignError, stable_hash
from .controllers import check_controllers
from .trust import (
    DEFAULT_HOOKS,
    DEFAULT_METRICS,
    DEFAULT_SIMULATE,
    NAME_PATTERN,
    check_hooks,
    safe_name,
)

__all__ = [
    "DEFAULT_HOOKS",
    "DEFAULT_METRICS",
    "DEFAULT_SIMULATE",
    "NAME_PATTERN",
    "CampaignDesign",
    "ControllerSpec",
    "Design",
    "check_hooks",
    "find_config",
    "load_design",
]

_TARGET = r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$"  # module:function
_UNITS = {"duration": " [s]", "radius": " [m]"}


def find_config(config: str | Path, base: str | Path | None = None) -> Path:
    """The file a config reference names.

    A bare name (no path separator, no suffix: ``"campaign"``) is a packaged config
    (``heatmon_env/configs/NAME.yaml``) and resolves from any working directory. A relative
    path is looked up next to ``base`` (the folder of the file that names it), then in the
    working directory.

    Raises
    ------
    ValueError
        ``file not found: ...``, or the packaged names when no config has that name.
    """
    from heatmon_env.config_files import is_config_name, packaged_config

    if is_config_name(str(config)):
        try:
            return packaged_config(str(config), ValueError)
        except ValueError as err:
            raise ValueError(str(err).removeprefix("config: ")) from None
    p = Path(config).expanduser()
    if not p.is_absolute() and base is not None and (Path(base) / p).exists():
        p = Path(base) / p
    if not p.exists():
        raise ValueError(f"file not found: {config}")
    return p


def _read_mapping(path: Path) -> dict:
    """The mapping of a YAML file (one-line errors of ``read_yaml_mapping``, no field)."""
    from heatmon_env.config_files import read_yaml_mapping

    try:
        return read_yaml_mapping(path, ValueError)
    except ValueError as err:
        raise ValueError(str(err).removeprefix("config: ")) from None


def _base(info: ValidationInfo) -> Path | None:
    return (info.context or {}).get("base")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class ControllerSpec(_Strict):
    """One level of the controller factor.

    In the design file, a policy spec string (``nmpc``) or a mapping. ``kwargs_file`` is a
    YAML file of constructor arguments (the ``kwargs`` mapping in it, or the whole file),
    merged under ``kwargs``; the merged ``kwargs`` are what the fingerprint sees.

    Attributes
    ----------
    name : str
        Level name in the results (``nmpc``, ``ptf``, ``learned``...); default: the spec's
        name before ``:``.
    policy : str
        Spec for :func:`agents.base.make_policy` (``nmpc``, ``ptf``, ``learned:PATH``...);
        ``{M}`` in it is replaced by each run's number of POIs (:meth:`policy_for`).
    kwargs : dict
        Keyword arguments of the policy constructor (e.g. the tuned PTF gains).
    kwargs_file : str or None
        The resolved file the kwargs were read from (informative).
    """

    name: str = Field(min_length=1)
    policy: str = Field(min_length=1)
    kwargs: dict[str, Any] = Field(default_factory=dict)
    kwargs_file: str | None = None

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        if isinstance(data, str):
            data = {"policy": data}
        if isinstance(data, dict) and not data.get("name") and isinstance(
                data.get("policy"), str):
            data = {**data, "name": data["policy"].partition(":")[0]}
        return data

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return safe_name(v)

    @field_validator("kwargs_file")
    @classmethod
    def _kwargs_file(cls, v: str | None, info: ValidationInfo) -> str | None:
        if v is None:
            return None
        try:
            found = find_config(v, _base(info))
        except ValueError as err:
            hint = " (run scripts/tune_ptf.py to write it)" if "ptf" in v else ""
            raise ValueError(f"{err}{hint}") from None
        _read_mapping(found)
        return str(found)

    @model_validator(mode="after")
    def _merge_kwargs_file(self) -> ControllerSpec:
        if self.kwargs_file:
            data = _read_mapping(Path(self.kwargs_file))
            data.pop("name", None)  # the reader's default, not a constructor argument
            loaded = data["kwargs"] if isinstance(data.get("kwargs"), dict) else data
            self.kwargs = {**loaded, **self.kwargs}
        return self

    def policy_for(self, m: int) -> str:
        """The spec of the runs with ``M = m``: ``{M}`` in ``policy`` replaced by ``m``.

        A learned policy sees a fixed number of POIs, so a campaign over several M levels
        names one model per level: ``learned:models/ppo_campaign_M{M}``.
        """
        return self.policy.replace("{M}", str(int(m)))

    def as_dict(self) -> dict[str, Any]:
        """``name, policy, kwargs`` (the file the kwargs came from is not part of a run)."""
        return {"name": self.name, "policy": self.policy, "kwargs": copy.deepcopy(self.kwargs)}


PositiveInt = Annotated[int, Field(ge=1)]
#: Most replicates per M level: 10,000 x the levels x the controllers runs are planned (and
#: their seeds drawn) before the first one starts.
MAX_REPLICATES = 10_000


class CampaignDesign(_Strict):
    """A validated campaign design (layout in the module docstring).

    Attributes
    ----------
    name : str
    description : str or None
        Free text; not part of the fingerprint.
    scenario : dict
        The validated base scenario mapping (``duration`` set; ``pois.random.count`` is set
        per M level by :func:`heatmon.campaign.build_tasks`).
    controllers : list of ControllerSpec
    M : list of int
        Levels of the number of POIs, distinct, in [1, 1024] (``heatmon_env.limits``).
    replicates : int
        Scenarios per M level (each met by every controller), in [1, 10000].
    duration : float
        Simulated time T of every run [s] (after validation: never None).
    base_seed : int
    radius : float
        Coverage radius rho of the metrics [m] (after validation: never None).
    simulate, metrics : str
        ``module:function`` of the simulator and of the metrics.
    source : str
        The design file as the caller named it (informative, not part of the fingerprint).
    """

    name: str = "campaign"
    description: str | None = None
    scenario: dict[str, Any]
    controllers: list[ControllerSpec] = Field(
        default_factory=lambda: ["nmpc", "ptf"], min_length=1, validate_default=True)
    M: list[Annotated[int, Field(ge=1, le=MAX_POIS)]] = Field(
        default_factory=lambda: [5, 7, 9], min_length=1)
    replicates: int = Field(default=30, ge=1, le=MAX_REPLICATES)
    duration: float | None = Field(default=None, gt=0)
    base_seed: int = Field(default=0, ge=0)
    radius: float | None = Field(default=None, gt=0)
    simulate: str = Field(default=DEFAULT_SIMULATE, pattern=_TARGET)
    metrics: str = Field(default=DEFAULT_METRICS, pattern=_TARGET)
    source: str = ""

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return safe_name(v)

    @field_validator("scenario", mode="before")
    @classmethod
    def _scenario_source(cls, v: Any, info: ValidationInfo) -> Any:
        if isinstance(v, (str, Path)):
            return _read_mapping(find_config(v, _base(info)))
        if not isinstance(v, dict):
            raise ValueError(  # noqa: TRY004 - pydantic reports ValueErrors only
                f"must be a scenario file or mapping, got {type(v).__name__}")
        return copy.deepcopy(v)

    @field_validator("M")
    @classmethod
    def _distinct(cls, v: list[int]) -> list[int]:
        if len(set(v)) != len(v):
            raise ValueError(f"must be distinct integers >= 1, got {v}")
        return v

    @model_validator(mode="after")
    def _check(self) -> CampaignDesign:
        from heatmon_env.scenario import ScenarioError, load_scenario

        names = [c.name for c in self.controllers]
        if len(set(names)) != len(names):
            raise ValueError(f"controllers: level names must be unique, got {names}")
        try:
            over = {} if self.duration is None else {"duration": float(self.duration)}
            scen = load_scenario(self.scenario, **over)
            if scen.pois.random is None:
                raise ValueError("scenario.pois: the campaign needs random POIs (pois.random)"
                                 " so that M can vary")
            dumped = scen.model_dump(mode="json")
            for m in self.M:  # every level must be a valid scenario too
                load_scenario(dumped, **{"pois.random.count": m})
        except ScenarioError as err:
            raise ValueError("scenario: " + "; ".join(
                s.strip() for s in str(err).removeprefix("invalid scenario:").splitlines()
                if s.strip())) from None
        from agents.nmpc.config import check_scenario

        try:  # the NMPC's sections, which the world passes through unread: checked here
            check_scenario(scen)
        except ValueError as err:
            raise ValueError(f"scenario: {err}") from None
        check_controllers(self.controllers, scen.agent_names, self.M)  # before any run
        self.scenario = dumped
        self.duration = float(scen.duration)
        self.radius = float(scen.coverage_radius if self.radius is None else self.radius)
        return self

    def as_dict(self) -> dict[str, Any]:
        """Everything that determines the runs' results, as plain JSON-able data."""
        return {
            "name": self.name,
            "scenario": copy.deepcopy(self.scenario),
            "controllers": [c.as_dict() for c in self.controllers],
            "M": list(self.M),
            "replicates": self.replicates,
            "duration": self.duration,
            "base_seed": self.base_seed,
            "seed_scheme": "numpy.random.SeedSequence([base_seed, M, replicate])"
                           ".generate_state(1)[0]",
            "radius": self.radius,
            "simulate": self.simulate,
            "metrics": self.metrics,
        }

    def fingerprint(self) -> str:
        """Hash of :meth:`as_dict`: equal fingerprints mean equal runs."""
        return stable_hash(self.as_dict())

    @property
    def n_runs(self) -> int:
        """Runs of the design: controllers x M levels x replicates."""
        return len(self.controllers) * len(self.M) * self.replicates


Design = CampaignDesign  # the name of earlier releases


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part not in ("function-after", "function-before"):
            out += f".{part}" if out else str(part)
    return out


_BOUNDS = {"greater_than_equal": (">=", "ge"), "greater_than": (">", "gt"),
           "less_than_equal": ("<=", "le")}


def _message(e: dict) -> str:
    """One validation error as ``field: what is allowed (got ...)``."""
    loc = e["loc"]
    kind, ctx, got = e["type"], e.get("ctx") or {}, e.get("input")
    unit = _UNITS.get(str(loc[-1]) if loc else "", "")
    if kind == "extra_forbidden":
        model = ControllerSpec if loc and loc[0] == "controllers" else CampaignDesign
        allowed = sorted(set(model.model_fields) - {"source"})
        msg = f"unknown key; allowed: {', '.join(allowed)}"
    elif kind == "missing":
        msg = "required"
    elif kind in _BOUNDS:
        op, key = _BOUNDS[kind]
        msg = f"must be {op} {ctx[key]}{unit} (got {short_repr(got)})"
    elif kind == "int_type":
        msg = f"must be an integer (got {got!r})"
    elif kind == "finite_number":
        msg = f"must be a finite number{unit} (got {got!r})"
    elif kind == "float_type":
        msg = f"must be a number{unit} (got {got!r})"
    elif kind == "string_pattern_mismatch":
        msg = f"must be 'module:function' (got {got!r})"
    elif kind == "too_short":
        msg = "must not be empty"
    elif kind == "list_type":
        msg = f"must be a list (got {got!r})"
    elif kind in ("model_type", "model_attributes_type") and loc and loc[0] == "controllers":
        msg = f"must be a policy spec string or a mapping (got {got!r})"
    else:
        msg = e["msg"].removeprefix("Value error, ")
    where = _loc(loc)
    if kind == "value_error" and msg.split(":")[0].split(".")[0] in CampaignDesign.model_fields:
        where = ""  # the message of a model-level check names its field itself
    return f"{where}: {msg}" if where else msg


def load_design(
    config: str | Path | dict = "campaign",
    *,
    replicates: int | None = None,
    duration: float | None = None,
    M: Sequence[int] | None = None,
    controllers: Sequence[Any] | None = None,
    allowed_hooks: Iterable[str] = (),
) -> CampaignDesign:
    """Read and validate a campaign design.

    Parameters
    ----------
    config : str, Path or dict
        The campaign YAML (layout in the module docstring; found with :func:`find_config`:
        a bare name such as ``"campaign"`` is the packaged design and resolves from any
        working directory), or its mapping (whose relative paths are looked up in the
        working directory).
    replicates, duration, M, controllers : optional
        Overrides of the file's values (the CLI's ``--replicates`` and ``--duration``).
    allowed_hooks : iterable of str
        Modules (or ``module:function`` targets) the design's ``simulate`` / ``metrics``
        may name besides the defaults (:func:`check_hooks`; the CLI's ``--allow-hook``).

    Raises
    ------
    CampaignError
        One line naming every bad field and its allowed values, or a hook not allowed.
    """
    base: Path | None = None
    source = ""
    if isinstance(config, (str, Path)):
        try:
            path = find_config(config)
            data = _read_mapping(path)
        except ValueError as err:
            raise CampaignError(f"config: {err}") from None
        base, source = path.parent, str(config)  # as given: no machine path in design.json
    elif isinstance(config, dict):
        data = copy.deepcopy(config)
    else:
        raise CampaignError(f"config: expected a path or a mapping, got {type(config).__name__}")
    if "source" in data:  # set here from the file name, never read from the file
        raise CampaignError(_message({"loc": ("source",), "type": "extra_forbidden"}))
    for key, value in (("replicates", replicates), ("duration", duration), ("M", M),
                       ("controllers", controllers)):
        if value is not None:
            data[key] = list(value) if key in ("M", "controllers") else value
    try:
        design = CampaignDesign.model_validate(data, context={"base": base})
    except ValidationError as err:
        raise CampaignError("; ".join(_message(e) for e in err.errors())) from None
    check_hooks(design, allowed_hooks)
    design.source = source
    return design
