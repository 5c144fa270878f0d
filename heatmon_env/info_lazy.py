"""``infos`` that cost nothing unless read.

A step's ``infos[agent]`` is a :class:`LazyInfo`: a ``dict`` whose entries are made on
the first read of any of them (indexing, iteration, ``len``, ``in``, ``==``, copying,
pickling), from a snapshot of the world taken when the step ended, so an info read later
(after further steps) still holds its own step's values. The snapshot is a few small array
copies; the dicts of :class:`heatmon_env.info.AgentInfo` (and their array view,
:mod:`heatmon_env.info_arrays`) are built once per step for all agents together, and only
when some agent's info is read. A copy (``dict(info)``, ``copy.copy``, ``pickle``) is a
plain ``dict``.

The entries a controller reads each period (:data:`QUICK_KEYS`, array view) are made
together, and alone, on the first read of one of them (indexing, ``get``; ``in`` answers
without making them) from the same snapshot, equal to what the whole build gives them;
any other use makes the rest and keeps them.

Until it is filled the dict holds one placeholder entry, so that C code which reads a
dict's size before asking its ``items()`` (the ``json`` encoder does) sees a non-empty
mapping and asks; every Python-level read fills it first and never sees the placeholder.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import numpy as np

from .info_arrays import array_value

__all__ = ["QUICK_KEYS", "LazyInfo"]

#: the placeholder key of an unfilled info (removed by the fill)
_PENDING = "__heatmon_info_pending__"
#: entries of the array view that a read makes alone (:meth:`StepInfos.quick`)
QUICK_KEYS = frozenset({"t", "position", "velocity", "theta", "xi", "poi_xy", "poi_active",
                        "control_points", "others_position", "others_control_points"})


class LazyInfo(dict):
    """A ``dict`` filled by ``make()`` on its first use.

    Parameters
    ----------
    make : callable
        Returns the entries (a mapping); called at most once.
    quick : callable, optional
        ``quick()``: the entries of :data:`QUICK_KEYS` alone, as ``make()`` would give
        them; the fill keeps them.
    """

    __slots__ = ("_make", "_quick")

    def __init__(self, make: Callable[[], dict[str, Any]],
                 quick: Callable[[str], Any] | None = None) -> None:
        super().__init__()
        self._make: Callable[[], dict[str, Any]] | None = make
        self._quick = quick
        dict.__setitem__(self, _PENDING, None)

    def _fill(self) -> None:
        make = self._make
        if make is not None:
            self._make = None
            made = make()
            dict.__delitem__(self, _PENDING)
            if not dict.__len__(self):
                dict.update(self, made)
                return
            # the entries made alone stay (a caller may hold them), in make()'s order
            have = dict(dict.items(self))
            dict.clear(self)
            for k, v in made.items():
                dict.__setitem__(self, k, have.get(k, v))

    def _one(self, key: Any) -> Any:
        """Entry ``key`` of :data:`QUICK_KEYS` of the unfilled info (the first such read
        makes all of them, and only them)."""
        try:
            return dict.__getitem__(self, key)
        except KeyError:
            dict.update(self, self._quick())
            return dict.__getitem__(self, key)

    @property
    def is_built(self) -> bool:
        """True once the entries have been made."""
        return self._make is None

    # every read or write of the mapping fills it first
    def __getitem__(self, key: Any) -> Any:
        if self._make is not None:
            if self._quick is not None and key in QUICK_KEYS:
                return self._one(key)
            self._fill()
        return dict.__getitem__(self, key)

    def __setitem__(self, key: Any, value: Any) -> None:
        self._fill()
        dict.__setitem__(self, key, value)

    def __delitem__(self, key: Any) -> None:
        self._fill()
        dict.__delitem__(self, key)

    def __contains__(self, key: object) -> bool:
        if self._make is not None and self._quick is not None and key in QUICK_KEYS:
            return True  # the array view always holds them
        self._fill()
        return dict.__contains__(self, key)

    def __iter__(self) -> Iterator[Any]:
        self._fill()
        return dict.__iter__(self)

    def __reversed__(self) -> Iterator[Any]:
        self._fill()
        return dict.__reversed__(self)

    def __len__(self) -> int:
        self._fill()
        return dict.__len__(self)

    def __eq__(self, other: object) -> bool:
        self._fill()
        if isinstance(other, LazyInfo):
            other._fill()
        return dict.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        self._fill()
        return dict.__repr__(self)

    def __or__(self, other: Any) -> dict:
        return dict(self.items()) | other

    def __ror__(self, other: Any) -> dict:
        return other | dict(self.items())

    def __ior__(self, other: Any):
        self.update(other)
        return self

    def __reduce__(self) -> tuple:  # pickle and copy: a plain dict of the entries
        return (dict, (dict(self.items()),))

    def keys(self):
        self._fill()
        return dict.keys(self)

    def values(self):
        self._fill()
        return dict.values(self)

    def items(self):
        self._fill()
        return dict.items(self)

    def get(self, key: Any, default: Any = None) -> Any:
        if self._make is not None and self._quick is not None and key in QUICK_KEYS:
            return self._one(key)
        self._fill()
        return dict.get(self, key, default)

    def copy(self) -> dict:
        return dict(self.items())

    def pop(self, *args: Any) -> Any:
        self._fill()
        return dict.pop(self, *args)

    def popitem(self) -> tuple:
        self._fill()
        return dict.popitem(self)

    def setdefault(self, key: Any, default: Any = None) -> Any:
        self._fill()
        return dict.setdefault(self, key, default)

    def update(self, *args: Any, **kwargs: Any) -> None:
        self._fill()
        dict.update(self, *args, **kwargs)

    def clear(self) -> None:
        self._make = None
        dict.clear(self)


class StepInfos:
    """One step's ``infos`` of :class:`heatmon_env.parallel.HeatMonitoringEnv`, made on
    first read from the snapshot taken at the step's end.

    Parameters
    ----------
    env : HeatMonitoringEnv
        Read now (the snapshot); its extensions' ``infos`` hooks are asked later only when
        none keeps a state of its own (the paper's communication setting and nothing else
        switched on); else the infos are made at once.
    view : View
        What each agent was told at the step's end (:class:`heatmon_env.observation.View`,
        a copy of its own).
    invalid : bool
        Whether the infos carry ``invalid_actions`` (every ``step``; not ``reset``).
    """

    def __init__(self, env: Any, view: Any, invalid: bool) -> None:
        w = env.world
        team = w.team
        self._env = env
        self._agents = list(env.agents)
        self._snap = (w.t, w.steps, team.p.copy(), team.v.copy(), team.theta.copy(),
                      _frozen(w.xi), _frozen(w.poi_xy), _frozen(w.poi_active),
                      w.control_points.copy(), env._last_step, env._obs_clips.copy(),
                      env._invalid_actions.copy() if invalid else None,
                      env._safety_info())
        self._structured: dict[str, dict] | None = None
        self._shared: tuple[Any, ...] | None = None  # the quick entries' common part
        self._arrays: dict[str, dict] | None = None
        # views with a state of their own (the network, the batteries) are read now
        self._view = view
        self.lazy = all(e.section == "communication" and not e.active for e in env._extensions)
        if not self.lazy:
            self.structured()

    def structured(self) -> dict[str, dict]:
        """The :class:`heatmon_env.info.AgentInfo` of every agent (built once)."""
        if self._structured is None:
            self._structured = self._build()
        return self._structured

    def arrays(self) -> dict[str, dict]:
        """The :class:`heatmon_env.info_arrays.AgentArrayInfo` of every agent (built once)."""
        if self._arrays is None:
            self._arrays = self._env._array_infos(self.structured())
        return self._arrays

    def public(self, mode: str) -> dict[str, dict]:
        """``infos`` as ``step`` returns them in ``info_mode`` ``mode``."""
        view = self.structured if mode == "structured" else self.arrays
        if not self.lazy:
            return view()
        if mode == "structured":
            return {ag: LazyInfo(lambda ag=ag: view()[ag]) for ag in self._agents}
        return {ag: LazyInfo(lambda ag=ag: view()[ag], partial(self.quick, ag))
                for ag in self._agents}

    def quick(self, agent: str) -> dict[str, Any]:
        """The entries :data:`QUICK_KEYS` of ``agent``'s array view, made alone from the
        snapshot as the whole view makes them (the view's own values once it is built).

        Lazy infos only: the extensions then add no entry of these keys (the paper's
        communication setting adds the messages' ages and ``xi_error``).
        """
        if self._arrays is not None:
            full = self._arrays[agent]
            return {k: full[k] for k in QUICK_KEYS}
        p, v, th, xi, poi, cp = (self._snap[k] for k in (2, 3, 4, 5, 6, 8))
        shared = self._shared
        if shared is None:  # what every agent's entries are made of, converted once a step
            idx = self._env._others_idx  # every other robot, scenario order
            shared = self._shared = (array_value(self._snap[0]), array_value(self._snap[7]),
                                     p[idx], cp[idx])
        t, active, others_p, others_cp = shared
        j = self._env._index[agent]
        # as ArrayInfos converts them: each agent's own copy
        out = {"t": t.copy(), "position": p[j].copy(), "velocity": v[j].copy(),
               "theta": np.array(float(th[j])), "xi": xi.copy(), "poi_xy": poi.copy(),
               "poi_active": active.copy(), "control_points": cp[j].copy(),
               "others_position": others_p[j].copy(),
               "others_control_points": others_cp[j].copy()}
        return out

    def _build(self) -> dict[str, dict]:
        env = self._env
        (t, _steps, p, v, th, xi, poi, active, cp, last, clips, invalid,
         safety) = self._snap
        cost = last.cost if last else 0.0
        names = env.possible_agents
        index = env._index
        infos: dict[str, dict] = {}
        for ag in self._agents:
            j = index[ag]
            infos[ag] = {
                "t": t,
                "position": p[j].copy(),
                "velocity": v[j].copy(),
                "theta": float(th[j]),
                "xi": xi,
                "poi_xy": poi,
                "poi_active": active,
                "control_points": cp[j].copy(),
                "others": {names[r]: {"position": p[r].copy(), "control_points": cp[r].copy()}
                           for r in env._others_idx[j]},
                "cost": cost,
                "safety": safety,
                "observation_clips": int(clips[j]),
            }
        view = self._view  # taken with the snapshot: ages of this step's messages
        for ext in env._extensions:
            ext.infos(infos, view)
        if invalid is not None:
            for ag, info in infos.items():
                info["invalid_actions"] = int(invalid[index[ag]])
        return infos


def _frozen(a: Any) -> Any:
    """A read-only copy."""
    out = a.copy()
    out.flags.writeable = False
    return out
