"""Moved to :mod:`heatmon_env.ext.comms.extension` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.comms.extension import (  # noqa: F401
    Comms,
    _TAG,
)
