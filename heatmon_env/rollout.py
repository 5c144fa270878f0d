"""Closed-loop rollouts of a policy in a scenario, and the ``heatmon rollout`` / ``compare`` CLI.

:func:`simulate` runs one episode and logs it as a :class:`Trajectory` (saved as one
``.npz``). The CLI writes, per run, ``trajectory.npz``, ``metrics.json`` and the figures
of :mod:`heatmon_env.plots`; ``compare`` runs several policies on the same scenario and
seed and writes a side-by-side table (Markdown and CSV) and overlay figures.

Examples
--------
>>> traj = simulate("configs/single_uav.yaml", "ptf", duration=5.0, seed=0)  # doctest: +SKIP
>>> traj.p.shape                                                              # doctest: +SKIP
(101, 1, 3)

Command line::

    heatmon rollout --config configs/single_uav.yaml --policy ptf --duration 60 --out runs/ptf
    heatmon compare --config configs/single_uav.yaml --policies nmpc,ptf --out runs/cmp
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import bezier
from .metrics import compute_metrics
from .scenario import Scenario, load_scenario

__all__ = ["Trajectory", "simulate", "trajectory_metrics", "register", "run_rollout",
           "run_compare"]

F = NDArray[np.float64]

# arrays of a Trajectory, with their documented shapes
_ARRAYS = ("t", "p", "v", "p_ref", "xi", "cost", "reward", "poi_xy", "control_points",
           "interventions", "qp_failures")


def _jsonable(x: Any) -> Any:
    """Numbers, arrays, dicts and lists made JSON-serialisable (NaN/inf become None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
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
    poi_xy : (M, 2) POI centres.
    control_points : (K, N, 4, 3) curve issued at ``t_k`` and tracked until ``t_{k+1}``
        (the last row repeats the last issued curve: none is issued at the end), so
        ``p_ref[k] = curve control_points[k - 1] at control_dt``.
    interventions : (K, N) physics steps of the period whose input the safety QP changed.
    qp_failures : (K,) failed safety QPs in the period.
    cbf_min : dict kind -> (K, rows) minimum barrier value over the period per barrier
        row (NaN at ``t = 0``); kinds ``collision``, ``boundary``, ``no_fly`` as present.
    cbf_robot, cbf_other : dict kind -> (rows,) robot and other robot / axis / zone of
        each barrier row.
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
    agents: list[str] = field(default_factory=list)
    scenario: str = ""
    seed: int | None = None
    policy: str = ""
    wall_time: float = 0.0
    policy_stats: dict[str, Any] = field(default_factory=dict)
    safety_totals: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False
    error: str | None = None
    coverage_radius: float = 0.0
    control_dt: float = 0.0
    horizon: float = 0.0
    scenario_config: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ shapes
    @property
    def n_samples(self) -> int:
        """K, the number of samples."""
        return int(self.t.shape[0])

    @property
    def n_steps(self) -> int:
        """Control steps simulated (K - 1)."""
        return self.n_samples - 1

    # ------------------------------------------------------------------ io
    def save(self, path: "str | Path") -> Path:
        """Write the trajectory to ``path`` (``.npz``; metadata as JSON inside)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data: dict[str, Any] = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        for kind, arr in self.cbf_min.items():
            data[f"cbf_min__{kind}"] = np.asarray(arr)
            data[f"cbf_robot__{kind}"] = np.asarray(self.cbf_robot.get(kind, []), dtype=np.int64)
            data[f"cbf_other__{kind}"] = np.asarray(self.cbf_other.get(kind, []), dtype=np.int64)
        meta = {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _ARRAYS and f.name not in ("cbf_min", "cbf_robot", "cbf_other")}
        data["meta_json"] = np.array(json.dumps(_jsonable(meta)))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **data)
        tmp.replace(path)  # atomic: a killed run never leaves a half-written file
        return path

    @classmethod
    def load(cls, path: "str | Path") -> "Trajectory":
        """Read a trajectory written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _ARRAYS}
            cbf_min, cbf_robot, cbf_other = {}, {}, {}
            for key in z.files:
                if key.startswith("cbf_min__"):
                    kind = key.split("__", 1)[1]
                    cbf_min[kind] = z[key]
                    cbf_robot[kind] = z[f"cbf_robot__{kind}"]
                    cbf_other[kind] = z[f"cbf_other__{kind}"]
            meta = json.loads(str(z["meta_json"]))
        names = {f.name for f in fields(cls)}
        meta = {k: v for k, v in meta.items() if k in names}
        return cls(**arrays, cbf_min=cbf_min, cbf_robot=cbf_robot, cbf_other=cbf_other, **meta)

    def metrics(self, radius: float | None = None) -> dict[str, Any]:
        """:func:`heatmon_env.metrics.compute_metrics` of this trajectory."""
        return trajectory_metrics(self, radius)


