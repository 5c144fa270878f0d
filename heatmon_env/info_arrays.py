"""``infos[agent]`` as arrays of fixed shape: the env's default (``info_mode="arrays"``).

Clients that turn every info value into a tensor need numbers or arrays whose keys, shapes
and dtypes stay the same through the episode. TorchRL's ``PettingZooWrapper`` builds its
info spec from the infos of ``reset``, one entry per key with the shape of
``torch.as_tensor(value)``, and writes every step's values in place; a nested dict, or a
key that appears only later, fails there. :class:`AgentArrayInfo` holds
what :class:`heatmon_env.info.AgentInfo` holds, with its two nested entries laid out flat:

* ``others`` (name -> :class:`~heatmon_env.info.OtherAgentInfo`) becomes ``others_<field>``
  arrays with one row per other agent in scenario order (the order of the observation;
  an agent missing from ``others`` gets a row of NaN);
* ``safety`` (:class:`~heatmon_env.info.SafetyInfo`) becomes ``safety_<field>`` entries,
  one per barrier kind of :data:`heatmon_env.safety.monitor.KINDS` whether the scenario has
  it or not: a kind it lacks has no rows (``(0,)``), ``+inf`` as its smallest distance and
  no violation (a minimum over nothing is ``+inf``, a count over nothing 0). Right after
  ``reset`` no period has run: ``safety_cbf_min_<kind>`` is ``+inf`` on every row.

``invalid_actions`` is there from ``reset`` on (0). Every value is a fresh array owned by
its agent's entry (float64, counts int64). Any further key of the structured infos is
passed through as an array (a mapping flattened as ``<key>_<sub>``), so the two views
hold the same information.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, TypedDict

import numpy as np
from numpy.typing import NDArray

from .info import AgentInfo
from .safety.monitor import KINDS

__all__ = ["INFO_MODES", "AgentArrayInfo", "ArrayInfos", "others_array"]

F = NDArray[np.float64]
I64 = NDArray[np.int64]
INFO_MODES = ("arrays", "structured")
_OTHER_FIELDS = {"position": (3,), "control_points": (4, 3), "issued_at": (),
                 "age": (), "position_age": ()}
_TOTALS = ("steps", "solves", "interventions", "failures", "coupled_solves")


class AgentArrayInfo(TypedDict):
    """``infos[agent]`` with ``info_mode="arrays"``; N robots, M POIs, rows R_kind."""

    t: F  #: () time at the start of the coming period [s]
    position: F  #: (3,) own position (UGV: point P)
    velocity: F  #: (3,)
    theta: F  #: () heading [rad] (0 for a UAV)
    xi: F  #: (M,) the heats it acts on (ground station's, or its consensus estimate)
    xi_error: F  #: (M,) ``xi`` minus the true heats (evaluation only)
    poi_xy: F  #: (M, 2)
    poi_active: I64  #: (M,) 1 where a POI slot holds a POI (all 1 without ``events``)
    control_points: F  #: (4, 3) own curve issued at the last period
    cost: F  #: () unscaled integral of xi^T H xi over the last period
    invalid_actions: I64  #: () this episode's invalid actions of the agent
    others_position: F  #: (N - 1, 3) as received (``OtherAgentInfo.position``)
    others_control_points: F  #: (N - 1, 4, 3) latest curve received from each
    others_issued_at: F  #: (N - 1,) [s]
    others_age: F  #: (N - 1,) [s]
    others_position_age: F  #: (N - 1,) [s]
    safety_interventions: I64  #: (N,) physics steps of the period the QP changed
    safety_qp_failures: I64  #: ()
    safety_distance: F  #: () the robot-robot distance D [m]
    safety_cbf_min_collision: F  #: (R_collision,) barrier minima of the period
    safety_cbf_min_boundary: F  #: (R_boundary,)
    safety_cbf_min_no_fly: F  #: (R_no_fly,)
    safety_min_distance_collision: F  #: () smallest true distance of the period [m]
    safety_min_distance_boundary: F  #: ()
    safety_min_distance_no_fly: F  #: ()
    safety_violations_collision: I64  #: () instances in violation over the period
    safety_violations_boundary: I64  #: ()
    safety_violations_no_fly: I64  #: ()
    safety_total_steps: I64  #: () the safety layer's counters since reset
    safety_total_solves: I64  #: ()
    safety_total_interventions: I64  #: ()
    safety_total_failures: I64  #: ()
    safety_total_coupled_solves: I64  #: ()
    safety_total_min_distance_collision: F  #: () since reset [m]
    safety_total_min_distance_boundary: F  #: ()
    safety_total_min_distance_no_fly: F  #: ()
    safety_total_violations_collision: I64  #: () since reset
    safety_total_violations_boundary: I64  #: ()
    safety_total_violations_no_fly: I64  #: ()


class ArrayInfos:
    """Turns the structured infos of one env into :class:`AgentArrayInfo` entries.

    Parameters
    ----------
    names : sequence of str
        The agents, scenario order.
    cbf_rows : mapping
        Barrier kind -> rows of ``SafetyInfo.cbf_min`` (a kind absent: no rows).
    """

    def __init__(self, names: Sequence[str], cbf_rows: Mapping[str, int],
                 kinds: Sequence[str] = KINDS) -> None:
        self.names = list(names)
        self.others = {a: [b for b in self.names if b != a] for a in self.names}
        self.kinds = tuple(kinds)  #: barrier / measured kinds laid out
        self.cbf_rows = {kd: int(cbf_rows.get(kd, 0)) for kd in self.kinds}

    @classmethod
    def of_world(cls, names: Sequence[str], world: Any) -> ArrayInfos:
        """The converter of a :class:`heatmon_env.world.World`'s barrier rows (with
        batteries, the kind ``energy`` too)."""
        kinds = KINDS + (("energy",) if getattr(world, "battery", None) is not None else ())
        return cls(names, {kd: len(v["robot"]) for kd, v in world.barrier_layout().items()},
                   kinds)

    def __call__(self, infos: Mapping[str, AgentInfo],
                 invalid_actions: Mapping[str, int] | None = None) -> dict[str, AgentArrayInfo]:
        """The array view of every agent's structured info (``invalid_actions`` read from
        the info, else from the mapping, else 0)."""
        out = {}
        shared: dict[int, dict[str, Any]] = {}  # the safety entries, once per SafetyInfo
        for ag, info in infos.items():
            d: dict[str, Any] = {}
            for key, val in info.items():
                if key == "others":
                    self._others(ag, val, d)
                elif key == "safety":
                    if id(val) not in shared:
                        shared[id(val)] = self._safety(val)
                    for k, v in shared[id(val)].items():
                        d[k] = v.copy()
                elif type(val) is float:  # the common cases first: t, theta, cost
                    d[key] = np.array(val)
                elif type(val) is np.ndarray and val.dtype.kind == "f":
                    d[key] = val.copy()
                else:
                    _put(d, key, val)
            if "invalid_actions" not in d:
                d["invalid_actions"] = np.asarray((invalid_actions or {}).get(ag, 0), np.int64)
            out[ag] = d
        return out  # type: ignore[return-value]

    def _others(self, agent: str, others: Mapping[str, Any], d: dict[str, Any]) -> None:
        names = self.others[agent]
        try:  # every other agent with every field: one array per kind of field
            rows = [others[b] for b in names]
            pos = np.array([o["position"] for o in rows], float).reshape(len(names), 3)
            cps = np.array([o["control_points"] for o in rows], float).reshape(len(names), 4, 3)
            times = np.array([(o["issued_at"], o["age"], o["position_age"]) for o in rows],
                             float).reshape(len(names), 3).T.copy()
        except KeyError:  # an agent or a field missing (none in these scenarios): NaN there
            for field, shape in _OTHER_FIELDS.items():
                arr = np.full((len(names), *shape), np.nan)
                for r, name in enumerate(names):
                    if field in others.get(name, {}):
                        arr[r] = others[name][field]
                d[f"others_{field}"] = arr
            return
        d["others_position"], d["others_control_points"] = pos, cps
        d["others_issued_at"], d["others_age"], d["others_position_age"] = times

    def _safety(self, s: Mapping[str, Any]) -> dict[str, Any]:
        d: dict[str, Any] = {
            "safety_interventions": np.array(s["interventions"], np.int64),
            "safety_qp_failures": np.array(s["qp_failures"], np.int64),
            "safety_distance": np.array(s["safety_distance"], float)}
        cbf = s["cbf_min"]
        for kd, rows in self.cbf_rows.items():
            d[f"safety_cbf_min_{kd}"] = (np.array(cbf[kd], float).reshape(rows) if kd in cbf
                                         else np.full(rows, np.inf))
        _per_kind(d, "safety_min_distance", s["min_distance"], float, np.inf, self.kinds)
        _per_kind(d, "safety_violations", s["violations"], np.int64, 0, self.kinds)
        tot = s["totals"]
        for key in _TOTALS:
            d[f"safety_total_{key}"] = np.array(tot[key], np.int64)
        _per_kind(d, "safety_total_min_distance", tot["min_distance"], float, np.inf, self.kinds)
        _per_kind(d, "safety_total_violations", tot["violations"], np.int64, 0, self.kinds)
        for key, val in s.items():
            if key not in _SAFETY_KNOWN:
                _put(d, f"safety_{key}", val)
        return d


_SAFETY_KNOWN = frozenset({"interventions", "qp_failures", "safety_distance", "cbf_min",
                           "min_distance", "violations", "totals"})


def array_value(val: Any) -> Any:
    """One plain (not nested) value of the structured infos as the array view holds it."""
    if type(val) is float:
        return np.array(val)
    if type(val) is np.ndarray and val.dtype.kind == "f":
        return val.copy()
    d: dict[str, Any] = {}
    _put(d, "value", val)
    return d["value"]


def _per_kind(d: dict[str, Any], prefix: str, values: Mapping[str, Any], dtype: Any,
              empty: float, kinds: Sequence[str] = KINDS) -> None:
    for kd in kinds:
        d[f"{prefix}_{kd}"] = np.array(values.get(kd, empty), dtype)


def _put(d: dict[str, Any], key: str, val: Any) -> None:
    """``d[key]`` as a fresh numeric array; a mapping flattened as ``key_sub``."""
    if isinstance(val, (dict, Mapping)):
        for sub, v in val.items():
            _put(d, f"{key}_{sub}", v)
        return
    arr = np.array(val)
    kind = arr.dtype.kind
    if kind == "f":
        d[key] = arr
    elif kind in "biu":
        d[key] = arr.astype(np.int64)
    else:
        raise TypeError(f"infos: {key!r} is {type(val).__name__}, not a number or an array")


def others_array(info: Mapping[str, Any], field: str) -> F:
    """The other agents' ``field`` (``position``, ``control_points``, ``issued_at``,
    ``age``, ``position_age``) as an array, one row per other agent in scenario order, from
    either info view (``others_<field>`` of the arrays view, ``others`` of the structured)."""
    if f"others_{field}" in info:
        return np.asarray(info[f"others_{field}"], float)
    if field not in _OTHER_FIELDS:
        raise KeyError(f"field: one of {', '.join(_OTHER_FIELDS)}, got {field!r}")
    rows = [np.asarray(o[field], float) for o in info.get("others", {}).values()]
    return np.array(rows, float).reshape(len(rows), *_OTHER_FIELDS[field])
