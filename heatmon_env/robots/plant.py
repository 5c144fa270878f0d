"""The plant protocol: what a robot kind gives the world, and the registry by ``kind``.

A robot kind is one :class:`Plant` subclass in its own module, registered under the
scenario's ``kind`` tag with :func:`register_plant`. A plant acts on the rows of the team's
arrays that hold its robots (``g``, an index array or a slice), so a team of one kind
runs each law once over all of its robots. Each method is one piece of Sec. IV:

* :meth:`Plant.load` -- a robot's parameters into the team's arrays;
* :meth:`Plant.start` -- the state at rest at its start;
* :meth:`Plant.input_box` -- the bound (25) of each safety-QP variable;
* :meth:`Plant.track` -- the low-level tracker's nominal input;
* :meth:`Plant.brake` -- the defined safe input of a failed safety QP;
* :meth:`Plant.integrate` -- the plant over one physics step, input held;
* :meth:`Plant.velocity_bound` -- the largest speed per axis it reaches in the area;
* :attr:`Plant.symbolic` -- the plant written for numpy and CasADi alike (the fused and the
  compiled periods build on it), or None when the kind runs the numpy loop only.

``team`` is the :class:`heatmon_env.robots.team.Team` whose arrays (``p, v, theta`` and
the parameters) the plant reads and writes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["PLANTS", "Plant", "plant", "register_plant"]

F = NDArray[np.float64]
Rows = NDArray[np.int64] | slice


class Plant:
    """One robot kind (module docstring). Subclasses set :attr:`kind` and :attr:`axes`."""

    kind: ClassVar[str] = ""
    #: axes the tracked point moves in: 3 (x, y, z) or 2 (the plane, z = 0)
    axes: ClassVar[int] = 3
    #: ``(p, v, u, dt) -> (p1, v1, mid)`` on numpy arrays or CasADi expressions, or None
    symbolic: ClassVar[Callable[..., tuple[Any, Any, Any]] | None] = None

    def load(self, team: Any, j: int, robot: Any) -> None:
        """Write robot ``j``'s parameters (its validated config) into the team's arrays."""
        raise NotImplementedError

    def start(self, team: Any, g: Rows) -> None:
        """Put robots ``g`` at rest at their starts (``team.start`` rows)."""
        raise NotImplementedError

    def input_box(self, team: Any, g: Rows) -> F:
        """Bound of each of the three safety-QP variables of robots ``g``, (len g, 3)."""
        raise NotImplementedError

    def track(self, team: Any, g: Rows, p_d: F, v_d: F, a_d: F, u: F) -> None:
        """Write the trackers' nominal inputs of robots ``g`` into ``u[g]``."""
        raise NotImplementedError

    def brake(self, team: Any, g: Rows, u: F) -> None:
        """Write the safe input of a failed safety QP of robots ``g`` into ``u[g]``."""
        raise NotImplementedError

    def integrate(self, team: Any, g: Rows, u: F, dt: float, mid: F) -> None:
        """Advance robots ``g`` by ``dt`` with ``u[g]`` held; their positions at ``dt / 2``
        into ``mid[g]``."""
        raise NotImplementedError

    def velocity_bound(self, robot: Any, sides: F) -> F:
        """The largest ``|v|`` per axis (3,) the robot reaches while it stays in an area of
        ``sides`` ``(lx, ly, lz)`` [m/s]."""
        raise NotImplementedError


PLANTS: dict[str, Plant] = {}


def register_plant(cls: type[Plant]) -> type[Plant]:
    """Class decorator: register a plant under its ``kind``."""
    if not cls.kind or cls.kind in PLANTS:
        raise ValueError(f"plant kind: must be new and not empty, got {cls.kind!r}")
    PLANTS[cls.kind] = cls()
    return cls


def plant(kind: str) -> Plant:
    """The registered plant of ``kind``."""
    try:
        return PLANTS[kind]
    except KeyError:
        raise ValueError(f"kind: no robot kind {kind!r}; the kinds are"
                         f" {', '.join(sorted(PLANTS))}") from None
