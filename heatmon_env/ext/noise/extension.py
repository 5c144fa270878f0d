"""The env hooks of measurement noise (``noise:``, :mod:`.schema`).

Every control period each agent j is told, in its observation and its ``infos``:

* its own position ``p_j + e_p`` with ``e_p ~ N(0, position^2)`` per axis (``z`` kept at 0
  for a planar robot); the POI and other-robot entries are relative to it;
* the heats ``xi + e_xi``, ``e_xi ~ N(0, heat^2)`` per POI (added to whatever it is told:
  the ground station's map, or its own estimate under consensus);
* the others' curves with ``N(0, curve^2)`` added to every control point coordinate (to the
  ones its messages carry when a network runs before it).

Velocities, headings and the others' positions are told as they are. The draws come from a
generator seeded by the env's ``reset(seed=...)`` and a tag of its own, so the same seed
gives the same noise and the noise does not change any other seeded stream.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..base import Extension

__all__ = ["EXTENSION", "NoiseExtension"]

_TAG = 0x6E6F6973  # mixes this stream apart from the network's and the POIs'


class NoiseExtension(Extension):
    """Seeded Gaussian noise on what each agent measures and is told (module docstring)."""

    section = "noise"

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        cfg = env.scenario.noise
        self.std_p, self.std_xi, self.std_cp = cfg.position, cfg.heat, cfg.curve
        team = env.world.team
        self._axes = np.array([[1.0, 1.0, 1.0 if pl.axes == 3 else 0.0]
                               for pl in team.plants])  # planar robots: no z error
        self._seeds: np.random.SeedSequence | None = None
        self.rng = np.random.default_rng(0)
        self._told: tuple[int, Any] | None = None  # (step, view) drawn for this period

    def reset(self, seed: int | None) -> None:
        if seed is not None or self._seeds is None:
            self._seeds = np.random.SeedSequence(None if seed is None else [int(seed), _TAG])
        self.rng = np.random.default_rng(self._seeds.spawn(1)[0])
        self._told = None

    def tell(self, view: Any) -> None:
        n, rng = len(view.others), self.rng
        if self.std_p > 0:  # its own row of the positions it knows: its measurement
            d = np.arange(n)
            view.known_p[d, d] += self.std_p * rng.standard_normal((n, 3)) * self._axes
        if self.std_xi > 0:
            view.xi += self.std_xi * rng.standard_normal(view.xi.shape)
        if self.std_cp > 0:
            eye = np.eye(n, dtype=bool)[:, :, None, None]  # its own curve is its own
            err = self.std_cp * rng.standard_normal(view.known_cp.shape)
            view.known_cp += np.where(eye, 0.0, err * self._axes[None, :, None, :])

    def infos(self, infos: dict[str, dict], view: Any) -> None:
        """The same noisy values in ``infos``: ``position``, ``xi``, the others' curves."""
        env = self.env
        names = env.possible_agents
        own = view.p
        for ag, info in infos.items():
            j = env._index[ag]
            info["position"] = own[j]
            xi = view.xi[j].copy()
            xi.flags.writeable = False
            info["xi"] = xi
            for r in view.others[j]:
                o = info["others"].get(names[r])
                if o is not None:
                    o["control_points"] = view.known_cp[j, r].copy()


EXTENSION = NoiseExtension