def trajectory_metrics(traj: Trajectory, radius: float | None = None) -> dict[str, Any]:
    """Coverage metrics of a trajectory with the scenario's coverage radius by default."""
    rho = traj.coverage_radius if radius is None else radius
    return compute_metrics(traj.t, traj.p[:, :, :2], traj.v[:, :, :2], traj.poi_xy, rho)


# ---------------------------------------------------------------------- simulation
class _Log:
    """Preallocated buffers of a rollout."""

    def __init__(self, k: int, n: int, m: int) -> None:
        self.t = np.zeros(k)
        self.p = np.zeros((k, n, 3))
        self.v = np.zeros((k, n, 3))
        self.p_ref = np.zeros((k, n, 3))
        self.xi = np.zeros((k, m))
        self.cost = np.zeros(k)
        self.reward = np.zeros(k)
        self.control_points = np.zeros((k, n, 4, 3))
        self.interventions = np.zeros((k, n), dtype=np.int64)
        self.qp_failures = np.zeros(k, dtype=np.int64)
        self.cbf_min: dict[str, F] = {}
        self.size = k
        self.count = 0

    def record(self, env, p_ref: F, cost: float, reward: float, safety: dict | None) -> None:
        w = env.world
        k = self.count
        self.t[k] = w.t
        self.p[k] = w.team.p
        self.v[k] = w.team.v
        self.p_ref[k] = p_ref
        self.xi[k] = w.xi
        self.cost[k] = cost
        self.reward[k] = reward
        self.control_points[k] = w.control_points
        if safety is not None:
            self.interventions[k] = safety["interventions"]
            self.qp_failures[k] = safety["qp_failures"]
            for kind, h in safety["cbf_min"].items():
                buf = self.cbf_min.get(kind)
                if buf is None:
                    buf = self.cbf_min[kind] = np.full((self.size, len(h)), np.nan)
                buf[k] = h
        self.count += 1


class _StopOnSigint:
    """Ctrl-C ends the rollout after the current step (a second Ctrl-C interrupts at once).

    Solvers such as Ipopt catch a KeyboardInterrupt raised inside a solve and report a
    failed solve instead, so the first SIGINT only sets a flag that the loop checks
    between steps. Installed only in the main thread (signals cannot be set elsewhere).
    """

    def __init__(self) -> None:
        import signal
        import threading

        self.requested = False
        self._prev = None
        if threading.current_thread() is threading.main_thread():
            try:
                self._prev = signal.signal(signal.SIGINT, self._handle)
            except (ValueError, OSError):  # pragma: no cover - embedded interpreters
                self._prev = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def restore(self) -> None:
        import signal

        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)
            self._prev = None


def _resolve_team(policy: Any, agents: list[str], policy_kwargs: dict | None):
    from agents.base import TeamPolicy, make_policy

    if isinstance(policy, TeamPolicy):
        return policy, getattr(policy, "spec", type(next(iter(policy.policies.values()))).__name__)
    if isinstance(policy, str):
        return make_policy(policy, agents, **(policy_kwargs or {})), policy
    raise TypeError(f"policy: must be a spec string (nmpc, ptf, hover, random, learned:PATH) or a"
                    f" TeamPolicy, got {type(policy).__name__}")


