"""Moved to :mod:`heatmon_env.ext.energy.battery` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.energy.battery import (  # noqa: F401
    ABSENT_POSITION,
    Battery,
    charge,
    in_station,
    mask_absent,
    period_hooks,
    uav_drain,
    ugv_drain,
    _DRAIN,
    _NoPeriod,
    _Period,
    _uav_spend,
    _ugv_spend,
)
