"""The observation as a list of named blocks, what each agent is told, and the bounds.

An agent's observation is the concatenation of the blocks of an
:class:`ObservationLayout`: the world's three (``own``, ``pois``, ``others``), then those
the extensions append (:mod:`heatmon_env.ext`). A block has ``items`` (1, the POI slots,
the other robots) of the same named fields; an extension may also add a field to every
item of a block (the POI slots' presence bit of ``events:``). Nothing outside this module
computes an offset: :meth:`ObservationLayout.columns` names them. The values come from a
:class:`View`, what each agent is told (the world's truth, changed in place by the
extensions' ``tell`` hooks: messages, estimates, noise). :func:`velocity_bound` derives the
Box bound of the velocity entries from the scenario; :func:`observation_index` gives the
world's layout as one gather (for the batched env, which runs it without extensions).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .robots import plant

__all__ = ["Block", "ObservationLayout", "View", "clip_to_box", "observation_index",
           "velocity_bound", "world_layout"]


def clip_to_box(obs: NDArray[np.float32], lo: NDArray[np.float32], hi: NDArray[np.float32],
                zero_cols: NDArray[np.int64] | None = None) -> NDArray[np.bool_]:
    """Clip observations ``(K, D)`` to ``[lo, hi]`` in place and set ``zero_cols`` (empty
    POI slots) to 0; return, per row, whether any other entry lay outside (was clipped)."""
    outside = ((obs < lo) | (obs > hi))
    if zero_cols is not None:
        outside[:, zero_cols] = False
    np.minimum(np.maximum(obs, lo, out=obs), hi, out=obs)
    if zero_cols is not None:
        obs[:, zero_cols] = 0.0
    return outside.any(axis=1)


def velocity_bound(scenario: Any) -> NDArray[np.float64]:
    """The largest ``|v|`` per axis (x, y, z) a robot of the scenario reaches while it stays
    in the area [m/s]: the observation's velocity bound (the largest over the robots).

    A UAV's input is saturated at ``a_max`` per axis (25) whatever its tracker or safety
    filter asks, so moving at ``v`` along an axis it needs ``v^2 / (2 a_max)`` to stop: a
    UAV whose speed on axis k exceeds ``sqrt(2 a_max L_k)`` (``L = lx, ly, lz``) leaves the
    area. Neither ``v_xy_max`` nor ``v_z_max`` bounds it: they are the NMPC's box, and the
    tracker (27) follows any reference, overshooting it. A UGV's point P moves at
    ``sqrt(v^2 + (b omega)^2) <= sqrt(v_max^2 + (b omega_max)^2)`` (30) in the plane, and
    not at all in z. A robot beyond the bound (one that leaves the area: its boundary
    barrier off, or a violation) is clipped to it, and the env counts the clip
    (``infos[agent]["observation_clips"]``).
    """
    a = scenario.area
    sides = np.array([a.lx, a.ly, a.lz], float)
    bound = np.zeros(3)
    for r in scenario.robots:
        bound = np.maximum(bound, plant(r.kind).velocity_bound(r, sides))
    return bound


@dataclass
class Block:
    """A named part of the observation: ``items`` rows of the same named fields."""

    name: str
    items: int
    fields: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = field(
        default_factory=dict)  # name -> (lo, hi), each of the field's width

    @property
    def width(self) -> int:
        """Entries per item."""
        return sum(len(lo) for lo, _ in self.fields.values())


class ObservationLayout:
    """The observation's blocks, in order (module docstring)."""

    def __init__(self) -> None:
        self.blocks: dict[str, Block] = {}

    def add_block(self, name: str, items: int = 1) -> Block:
        """Append an empty block; fill it with :meth:`add_field`."""
        if name in self.blocks:
            raise ValueError(f"observation block {name!r}: already in the layout")
        self.blocks[name] = b = Block(name, int(items))
        return b

    def add_field(self, block: str, name: str, lo: Any, hi: Any) -> None:
        """Add a field (bounds ``lo``, ``hi``, one per entry) to every item of ``block``."""
        lo, hi = np.atleast_1d(np.asarray(lo, float)), np.atleast_1d(np.asarray(hi, float))
        self.blocks[block].fields[name] = (lo, hi)

    @property
    def size(self) -> int:
        """Entries of one agent's observation."""
        return sum(b.items * b.width for b in self.blocks.values())

    def columns(self, block: str, name: str | None = None) -> NDArray[np.int64]:
        """The entries of a block, (items, width), or of one of its fields, (items, w)."""
        off = 0
        for b in self.blocks.values():
            if b.name == block:
                cols = off + np.arange(b.items * b.width).reshape(b.items, b.width)
                if name is None:
                    return cols
                at = 0
                for f, (lo, _) in b.fields.items():
                    if f == name:
                        return cols[:, at:at + len(lo)]
                    at += len(lo)
                raise KeyError(f"observation block {block!r} has no field {name!r}")
            off += b.items * b.width
        raise KeyError(f"no observation block {block!r}")

    def bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The Box bounds of one agent's observation, float32."""
        lo = [np.tile(np.concatenate([f[0] for f in b.fields.values()]), b.items)
              for b in self.blocks.values()]
        hi = [np.tile(np.concatenate([f[1] for f in b.fields.values()]), b.items)
              for b in self.blocks.values()]
        return np.concatenate(lo).astype(np.float32), np.concatenate(hi).astype(np.float32)

    def world_columns(self) -> NDArray[np.int64] | slice:
        """The entries of the world's fields (:func:`world_layout`) in the order of the
        gather :func:`observation_index` (a slice when no extension added a field to them)."""
        cols = [self.columns(b, f) for b, fs in _WORLD_FIELDS.items() for f in fs]
        per_block, at = [], 0
        for b, fs in _WORLD_FIELDS.items():
            per_block.append(np.concatenate(cols[at:at + len(fs)], axis=1).ravel())
            at += len(fs)
        out = np.concatenate(per_block)
        if np.array_equal(out, np.arange(out.size)):
            return slice(0, out.size)
        return out


