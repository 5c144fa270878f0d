"""``heatmon campaign`` (run or resume the Sec. VII campaign) and ``heatmon analyze DIR``.

Errors a user can fix (a bad design, a hook not allowed, a folder in use by another
campaign, an unreadable store) are :class:`~heatmon.campaign.CampaignError`, which
:func:`heatmon.cli.main` prints as one line with exit code 2. Ctrl-C stops a campaign once
the next finished run is stored (a second Ctrl-C at once), with exit code 130; SIGTERM
likewise, with exit code 143.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..campaign import analyze, inside, load_design, run_campaign
from ..campaign.runner import DEFAULT_BATCH
from .common import check_number
from .interrupts import StopOnSigint, exit_code

__all__ = ["register"]


def _cmd_campaign(args: argparse.Namespace) -> int:
    # a CampaignError (or ValueError / OSError) reaches heatmon.cli.main: one line, exit 2
    # (--replicates and --duration are the design's: load_design names them)
    check_number("--workers", args.workers, ge=0)
    check_number("--dask-local", args.dask_local, ge=1)
    check_number("--batch", args.batch, ge=1)
    design = load_design(args.config, replicates=args.replicates, duration=args.duration,
                         allowed_hooks=args.allow_hook)
    out = args.out or str(inside("results", Path("results", design.name), "output folder"))
    print(f"[campaign] {design.name}: {len(design.controllers)} controllers x M {design.M}"
          f" x {design.replicates} replicates = {design.n_runs} runs of {design.duration} s"
          f" -> {out}", file=sys.stderr)
    stop = StopOnSigint()
    try:
        # the first Ctrl-C (or SIGTERM) stops after the next finished run is stored, a
        # second at once
        with stop:
            summary = run_campaign(design, out, workers=args.workers,
                                   scheduler=args.scheduler, dask_local=args.dask_local,
                                   force=args.force, keep_trajectories=args.keep_trajectories,
                                   progress=not args.no_progress,
                                   analyze_at_end=not args.no_analyze,
                                   allowed_hooks=args.allow_hook, stop=stop,
                                   batch=args.batch)
    except KeyboardInterrupt as err:
        return _interrupted(out, stop, err)
    print(f"[campaign] {summary['done']} runs done ({summary['errors']} errored,"
          f" {summary['skipped']} already finished, {summary['lost']} lost) in"
          f" {summary['wall_time']:.1f} s ({summary['runs_per_minute']:.2f} runs/min)",
          file=sys.stderr)
    if summary["violations"]:
        print(f"[campaign] warning: {summary['violations']} runs left the safe set (column"
              " safety_violations; the report lists them)", file=sys.stderr)
    if summary["complete"] and not args.no_analyze:
        print(f"[campaign] report: {Path(summary['out']) / 'report.md'}", file=sys.stderr)
    elif not summary["complete"]:
        print("[campaign] incomplete: rerun the same command to retry errored/lost runs",
              file=sys.stderr)
    return 0 if summary["complete"] else 1


def _interrupted(out: str, stop: StopOnSigint, err: KeyboardInterrupt) -> int:
    """One line; exit code 128 + the signal (130 for Ctrl-C, 143 for SIGTERM)."""
    print(f"heatmon campaign: interrupted: the finished runs are stored in {out}; rerun"
          " the same command to resume", file=sys.stderr)
    return exit_code(err, stop.signum)


def _undecided_na(table: Any) -> Any:
    """A table whose ``holds`` is None where the data cannot decide, shown as n/a."""
    return table.assign(holds=table["holds"].map(lambda h: "n/a" if h is None else h))


def _cmd_analyze(args: argparse.Namespace) -> int:
    # a missing or unreadable store is a CampaignError: one line and exit 2 (cli.main)
    check_number("--alpha", args.alpha, gt=0, lt=1)
    res = analyze(args.dir, alpha=args.alpha, figures=not args.no_figures)
    if len(res["anova"]):
        print(res["anova"].to_string(index=False))
    if len(res["findings"]):
        print(_undecided_na(res["findings"]).to_string(index=False))
    if len(res["claims"]):
        print(_undecided_na(res["claims"][["id", "paper", "campaign", "holds"]])
              .to_string(index=False))
    print(res["claims_summary"])
    if len(res["sensitivity"]):
        print("Method sensitivity (verdict per analysis):")
        print(res["sensitivity"].drop(columns="claim").to_string(index=False))
    print(res["safety"])
    print(f"report: {res['report_md']} and {res['report_html']}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``campaign`` and ``analyze`` to the ``heatmon`` command line."""
    p = subparsers.add_parser(
        "campaign", help="run (or resume) the Sec. VII statistical campaign",
        description="The Sec. VII statistical campaign: controller x M, paired replicates,"
        " results in an SQLite store, resumable.")
    p.add_argument("--config", default="campaign",
                   help="campaign design: a YAML path, or the name of a packaged config"
                   " (resolved from any working directory; default: %(default)s, the"
                   " Sec. VII design)")
    p.add_argument("--replicates", type=int, default=None, help="replicates per M level")
    p.add_argument("--duration", type=float, default=None, help="simulated time per run [s]")
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes (0: run in this process; default 2)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this dask.distributed scheduler")
    g.add_argument("--dask-local", type=int, default=None, metavar="N",
                   help="start a local dask cluster of N workers")
    p.add_argument("--out", default=None, help="output folder (default results/NAME)")
    p.add_argument("--force", action="store_true",
                   help="adopt a changed design in an existing output folder")
    p.add_argument("--keep-trajectories", action="store_true",
                   help="write each run's trajectory to OUT/trajectories/RUN_ID.npz")
    p.add_argument("--allow-hook", action="append", default=[], metavar="MODULE",
                   help="trust MODULE (or MODULE:FUNCTION) as the design's simulate: or"
                   " metrics: hook; without it only heatmon.rollout:simulate and"
                   " heatmon_env.metrics:compute_metrics run (repeatable)")
    p.add_argument("--batch", type=int, default=DEFAULT_BATCH, metavar="B",
                   help="run up to B runs of one controller and M together as the copies of"
                   " one batched env (the same results; 1: each run by itself; default"
                   " %(default)s)")
    p.add_argument("--no-analyze", action="store_true", help="skip the report at the end")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_campaign)

    a = subparsers.add_parser("analyze", help="statistics and report of a campaign folder")
    a.add_argument("dir", help="campaign output folder")
    a.add_argument("--alpha", type=float, default=0.05, help="significance level")
    a.add_argument("--no-figures", action="store_true", help="tables only")
    a.set_defaults(func=_cmd_analyze)
