"""The ``noise:`` section: seeded measurement noise on what each robot knows.

Layout (every standard deviation a finite number >= 0, at most 10^5; all 0 by default)::

    noise:
      position: 0.05    # std of each robot's measured own position, per axis [m]
      heat: 0.5         # std of each heat a robot is told (ground station or estimate)
      curve: 0.02       # std of each control point of the curves it receives [m]

The noise is drawn afresh every control period, independently per robot, axis, POI and
control point, from a generator seeded by the env's ``reset(seed=...)`` (the same seed, the
same noise). It changes what the agents observe and are told (observations and infos),
never the world: the heats, rewards, metrics and the safety layer use the true states, so
the safety guarantee does not depend on it. A planar robot's z stays 0.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from ...limits import MAX_LENGTH
from ...scenario_parts import _Strict, bounded

__all__ = ["FIELD", "Noise", "check"]

Std = bounded(0.0, MAX_LENGTH)


class Noise(_Strict):
    """Standard deviations of the measurement noise (module docstring)."""

    position: Std = Field(default=0.0, description="own position, per axis [m]")
    heat: Std = Field(default=0.0, description="each heat told")
    curve: Std = Field(default=0.0, description="each received control point, per axis [m]")


#: the section of the scenario (:mod:`heatmon_env.ext.registry`)
FIELD = (Noise | None, Field(default=None, exclude_if=lambda e: e is None))


def check(scenario: Any) -> None:
    """No cross-field checks: any standard deviation the section accepts is safe."""
