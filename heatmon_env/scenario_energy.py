"""Moved to :mod:`heatmon_env.ext.energy.schema` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.energy.schema import (  # noqa: F401
    DELTA_FRACTION,
    Energy,
    Station,
    UAVDrain,
    UGVDrain,
    check_energy,
    energy_per_metre,
    layer_gap,
    uav_layers,
    _check_barrier,
)
