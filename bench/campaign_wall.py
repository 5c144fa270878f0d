"""Wall time of the Sec. VII campaign on this machine, measured or extrapolated.

Runs the packaged design ``campaign`` (``configs/campaign.yaml``; ``--config`` takes a YAML
path or a packaged config name), or a fraction of its replicates, with
``--workers`` local worker processes into a fresh folder and reports the wall time, the
runs per minute and, for a fraction (or a shorter ``--duration``, scaled linearly), the
extrapolated wall time of the full design:

* ``by_rate``: full runs / measured runs per minute;
* ``by_cost``: per controller and M, the mean wall time of one run times the full count,
  summed and divided by the number of workers (ideal load balance);
* ``by_cpu``: the same with each run's CPU time: the wall time on otherwise idle cores,
  less dependent on what else loads the machine (it still grows with the load: caches
  and cores are shared).

Usage::

    .venv/bin/python bench/campaign_wall.py                          # the full design, 2 workers
    .venv/bin/python bench/campaign_wall.py --fraction 0.034         # 1 replicate per cell
    .venv/bin/python bench/campaign_wall.py --fraction 0.034 --duration 30   # shorter runs
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from heatmon.campaign import load_design, load_results, run_campaign
from heatmon.campaign.runner import DEFAULT_BATCH


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="campaign",
                    help="campaign design: a YAML path or a packaged config name")
    ap.add_argument("--fraction", type=float, default=1.0,
                    help="fraction of the replicates to run (at least 1 per cell)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated time per run [s] (default: the design's)")
    ap.add_argument("--out", default=None, help="campaign folder (default: a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--batch", type=int, default=DEFAULT_BATCH,
                    help="runs per batched env (1: each run by itself; default %(default)s)")
    args = ap.parse_args(argv)
    if not 0 < args.fraction <= 1:
        ap.error(f"--fraction: must be in (0, 1], got {args.fraction}")

    full = load_design(args.config)
    reps = max(1, round(args.fraction * full.replicates))
    design = load_design(args.config, duration=args.duration, replicates=reps)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="heatmon_bench_"))
    print(f"design {design.name}: {design.n_runs} of {full.n_runs} runs"
          f" ({reps}/{full.replicates} replicates), T = {design.duration} s,"
          f" {args.workers} workers -> {out}", flush=True)
    t0, c0 = time.perf_counter(), _cpu()
    summary = run_campaign(design, out, workers=args.workers, progress=True,
                           analyze_at_end=False, batch=args.batch)
    wall = time.perf_counter() - t0
    total_cpu = _cpu() - c0  # workers included: their start-up, imports and compiles
    df = load_results(out, include_errors=True)
    per_cell = df.groupby(["controller", "M"], observed=True)["wall_time"].mean()
    scale = full.duration / design.duration
    by_cost = float(per_cell.sum() * full.replicates * scale / args.workers)
    cpu_cell = df.groupby(["controller", "M"], observed=True)["cpu_time"].mean()
    # CPU seconds of the full design at the design's duration (per-step cost is stationary,
    # so a shorter --duration scales linearly)
    by_cpu = float(cpu_cell.sum() * full.replicates * scale / args.workers)
    rate = summary["done"] / wall * 60 if wall > 0 else 0.0
    res = {
        "config": args.config, "duration": design.duration, "workers": args.workers,
        "batch": args.batch, "total_cpu_s": total_cpu,
        "load_average": list(os.getloadavg()),
        "runs": int(summary["done"]), "errors": int(summary["errors"]),
        "wall_time_s": wall, "runs_per_minute": rate,
        "mean_run_wall_s": {f"{c}/M={m}": float(v) for (c, m), v in per_cell.items()},
        "full_runs": full.n_runs,
        "full_wall_s_by_rate": full.n_runs / rate * 60 * scale if rate else None,
        "full_wall_s_by_cost": by_cost,
        "mean_run_cpu_s": {f"{c}/M={m}": float(v) for (c, m), v in cpu_cell.items()},
        "full_wall_s_by_cpu_free_machine": by_cpu,
        "full_duration": full.duration,
    }
    print(f"measured: {res['runs']} runs in {wall:.1f} s = {rate:.2f} runs/min"
          f" ({res['errors']} errors), batch {args.batch}: {total_cpu:.1f} s of CPU in all"
          f" (workers included), load average {os.getloadavg()[0]:.1f}")
    for k, v in res["mean_run_wall_s"].items():
        print(f"  per run {k}: wall {v:.1f} s, CPU {res['mean_run_cpu_s'][k]:.1f} s")
    print(f"full campaign on {args.workers} otherwise idle cores (CPU time x"
          f" {full.duration / design.duration:g} for T = {full.duration} s): {by_cpu / 60:.1f} min")
    if design.n_runs < full.n_runs or scale != 1:
        print(f"extrapolated full campaign ({full.n_runs} runs, {args.workers} workers):"
              f" {res['full_wall_s_by_rate'] / 60:.1f} min by rate,"
              f" {by_cost / 60:.1f} min by per-cell cost")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    if not args.out and not args.keep:
        shutil.rmtree(out, ignore_errors=True)
    return 0 if summary["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
