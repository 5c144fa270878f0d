"""``heatmon train``: a shared-parameter SB3 policy (PPO / SAC) for all agents."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import agents.rl.train as _train
from agents.rl.config import make_config, read_config
from agents.rl.presets import PRESETS
from agents.rl.train import ALGOS, train_from_config

from .common import UsageError, check_number, parse_pairs
from .extras import plain
from .interrupts import StopOnSigint, exit_code
from .train_rllib import add_arguments as _rllib_arguments
from .train_rllib import run_rllib

__all__ = ["register"]


def _specs(text: str) -> list[str]:
    specs = [s.strip() for s in text.split(",") if s.strip()]
    if not specs:
        raise UsageError("--references: give policy specs, e.g. nmpc,ptf,hover (or"
                         " --no-references)")
    return specs


def _reference_kwargs(items: list[str] | None, specs: list[str]) -> dict[str, dict[str, Any]]:
    """``--reference-arg ptf.beta=4`` as ``{"ptf": {"beta": 4}}``."""
    out: dict[str, dict[str, Any]] = {}
    for key, val in parse_pairs(items, "--reference-arg").items():
        pol, dot, name = key.partition(".")
        if not dot or not name:
            raise UsageError(f"--reference-arg: expected POLICY.KEY=VALUE, got {key!r}")
        if pol not in specs:
            raise UsageError(f"--reference-arg: {pol!r} is not one of the references {specs}")
        out.setdefault(pol, {})[name] = val
    return out


#: TrainConfig fields a preset may set (the CLI's flag of the same name, dashes for _)
_PRESET_KEYS = ("n_envs", "action_hold", "net_arch", "norm_obs", "duration", "norm_reward",
                "gamma", "time_feature", "poi_order", "heat_eval_episodes", "heat_eval_freq",
                "keep", "n_steps", "batch_size", "policy", "family")


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """TrainConfig settings: the ``--from`` file's, then the preset's, then every option
    given on the command line (a flag left out changes nothing)."""
    base: dict[str, Any] = {}
    if args.from_file:
        try:
            base = read_config(args.from_file).model_dump()
        except ValueError as err:
            raise UsageError(str(err)) from None
    elif args.config is None or args.timesteps is None:
        raise UsageError("train: give --config and --timesteps (or --from FILE)")
    if args.preset:
        base.update(PRESETS[args.preset])
    given = {"config": args.config, "algo": args.algo, "timesteps": args.timesteps,
             "seed": args.seed, "out": args.out, "action_mode": args.action_mode,
             "log_dir": args.log_dir, "eval_freq": args.eval_freq,
             "checkpoint_freq": args.checkpoint_freq, "vector": args.vector,
             "n_eval_episodes": args.eval_episodes,
             "time_limit": None if args.time_limit is None else 60.0 * args.time_limit,
             **{k: getattr(args, k, None) for k in _PRESET_KEYS}}
    base.update({k: v for k, v in given.items() if v is not None})
    if args.set:
        base["overrides"] = {**base.get("overrides", {}), **parse_pairs(args.set, "--set")}
    if args.no_progress:
        base["progress_bar"] = False
    base.setdefault("out", f"runs/{base.get('algo', 'ppo')}")
    if args.from_file and Path(base["out"]).resolve() == Path(args.from_file).resolve().parent:
        raise UsageError(f"--out: give a folder other than {Path(args.from_file).parent}, whose"
                         " train_config.json --from reads")
    # a preset with its own held-out evaluation draws no reference lines unless asked
    no_refs = args.no_references or (args.references is None
                                     and bool(base.get("heat_eval_episodes")))
    if args.references is not None or args.no_references or not args.from_file:
        refs = None if no_refs else _specs(args.references or "nmpc,ptf,hover")
        base["references"] = refs
        base["reference_kwargs"] = _reference_kwargs(args.reference_arg, refs or []) or None
    return base


#: the range of every numeric option (check_number's keywords), checked before any work
_RANGES: dict[str, dict[str, float]] = {
    "timesteps": {"ge": 1}, "seed": {"ge": 0}, "n_envs": {"ge": 1}, "action_hold": {"ge": 1},
    "duration": {"gt": 0}, "gamma": {"gt": 0, "le": 1}, "n_steps": {"ge": 1},
    "batch_size": {"ge": 1}, "time_limit": {"gt": 0}, "eval_freq": {"ge": 1},
    "eval_episodes": {"ge": 1}, "heat_eval_episodes": {"ge": 0}, "heat_eval_freq": {"ge": 1},
    "checkpoint_freq": {"ge": 1},
}


def _check(args: argparse.Namespace) -> None:
    for key, rng in _RANGES.items():
        check_number("--" + key.replace("_", "-"), getattr(args, key), **rng)
    for width in args.net_arch or []:
        check_number("--net-arch", width, ge=1)


def _run(args: argparse.Namespace) -> int:
    _check(args)
    if getattr(args, "engine", "sb3") == "rllib":
        return run_rllib(args)
    try:
        cfg = make_config(**_settings(args))
    except ValueError as err:
        raise UsageError(str(err)) from None
    stop = StopOnSigint()
    started = time.time()
    try:
        with stop:  # Ctrl-C / SIGTERM: learning ends after the current step, model saved
            out = train_from_config(cfg, stop=stop)
    except KeyboardInterrupt as err:  # a second signal: train saved the model, then raised
        return _interrupted(Path(cfg.out), exit_code(err, stop.signum), started)
    meta = json.loads((out / "train_config.json").read_text())
    if meta.get("interrupted"):
        return _interrupted(out, stop.exit_code, started)
    if "family_counts" in meta:
        he = meta["heat_eval"]
        print(f"saved {out / 'model.zip'} ({meta['policy']} policy, M in"
              f" {meta['family_counts']}, {meta['timesteps']} decisions in"
              f" {meta['cpu_time_s']:.0f} s of CPU); held-out heat cost, geometric mean over"
              f" M = {list(he['costs'])}: best {he['best_geo_mean']:.4g} at"
              f" {he['best_steps']} decisions (kept)")
        return 0
    print(f"saved {out / 'model.zip'} ({meta['timesteps']} steps, "
          f"{meta['env_steps_per_s']:.0f} env steps/s, kept: {meta['keep']})")
    costs = {"learned (last model)": meta["last_model_heat_cost"], **meta["references"]}
    print(f"heat cost on the evaluation seeds {meta['eval_seeds']}: " + ", ".join(
        f"{k} {v['mean']:.4g}" for k, v in costs.items()))
    he = meta["heat_eval"]
    if he is not None and he["best_heat_cost_mean"] is not None:
        print(f"held-out heat cost on {he['episodes']} episodes: best"
              f" {he['best_heat_cost_mean']:.4g} at {he['best_steps']} steps"
              f" (the model kept with --keep {meta['keep']})")
    if (out / "learning_curve.png").exists():
        print(f"learning curve: {out / 'learning_curve.png'}")
    return 0


def _interrupted(out: Path, code: int, started: float) -> int:
    """One line: what an interrupted training saved; exit code ``code`` (128 + signal)."""
    path = out / "train_config.json"
    try:  # this run's, not one an earlier training left there
        meta = json.loads(path.read_text()) if path.stat().st_mtime >= started - 1 else {}
    except (OSError, ValueError):
        meta = {}
    if meta.get("interrupted"):
        print(f"heatmon train: interrupted after {meta['timesteps']} env steps; saved"
              f" {out / 'model.zip'} and {out / 'train_config.json'} (marked interrupted)",
              file=sys.stderr)
    else:
        print(f"heatmon train: interrupted before the training's outputs were saved in {out}",
              file=sys.stderr)
    return code


def register(subparsers: Any) -> None:
    """Add the ``train`` sub-command."""
    p = subparsers.add_parser("train", help="train a shared-parameter SB3 policy (PPO/SAC)",
                              description=plain(_train.__doc__ or ""),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=None, help="scenario YAML (needed without --from)")
    p.add_argument("--from", dest="from_file", default=None, metavar="FILE",
                   help="the settings of an earlier run (its train_config.json; the scenario"
                        " is stored in it); options given override them")
    p.add_argument("--algo", choices=ALGOS, default=None, help="default ppo")
    p.add_argument("--timesteps", type=int, default=None,
                   help="total env steps (needed without --from)")
    p.add_argument("--seed", type=int, default=None, help="default 0")
    p.add_argument("--policy", choices=("mlp", "set"), default=None,
                   help="an MLP over the observation (default), or the permutation-invariant"
                        " set network trained on a family of POI counts (agents/rl/family.py)")
    p.add_argument("--out", default=None,
                   help="output folder (model.zip, ...; default runs/ALGO)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="named settings (agents/rl/presets.py); options given override them")
    p.add_argument("--n-envs", type=int, default=None,
                   help="env copies (batched: default 64; SuperSuit: default 2 worker processes)")
    p.add_argument("--vector", action=argparse.BooleanOptionalAction, default=None,
                   help="train on the batched env (default); --no-vector: SuperSuit copies")
    p.add_argument("--action-hold", type=int, default=None, metavar="K",
                   help="control periods per decision (batched env; default 1)")
    p.add_argument("--net-arch", type=int, nargs="+", default=None, metavar="UNITS",
                   help="hidden layer sizes of the policy and value networks (default 64 64)")
    p.add_argument("--norm-obs", action=argparse.BooleanOptionalAction, default=None,
                   help="VecNormalize observation standardisation (default on)")
    p.add_argument("--time-feature", action=argparse.BooleanOptionalAction, default=None,
                   help="keep t/T in the observation (default on; batched env)")
    p.add_argument("--poi-order", choices=("env", "heat"), default=None,
                   help="POI blocks as the env orders them (default) or hottest first"
                        " (batched env)")
    p.add_argument("--duration", type=float, default=None, help="training episode length [s]")
    p.add_argument("--action-mode", choices=("velocity", "bezier"), default=None,
                   help="default velocity")
    p.add_argument("--log-dir", default=None, help="TensorBoard/checkpoints/eval (default OUT)")
    p.add_argument("--norm-reward", action=argparse.BooleanOptionalAction, default=None,
                   help="VecNormalize reward scaling for the learner (default on)")
    p.add_argument("--gamma", type=float, default=None, help="discount factor (default 0.99)")
    p.add_argument("--n-steps", type=int, default=None, help="PPO rollout length per slot")
    p.add_argument("--batch-size", type=int, default=None, help="minibatch (default 256)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MIN",
                   help="stop after MIN minutes of wall time")
    p.add_argument("--eval-freq", type=int, default=None, help="default 50000")
    p.add_argument("--eval-episodes", type=int, default=None, metavar="N",
                   help="held-out episodes per evaluation (seeds SEED+10000 ..; default 2)")
    p.add_argument("--heat-eval-episodes", type=int, default=None, metavar="N",
                   help="held-out heat-cost evaluation on N episodes of the scenario's length"
                   " (batched env; default 0: off)")
    p.add_argument("--heat-eval-freq", type=int, default=None,
                   help="env steps between heat-cost evaluations (default --eval-freq)")
    p.add_argument("--keep", choices=("last", "best"), default=None,
                   help="model written to OUT: the last, or the best by held-out heat cost")
    p.add_argument("--references", default=None, metavar="SPECS",
                   help="controllers drawn as horizontal lines in learning_curve.png, measured"
                        " on the evaluation seeds before training (default nmpc,ptf,hover)")
    p.add_argument("--reference-arg", action="append", metavar="POLICY.KEY=VALUE",
                   help="constructor argument of a reference, e.g. ptf.beta=4; repeatable")
    p.add_argument("--no-references", action="store_true",
                   help="no reference lines (skips their rollouts)")
    p.add_argument("--checkpoint-freq", type=int, default=None, help="default 100000")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="scenario override, e.g. --set pois.random.count=7")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _rllib_arguments(p)
    p.set_defaults(func=_run)