def simulate(
    config: "str | Path | dict | Scenario",
    policy: Any,
    *,
    duration: float | None = None,
    seed: int = 0,
    progress: bool = False,
    checkpoint: "str | Path | None" = None,
    checkpoint_every: int = 200,
    policy_kwargs: dict | None = None,
    **overrides: Any,
) -> Trajectory:
    """Run one closed-loop episode and log it.

    Parameters
    ----------
    config : str, Path, dict or Scenario
        The scenario.
    policy : str or agents.base.TeamPolicy
        A spec (``nmpc``, ``ptf``, ``hover``, ``random``, ``learned:PATH``) or a team policy
        whose ``action_mode`` selects the env's action mode.
    duration : float, optional
        Episode length T [s] (the scenario's by default).
    seed : int
        Seed of ``env.reset`` (random POIs) and of ``team.reset`` (random policies): the
        same seed gives the same trajectory.
    progress : bool
        Show a tqdm progress bar.
    checkpoint : path, optional
        Write the partial trajectory there every ``checkpoint_every`` steps, on Ctrl-C and
        at the end, so a killed run loses little.
    checkpoint_every : int
        Steps between checkpoints (>= 1).
    policy_kwargs : dict, optional
        Constructor arguments of each agent's policy (spec strings only).
    **overrides
        Scenario fields to replace (dotted for nested ones), as for ``parallel_env``.

    Returns
    -------
    Trajectory
        ``interrupted=True`` when a KeyboardInterrupt stopped the run: the samples up to the
        last completed step are kept.
    """
    from tqdm.auto import tqdm

    from .env import parallel_env

    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every: must be >= 1, got {checkpoint_every}")
    if duration is not None:
        overrides["duration"] = float(duration)
    sc = load_scenario(config, **overrides)
    team, spec = _resolve_team(policy, list(sc.agent_names), policy_kwargs)
    env = parallel_env(sc, action_mode=team.action_mode)
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    team.reset(env, seed=seed)
    w = env.world
    log = _Log(sc.n_steps + 1, w.n, w.m)
    log.record(env, w.team.p.copy(), 0.0, 0.0, None)
    layout = w.barrier_layout()
    interrupted = False
    error: str | None = None

    def build() -> Trajectory:
        k = log.count
        cut = {kind: buf[:k].copy() for kind, buf in log.cbf_min.items()}
        stats = team.stats()
        return Trajectory(
            t=log.t[:k].copy(), p=log.p[:k].copy(), v=log.v[:k].copy(),
            p_ref=log.p_ref[:k].copy(), xi=log.xi[:k].copy(), cost=log.cost[:k].copy(),
            reward=log.reward[:k].copy(), poi_xy=w.poi_xy.copy(),
            control_points=log.control_points[:k].copy(),
            interventions=log.interventions[:k].copy(), qp_failures=log.qp_failures[:k].copy(),
            cbf_min=cut,
            cbf_robot={kd: layout[kd]["robot"] for kd in cut if kd in layout},
            cbf_other={kd: layout[kd]["other"] for kd in cut if kd in layout},
            agents=list(env.possible_agents), scenario=sc.name, seed=seed, policy=str(spec),
            wall_time=time.perf_counter() - t0, policy_stats=stats,
            safety_totals=w.safety.stats.as_dict(), interrupted=interrupted, error=error,
            coverage_radius=float(sc.coverage_radius), control_dt=float(sc.control_dt),
            horizon=float(sc.horizon), scenario_config=sc.model_dump(mode="json"),
        )

    bar = tqdm(total=sc.n_steps, disable=not progress, desc=f"{spec} {sc.name}", unit="step")
    stop = _StopOnSigint()
    try:
        while env.agents:
            if stop.requested:
                raise KeyboardInterrupt
            actions = team.act(obs, infos)
            obs, rewards, _, _, infos = env.step(actions)
            p_ref = bezier.position(w.control_points, sc.control_dt, w.horizon)
            log.control_points[log.count - 1] = w.control_points  # issued at t_{k-1}
            info = next(iter(infos.values()))
            log.record(env, p_ref, info["cost"], next(iter(rewards.values())), info["safety"])
            bar.update(1)
            if checkpoint is not None and w.steps % checkpoint_every == 0 and env.agents:
                build().save(checkpoint)
    except KeyboardInterrupt:
        interrupted = True
    except Exception as err:  # keep what was simulated, then let the error surface
        interrupted = True
        error = f"{type(err).__name__}: {err}"
        if checkpoint is not None:
            build().save(checkpoint)
        raise
    finally:
        stop.restore()
        bar.close()
    traj = build()
    if checkpoint is not None:
        traj.save(checkpoint)
    env.close()
    return traj


