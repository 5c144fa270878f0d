"""Run the NMPC on every Sec. V-VI scenario of ``configs/`` under two safety profiles and
write the reproduction report.

Usage::

    .venv/bin/python scripts/reproduce_paper.py [--duration 150] [--out runs/reproduction_figures]
        [--doc PATH] [--reuse] [--only NAME ...]

Each scenario runs twice with ``heatmon rollout --policy nmpc --seed 0``: with the shipped
safety defaults and with ``safety.profile: paper`` on every robot (the rows as the paper
prints them, ``heatmon_env.scenario_parts.PAPER_ROWS``). The runs go to
``--runs/<profile>/<name>``; the figures are copied to ``--out/<profile>/<name>/`` and
everything the report states (metrics, the V-A cycle, the static deployment's distances,
each UAV's mean speed in Fig. 8a) to ``--out/results.json``. ``--doc`` renders the report
from that file (``docs/reproduction.md`` is ``--out docs/reproduction --doc
docs/reproduction.md``); ``--render-only`` re-renders it from an existing results file.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))  # reproduction_doc beside this file

from reproduction_doc import render

from heatmon.cli import main as heatmon

SCENARIOS = ["single_uav", "single_uav_nofly", "single_uav_nofly_center", "uav_ugv",
             "three_uav_static", "three_uav_kd0", "three_uav_kd1", "two_uav_experiment"]
PROFILES = ["default", "paper"]
#: The quick row a test recomputes: short, cheap and with every number of a full row.
CHECK = {"config": "single_uav", "profile": "paper", "duration": 10.0}
TRANSIENT = 30.0  #: [s] left out of the cycle estimate (the paper's "after the transitory")
KEEP = ("T_f", "T_n", "T_o", "V", "V_robot", "T_n_i", "T_f_max_i", "visits_i", "cost_integral",
        "final_heats")


def overrides(config: str, profile: str) -> list[str]:
    """The ``--set`` arguments that put every robot of ``config`` under ``profile``."""
    if profile == "default":
        return []
    data = yaml.safe_load(Path(f"configs/{config}.yaml").read_text())
    return [f"robots.{j}.safety.profile={profile}" for j in range(len(data["robots"]))]


def rollout(config: str, profile: str, duration: float, run: Path, reuse: bool) -> dict | None:
    """Run (or, with ``reuse``, read back) one episode; its ``metrics.json`` or None."""
    metrics = run / "metrics.json"
    if reuse and metrics.exists() and (run / "trajectory.npz").exists():
        m = json.loads(metrics.read_text())
        if abs(float(m.get("duration", -1)) - duration) < 1e-9 and not m.get("interrupted"):
            return m
    args = ["rollout", "--config", f"configs/{config}.yaml", "--policy", "nmpc",
            "--duration", str(duration), "--seed", "0", "--out", str(run), "--no-progress"]
    for s in overrides(config, profile):
        args += ["--set", s]
    code = heatmon(args)
    if code != 0:
        print(f"{config} ({profile}): rollout failed with exit code {code}")
        return None
    return json.loads(metrics.read_text())


def visit_starts(t: np.ndarray, near: np.ndarray) -> list[np.ndarray]:
    """Per POI, the times at which a robot enters its coverage disc (``near``: steps x M)."""
    enter = near[1:] & ~near[:-1]
    return [t[1:][enter[:, i]] for i in range(near.shape[1])]


def heat_period(t: np.ndarray, xi: np.ndarray, shortest: float = 5.0) -> tuple[float, float]:
    """(lag, strength) of the heats' autocorrelation after ``TRANSIENT``: the lag of its
    first high peak from ``shortest`` seconds on (a second estimate of the cycle: every heat
    repeats after it) and the correlation there, 1 for a motion that repeats exactly (how
    periodic the run is)."""
    x = xi[t >= TRANSIENT]
    x = x - x.mean(axis=0)
    dt = float(t[1] - t[0])
    lags = np.arange(int(shortest / dt), len(x) // 2)
    var = float(np.sum(x * x)) / len(x)
    if lags.size == 0 or var == 0:
        return float("nan"), 0.0
    ac = np.array([np.sum(x[:-k] * x[k:]) / (len(x) - k) for k in lags]) / var
    peaks = [i for i in range(1, len(ac) - 1) if ac[i - 1] < ac[i] >= ac[i + 1]
             and ac[i] >= 0.8 * ac.max()]  # the first high peak, not a multiple of it
    i = peaks[0] if peaks else int(np.argmax(ac))
    return float(lags[i] * dt), float(ac[i])


def last_rise(t: np.ndarray, near: np.ndarray) -> float:
    """The last time at which max_i T_f(i) (the longest uncovered interval of any POI so
    far, the ongoing one included) grew: after it the metric is constant (Fig. 4d)."""
    gap = np.zeros(near.shape[1])
    best, when = 0.0, float(t[0])
    for k in range(1, len(t)):
        gap = np.where(near[k], 0.0, gap + (t[k] - t[k - 1]))
        if gap.max() > best + 1e-9:
            best, when = float(gap.max()), float(t[k])
    return when


def derived(run: Path, radius: float) -> dict:
    """What the report states beyond the metrics, from the run's trajectory.

    ``revisit_i``: per POI, the mean time between successive entries into its coverage disc
    after ``TRANSIENT``; ``cycle``: the longest of them (every POI is visited at least once a
    cycle); ``final_poi_distance``: each robot's planar distance to its nearest POI at the
    end; ``min_pair_distance``: the smallest distance between two robots over the run.
    """
    z = np.load(run / "trajectory.npz", allow_pickle=False)
    t, p, poi = z["t"], z["p"], z["poi_xy"]
    d = np.linalg.norm(p[:, :, None, :2] - poi[None, None, :, :], axis=-1)  # T x N x M
    near = d.min(axis=1) < radius
    revisit = []
    for starts in visit_starts(t, near):
        late = starts[starts >= TRANSIENT]
        revisit.append(float(np.mean(np.diff(late))) if late.size >= 2 else None)
    known = [r for r in revisit if r is not None]
    out = {"revisit_i": revisit, "cycle": max(known) if known else None,
           "cycle_autocorr": heat_period(t, z["xi"])[0],
           "periodicity": heat_period(t, z["xi"])[1],
           "tf_last_rise": last_rise(t, near),
           "final_poi_distance": [float(x) for x in d[-1].min(axis=1)]}
    late = t >= TRANSIENT
    speed = np.linalg.norm(z["v"][:, :, :2], axis=-1)
    out["V_robot_late"] = [float(x) for x in speed[late].mean(axis=0)]
    j = int(np.argmin(out["V_robot_late"]))  # the slowest robot and the POI it stays at
    home = int(np.bincount(d[late, j].argmin(axis=1), minlength=poi.shape[0]).argmax())
    out["slowest"] = {"robot": j, "poi": home, "max_distance": float(d[late, j, home].max()),
                      "within_radius": float(np.mean(d[late, j, home] < radius))}
    if p.shape[1] > 1:
        pair = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
        iu = np.triu_indices(p.shape[1], 1)
        out["min_pair_distance"] = float(pair[:, iu[0], iu[1]].min())
    return out


def safety_counts(run: Path) -> dict:
    """Violations and QP failures of the run, from the trajectory's per-step counters."""
    z = np.load(run / "trajectory.npz", allow_pickle=False)
    viol = {k.split("__", 1)[1]: int(z[k].sum()) for k in z.files if k.startswith("violations__")}
    return {"violations": viol, "qp_failures": int(z["qp_failures"].sum())}


