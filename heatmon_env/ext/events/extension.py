"""The env hooks of POIs that come and go (``events:``).

The world replays the timeline (:class:`heatmon_env.ext.events.schedule.POISchedule`, called
by :class:`heatmon_env.world.World` at reset and after every period). Here: every POI slot
of the observation gets a presence bit (1 while it holds a POI) and an empty slot is shown as
zeros; without a ground station (``communication.heat_map: consensus``) each agent's heat
estimate follows the timeline too: a slot whose POI appears (or empties) starts from the
world's value (the new POI's ``xi0``, known to all, or 0), and the estimates are integrated
with the POIs where they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..base import Extension

__all__ = ["EXTENSION", "EventsExtension"]


class EventsExtension(Extension):
    """POI slots' presence bits, empty slots hidden, estimates that follow the timeline."""

    section = "events"

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self._ids = env.world.poi_ids.copy()
        self._cols: NDArray[np.int64] | None = None  # its columns of the layout

    def observation(self, layout: Any) -> None:
        layout.add_field("pois", "present", 0.0, 1.0)

    def reset(self, seed: int | None) -> None:
        self._ids = self.env.world.poi_ids.copy()

    def after_period(self) -> None:
        """A slot's POI changed (added, removed): the agents' estimates of it restart."""
        w = self.env.world
        comms = getattr(self.env, "_comms", None)
        changed = w.poi_ids != self._ids
        self._ids = w.poi_ids.copy()
        if comms is None or not comms.consensus:
            return
        est = comms.estimates
        est.set_pois(w.poi_xy, changed, w.xi)

    def tell(self, view: Any) -> None:
        view.hidden_pois = ~self.env.world.poi_active

    def observe(self, obs: NDArray[np.float64], view: Any) -> None:
        if self._cols is None:
            self._cols = self.env.observation_layout.columns("pois", "present")[:, 0]
        obs[:, self._cols] = self.env.world.poi_active


EXTENSION = EventsExtension
