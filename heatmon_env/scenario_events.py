"""Moved to :mod:`heatmon_env.ext.events.schema` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.events.schema import (  # noqa: F401
    AddPOI,
    Events,
    MovePOI,
    RemovePOI,
    Waypoint,
    check_events,
    event_step,
    slot_plan,
    _inside,
    _lifetimes,
    _planar,
    _segment_clear,
)
