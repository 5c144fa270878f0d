"""Packaged scenarios cut short for the tests that iterate over every config.

A scenario with POI events refuses a ``duration`` shorter than its events' times; the tests
that run each config for a few periods use :func:`short` to move the events into the
shortened episode in proportion (so the short run still sees them).
"""

from __future__ import annotations

from typing import Any

from heatmon_env.scenario import load_scenario


def short(name: str, duration: float) -> dict[str, Any]:
    """The packaged scenario ``name`` as a mapping with ``duration`` and, if it has events,
    every event time scaled by ``duration / T``."""
    d = load_scenario(name).model_dump()
    if d.get("events"):
        f = duration / d["duration"]
        ev = d["events"]
        for e in ev["add"] + ev["remove"] + ev["move"]:
            e["t"] *= f
        for w in (w for mv in ev["move"] for w in mv["path"]):
            w["t"] *= f
    d["duration"] = duration
    return d
