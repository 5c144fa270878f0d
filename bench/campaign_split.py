"""Where the batched campaign's CPU goes: one group of B runs per cell, the pieces timed apart.

Runs, for each (controller, M) cell of the packaged design ``campaign``, one group of
``--batch`` runs of ``--duration`` seconds through :func:`heatmon.campaign.batched.run_batch`
(after a short group of the same cell, so that imports and builds from the warm cache are
not counted) and reports the CPU time per copy and control period of each piece, timed
with ``time.process_time`` around the calls (no profiler, whose per-call cost would swell
the Python parts):

* ``nmpc RTI C``, ``nmpc scorer C``: the compiled real-time iteration and the warm start's
  candidate scoring, each one mapped call over the copies;
* ``nmpc Python``: the rest of ``BatchNMPC.act`` (parameters, starts, outputs, statistics);
* ``ptf act``: ``BatchPTF.act`` (numpy only);
* ``env C``, ``env Python``: the batched env's compiled period and the Python around it;
* ``loop and recording``: the batched loop (clipping, recording the arrays);
* ``set-up``: the batched env and the policy made and reset (problems from the warm cache);
* ``metrics and rows``: the metrics and the result rows of the group's runs.

The CPU of one full run of a cell is the figure times ``duration / control_dt`` (3000
periods for the design's 150 s). Worker start-up (interpreter, imports) is not in it.

Usage::

    .venv/bin/python bench/campaign_split.py --batch 30 --duration 15 --json split.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import heatmon.campaign as cp
from agents.nmpc import batch as nmpc_batch
from agents.nmpc import calls as nmpc_calls
from agents.ptf import batch as ptf_batch
from heatmon.campaign import batched
from heatmon_env import vector
from heatmon_env.robots import buffered
from heatmon_env.scenario import load_scenario
from heatmon_env.vector import batch as env_batch
from heatmon_env.vector import lanes

PIECES = ("nmpc RTI C", "nmpc scorer C", "nmpc Python", "ptf act", "env C", "env Python",
          "loop and recording", "set-up", "metrics and rows")


class _Timer:
    """CPU seconds per key, from wrappers around the pieces' functions."""

    def __init__(self) -> None:
        self.acc: dict[str, float] = {}
        self.scoring = False

    def add(self, key: str, dt: float) -> None:
        self.acc[key] = self.acc.get(key, 0.0) + dt

    def wrap(self, owner: Any, name: str, key: str) -> None:
        orig = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            c0 = time.process_time()
            try:
                return orig(*args, **kwargs)
            finally:
                self.add(key, time.process_time() - c0)

        setattr(owner, name, timed)

    def install(self) -> None:
        call = nmpc_calls.BufferedCall.__call__

        def c_call(obj: Any) -> None:  # the scorer's call inside _best_candidates
            c0 = time.process_time()
            call(obj)
            self.add("nmpc scorer C" if self.scoring else "nmpc RTI C",
                     time.process_time() - c0)

        nmpc_calls.BufferedCall.__call__ = c_call
        best = nmpc_batch.BatchNMPC._best_candidates

        def scoring(*args: Any) -> Any:
            self.scoring = True
            try:
                return best(*args)
            finally:
                self.scoring = False

        nmpc_batch.BatchNMPC._best_candidates = scoring
        self.wrap(buffered.BufferedFunction, "__call__", "env C")  # mapped period, DAQP
        self.wrap(lanes.Library, "__call__", "env C")  # the period kernel
        self.wrap(env_batch.BatchWorld, "step", "env step")
        self.wrap(nmpc_batch.BatchNMPC, "act", "nmpc act")
        self.wrap(ptf_batch.BatchPTF, "act", "ptf act")
        self.wrap(batched, "_simulate", "simulate")
        self.wrap(vector.BatchHeatMonitoringEnv, "__init__", "set-up")
        self.wrap(nmpc_batch.BatchNMPC, "reset", "set-up")
        self.wrap(ptf_batch.BatchPTF, "reset", "set-up")


def split(acc: dict[str, float], cpu: float) -> dict[str, float]:
    """The pieces of one group's CPU seconds ``cpu`` from the timer's sums."""
    g = acc.get
    out = {"nmpc RTI C": g("nmpc RTI C", 0.0), "nmpc scorer C": g("nmpc scorer C", 0.0),
           "ptf act": g("ptf act", 0.0), "env C": g("env C", 0.0)}
    out["nmpc Python"] = g("nmpc act", 0.0) - out["nmpc RTI C"] - out["nmpc scorer C"]
    out["env Python"] = g("env step", 0.0) - out["env C"]
    out["set-up"] = g("set-up", 0.0)
    out["loop and recording"] = (g("simulate", 0.0) - g("nmpc act", 0.0) - out["ptf act"]
                                 - g("env step", 0.0) - out["set-up"])
    out["metrics and rows"] = cpu - g("simulate", 0.0)
    return {k: out[k] for k in PIECES}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="campaign", help="campaign design (YAML or name)")
    ap.add_argument("--batch", type=int, default=30, help="runs per group (copies)")
    ap.add_argument("--duration", type=float, default=15.0, help="simulated time per run [s]")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    if args.batch < 1 or not args.duration > 0:
        ap.error("--batch must be >= 1 and --duration > 0")
    design = cp.load_design(args.config, duration=args.duration, replicates=args.batch)
    warm = cp.build_tasks(cp.load_design(args.config, duration=0.5, replicates=2))
    tasks = cp.build_tasks(design)
    timer = _Timer()
    timer.install()
    cells = sorted({(t.controller, t.M) for t in tasks})
    res: dict[str, Any] = {"config": args.config, "batch": args.batch,
                           "duration": args.duration, "load_average": list(os.getloadavg()),
                           "cells": {}}
    print(f"us per copy and period, batch {args.batch}, T = {args.duration} s")
    print("cell".ljust(12) + "".join(p.rjust(20) for p in ("total", *PIECES)))
    for ctrl, m in cells:
        batched.run_batch([t for t in warm if (t.controller, t.M) == (ctrl, m)])
        group = [t for t in tasks if (t.controller, t.M) == (ctrl, m)][:args.batch]
        timer.acc.clear()
        c0 = time.process_time()
        rows = batched.run_batch(group)
        cpu = time.process_time() - c0
        errors = [r.error for r in rows if r.error]
        if errors:
            print(f"{ctrl}/M={m}: {errors[0]}", file=sys.stderr)
            return 1
        periods = len(group) * load_scenario(group[0].scenario,
                                             duration=float(group[0].duration)).n_steps
        us = {k: v / periods * 1e6 for k, v in split(timer.acc, cpu).items()}
        total = cpu / periods * 1e6
        res["cells"][f"{ctrl}/M={m}"] = {"copy_periods": periods, "total": total, **us}
        print(f"{ctrl}/M={m}".ljust(12) + f"{total:20.1f}"
              + "".join(f"{us[p]:20.1f}" for p in PIECES), flush=True)
    res["load_average_end"] = list(os.getloadavg())
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
