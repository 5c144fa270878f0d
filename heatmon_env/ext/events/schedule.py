"""POIs that come and go: the timeline of a scenario's ``events:`` section at run time.

:class:`POISchedule` turns the validated events (:mod:`heatmon_env.scenario_events`) and
the episode's initial POIs into, per control step ``k``, which slots hold a POI (the
``active`` mask), which POI id each holds, where the POIs are, and which appear now (their
heat starts at their ``xi0``). The world (:class:`heatmon_env.world.World`) calls
:meth:`POISchedule.apply` at ``reset`` and after every period; everything here is numpy.

Discretisation: an add or a removal at ``t`` takes effect at step ``ceil(t / control_dt)``
(:func:`heatmon_env.scenario_events.event_step`); a moving POI's position is evaluated on
its path at ``t_k = k control_dt`` and held over the period ``[t_k, t_k+1)`` (what the
agents observe at ``t_k`` is what the heats are integrated with).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...heat import l_max_for_area
from ...scenario import Scenario
from .schema import event_step, slot_plan

__all__ = ["POISchedule", "POIState", "identity_view"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class POIState:
    """The POIs at one control step, per slot (``M_max`` of them).

    Attributes
    ----------
    active : (M_max,) bool, the slot holds a POI.
    ids : (M_max,) int, the POI id in each slot (-1 when empty).
    xy : (M_max, 2) positions (an empty slot keeps its last position, unobserved).
    appear : (M_max,) bool, the slot's POI appears at this step (its heat starts at xi0).
    """

    active: NDArray[np.bool_]
    ids: NDArray[np.int64]
    xy: F
    appear: NDArray[np.bool_]


class POISchedule:
    """The POI timeline of one scenario with events.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario whose ``events`` is set.
    """

    def __init__(self, scenario: Scenario) -> None:
        ev = scenario.events
        if ev is None:
            raise ValueError("events: the scenario has no events section")
        self.dt = scenario.control_dt
        self.m0 = scenario.pois.count
        self.m = scenario.poi_slots
        self.area = (scenario.area.lx, scenario.area.ly)
        self.slot, _ = slot_plan(ev, self.m0, self.dt)
        n_ids = len(self.slot)
        self.n_ids = n_ids
        self.on = np.array([0] * self.m0 + [event_step(a.t, self.dt) for a in ev.add], int)
        self.off = np.full(n_ids, np.iinfo(np.int64).max, dtype=np.int64)
        for r in ev.remove:
            self.off[r.poi] = event_step(r.t, self.dt)
        self.add_xy = np.array([a.position for a in ev.add], float).reshape(-1, 2)
        self.add_xi0 = np.array([a.xi0 for a in ev.add], float)
        self.paths = {mv.poi: (np.r_[mv.t, [w.t for w in mv.path]],
                               np.array([w.position for w in mv.path], float))
                      for mv in ev.move}
        self.base_xy = np.zeros((n_ids, 2))
        self.xi0 = np.zeros(n_ids)

    def start(self, poi_xy: F, xi0: F) -> tuple[F, F, F]:
        """Bind the episode's initial POIs; slot arrays for the world.

        Parameters
        ----------
        poi_xy : (M, 2), xi0 : (M,)
            The initial POIs of the episode (:func:`heatmon_env.scenario.resolve_pois`).

        Returns
        -------
        slot_xy : (M_max, 2) positions at t = 0 (an empty slot at its first POI's place).
        slot_xi0 : (M_max,) initial heats (0 in an empty slot).
        l_max : (M_max,) per slot the largest distance from any place a POI of the slot
            takes to an area corner (SPEC decision 3 over the slot's whole timeline: the
            distance to the farthest corner is convex, so its maximum on a path is at a
            waypoint).
        """
        self.base_xy = np.vstack([np.asarray(poi_xy, float), self.add_xy])
        self.xi0 = np.r_[np.asarray(xi0, float), self.add_xi0]
        l_max = np.zeros(self.m)
        slot_xy = np.zeros((self.m, 2))
        placed = np.zeros(self.m, bool)
        for i in range(self.n_ids):
            s = self.slot[i]
            pts = [self.base_xy[i]] + list(self.paths.get(i, (None, np.zeros((0, 2))))[1])
            l_max[s] = max(l_max[s], float(np.max(l_max_for_area(np.array(pts), *self.area))))
            if not placed[s]:
                slot_xy[s], placed[s] = self.base_xy[i], True
        l_max[~placed] = float(np.hypot(*self.area))  # a slot no POI uses
        st = self.state(0, slot_xy)
        return st.xy, np.where(st.active, self.xi0[np.maximum(st.ids, 0)], 0.0), l_max

    def apply(self, world: Any) -> None:
        """Apply the events of ``world.steps`` to a :class:`heatmon_env.world.World`: the
        mask and POI ids, the positions, a new POI's heat from its ``xi0``; an absent POI has
        heat 0 and weighs 0 in the cost (``World.set_pois``)."""
        st = self.state(world.steps, world.poi_xy)
        xi = np.where(st.appear, self.xi0[np.maximum(st.ids, 0)], world.xi)
        xi[~st.active] = 0.0
        world.xi, world.poi_active, world.poi_ids = xi, st.active, st.ids
        world.set_pois(st.xy, world.xi0, world.gains)

    def position(self, i: int, t: float) -> F:
        """Position of POI ``i`` at time ``t``: its place, or on its path (linear)."""
        if i not in self.paths:
            return self.base_xy[i].copy()
        ts, pts = self.paths[i]
        pts = np.vstack([self.base_xy[i], pts])
        return np.array([np.interp(t, ts, pts[:, 0]), np.interp(t, ts, pts[:, 1])])

    def alive(self, k: int) -> NDArray[np.bool_]:
        """(n_ids,) which POI ids exist at step ``k``."""
        return (self.on <= k) & (k < self.off)

    def state(self, k: int, last_xy: F) -> POIState:
        """The slots at step ``k``; ``last_xy`` (M_max, 2) are the slots' previous positions."""
        active = np.zeros(self.m, bool)
        ids = np.full(self.m, -1, dtype=np.int64)
        xy = np.array(last_xy, float)
        appear = np.zeros(self.m, bool)
        t = k * self.dt
        for i in np.flatnonzero(self.alive(k)):
            s = self.slot[i]
            active[s], ids[s] = True, i
            xy[s] = self.position(int(i), t)
            appear[s] = self.on[i] == k
        return POIState(active, ids, xy, appear)


def identity_view(poi_track: F, poi_id: NDArray[np.int64], n_ids: int | None = None
                  ) -> tuple[F, NDArray[np.bool_]]:
    """Per POI id, its positions and whether it exists, from per-slot records.

    Parameters
    ----------
    poi_track : (K, M_max, 2) slot positions at each sample.
    poi_id : (K, M_max) the POI id in each slot (-1 empty).
    n_ids : int, optional
        Number of POI ids (default: the largest id + 1).

    Returns
    -------
    xy : (K, P, 2) positions of each id (its slot's when it exists, else its nearest
        existing sample's, unused by the metrics).
    alive : (K, P) bool.
    """
    poi_track = np.asarray(poi_track, float)
    poi_id = np.asarray(poi_id, np.int64)
    k = poi_id.shape[0]
    p = int(poi_id.max()) + 1 if n_ids is None else int(n_ids)
    xy = np.zeros((k, max(p, 0), 2))
    alive = np.zeros((k, max(p, 0)), bool)
    rows, slots = np.nonzero(poi_id >= 0)
    ids = poi_id[rows, slots]
    xy[rows, ids] = poi_track[rows, slots]
    alive[rows, ids] = True
    for i in range(p):  # fill absent samples with the nearest existing one (finite, unused)
        live = np.flatnonzero(alive[:, i])
        if live.size:
            near = live[np.clip(np.searchsorted(live, np.arange(k)), 0, live.size - 1)]
            xy[:, i] = xy[near, i]
    return xy, alive
