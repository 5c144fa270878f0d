"""The extensions: scenario section -> folder under :mod:`heatmon_env.ext`.

One line per extension. A folder holds ``schema.py`` with ``FIELD`` (the pydantic
annotation and default of its scenario section) and ``check(scenario)`` (its cross-field
checks, run after the world's), and ``extension.py`` with ``EXTENSION``, its
:class:`~heatmon_env.ext.base.Extension` subclass. The scenario reads the schemas when it is
built; the envs build the extensions. The order is the order in which the hooks run.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

__all__ = ["EXTENSIONS", "extension_classes", "schema_module"]

EXTENSIONS: dict[str, str] = {
    "communication": "comms",
    "events": "events",
    "energy": "energy",
    "noise": "noise",
}


def schema_module(section: str) -> ModuleType:
    """The ``schema`` module of a section's folder."""
    return importlib.import_module(f"{__package__}.{EXTENSIONS[section]}.schema")


def extension_classes() -> list[type[Any]]:
    """Every registered extension's class, in the registry's order."""
    return [importlib.import_module(f"{__package__}.{folder}.extension").EXTENSION
            for folder in EXTENSIONS.values()]
