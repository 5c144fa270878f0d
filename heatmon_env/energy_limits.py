"""Moved to :mod:`heatmon_env.ext.energy.limits` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.energy.limits import (  # noqa: F401
    ALPHA_FRACTION,
    DELTA_FRACTION,
    LAYER_CLEARANCE,
    SPEED_CAP_FRACTION,
    SPEED_GAIN,
    alpha,
    altitude_layers,
    layer_thickness,
    radial_gap_rate,
    rho_min,
    smoothed_edge,
    speed_cap,
    speed_envelope,
    start_energy,
    _SPEED_MAX,
    _SPEED_STEP,
)
