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
    .venv/bin/python bench/campaign_wall.py --workers 1 --batch 30 \
        --compare docs/results/sec7_campaign          # the rows and verdicts against a store

``--compare DIR`` checks the campaign's store against the one in ``DIR`` run for run: every
column but the times, the place, the task hash and the timing statistics must be equal
(each differing column is listed with its largest difference), and ``heatmon analyze`` of
the new store must give the claims table of ``DIR`` (the verdicts and the campaign text).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

from heatmon.campaign import analyze, load_design, load_results, run_campaign
from heatmon.campaign.runner import DEFAULT_BATCH


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the worker processes)."""
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


#: Columns that differ between two runs of the same task: times, place, hashes.
UNCOMPARED = {"task_hash", "solve_time_mean", "solve_time_median", "solve_time_max",
              "sim_wall_time", "wall_time", "cpu_time", "host", "pid", "finished_at"}


def _rows(folder: Path) -> dict[str, dict]:
    # immutable: a reader that writes nothing beside the store (no -wal, no -shm file)
    con = sqlite3.connect(f"file:{folder / 'results.sqlite'}?mode=ro&immutable=1", uri=True)
    try:
        con.row_factory = sqlite3.Row
        return {r["run_id"]: dict(r) for r in con.execute("SELECT * FROM runs")}
    finally:
        con.close()


def _stats(text: str | None) -> dict:
    return {k: v for k, v in json.loads(text or "{}").items() if "time" not in k}


def compare_stores(new: Path, ref: Path) -> dict:
    """Run-for-run comparison of two stores and of their claims tables (module docstring)."""
    a, b = _rows(new), _rows(ref)
    diff: dict[str, dict] = {}
    for run_id in sorted(set(a) & set(b)):
        for col, ref_val in b[run_id].items():
            val = a[run_id].get(col)
            if col in UNCOMPARED or val == ref_val:
                continue
            keys = None
            if col == "stats_json":  # which statistics differ (the times aside)
                sa, sb = _stats(val), _stats(ref_val)
                keys = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
                if not keys:
                    continue
            d = diff.setdefault(col, {"runs": 0, "max_abs": 0.0})
            d["runs"] += 1
            if keys is not None:
                d["keys"] = sorted(set(d.get("keys", [])) | set(keys))
            if isinstance(val, (int, float)) and isinstance(ref_val, (int, float)):
                d["max_abs"] = max(d["max_abs"], abs(float(val) - float(ref_val)))
            else:
                d["max_abs"] = None
    claims = {}
    for folder, key in ((new, "new"), (ref, "ref")):
        path = folder / "claims.csv"
        claims[key] = path.read_text().splitlines() if path.exists() else None
    compared = len(set(a) & set(b))
    return {"runs_compared": compared, "runs_only_new": len(set(a) - set(b)),
            "runs_only_ref": len(set(b) - set(a)), "columns_compared": len(
                [c for c in next(iter(b.values()), {}) if c not in UNCOMPARED]),
            "differing_columns": diff,
            "claims_identical": claims["new"] is not None and claims["new"] == claims["ref"]}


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
    ap.add_argument("--compare", default=None, metavar="DIR",
                    help="check the rows and the claims table against the campaign in DIR")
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
    if args.compare:  # after the timing: the report is not part of the campaign's CPU
        analyze(out, figures=False)
        res["compare"] = cmp = compare_stores(out, Path(args.compare))
        print(f"against {args.compare}: {cmp['runs_compared']} runs compared, columns"
              f" differing: {cmp['differing_columns'] or 'none'}; claims table"
              f" {'identical' if cmp['claims_identical'] else 'DIFFERENT'}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    if not args.out and not args.keep:
        shutil.rmtree(out, ignore_errors=True)
    return 0 if summary["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
