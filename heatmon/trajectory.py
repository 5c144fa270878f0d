"""The log of one closed-loop episode (:class:`Trajectory`) and its ``.npz`` file format.

A trajectory is sampled every control period; :meth:`Trajectory.save` writes every array
plus the run's metadata (as JSON inside the archive) atomically, :meth:`Trajectory.load`
reads it back with ``allow_pickle=False`` (loading a trajectory never runs code). The
policies' per-solve statistics (solve times, iterations, status, ...) are stored as arrays
of the archive, not as JSON: converting thousands of numbers to JSON at every checkpoint
cost more than the rest of the file. A checkpoint is written uncompressed
(``compress=False``), the complete run compressed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import SolverStats
from heatmon_env.atomic import replacing
from heatmon_env.events import identity_view
from heatmon_env.metrics import CoverageMetrics, compute_metrics
from heatmon_env.metrics_events import compute_lifetime_metrics

__all__ = ["Trajectory", "jsonable", "trajectory_metrics"]

#: A per-solve list of the policy statistics stored as an array of the archive: in the JSON
#: metadata ``{ARRAY_REF: name}`` (``"none": true`` when NaN stands for a None).
ARRAY_REF = "__array__"

F = NDArray[np.float64]

# arrays of a Trajectory, with their documented shapes
# per-kind safety measurements, stored as PREFIX__KIND arrays
_PER_KIND = ("min_distance", "violations")
_NOT_META = ("cbf_min", "cbf_robot", "cbf_other", *_PER_KIND)
_ARRAYS = ("t", "p", "v", "p_ref", "xi", "cost", "reward", "poi_xy", "control_points",
           "interventions", "qp_failures")
_EVENT_ARRAYS = ("poi_track", "poi_id")  # only with POI events: saved when not empty


def jsonable(x: Any) -> Any:
    """Numbers, arrays, dicts and lists made JSON-serialisable (NaN/inf become None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, (int, str)):
        return x
    return str(x)


def _lift(value: Any, key: str, data: dict[str, Any]) -> Any:
    """``value`` with its 1-D lists of numbers, booleans or strings moved to ``data[key...]``.

    A list of floats holding None (a failed solve's cost terms) is stored with NaN there and
    comes back with None; nested lists and mixed lists stay in the JSON.
    """
    if isinstance(value, dict):
        return {k: _lift(v, f"{key}.{k}", data) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)) and len(value):
        try:
            arr = np.asarray(value)
        except ValueError:  # lists of unequal lengths
            return value
        none = False
        if arr.dtype == object and arr.ndim == 1:  # None among floats
            if not all(v is None or isinstance(v, (float, int, np.floating, np.integer))
                       and not isinstance(v, bool) for v in value):
                return value
            arr = np.array([np.nan if v is None else v for v in value], float)
            none = True
        if arr.ndim == 1 and arr.dtype.kind in "biufU":
            data[key] = arr
            return {ARRAY_REF: key, "none": True} if none else {ARRAY_REF: key}
    return value


def _drop(value: Any, z: Any) -> Any:
    """The inverse of :func:`_lift` on the loaded archive ``z``."""
    if isinstance(value, dict):
        if ARRAY_REF in value:
            arr = z[value[ARRAY_REF]]
            out = arr.tolist()
            if value.get("none"):
                out = [None if isinstance(v, float) and math.isnan(v) else v for v in out]
            return out
        return {k: _drop(v, z) for k, v in value.items()}
    return value


