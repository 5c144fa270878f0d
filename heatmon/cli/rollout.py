"""``heatmon rollout`` (one policy), ``heatmon compare`` (several, same scenario and seed) and
``heatmon plot`` (the figures of a finished run or comparison, drawn from its files)."""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import TeamPolicy, make_policy
from agents.nmpc.config import check_scenario
from heatmon_env.scenario import Scenario, load_scenario

from ..compare import write_comparison
from ..report import draw_figures, write_run
from ..rollout import simulate
from ..trajectory import Trajectory
from .common import (
    StopOnSigint,
    UsageError,
    check_duration,
    check_writable,
    parse_pairs,
    progress_wanted,
    run_dir_name,
)

__all__ = ["register", "run_compare", "run_plot", "run_rollout"]

log = logging.getLogger(__name__)


def _scenario(args: argparse.Namespace) -> Scenario:
    """The scenario with ``--set`` overrides, ``--duration`` checked against its period."""
    if args.seed < 0:
        raise UsageError(f"--seed: must be an integer >= 0, got {args.seed}")
    if args.checkpoint_every < 1:
        raise UsageError(f"--checkpoint-every: must be >= 1 step, got {args.checkpoint_every}")
    sc = load_scenario(args.config, **parse_pairs(args.set, "--set"))
    check_duration(args.duration, sc.control_dt)
    return sc


def _team(spec: str, sc: Scenario, kwargs: dict[str, Any] | None) -> TeamPolicy:
    """The team of ``spec``, built before any simulation (a bad spec or argument fails now)."""
    team = make_policy(spec, list(sc.agent_names), **(kwargs or {}))
    if spec == "nmpc":  # its scenario section, which the world passes through unread
        check_scenario(sc)
    team.spec = spec  # the name simulate() reports
    return team


def _warn_violations(traj: Trajectory, what: str) -> None:
    """A run that left the safe set says so (violations measured from true distances)."""
    if traj.n_violations:
        kinds = ", ".join(f"{kd} {int(np.sum(v))}" for kd, v in traj.violations.items()
                          if np.sum(v))
        closest = traj.min_distance.get("collision")
        extra = ("" if closest is None else
                 f"; closest robots {np.nanmin(closest):.3f} m against {traj.safety_distance} m")
        log.warning("warning: %s left the safe set: %d violations (%s)%s", what,
                    traj.n_violations, kinds, extra)


def run_rollout(args: argparse.Namespace) -> int:
    """``heatmon rollout``: one policy, one scenario, files into ``--out``."""
    sc = _scenario(args)
    team = _team(args.policy, sc, parse_pairs(args.policy_arg, "--policy-arg"))
    out = check_writable(args.out)
    with StopOnSigint() as stop:
        traj = simulate(sc, team, duration=args.duration, seed=args.seed,
                        progress=progress_wanted(args), checkpoint=out / "trajectory.npz",
                        checkpoint_every=args.checkpoint_every, stop=stop)
        # simulate() wrote trajectory.npz as its last checkpoint: the complete run
        rep = write_run(traj, out, animate=args.animate, figures=args.figures, save=False)
    _warn_violations(traj, traj.policy)
    print(f"{traj.policy} on {traj.scenario}: T_f = {rep['T_f']:.2f} s, T_n = {rep['T_n']:.3f},"
          f" T_o = {rep['T_o']:.3f}, V = {rep['V']:.3f} m/s ({traj.n_steps} steps,"
          f" {traj.wall_time:.1f} s){' [interrupted]' if traj.interrupted else ''} -> {out}")
    return _exit_code(traj, stop)


def _exit_code(traj: Trajectory, stop: StopOnSigint) -> int:
    """0, or 128 + the signal when one stopped the run (or came while it was written)."""
    return stop.exit_code if traj.interrupted or stop.requested else 0