class View:
    """What each agent j is told now, the world's truth at first; the extensions' ``tell``
    hooks change it in place.

    Row j of each array is agent j's: ``known_p`` (N, N, 3) the positions it knows of every
    robot (``known_p[j, j]`` its own measured position, from which its observation's relative
    entries are taken), ``known_cp`` (N, N, 4, 3) the last curves it knows, ``xi`` (N, M) the
    heats it is told. They are views into one source matrix (a row per agent), from which the
    world's blocks are gathered at once. ``others`` (N, N - 1): the other robots of each
    agent, scenario order; ``hidden_pois`` (M,): POI slots shown as zeros, or None.
    """

    def __init__(self, src: NDArray[np.float64], n: int, m: int,
                 others: NDArray[np.int64]) -> None:
        self.src = np.empty((n, src.size))
        self.src[:] = src
        at = _offsets(n, m)
        self.known_p = self.src[:, :3 * n].reshape(n, n, 3)
        self.known_cp = self.src[:, at["cp"]:at["cp"] + 12 * n].reshape(n, n, 4, 3)
        self.xi = self.src[:, at["xi"]:at["xi"] + m]
        self.others = others
        self.hidden_pois: NDArray[np.bool_] | None = None
        self.steps = 0  # the world's periods when told (set by of_world)
        self._diag = np.arange(n)

    @classmethod
    def of_world(cls, world: Any, t_frac: float, others: NDArray[np.int64]) -> View:
        """The world's truth, told to every agent."""
        team = world.team
        th = team.theta
        src = np.concatenate([team.p.ravel(), team.v.ravel(), np.cos(th), np.sin(th),
                              [t_frac], world.poi_xy.ravel(), world.xi,
                              world.control_points.ravel(), [0.0]])
        view = cls(src, world.n, world.m, others)
        view.steps = int(world.steps)
        return view

    @property
    def p(self) -> NDArray[np.float64]:
        """Each agent's own measured position, (N, 3) (a copy; write ``known_p[j, j]``)."""
        return self.known_p[self._diag, self._diag]

    def world_blocks(self, plus: NDArray[np.int64], minus: NDArray[np.int64]
                     ) -> NDArray[np.float64]:
        """The world's fields of every agent's observation, (N, entries), one gather."""
        rows = self._diag[:, None]
        return self.src[rows, plus] - self.src[rows, minus]


