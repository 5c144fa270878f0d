"""Zero-shot probe of the top-K sorted view: a single-M model at other M.

The M = 5 sorted MLP (``models/ppo_campaign``: five POI blocks hottest first) is given,
at M > 5, the five hottest POIs (the blocks sorted by
:func:`agents.rl.observation.sort_pois_by_heat`, then cut after the fifth), on the
campaign's paired scenarios (as ``scripts/rl_family_eval.py``), beside the NMPC's
costs from the campaign's results. A policy that stays near the NMPC without training
says the cut loses little: the reason to train the family model on that view.

Usage::

    python scripts/rl_topk_probe.py [--model models/ppo_campaign] [--M 5 7 9] [--replicates 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from rl_family_eval import batched_costs, nmpc_costs

from agents.learned import LearnedPolicy
from agents.rl.observation import POI_START, sort_pois_by_heat
from heatmon.campaign.tasks import paired_seed


class TopK:
    """A single-M sorted model acting on the ``k`` hottest of any M >= k POIs."""

    def __init__(self, policy: LearnedPolicy) -> None:
        self.policy, self.k = policy, int(policy.n_pois)
        self.action_hold = policy.action_hold

    def batch_actions(self, obs: NDArray[np.float32], m: int, _n: int) -> NDArray[np.float32]:
        if m < self.k:
            raise ValueError(f"M: the probe needs M >= {self.k}, got {m}")
        view = sort_pois_by_heat(obs, m)[:, :POI_START + 3 * self.k]
        return self.policy.normalized_action(view)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/ppo_campaign")
    ap.add_argument("--M", type=int, nargs="+", default=[5, 7, 9])
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--nmpc-results", default="docs/results/sec7_campaign")
    args = ap.parse_args(argv)
    probe = TopK(LearnedPolicy(args.model))
    t0 = time.process_time()
    print("| M | top-5 view of the M = 5 model | NMPC | learned / NMPC | below the NMPC |")
    print("|---|---|---|---|---|")
    for m in args.M:
        seeds = [paired_seed(7, m, r) for r in range(args.replicates)]
        le = batched_costs(probe, m, seeds, 150.0)
        nm = nmpc_costs(Path(args.nmpc_results), m, seeds, 150.0)
        if nm is None:
            print(f"| {m} | {le.mean():.4g} | n/a | n/a | n/a |")
            continue
        print(f"| {m} | {le.mean():.4g} | {nm.mean():.4g} | {le.mean() / nm.mean():.2f} |"
              f" {int(np.sum(le < nm))}/{len(le)} |")
    print(f"({time.process_time() - t0:.0f} s of CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