@dataclass
class Trajectory:
    """The log of one closed-loop episode, sampled every control period.

    ``K`` = number of control steps + 1 (``t = 0`` included), ``N`` robots, ``M`` POIs.

    Attributes
    ----------
    t : (K,) sample times [s].
    p, v : (K, N, 3) robot positions and velocities (UGV: point P, z = 0).
    p_ref : (K, N, 3) reference position at each sample: the curve issued at the previous
        step evaluated at ``control_dt`` (at ``t = 0`` the held start position).
    xi : (K, M) POI heats.
    cost : (K,) integral of ``xi^T H xi`` over the period ending at ``t_k`` (0 at ``t = 0``).
    reward : (K,) shared reward of the step ending at ``t_k`` (0 at ``t = 0``).
    poi_xy : (M, 2) POI centres (with events: the slots' positions at the end).
    poi_track, poi_id : with POI events only (else empty): (K, M_max, 2) the slots'
        positions and (K, M_max) the POI id in each slot (-1 empty) at each sample; the
        metrics then count each POI over its lifetime
        (:mod:`heatmon_env.metrics_events`).
    control_points : (K, N, 4, 3) curve issued at ``t_k`` and tracked until ``t_{k+1}``
        (the last row repeats the last issued curve: none is issued at the end), so
        ``p_ref[k] = curve control_points[k - 1] at control_dt``.
    interventions : (K, N) physics steps of the period whose input the safety QP changed.
    qp_failures : (K,) failed safety QPs in the period.
    cbf_min : dict kind -> (K, rows) minimum barrier value over the period per barrier
        row (NaN at ``t = 0``); kinds ``collision``, ``boundary``, ``no_fly`` as present.
    cbf_robot, cbf_other : dict kind -> (rows,) robot and other robot / axis / zone of
        each barrier row.
    min_distance : dict kind -> (K,) smallest true distance over each period [m], measured
        from the states whatever the QP did (``collision``: between robots; ``boundary`` /
        ``no_fly``: signed to the area's faces / a zone's edge, negative inside out); the
        sample at ``t = 0`` is the start state.
    violations : dict kind -> (K,) instances of the safe set violated in each period
        (see :class:`heatmon_env.info.SafetyInfo`); ``safety_distance`` the scenario's D.
    agents, scenario, seed, policy : run identity; ``scenario_config`` the validated
        scenario as a dict (reproducible).
    wall_time : float, seconds of simulation; ``policy_stats`` from
        :meth:`agents.base.TeamPolicy.stats`; ``safety_totals`` the safety layer's
        counters; ``interrupted`` True when the run stopped early (Ctrl-C, or an error,
        then named in ``error``; :func:`simulate` re-raises errors after the checkpoint).
    """

    t: F
    p: F
    v: F
    p_ref: F
    xi: F
    cost: F
    reward: F
    poi_xy: F
    control_points: F
    interventions: NDArray[np.int64]
    qp_failures: NDArray[np.int64]
    cbf_min: dict[str, F] = field(default_factory=dict)
    cbf_robot: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    cbf_other: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    min_distance: dict[str, F] = field(default_factory=dict)
    violations: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    safety_distance: float = 0.0
    agents: list[str] = field(default_factory=list)
    scenario: str = ""
    seed: int | None = None
    policy: str = ""
    wall_time: float = 0.0
    policy_stats: dict[str, SolverStats] = field(default_factory=dict)
    safety_totals: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False
    error: str | None = None
    coverage_radius: float = 0.0
    control_dt: float = 0.0
    horizon: float = 0.0
    scenario_config: dict[str, Any] = field(default_factory=dict)
    poi_track: F = field(default_factory=lambda: np.zeros((0, 0, 2)))
    poi_id: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 0), np.int64))

    # ------------------------------------------------------------------ shapes
    @property
    def n_samples(self) -> int:
        """K, the number of samples."""
        return int(self.t.shape[0])

    @property
    def n_steps(self) -> int:
        """Control steps simulated (K - 1)."""
        return self.n_samples - 1

    @property
    def n_violations(self) -> int:
        """Violations of the safe set over the run, all kinds."""
        return int(sum(int(np.sum(v)) for v in self.violations.values()))

    # ------------------------------------------------------------------ io
    def save(self, path: str | Path, compress: bool = True) -> Path:
        """Write the trajectory to ``path`` (``.npz``; metadata as JSON inside).

        ``compress=False`` writes the arrays as they are (a checkpoint during a run: a copy
        of the memory, no zlib); :meth:`load` reads either.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data: dict[str, Any] = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        data.update({k: np.asarray(getattr(self, k)) for k in _EVENT_ARRAYS
                     if np.asarray(getattr(self, k)).size})
        for kind, arr in self.cbf_min.items():
            data[f"cbf_min__{kind}"] = np.asarray(arr)
            data[f"cbf_robot__{kind}"] = np.asarray(self.cbf_robot.get(kind, []), dtype=np.int64)
            data[f"cbf_other__{kind}"] = np.asarray(self.cbf_other.get(kind, []), dtype=np.int64)
        for prefix in _PER_KIND:
            for kind, arr in getattr(self, prefix).items():
                data[f"{prefix}__{kind}"] = np.asarray(arr)
        meta = {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _ARRAYS + _EVENT_ARRAYS and f.name not in _NOT_META}
        meta["policy_stats"] = {a: _lift(st.as_dict(), f"stats__{i}", data)
                                for i, (a, st) in enumerate(self.policy_stats.items())}
        data["meta_json"] = np.array(json.dumps(jsonable(meta)))
        with replacing(path) as tmp:  # a killed run never leaves a half-written file
            (np.savez_compressed if compress else np.savez)(tmp, **data)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _ARRAYS + _EVENT_ARRAYS if k in z.files}
            cbf_min, cbf_robot, cbf_other = {}, {}, {}
            for key in z.files:
                if key.startswith("cbf_min__"):
                    kind = key.split("__", 1)[1]
                    cbf_min[kind] = z[key]
                    cbf_robot[kind] = z[f"cbf_robot__{kind}"]
                    cbf_other[kind] = z[f"cbf_other__{kind}"]
            per_kind: dict[str, dict[str, Any]] = {prefix: {} for prefix in _PER_KIND}
            for key in z.files:
                prefix, sep, kind = key.partition("__")
                if sep and prefix in per_kind:
                    per_kind[prefix][kind] = z[key]
            meta = json.loads(str(z["meta_json"]))
            meta["policy_stats"] = _drop(meta.get("policy_stats") or {}, z)
        names = {f.name for f in fields(cls)}
        meta = {k: v for k, v in meta.items() if k in names}
        meta["policy_stats"] = {a: SolverStats.from_dict(st)
                                for a, st in (meta.get("policy_stats") or {}).items()}
        return cls(**arrays, cbf_min=cbf_min, cbf_robot=cbf_robot, cbf_other=cbf_other,
                   **per_kind, **meta)

    def metrics(self, radius: float | None = None) -> CoverageMetrics:
        """:func:`heatmon_env.metrics.compute_metrics` of this trajectory."""
        return trajectory_metrics(self, radius)


def trajectory_metrics(traj: Trajectory, radius: float | None = None) -> CoverageMetrics:
    """Coverage metrics of a trajectory with the scenario's coverage radius by default."""
    rho = traj.coverage_radius if radius is None else radius
    if traj.poi_id.size:  # POIs came and went: each over its lifetime
        xy, alive = identity_view(traj.poi_track, traj.poi_id)
        return compute_lifetime_metrics(traj.t, traj.p[:, :, :2], traj.v[:, :, :2], xy, alive,
                                        rho)
    return compute_metrics(traj.t, traj.p[:, :, :2], traj.v[:, :, :2], traj.poi_xy, rho)