@functools.lru_cache(maxsize=64)
def _offsets(n: int, m: int) -> dict[str, int]:
    """Where each part of the source vector of :func:`observation_index` starts."""
    mu = 8 * n + 1
    return {"p": 0, "v": 3 * n, "cos": 6 * n, "sin": 7 * n, "t": 8 * n, "mu": mu,
            "xi": mu + 2 * m, "cp": mu + 3 * m, "zero": mu + 3 * m + 12 * n}


#: the world's fields of each block, in the order of :func:`observation_index`
_WORLD_FIELDS = {"own": ("p", "v", "cos", "sin", "t"), "pois": ("mu", "xi"),
                 "others": ("p", "cp")}


def world_layout(n: int, m: int, area: Any, velocity: NDArray[np.float64],
                 heats: tuple[float, float]) -> ObservationLayout:
    """The world's blocks: ``own`` (p, v, cos, sin, t), ``pois`` (mu - Pi p, xi) per POI
    slot, ``others`` (p_r - p, control points - p) per other robot, with their bounds."""
    span = float(max(area.lx, area.ly, area.lz))
    lay = ObservationLayout()
    lay.add_block("own")
    for f, lo, hi in (("p", [0.0] * 3, [area.lx, area.ly, area.lz]), ("v", -velocity, velocity),
                      ("cos", -1.0, 1.0), ("sin", -1.0, 1.0), ("t", 0.0, 1.0)):
        lay.add_field("own", f, lo, hi)
    lay.add_block("pois", m)
    lay.add_field("pois", "mu", [-span] * 2, [span] * 2)
    lay.add_field("pois", "xi", heats[0], heats[1])
    lay.add_block("others", n - 1)
    lay.add_field("others", "p", [-span] * 3, [span] * 3)
    lay.add_field("others", "cp", [-span] * 12, [span] * 12)
    return lay


def observation_index(n: int, m: int, mask: bool = False
                      ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Gather indices of every agent's observation (layout in the docstring of
    :class:`heatmon_env.parallel.HeatMonitoringEnv`).

    Observations are ``src[plus] - src[minus]`` with ``src = [p (3 N), v (3 N),
    cos theta (N), sin theta (N), t / T, mu (2 M), xi (M), control points (12 N), 0]``
    and, with ``mask`` (events), the POI mask ``(M)`` after the 0.
    """
    at = _offsets(n, m)
    P, V, C, S, T = at["p"], at["v"], at["cos"], at["sin"], at["t"]
    MU, XI, CP, Z = at["mu"], at["xi"], at["cp"], at["zero"]
    plus, minus = [], []
    for j in range(n):
        pl = [P + 3 * j + d for d in range(3)] + [V + 3 * j + d for d in range(3)]
        pl += [C + j, S + j, T]
        mi = [Z] * 9
        for i in range(m):
            pl += [MU + 2 * i, MU + 2 * i + 1, XI + i] + [Z + 1 + i] * mask
            mi += [P + 3 * j, P + 3 * j + 1, Z] + [Z] * mask
        for r in range(n):
            if r == j:
                continue
            pl += [P + 3 * r + d for d in range(3)]
            mi += [P + 3 * j + d for d in range(3)]
            pl += [CP + 12 * r + 3 * c + d for c in range(4) for d in range(3)]
            mi += [P + 3 * j + d for c in range(4) for d in range(3)]
        plus.append(pl)
        minus.append(mi)
    return np.array(plus, int), np.array(minus, int)
