"""Moved to :mod:`heatmon_env.ext.events.schedule` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.events.schedule import (  # noqa: F401
    POISchedule,
    POIState,
    identity_view,
)
