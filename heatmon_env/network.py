"""Moved to :mod:`heatmon_env.ext.comms.network` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.comms.network import (  # noqa: F401
    Message,
    Network,
    Transmission,
    adjacency,
)
