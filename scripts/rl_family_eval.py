"""Evaluate one family model at several M on the campaign's paired scenarios.

Usage::

    .venv/bin/python scripts/rl_family_eval.py --model models/ppo_family_topk [--M 5 7 9]
        [--replicates 30] [--json FILE] [--nmpc-results docs/results/sec7_campaign]

Replicate ``r`` of level ``M`` is the campaign's scenario ``paired_seed(7, M, r)``
(``configs/campaign.yaml``: same POIs, xi_0 and start as every controller of the
campaign; never seen in training, whose copies were seeded 0 .. 111 and continued their
own generators, nor in the model selection, seeds 30000 + 100 M ..). The learned policy
and hover (zero velocity) run on the batched env, one copy per scenario, each copy
seeded as ``heatmon rollout --seed`` seeds the PettingZoo env (``--check`` compares one
short episode with ``heatmon.rollout.simulate`` through ``LearnedPolicy``). The NMPC's
costs on the same scenarios are read from the campaign's results (``results.sqlite``).
Prints the mean heat cost per M and controller, the ratios, and the paired wins.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import time
from pathlib import Path

import gymnasium
import numpy as np

import heatmon_env
from agents.learned import LearnedPolicy
from agents.rl.batched import NormalizedActionVecEnv
from heatmon.campaign.tasks import paired_seed
from heatmon_env.scenario import load_scenario

CONFIG = "configs/campaign_scenario.yaml"


def batched_costs(policy: LearnedPolicy | None, m: int, seeds: list[int],
                  duration: float) -> np.ndarray:
    """Heat cost per scenario: the learned policy (or hover when None) on one copy each."""
    sc = load_scenario(CONFIG, **{"pois.random.count": m, "duration": duration})
    venv = NormalizedActionVecEnv(heatmon_env.vector_env(sc, len(seeds), action_mode="velocity"))
    batch = venv.batch
    # copy e reset from the generator the PettingZoo env's reset(seed=seeds[e]) uses
    batch._rngs = [gymnasium.utils.seeding.np_random(int(s))[0] for s in seeds]
    batch._seed = None
    hold = 1 if policy is None else policy.action_hold
    obs = venv.reset()
    cost = np.zeros(len(seeds))
    a = np.zeros((len(seeds), 3), np.float32)
    for k in range(sc.n_steps):
        if policy is not None and k % hold == 0:
            a = policy.batch_actions(obs, m, 1)
        obs, _, _, _ = venv.step(a)
        cost += batch.last_cost
    venv.close()
    return cost


def nmpc_costs(results: Path, m: int, seeds: list[int], duration: float) -> np.ndarray | None:
    """The campaign's NMPC costs on these scenarios (None unless every one is there)."""
    db = results / "results.sqlite"
    if not db.is_file():
        return None
    with sqlite3.connect(db) as c:
        rows = dict(c.execute("select seed, cost from runs where controller = 'nmpc' and M = ?"
                              " and duration = ? and error is null", (m, duration)).fetchall())
    if not all(s in rows for s in seeds):
        return None
    return np.array([rows[s] for s in seeds], float)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--M", type=int, nargs="+", default=[5, 7, 9])
    ap.add_argument("--replicates", type=int, default=30)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--base-seed", type=int, default=7)
    ap.add_argument("--nmpc-results", default="docs/results/sec7_campaign")
    ap.add_argument("--json", default=None)
    ap.add_argument("--figure", default=None,
                    help="the model's learning curve with the NMPC's and hover's means (PNG)")
    ap.add_argument("--reuse", default=None, help="rows of an earlier --json (no runs)")
    ap.add_argument("--check", action="store_true",
                    help="compare one 5 s episode per M with heatmon.rollout.simulate")
    args = ap.parse_args(argv)
    policy = LearnedPolicy(args.model)
    rows = {}
    t0 = time.process_time()
    if args.reuse:
        rows = {int(k): v for k, v in json.loads(Path(args.reuse).read_text())["rows"].items()}
    for m in [] if args.reuse else args.M:
        seeds = [paired_seed(args.base_seed, m, r) for r in range(args.replicates)]
        if args.check:
            from heatmon.rollout import simulate

            ref = float(np.sum(simulate(CONFIG, f"learned:{args.model}", duration=5.0,
                                        seed=seeds[0], **{"pois.random.count": m}).cost))
            got = float(batched_costs(policy, m, seeds[:1], 5.0)[0])
            print(f"check M={m}: simulate {ref:.6g}, batched {got:.6g}")
        learned = batched_costs(policy, m, seeds, args.duration)
        hover = batched_costs(None, m, seeds, args.duration)
        nmpc = nmpc_costs(Path(args.nmpc_results), m, seeds, args.duration)
        rows[m] = {"seeds": seeds, "learned": learned.tolist(), "hover": hover.tolist(),
                   "nmpc": None if nmpc is None else nmpc.tolist()}
    print(f"model {args.model}, {args.replicates} paired scenarios per M, T = {args.duration:g} s"
          f" ({time.process_time() - t0:.0f} s of CPU)")
    print("| M | learned | NMPC | hover | NMPC / learned | hover / learned |"
          " below NMPC | below hover/10 |")
    print("|---|---|---|---|---|---|---|---|")
    for m, r in rows.items():
        le, ho = np.array(r["learned"]), np.array(r["hover"])
        nm = None if r["nmpc"] is None else np.array(r["nmpc"])
        nm_txt = "n/a" if nm is None else f"{nm.mean():.4g}"
        ratio = "n/a" if nm is None else f"{nm.mean() / le.mean():.2f}"
        wins = "n/a" if nm is None else f"{int(np.sum(le < nm))}/{len(le)}"
        print(f"| {m} | {le.mean():.4g} | {nm_txt} | {ho.mean():.4g} | {ratio} |"
              f" {ho.mean() / le.mean():.1f} | {wins} | {int(np.sum(le <= ho / 10))}/{len(le)} |")
    if args.figure:
        from agents.rl.family import family_curve

        log = json.loads((Path(args.model) / "train_config.json").read_text())["heat_eval"]
        refs = {name: {str(m): float(np.mean(r[name])) for m, r in rows.items() if r[name]}
                for name in ("nmpc", "hover")}
        family_curve(log, args.figure, refs)
    if args.json:
        Path(args.json).write_text(json.dumps({"model": args.model, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
