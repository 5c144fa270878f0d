"""Moved to :mod:`heatmon_env.ext.energy.extension` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.energy.extension import BatteryInfo, EnergyExtension  # noqa: F401