def run_compare(args: argparse.Namespace) -> int:
    """``heatmon compare``: several policies on the same scenario and seed."""
    specs = [s.strip() for s in args.policies.split(",") if s.strip()]
    if not specs:
        raise UsageError("--policies: give at least one policy, e.g. nmpc,ptf")
    names = [run_dir_name(s) for s in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"--policies: each policy once, got {', '.join(dup)} more than once")
    pargs: dict[str, dict[str, Any]] = {}
    for key, val in parse_pairs(args.policy_arg, "--policy-arg").items():
        pol, dot, name = key.partition(".")
        if not dot:
            raise UsageError(f"--policy-arg: expected POLICY.KEY=VALUE for compare, got {key!r}")
        pargs.setdefault(pol, {})[name] = val
    heads = [s.partition(":")[0] for s in specs]
    for pol in pargs:
        if pol not in heads:
            raise UsageError(f"--policy-arg: {pol!r} is not one of the policies {heads}")
    sc = _scenario(args)
    # every spec and its arguments checked (the teams built) before the first rollout
    teams = {spec: _team(spec, sc, pargs.get(spec.partition(":")[0])) for spec in specs}
    out = check_writable(args.out)
    reports, trajs = {}, []
    code = 0
    with StopOnSigint() as stop:
        for spec in specs:
            sub = out / run_dir_name(spec)
            traj = simulate(sc, teams[spec], duration=args.duration, seed=args.seed,
                            progress=progress_wanted(args), checkpoint=sub / "trajectory.npz",
                            checkpoint_every=args.checkpoint_every, stop=stop)
            rep = write_run(traj, sub, animate=args.animate, figures=args.figures, save=False)
            _warn_violations(traj, spec)
            reports[run_dir_name(spec)] = rep
            trajs.append(traj)
            print(f"{spec}: T_f = {rep['T_f']:.2f} s, T_n = {rep['T_n']:.3f},"
                  f" T_o = {rep['T_o']:.3f}, V = {rep['V']:.3f} m/s ({traj.wall_time:.1f} s)")
            code = _exit_code(traj, stop)
            if code:  # the policies after an interrupted one are not run
                break
        md, _ = write_comparison(reports, out, str(args.config), args.seed)
        if args.figures and all(t.n_samples > 1 for t in trajs):
            from ..plots import plot_compare  # matplotlib only when figures are drawn

            plot_compare(trajs, out)
    print(f"comparison written to {md}")
    return code


def _set_figures(path: Path, names: list[str]) -> None:
    """Record the figures drawn in the run's ``metrics.json`` (when it has one)."""
    from heatmon_env.atomic import write_text

    mpath = path / "metrics.json"
    if mpath.is_file():
        rep = json.loads(mpath.read_text())
        rep["figures"] = names
        write_text(mpath, json.dumps(rep, indent=2))


def _plot_run(path: Path, animate: bool) -> tuple[Trajectory, list[str]]:
    traj = Trajectory.load(path / "trajectory.npz")
    names = draw_figures(traj, path, animate=animate)
    _set_figures(path, names)
    return traj, names


def run_plot(args: argparse.Namespace) -> int:
    """``heatmon plot RUN_DIR``: the figures of a run (or of a comparison) from its files."""
    path = Path(args.run_dir)
    if (path / "trajectory.npz").is_file():
        traj, names = _plot_run(path, args.animate)
        if not names:
            raise UsageError(f"RUN_DIR: {path} holds a run of {traj.n_samples} sample; nothing"
                             " to draw")
        print(f"{len(names)} figures of {traj.policy} on {traj.scenario} -> {path}")
        return 0
    table = path / "comparison.csv"
    if not table.is_file():
        raise UsageError(f"RUN_DIR: {path} holds neither trajectory.npz (a run) nor"
                         " comparison.csv (a comparison)")
    with table.open(newline="") as fh:
        runs = [row["policy"] for row in csv.DictReader(fh)]  # the comparison's order
    missing = [r for r in runs if not (path / r / "trajectory.npz").is_file()]
    if missing:
        raise UsageError(f"RUN_DIR: {path}: no trajectory.npz for {', '.join(missing)}")
    trajs = [_plot_run(path / r, args.animate)[0] for r in runs]
    if all(t.n_samples > 1 for t in trajs):
        from ..plots import plot_compare

        plot_compare(trajs, path)
    print(f"figures of {len(trajs)} runs and their comparison -> {path}")
    return 0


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
    p.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                   help="draw the figures (default); --no-figures writes the numbers only,"
                   " `heatmon plot DIR` draws them later")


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
    g = subparsers.add_parser(
        "plot", help="draw the figures of a finished run or comparison from its files",
        description="Draw the figures of RUN_DIR from its trajectory.npz (a run of `heatmon"
        " rollout`), or of every run of a comparison and their overlays (a folder of `heatmon"
        " compare`): the same figures `rollout` and `compare` draw.")
    g.add_argument("run_dir", metavar="RUN_DIR", help="output folder of rollout or compare")
    g.add_argument("--animate", action="store_true", help="also write animation.gif")
    g.set_defaults(func=run_plot)