# ---------------------------------------------------------------------- reports
def _summary(values: Any) -> Any:
    """Long numeric lists summarised (count, mean, std, min, max); the rest kept."""
    if isinstance(values, dict):
        return {k: _summary(v) for k, v in values.items()}
    if isinstance(values, (list, tuple, np.ndarray)):
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            if len(values) > 20 and all(isinstance(v, str) for v in values):
                names, counts = np.unique(np.asarray(values, dtype=str), return_counts=True)
                return {"count": len(values), "values": dict(zip(names.tolist(),
                                                                  counts.tolist()))}
            return _jsonable(values)
        if arr.ndim == 1 and arr.size > 20:
            fin = arr[np.isfinite(arr)]
            if fin.size == 0:
                return {"count": int(arr.size)}
            return {"count": int(arr.size), "mean": float(fin.mean()), "std": float(fin.std()),
                    "min": float(fin.min()), "max": float(fin.max())}
    return _jsonable(values)


def metrics_report(traj: Trajectory, metrics: dict[str, Any] | None = None) -> dict[str, Any]:
    """The content of ``metrics.json``: coverage metrics, solver and safety stats, run info."""
    m = trajectory_metrics(traj) if metrics is None else metrics
    cbf = {kind: float(np.nanmin(h)) if h.size and np.any(np.isfinite(h)) else None
           for kind, h in traj.cbf_min.items()}
    return _jsonable({
        "policy": traj.policy,
        "scenario": traj.scenario,
        "seed": traj.seed,
        "agents": traj.agents,
        "duration": float(traj.t[-1] - traj.t[0]) if traj.t.size else 0.0,
        "steps": traj.n_steps,
        "interrupted": traj.interrupted,
        "wall_time": traj.wall_time,
        "coverage_radius": m["radius"],
        "T_f": m["T_f"], "T_n": m["T_n"], "T_o": m["T_o"], "V": m["V"],
        "T_n_i": m["T_n_i"], "T_f_max_i": m["T_f_max_i"], "T_f_i": m["T_f_i"],
        "V_robot": m["V_robot"], "L_min": m["L_min"], "T_min": m["T_min"],
        "path_order": m["path_order"],
        "cost_integral": float(np.sum(traj.cost)),
        "final_heats": traj.xi[-1] if traj.xi.size else [],
        "solver": _summary(traj.policy_stats),
        "safety": {"totals": traj.safety_totals,
                   "interventions": traj.interventions.sum(axis=0),
                   "qp_failures": int(np.sum(traj.qp_failures)),
                   "cbf_min": cbf},
    })


def _write_run(traj: Trajectory, out: Path, animate: bool = False) -> dict[str, Any]:
    from .plots import animate as make_gif
    from .plots import plot_rollout

    out.mkdir(parents=True, exist_ok=True)
    traj.save(out / "trajectory.npz")
    m = trajectory_metrics(traj)
    report = metrics_report(traj, m)
    if traj.n_samples > 1:
        report["figures"] = [p.name for p in plot_rollout(traj, m, out)]
        if animate:
            gif = make_gif(traj, out / "animation.gif")
            if gif is not None:
                report["figures"].append(gif.name)
    (out / "metrics.json").write_text(json.dumps(report, indent=2))
    return report


def _parse_value(text: str) -> Any:
    import yaml

    return yaml.safe_load(text)


