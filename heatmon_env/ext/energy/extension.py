"""The env hooks of batteries (``energy:`` section): observation entries, the absent robots'
blocks, terminations, ``infos[agent]["battery"]``.

Observation (``energy:`` scenarios only; without the section the layout of
:class:`heatmon_env.parallel.HeatMonitoringEnv` is unchanged, entry for entry): the usual
``9 + 3 M + 15 (N - 1)`` entries, with the 15 entries of every absent other robot set to
0, followed by ``N`` entries: the own energy as a fraction of the capacity, then one
presence bit per other robot (scenario order; 1 while it is in the team).

Team shrink: a robot whose energy reaches 0 (:mod:`heatmon_env.energy`) gets
``terminated=True`` in the step in which it runs out (with its last observation, reward
and infos) and is removed from ``env.agents``; the episode goes on for the others. An
action given for it afterwards has nothing to move: it is dropped and counted, per agent,
in every present agent's ``infos[agent]["battery"]["ignored_actions"]`` (this episode's;
``battery_ignored_actions_<agent>`` in the arrays view), as a loop that acts on the keys of
the last observations does in the step after a robot ran out.
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np
from numpy.typing import NDArray

from ..base import Extension

__all__ = ["EXTENSION", "BatteryInfo", "EnergyExtension"]

F = NDArray[np.float64]


class BatteryInfo(TypedDict):
    """``infos[agent]["battery"]`` (``energy:`` scenarios only)."""

    energy: float  #: own energy [J]
    fraction: float  #: own energy / capacity
    charging: bool  #: charged during the last physics step
    charges: int  #: charging sessions begun since reset
    capacity: float
    stations: F  #: (S, 2) station centres
    radii: F  #: (S,)
    present: dict[str, bool]  #: every agent: still in the team
    #: every agent: actions given for it after it left the team, this episode (dropped)
    ignored_actions: dict[str, int]


class EnergyExtension(Extension):
    """The batteries as the env shows them (module docstring); the world runs them
    (:class:`heatmon_env.ext.energy.battery.Battery`, its physics-step hooks and the safety
    layer's energy row)."""

    section = "energy"

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.battery = env.world.battery
        self.n = env.world.n
        self.ignored = np.zeros(self.n, int)  # actions given for absent agents, this episode
        self._cols: tuple | None = None  # its columns of the layout, on first use

    def observation(self, layout: Any) -> None:
        """The block ``energy``: the own energy fraction, then a presence bit per other."""
        layout.add_block("energy")
        layout.add_field("energy", "fraction", 0.0, 1.0)
        layout.add_field("energy", "present", [0.0] * (self.n - 1), [1.0] * (self.n - 1))

    def observe(self, obs: NDArray[np.float64], view: Any) -> None:
        """An absent other robot's entries are zeros; the energy block."""
        b = self.battery
        if self._cols is None:
            lay = self.env.observation_layout
            self._cols = (lay.columns("others"), lay.columns("energy", "fraction")[0, 0],
                          lay.columns("energy", "present")[0])
        others, fraction, present = self._cols
        seen = b.present[view.others]  # (N, N - 1)
        if not seen.all():
            obs[:, others] *= seen[:, :, None]
        obs[:, fraction] = b.E / b.capacity
        obs[:, present] = seen

    def infos(self, infos: dict[str, dict], view: Any) -> None:
        """Add ``infos[agent]["battery"]`` (:class:`BatteryInfo`)."""
        b = self.battery
        env = self.env
        names = env.possible_agents
        if env.world.steps == 0:  # reset: a new episode counts afresh
            self.ignored[:] = 0
        present = {a: bool(b.present[i]) for i, a in enumerate(names)}
        ignored = {a: int(self.ignored[i]) for i, a in enumerate(names)}
        for ag, info in infos.items():
            j = env._index[ag]
            info["battery"] = {"energy": float(b.E[j]), "fraction": float(b.E[j] / b.capacity),
                               "charging": bool(b.charging[j]), "charges": int(b.charges[j]),
                               "capacity": b.capacity, "stations": b.stations.copy(),
                               "radii": b.radii.copy(), "present": present,
                               "ignored_actions": dict(ignored)}

    def check_actions(self, actions: Any) -> None:
        """Count the actions given for robots that have left the team (the world drops
        them: an absent robot issues nothing); a new episode counts afresh."""
        if self.env.world.steps == 0:
            self.ignored[:] = 0
        b, index = self.battery, self.env._index
        for ag in actions:
            j = index.get(ag)
            if j is not None and not b.present[j]:
                self.ignored[j] += 1

    def terminated(self, terms: dict[str, bool]) -> None:
        """Terminate the robots that ran out in the last step and drop them from
        ``env.agents``."""
        env = self.env
        names = env.possible_agents
        for j in self.battery.newly_absent:
            if names[j] in terms:
                terms[names[j]] = True
        present = self.battery.present
        env.agents = [a for a in env.agents if present[env._index[a]]]


EXTENSION = EnergyExtension
