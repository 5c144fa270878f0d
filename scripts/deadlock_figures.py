"""Deadlock detection and escape (agents.deadlock): the runs, table and figures of
docs/extensions.md.

Runs, each over the scenario's 150 s, seed 0:

* ``single_uav_nofly_center`` (the V-A no-fly zone over the central POI, as the paper
  describes it) with the NMPC and the PTF, without escape (``mode: detect``: stalls are
  counted, nothing changes) and with it (``mode: escape``);
* ``single_uav``, ``single_uav_nofly`` (the zone over a corner POI), ``three_uav_kd1`` and
  ``three_uav_kd0`` (no deadlock) with and without escape, to check the escape changes
  nothing where nothing is stuck;
* the plain rule (``require_intent: false``, ``heading_angle: 180``: low speed and rising
  cost alone) with escape on ``three_uav_kd1`` and the centre scenario.

Writes ``--out/results.json`` (one row per run: T_f, T_n, T_o, V, the integral of
xi^T H xi, detections, escapes, the longest stall, visits per POI, zone violations measured
from true distances) and the figures ``paths.png`` (centre scenario, without and with
escape, escape starts marked) and ``heats.png``.

Usage::

    .venv/bin/python scripts/deadlock_figures.py --out docs/figures/deadlock   # ~2 min, 2 workers
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

CENTER = "single_uav_nofly_center"
NO_DEADLOCK = ("single_uav", "single_uav_nofly", "three_uav_kd1", "three_uav_kd0")
RUNS: list[tuple[str, str, dict[str, Any]]] = [
    *[(CENTER, pol, {"mode": mode}) for pol in ("nmpc", "ptf") for mode in ("detect", "escape")],
    *[(sc, pol, {"mode": mode}) for sc in NO_DEADLOCK
      for pol in ("nmpc", "ptf") for mode in ("detect", "escape")],
    *[(sc, pol, {"mode": "escape", "require_intent": False, "heading_angle": 180.0})
      for sc in (CENTER, "three_uav_kd1") for pol in ("nmpc", "ptf")],
]


def _label(deadlock: dict[str, Any]) -> str:
    if deadlock["mode"] != "escape":
        return "without escape"
    return "with escape" if deadlock.get("require_intent", True) else "escape, plain rule"


def run(task: tuple[str, str, dict[str, Any]], duration: float | None) -> dict[str, Any]:
    """One rollout and its row (the trajectory's paths kept for the figures)."""
    from agents.deadlock import DeadlockConfig
    from heatmon import simulate
    from heatmon.stalls import longest_stall, visit_counts
    from heatmon.trajectory import trajectory_metrics

    scenario, policy, deadlock = task
    t0 = time.perf_counter()
    traj = simulate(scenario, policy, duration=duration, seed=0,
                    policy_kwargs={"deadlock": deadlock})
    m = trajectory_metrics(traj)
    dl = [traj.policy_stats[a].extra["deadlock"] for a in traj.agents]
    speed = DeadlockConfig(**deadlock).speed
    return {
        "scenario": scenario, "policy": policy, "deadlock": deadlock, "label": _label(deadlock),
        "T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o, "V": m.V, "T_f_i": list(m.T_f_i),
        "cost_integral": float(np.sum(traj.cost)),
        "detections": int(sum(d["detections"] for d in dl)),
        "escapes": int(sum(d["escapes"] for d in dl)),
        "escape_time": float(sum(d["escape_time"] for d in dl)),
        "longest_stall": max(longest_stall(traj, speed)),
        "visits_i": visit_counts(traj),
        "violations": {k: int(np.sum(v)) for k, v in traj.violations.items()},
        "events": [d["events"] for d in dl],
        "wall_time": time.perf_counter() - t0,
        "_traj": traj,
    }


def figures(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``paths.png`` and ``heats.png`` of the centre scenario, without and with escape."""
    from heatmon.plots import _draw_heats, _draw_paths, _figure, _save

    center = [r for r in rows if r["scenario"] == CENTER and r["label"] != "escape, plain rule"]
    center.sort(key=lambda r: (r["policy"], r["label"] != "without escape"))
    paths = _figure(10, 10)
    heats = _figure(11, 6.5)
    for k, r in enumerate(center):
        tr = r["_traj"]
        title = f"{r['policy'].upper()} {r['label']}"
        ax = paths.add_subplot(2, 2, k + 1)
        _draw_paths(ax, tr, f"{title}: T_f = {r['T_f']:.1f} s, V = {r['V']:.2f} m/s")
        for ev in r["events"][0]:
            i = int(round(ev["t"] / tr.control_dt))
            x, y = tr.p[min(i, tr.n_samples - 1), 0, :2]
            ax.plot(x, y, "v", color="m", ms=7, mec="k", label=None)
        if r["events"][0]:
            ax.plot([], [], "v", color="m", mec="k", label="escape starts")
            ax.legend(fontsize=7, loc="lower right")
        _draw_heats(heats.add_subplot(2, 2, k + 1), tr, title)
    return [_save(paths, out / "paths.png"), _save(heats, out / "heats.png")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/figures/deadlock", help="output folder")
    ap.add_argument("--duration", type=float, default=None, help="episode length [s]")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run, RUNS, [args.duration] * len(RUNS)))
    written = figures(rows, out)
    table = [{k: v for k, v in r.items() if k != "_traj"} for r in rows]
    (out / "results.json").write_text(json.dumps(
        {"command": ".venv/bin/python scripts/deadlock_figures.py "
                    + " ".join(sys.argv[1:] if argv is None else argv),
         "runs": table}, indent=1))
    for r in table:
        print(f"{r['scenario']:24s} {r['policy']:5s} {r['label']:19s} T_f {r['T_f']:6.1f}"
              f" T_n {r['T_n']:.3f} T_o {r['T_o']:.3f} V {r['V']:.3f}"
              f" cost {r['cost_integral']:9.0f} det {r['detections']:3d}"
              f" stall {r['longest_stall']:6.2f} visits {r['visits_i']}"
              f" viol {r['violations']}")
    print("wrote", ", ".join(str(p) for p in [*written, out / "results.json"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