def summarise(metrics: dict, run: Path) -> dict:
    """One row of ``results.json``: the kept metrics, the derived figures, the solver."""
    row = {k: metrics.get(k) for k in KEEP}
    row.update(derived(run, float(metrics["coverage_radius"])))
    row.update(safety_counts(run))
    cpu = [s["solve_cpu_time"]["mean"] for s in metrics["solver"].values()]
    row["solver"] = sorted({s["extra"]["solver"] for s in metrics["solver"].values()})
    row["solve_cpu_mean_max"] = max(cpu)
    row["solve_failures"] = sum(s["failures"] for s in metrics["solver"].values())
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--out", default="runs/reproduction_figures",
                    help="figures and results.json (docs/reproduction refreshes the docs')")
    ap.add_argument("--runs", default="runs/reproduction")
    ap.add_argument("--doc", default=None, help="render the report to this file")
    ap.add_argument("--only", nargs="*", default=None, help="scenarios to (re)run")
    ap.add_argument("--reuse", action="store_true", help="read back finished runs")
    ap.add_argument("--render-only", action="store_true", help="no runs: render --out's results")
    args = ap.parse_args(argv)
    out = Path(args.out)
    path = out / "results.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    if not args.render_only:
        results["duration"] = args.duration
        rows = results.setdefault("rows", {})
        for name in args.only or SCENARIOS:
            for profile in PROFILES:
                run = Path(args.runs) / profile / name
                m = rollout(name, profile, args.duration, run, args.reuse)
                if m is None:
                    continue
                rows.setdefault(profile, {})[name] = summarise(m, run)
                dst = out / profile / name
                dst.mkdir(parents=True, exist_ok=True)
                for png in run.glob("*.png"):
                    shutil.copy(png, dst / png.name)
        run = Path(args.runs) / "check"
        m = rollout(CHECK["config"], CHECK["profile"], CHECK["duration"], run, args.reuse)
        if m is not None:
            results["check"] = dict(CHECK, row={k: m.get(k) for k in ("T_f", "T_n", "T_o", "V")})
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=1) + "\n")
        print(f"written {path}")
    if args.doc:
        Path(args.doc).write_text(render(results))
        print(f"written {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
