"""Moved to :mod:`heatmon_env.ext.comms.consensus` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.comms.consensus import (  # noqa: F401
    HeatEstimates,
    consensus_update,
    hermite_path,
    known_paths,
)
