"""Moved to :mod:`heatmon_env.ext.events.schema` (the extension's folder); these names are re-exported
here for code that imports them from the old place."""

from .ext.events.schema import (  # noqa: F401
    _planar,
    AddPOI,
    RemovePOI,
    Waypoint,
    MovePOI,
    Events,
    event_step,
    _lifetimes,
    slot_plan,
    _inside,
    _segment_clear,
    check_events,
)
