"""Moved to :mod:`heatmon_env.ext.energy.limits` (the extension's folder); these names are re-exported
here for code that imports them from the old place."""

from .ext.energy.limits import (  # noqa: F401
    DELTA_FRACTION,
    ALPHA_FRACTION,
    LAYER_CLEARANCE,
    SPEED_CAP_FRACTION,
    SPEED_GAIN,
    _SPEED_STEP,
    _SPEED_MAX,
    alpha,
    rho_min,
    smoothed_edge,
    start_energy,
    speed_envelope,
    speed_cap,
    radial_gap_rate,
    layer_thickness,
    altitude_layers,
)
