"""The leaf models of a scenario: area, POIs, heat gains, safety options, no-fly zones.

Re-exported by :mod:`heatmon_env.scenario`, which assembles them into a
:class:`~heatmon_env.scenario.Scenario`; import them from there.

Numbers
-------
Every number of a scenario is a finite float: NaN and inf are refused. The fields are
typed with the annotated number types of this module -- :data:`Real` (any finite
number), :data:`Positive` (``> 0``), :data:`NonNegative` (``>= 0``) and their
scalar-or-list forms (:data:`ScalarOrList`, :data:`PositiveOrList`,
:data:`NonNegativeOrList`), and the two-sided ones made by :func:`bounded` ("finite and
within [lo, hi]": :data:`Length`, :data:`Coord`, :data:`Spread`, with the stated limits
of :mod:`heatmon_env.limits`) -- each of which checks the value and its range in one place
and names both, e.g. ``heat.k_d: must be a finite number >= 0 (got nan)``,
``robots.0.v_xy_max: must be > 0 and <= 1000 (got 1e+300)``. An integer too large for a
float is refused the same way, and an error shows at most a short excerpt of the value. Numeric
strings (YAML reads ``5e-3`` as one) are accepted; booleans are not numbers here. Models
built on ``_Strict`` also refuse NaN and inf in any plain ``float`` field (pydantic's
``allow_inf_nan=False``).
"""

from __future__ import annotations

import math
import numbers
import reprlib
from typing import Annotated, Any, Literal, Union

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

from .limits import MAX_LENGTH, MAX_POIS, MIN_SPREAD

__all__ = [
    "PAPER_ROWS",
    "Area",
    "Coord",
    "HeatGains",
    "Length",
    "LengthOrList",
    "NoFlyZone",
    "NonNegative",
    "NonNegativeOrList",
    "POIs",
    "Positive",
    "PositiveOrList",
    "RandomPOIs",
    "Real",
    "SafetyConfig",
    "ScalarOrList",
    "Spread",
    "SpreadOrList",
    "Vec",
    "bounded",
    "finite_number",
    "short_repr",
]


def finite_number(gt: float | None = None, ge: float | None = None,
                  le: float | None = None) -> BeforeValidator:
    """A pydantic validator: the value as a finite float, ``> gt`` / ``>= ge`` / ``<= le``
    when given.

    Its error names the range and the value: ``must be a finite number > 0 (got inf)``,
    ``must be > 0 (got -1.0)``, ``must be a finite number > 0 and <= 1000 (got 1e+300)``;
    an integer too large for a float is refused the same way (``got an integer of 401
    digits``). Used through the annotated types :data:`Real`, :data:`Positive`,
    :data:`NonNegative` and :func:`bounded` (``Annotated[float, finite_number(ge=1)]`` for
    another bound).
    """
    parts = [f"{op} {b:g}" for op, b in ((">", gt), (">=", ge), ("<=", le)) if b is not None]
    rng = (" " + " and ".join(parts)) if parts else ""

    def check(value: Any) -> float:
        x = None
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            try:
                x = float(value)
            except OverflowError:  # an int beyond float's range
                digits = int(abs(int(value)).bit_length() * math.log10(2)) + 1
                raise ValueError(f"must be a finite number{rng} (got an integer of about"
                                 f" {digits} digits)") from None
        elif isinstance(value, str):
            try:
                x = float(value)
            except ValueError:
                pass
        if x is None:
            raise ValueError(f"must be a finite number{rng} (got {short_repr(value)})")
        if not math.isfinite(x):
            raise ValueError(f"must be a finite number{rng} (got {x})")
        if ((gt is not None and not x > gt) or (ge is not None and not x >= ge)
                or (le is not None and not x <= le)):
            raise ValueError(f"must be{rng} (got {x})")
        return x

    return BeforeValidator(check)


def bounded(lo: float, hi: float, *, open_low: bool = False) -> Any:
    """The annotated type of a finite number in ``[lo, hi]`` (``(lo, hi]`` with
    ``open_low``), e.g. ``bounded(0, MAX_LENGTH, open_low=True)`` for a length."""
    if open_low:
        return Annotated[float, finite_number(gt=lo, le=hi)]
    return Annotated[float, finite_number(ge=lo, le=hi)]


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to about ``limit`` characters without building a huge one (a
    long list, a 5000-digit integer)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    return _REPR.repr(value)[:limit]


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 2, 6, 6, 4
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 40, 40, 40


#: A finite number.
Real = Annotated[float, finite_number()]
#: A finite number > 0.
Positive = Annotated[float, finite_number(gt=0.0)]
#: A finite number >= 0.
NonNegative = Annotated[float, finite_number(ge=0.0)]
Vec = list[Real]
#: A length in metres: > 0 and <= MAX_LENGTH (:mod:`heatmon_env.limits`).
Length = bounded(0.0, MAX_LENGTH, open_low=True)
#: A coordinate in metres, within [-MAX_LENGTH, MAX_LENGTH].
Coord = bounded(-MAX_LENGTH, MAX_LENGTH)
#: A heat spread (sigma, l_max) in metres: in [MIN_SPREAD, MAX_LENGTH].
Spread = bounded(MIN_SPREAD, MAX_LENGTH)


