"""NMPC and PTF coverage against the measurement-noise level (``noise:``, docs/extensions.md).

For each level ``s`` the scenario gets ``noise: {position: s, curve: s, heat: 10 s}`` (the
own position and the received control points with a standard deviation of ``s`` metres per
axis, every heat told with ``10 s``); each policy runs ``--duration`` seconds per seed and
the script prints, per policy and level, the mean over seeds of the heat cost (the integral
of ``xi^T H xi``, from the true heats), ``T_f``, ``T_n``, ``T_o`` and the CPU time. The
same seed gives the same POIs, start and noise for every level and policy.

Usage::

    python scripts/noise_study.py
    python scripts/noise_study.py --config three_uav_kd1 --duration 30 --seeds 0 1 \\
        --levels 0 0.05 0.1 0.2 --json noise.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from heatmon import simulate
from heatmon.trajectory import trajectory_metrics


def run(config: str, policy: str, level: float, duration: float, seed: int) -> dict:
    """One run at one noise level: the heat cost and the coverage metrics."""
    noise = {"position": level, "curve": level, "heat": 10.0 * level}
    t0 = time.process_time()
    traj = simulate(config, policy, duration=duration, seed=seed, noise=noise)
    m = trajectory_metrics(traj)
    return {"policy": policy, "level": level, "seed": seed, "cost": float(np.sum(traj.cost)),
            "T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o, "cpu": time.process_time() - t0}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="three_uav_kd1")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--policies", nargs="+", default=["nmpc", "ptf"])
    ap.add_argument("--json", default=None, help="write every run here")
    args = ap.parse_args(argv)
    rows = [run(args.config, pol, lv, args.duration, s)
            for pol in args.policies for lv in args.levels for s in args.seeds]
    print(f"{args.config}, {args.duration:g} s, seeds {args.seeds}; noise level s: position"
          " and curve std s [m], heat std 10 s")
    print("| policy | s [m] | heat cost | T_f [s] | T_n | T_o | CPU per run [s] |")
    print("|---|---|---|---|---|---|---|")
    for pol in args.policies:
        for lv in args.levels:
            g = [r for r in rows if r["policy"] == pol and r["level"] == lv]
            mean = {k: float(np.mean([r[k] for r in g])) for k in ("cost", "T_f", "T_n",
                                                                 "T_o", "cpu")}
            print(f"| {pol} | {lv:g} | {mean['cost']:.0f} | {mean['T_f']:.2f} |"
                  f" {mean['T_n']:.3f} | {mean['T_o']:.3f} | {mean['cpu']:.1f} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
