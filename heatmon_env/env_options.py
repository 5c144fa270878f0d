"""The environment's keyword options, told apart from scenario overrides."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .scenario import Scenario, ScenarioError

__all__ = ["OPTIONS", "merge_overrides"]

OPTIONS = ("render_mode", "action_mode", "invalid_action", "overrides")  # the env's own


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