def _scalar_or_list_tag(value: Any) -> str:
    return "list" if isinstance(value, (list, tuple)) else "scalar"


def _scalar_or_list(item: Any) -> Any:
    """A number or a list of them, each checked by ``item`` (one error per bad value)."""
    return Annotated[Union[Annotated[item, Tag("scalar")],  # noqa: UP007 (Tag on members)
                           Annotated[list[item], Tag("list")]],
                     Discriminator(_scalar_or_list_tag)]


#: A finite number or a list of them.
ScalarOrList = _scalar_or_list(Real)
#: A finite number > 0 or a list of them.
PositiveOrList = _scalar_or_list(Positive)
#: A finite number >= 0 or a list of them.
NonNegativeOrList = _scalar_or_list(NonNegative)
#: A :data:`Length` or a list of them.
LengthOrList = _scalar_or_list(Length)
#: A :data:`Spread` or a list of them.
SpreadOrList = _scalar_or_list(Spread)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False, validate_assignment=False,
                              allow_inf_nan=False)


class Area(_Strict):
    """The monitored box ``[0, lx] x [0, ly] x [0, lz]`` in metres (SPEC decision 4).

    Each side in ``[MIN_SPREAD, MAX_LENGTH]`` (1 mm, 100 km): the default ``l_max`` of
    a POI is its distance to the farthest corner (:data:`Spread`).
    """

    lx: Spread
    ly: Spread
    lz: Spread = 3.0


class RandomPOIs(_Strict):
    """POIs drawn uniformly at each ``reset(seed=...)`` (SPEC decision 10).

    ``count`` in [1, ``MAX_POIS``] (1024); ``region`` ``[[x_min, x_max], [y_min, y_max]]``
    with min < max, inside the area; ``xi0`` ``[low, high]`` with low <= high (a single
    value when equal).
    """

    count: int = Field(ge=1, le=MAX_POIS)
    region: list[Vec] = Field(description="[[x_min, x_max], [y_min, y_max]]")
    xi0: Vec = Field(default=[0.0, 10.0], description="[low, high] of the uniform initial heat")

    @field_validator("region")
    @classmethod
    def _region(cls, v: list[Vec]) -> list[Vec]:
        if len(v) != 2 or any(len(r) != 2 or not r[0] < r[1] for r in v):
            raise ValueError(f"must be [[x_min, x_max], [y_min, y_max]] with min < max, got {v}")
        return v

    @field_validator("xi0")
    @classmethod
    def _xi0(cls, v: Vec) -> Vec:
        if len(v) != 2 or v[0] > v[1]:
            raise ValueError(f"must be [low, high] with low <= high, got {v}")
        return v


class POIs(_Strict):
    """Points of interest: explicit ``positions`` or a ``random`` generator.

    ``positions``: at least one ``[x, y]`` and at most ``MAX_POIS`` (1024), each inside
    the area and outside every no-fly zone (unless the zone ``covers_pois``); ``xi0``: the
    initial heats, a finite number (any sign: heats may go negative, Sec. III-D) or one per
    POI. With ``random``,
    ``random.xi0`` gives the heats instead.
    """

    positions: Annotated[list[Vec], Field(max_length=MAX_POIS)] | None = None
    random: RandomPOIs | None = None
    xi0: ScalarOrList = 5.0

    @model_validator(mode="after")
    def _one_source(self) -> POIs:
        if (self.positions is None) == (self.random is None):
            raise ValueError("give exactly one of 'positions' or 'random'")
        return self

    @field_validator("positions")
    @classmethod
    def _positions(cls, v: list[Vec] | None) -> list[Vec] | None:
        if v is not None and len(v) == 0:
            raise ValueError("at least one POI is needed (M >= 1), got M = 0")
        for i, p in enumerate(v or []):
            if len(p) != 2:
                raise ValueError(f"POI {i} must be [x, y], got {p}")
        return v

    @property
    def count(self) -> int:
        return len(self.positions) if self.positions is not None else self.random.count


class HeatGains(_Strict):
    """Gains of the heat dynamics (4)-(6), (36); each a scalar or one value per POI.

    Ranges: ``k_r, k_d, k_sigma >= 0`` (tanh² makes the sign of ``k_sigma`` irrelevant);
    ``MIN_SPREAD <= sigma_min < sigma_max <= MAX_LENGTH`` (1 mm, 100 km); ``H > 0``
    (positive definite); ``l_max`` in ``[MIN_SPREAD, MAX_LENGTH]``. A list has one value
    per POI (M). The scenario bounds ``sigma_min`` further by ``physics_dt`` and ``H`` by
    the float32 reward (:mod:`heatmon_env.scenario_limits`).
    """

    k_r: NonNegativeOrList = 1.0
    k_d: NonNegativeOrList = 1.0
    k_sigma: NonNegativeOrList = 0.314
    sigma_min: SpreadOrList = 0.1
    sigma_max: LengthOrList = 0.5
    H: PositiveOrList = Field(default=1.0, description="diagonal of the cost weight H")
    l_max: SpreadOrList | None = Field(
        default=None, description="default: farthest area corner from each POI (decision 3)"
    )