def _pairs(items: list[str] | None, what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"{what}: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = _parse_value(val)
    return out


def _run_dir_name(spec: str) -> str:
    name, _, arg = spec.partition(":")
    return f"{name}_{Path(arg).stem}" if arg else name


def _progress(args: argparse.Namespace) -> bool:
    import sys

    return (not args.no_progress) and sys.stderr.isatty()


def run_rollout(args: argparse.Namespace) -> int:
    """``heatmon rollout``: one policy, one scenario, files into ``--out``."""
    out = Path(args.out)
    overrides = _pairs(args.set, "--set")
    traj = simulate(args.config, args.policy, duration=args.duration, seed=args.seed,
                    progress=_progress(args), checkpoint=out / "trajectory.npz",
                    checkpoint_every=args.checkpoint_every,
                    policy_kwargs=_pairs(args.policy_arg, "--policy-arg"), **overrides)
    rep = _write_run(traj, out, animate=args.animate)
    print(f"{traj.policy} on {traj.scenario}: T_f = {rep['T_f']:.2f} s, T_n = {rep['T_n']:.3f},"
          f" T_o = {rep['T_o']:.3f}, V = {rep['V']:.3f} m/s ({traj.n_steps} steps,"
          f" {traj.wall_time:.1f} s){' [interrupted]' if traj.interrupted else ''} -> {out}")
    return 130 if traj.interrupted else 0


_TABLE = [("T_f", "T_f [s]", "{:.2f}"), ("T_n", "T_n", "{:.3f}"), ("T_o", "T_o", "{:.3f}"),
          ("V", "V [m/s]", "{:.3f}"), ("cost_integral", "int xi^T H xi dt", "{:.4g}"),
          ("wall_time", "wall time [s]", "{:.1f}")]


def _solve_time(rep: dict[str, Any]) -> float | None:
    """Mean solve time [s] over agents, if the policy reports ``solve_time(s)``."""
    vals = []
    for st in (rep.get("solver") or {}).values():
        if not isinstance(st, dict):
            continue
        s = st.get("solve_time", st.get("solve_times"))
        if isinstance(s, dict) and s.get("mean") is not None:
            vals.append(s["mean"])
        elif isinstance(s, list) and s:
            vals.append(float(np.mean([x for x in s if x is not None])))
    return float(np.mean(vals)) if vals else None


def write_comparison(reports: dict[str, dict[str, Any]], out: Path, config: str,
                     seed: int) -> tuple[Path, Path]:
    """``comparison.md`` and ``comparison.csv``: one row per policy."""
    names = list(reports)
    m = max(len(r["T_n_i"]) for r in reports.values())
    header = ["policy", *[k for k, _, _ in _TABLE], "solve_time_mean_s", "qp_interventions",
              "qp_failures", "interrupted", *[f"T_n_{i + 1}" for i in range(m)],
              *[f"T_f_max_{i + 1}" for i in range(m)]]
    rows = []
    for name in names:
        r = reports[name]
        st = _solve_time(r)
        rows.append([name, *[r[k] for k, _, _ in _TABLE], st,
                     int(np.sum(r["safety"]["interventions"])), r["safety"]["qp_failures"],
                     r["interrupted"], *r["T_n_i"], *r["T_f_max_i"]])
    csv_path = out / "comparison.csv"
    with csv_path.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        wr.writerows(rows)
    r0 = reports[names[0]]
    lines = [f"# Comparison on `{r0['scenario']}`", "",
             f"Config `{config}`, seed {seed}, duration {r0['duration']:.1f} s, coverage radius"
             f" {r0['coverage_radius']:.2f} m, M = {len(r0['T_n_i'])} POIs,"
             f" L_min = {r0['L_min']:.2f} m.", "",
             "| policy | " + " | ".join(lbl for _, lbl, _ in _TABLE)
             + " | mean solve [ms] | QP interventions | QP failures |",
             "|---" * (len(_TABLE) + 4) + "|"]
    for name, row in zip(names, rows):
        r = reports[name]
        cells = [fmt.format(r[k]) for k, _, fmt in _TABLE]
        st = row[len(_TABLE) + 1]
        flag = " (interrupted)" if r["interrupted"] else ""
        lines.append(f"| {name}{flag} | " + " | ".join(cells)
                     + f" | {'-' if st is None else f'{1e3 * st:.1f}'} | {row[len(_TABLE) + 2]}"
                     f" | {row[len(_TABLE) + 3]} |")
    lines += ["", "Per POI: covered fraction T_n(i)/T and longest uncovered interval"
              " max T_f(i)/T.", "",
              "| policy | " + " | ".join(f"POI {i + 1}" for i in range(m)) + " |",
              "|---" * (m + 1) + "|"]
    for name in names:
        r = reports[name]
        cells = [f"{a:.3f} / {b:.3f}" for a, b in zip(r["T_n_i"], r["T_f_max_i"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "T_f: mean over POIs of the longest uncovered interval; T_n: mean covered"
              " fraction; T_o: distance of the covered fractions from 1/M (lower is more"
              " homogeneous); V: time-mean planar speed (SPEC decision 9).", "",
              "Figures: `paths.png`, `heats.png`, `cost.png` here; each policy's own figures,"
              " `trajectory.npz` and `metrics.json` in its sub-directory.", ""]
    md_path = out / "comparison.md"
    md_path.write_text("\n".join(lines))
    return md_path, csv_path


def run_compare(args: argparse.Namespace) -> int:
    """``heatmon compare``: several policies on the same scenario and seed."""
    from .plots import plot_compare

    out = Path(args.out)
    specs = [s.strip() for s in args.policies.split(",") if s.strip()]
    if not specs:
        raise SystemExit("--policies: give at least one policy, e.g. nmpc,ptf")
    overrides = _pairs(args.set, "--set")
    pargs: dict[str, dict[str, Any]] = {}
    for key, val in _pairs(args.policy_arg, "--policy-arg").items():
        pol, dot, name = key.partition(".")
        if not dot:
            raise SystemExit(f"--policy-arg: expected POLICY.KEY=VALUE for compare, got {key!r}")
        pargs.setdefault(pol, {})[name] = val
    reports, trajs = {}, []
    code = 0
    for spec in specs:
        sub = out / _run_dir_name(spec)
        traj = simulate(args.config, spec, duration=args.duration, seed=args.seed,
                        progress=_progress(args), checkpoint=sub / "trajectory.npz",
                        checkpoint_every=args.checkpoint_every,
                        policy_kwargs=pargs.get(spec.partition(":")[0]), **overrides)
        rep = _write_run(traj, sub, animate=args.animate)
        reports[_run_dir_name(spec)] = rep
        trajs.append(traj)
        print(f"{spec}: T_f = {rep['T_f']:.2f} s, T_n = {rep['T_n']:.3f}, T_o = {rep['T_o']:.3f},"
              f" V = {rep['V']:.3f} m/s ({traj.wall_time:.1f} s)")
        if traj.interrupted:
            code = 130
            break
    md, _ = write_comparison(reports, out, str(args.config), args.seed)
    if all(t.n_samples > 1 for t in trajs):
        plot_compare(trajs, out)
    print(f"comparison written to {md}")
    return code


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="scenario YAML (e.g. configs/single_uav.yaml)")
    p.add_argument("--duration", type=float, default=None, help="episode length T [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of POIs and random policies")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--animate", action="store_true", help="also write animation.gif")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="scenario override, dotted for nested fields (heat.k_d=0); repeatable")
    p.add_argument("--checkpoint-every", type=int, default=200, metavar="STEPS",
                   help="write the partial trajectory every STEPS steps (default 200)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(subparsers: Any) -> None:
    """Add the ``rollout`` and ``compare`` sub-commands."""
    p = subparsers.add_parser(
        "rollout", help="run one policy on a scenario; trajectory, metrics and figures",
        description="Run one closed-loop episode and write DIR/trajectory.npz, DIR/metrics.json"
        " and the figures (paths, heats, cost, coverage, CBF). Ctrl-C keeps what was simulated.")
    _common(p)
    p.add_argument("--policy", required=True,
                   help="nmpc, ptf, hover, random or learned:PATH")
    p.add_argument("--policy-arg", action="append", metavar="KEY=VALUE",
                   help="policy constructor argument (ptf: k=50); repeatable")
    p.set_defaults(func=run_rollout)
    c = subparsers.add_parser(
        "compare", help="run several policies on the same scenario and seed; side-by-side report",
        description="Run each policy on the same scenario and seed into DIR/<policy>/ and write"
        " DIR/comparison.md, DIR/comparison.csv and overlay figures.")
    _common(c)
    c.add_argument("--policies", required=True, help="comma-separated, e.g. nmpc,ptf")
    c.add_argument("--policy-arg", action="append", metavar="POLICY.KEY=VALUE",
                   help="policy constructor argument (ptf.k=50); repeatable")
    c.set_defaults(func=run_compare)
