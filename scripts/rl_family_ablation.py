"""The set-network vs sorted-MLP ablation of the family model (docs/learned.md, rung 5).

Trains one arm with the ``family_topk`` preset's settings (the same family M = 3 .. 9,
copies, seed, PPO settings, model selection and CPU budget) and only the network
changed:

- ``topk``: the sorted MLP on the five hottest POI tokens (the preset itself, the run of
  ``models/ppo_family_topk``);
- ``set``: the set network (:mod:`agents.rl.set_policy`) on all the POI tokens (the run of
  ``models/ppo_family``, 600 s of CPU).

Usage::

    python scripts/rl_family_ablation.py --arm set --out models/ppo_family --cpu-limit 600

The arms compare at equal CPU time of the training process: the held-out curve of each
(``train_config.json["heat_eval"]``, with the CPU seconds of every evaluation) and the
30 paired scenarios per M of ``scripts/rl_family_eval.py``. A run repeats from its file:
``heatmon train --from OUT/train_config.json --out NEW``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.rl.config import make_config
from agents.rl.presets import PRESETS
from agents.rl.train import train_from_config

CONFIG = "configs/campaign_scenario.yaml"


def settings(arm: str, out: str, cpu_limit: float, seed: int = 0) -> dict:
    """The TrainConfig settings of one arm (the ``family_topk`` preset, the network changed)."""
    preset = json.loads(json.dumps(PRESETS["family_topk"]))  # a deep copy
    preset["family"]["cpu_limit"] = float(cpu_limit)
    if arm == "set":
        preset["policy"] = "set"
        preset["family"]["top_k"] = None
    elif arm != "topk":
        raise ValueError(f"arm: must be 'topk' or 'set', got {arm!r}")
    return {"config": CONFIG, "timesteps": 20_000_000, "seed": int(seed), "out": out,
            "progress_bar": False, "references": None, **preset}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", choices=("topk", "set"), required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cpu-limit", type=float, default=1800.0, metavar="S")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    out = train_from_config(make_config(**settings(args.arm, args.out, args.cpu_limit,
                                                   args.seed)))
    meta = json.loads((Path(out) / "train_config.json").read_text())
    he = meta["heat_eval"]
    print(f"{args.arm}: {meta['timesteps']} decisions in {meta['cpu_time_s']:.0f} s of CPU;"
          f" best held-out geometric mean {he['best_geo_mean']:.4g} at {he['best_steps']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