class SafetyConfig(_Strict):
    """CBF-QP safety filter options (22)-(25), (32)-(34).

    ``gamma1, gamma2 > 0``; ``boundary_margin >= 0`` and below half the area's smallest
    side (a robot with the boundary barrier on must start that far inside the walls);
    ``collision_sharing >= 1``.

    Barrier forms (``docs/model.md``): ``collision_model`` ``relative`` (default) is the
    braking-distance barrier on the relative state of Wang, Ames and Egerstedt (2017),
    split reciprocally; ``paper`` keeps the position-only rows (23) with
    ``collision_sharing``, unsafe when the others move. ``boundary_model`` and
    ``no_fly_model``: ``braking`` (the same braking-distance barrier against a wall or a
    zone) or ``hocbf`` ((33)-(34) with ``gamma1``, ``gamma2``). ``class_k``: the outer
    class-K function of every second-order row, ``cubic`` (``gamma h^3``, as printed in
    (34)) or ``linear``. ``gamma_braking > 0``: the gamma of the braking-distance barriers;
    for a UAV at most ``1 / sqrt(a_max / 2)`` (cubic) or ``sqrt(a_max / 2)`` (linear), and
    ``gamma1`` with ``hocbf`` walls or zones at most what ``a_max`` can brake on the map
    (:mod:`heatmon_env.scenario_safety` checks these and the physics step).

    ``profile: paper`` sets the rows as the paper prints them (:data:`PAPER_ROWS`:
    collision rows (23) from the others' current positions, walls (24) and no-fly zones
    (32)-(34) as HOCBFs with ``gamma1 = gamma2 = 0.7`` and the cubic class-K term of (34));
    a row it sets may be repeated with the same value, a different value is refused.
    """

    profile: Literal["paper"] | None = Field(
        default=None, exclude_if=lambda p: p is None,
        description="'paper': the paper's rows (PAPER_ROWS); none: the fields as given")
    enabled: bool = True
    collision: bool = True
    boundary: bool = True
    no_fly: bool = True
    gamma1: Positive = 0.7
    gamma2: Positive = 0.7
    boundary_margin: NonNegative = Field(
        default=0.0, description="walls moved inwards by it; < half the area's smallest side")
    collision_sharing: Annotated[float, finite_number(ge=1.0)] = Field(
        default=2.0, description="paper collision model only. 1: others static; 2: reciprocal"
    )
    collision_model: Literal["relative", "paper"] = "relative"
    boundary_model: Literal["braking", "hocbf"] = "braking"
    no_fly_model: Literal["braking", "hocbf"] = "hocbf"
    class_k: Literal["cubic", "linear"] = "cubic"
    gamma_braking: Positive = 1.0

    @model_validator(mode="before")
    @classmethod
    def _profile(cls, data: Any) -> Any:
        if not isinstance(data, dict) or data.get("profile") != "paper":
            return data
        data = dict(data)
        for key, value in PAPER_ROWS.items():
            given = data.setdefault(key, value)
            if not _same(given, value):
                raise ValueError(f"{key}: profile 'paper' sets {value!r}, got {given!r}"
                                 f" (drop the field or the profile)")
        return data


def _same(given: Any, value: Any) -> bool:
    """``given`` (as a file gives it: ``"0.70"`` for 0.7) equals the profile's ``value``."""
    if isinstance(value, float) and not isinstance(given, bool):
        try:
            return float(given) == value
        except (TypeError, ValueError):
            return False
    return given == value


#: The safety rows of the paper (Sec. III-F, V-A), set by ``SafetyConfig.profile: paper``.
PAPER_ROWS: dict[str, Any] = {"collision_model": "paper", "boundary_model": "hocbf",
                              "no_fly_model": "hocbf", "class_k": "cubic",
                              "gamma1": 0.7, "gamma2": 0.7}


class NoFlyZone(_Strict):
    """Circular zone ``||Pi p - o|| >= d`` of eq. (32): ``center`` ``[x, y]``, ``radius`` > 0.

    The centre may lie outside the area (a zone cutting a corner), each coordinate within
    ``[-MAX_LENGTH, MAX_LENGTH]``; the radius at most ``MAX_LENGTH``. No robot may start
    inside the zone.
    """

    center: list[Coord]
    radius: Length
    covers_pois: bool = Field(
        default=False,
        description="allow POIs inside the zone (the paper's V-A test occludes one on purpose)",
    )

    @field_validator("center")
    @classmethod
    def _center(cls, v: Vec) -> Vec:
        if len(v) != 2:
            raise ValueError(f"must be [x, y], got {v}")
        return v
