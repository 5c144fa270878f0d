"""Moved to :mod:`heatmon_env.ext.energy.battery` (the extension's folder); these names are re-exported
here for code that imports them from the old place."""

from .ext.energy.battery import (  # noqa: F401
    ABSENT_POSITION,
    uav_drain,
    ugv_drain,
    charge,
    in_station,
    _uav_spend,
    _ugv_spend,
    _DRAIN,
    Battery,
    mask_absent,
    period_hooks,
    _NoPeriod,
    _Period,
)
