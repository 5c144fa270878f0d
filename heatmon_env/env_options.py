"""The env's own keyword options, and its scenario overrides given as keywords.

:func:`merge_overrides` tells the env's options from scenario fields, so that a keyword
that is neither is refused in one line listing both.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

from .info_arrays import INFO_MODES
from .scenario import Scenario, ScenarioError, load_scenario

__all__ = ["DEFAULT_CONFIG", "OPTIONS", "check_info_mode", "merge_overrides", "with_max_cycles"]

#: the env's own keywords (everything else is a scenario field)
OPTIONS = ("render_mode", "action_mode", "invalid_action", "info_mode", "max_cycles",
           "overrides", "backend")
#: the scenario of ``parallel_env()`` called without one (PettingZoo's tests do)
DEFAULT_CONFIG = "single_uav"


def check_info_mode(info_mode: str) -> str:
    """``info_mode`` itself, or a ``ValueError`` naming the allowed values."""
    if info_mode not in INFO_MODES:
        raise ValueError(f"info_mode: must be 'arrays' or 'structured', got {info_mode!r}")
    return info_mode


def merge_overrides(overrides: Mapping[str, Any] | None,
                    field_overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario overrides of both forms; a keyword that names no scenario field is
    refused here, where the env's options are known."""
    fields = Scenario.model_fields
    for key in field_overrides:
        if key.split(".")[0] not in fields:
            raise ScenarioError(
                f"{key}: neither an env option ({', '.join(OPTIONS)}) nor a scenario field"
                f" ({', '.join(fields)})")
    both = sorted(set(overrides or {}) & set(field_overrides))
    if both:
        raise ScenarioError(f"{both[0]}: given both in overrides and as a keyword")
    return {**(overrides or {}), **field_overrides}


def with_max_cycles(config: Any, max_cycles: int | None,
                    overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` with ``duration`` set to ``max_cycles`` control periods (PettingZoo's
    name for the episode length, as in its MPE environments); unchanged when None."""
    if max_cycles is None:
        return overrides
    if (isinstance(max_cycles, bool) or not isinstance(max_cycles, numbers.Integral)
            or max_cycles < 1):
        raise ValueError(f"max_cycles: must be an integer >= 1 (control periods), "
                         f"got {max_cycles!r}")
    if "duration" in overrides:
        raise ScenarioError("max_cycles: given together with duration; give one of them")
    control_dt = load_scenario(config, **overrides).control_dt  # as overridden, if it is
    return {**overrides, "duration": int(max_cycles) * control_dt}
