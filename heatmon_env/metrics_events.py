"""Moved to :mod:`heatmon_env.ext.events.metrics` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.events.metrics import (  # noqa: F401
    compute_lifetime_metrics,
)
