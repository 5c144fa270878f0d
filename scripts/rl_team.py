"""Train the learned three-UAV team (``models/ppo_team_set``, ``models/ppo_team3``).

One policy shared by the three UAVs, each acting on its own observation (POIs and
teammates as tokens): the set network (``--policy set``, ``models/ppo_team_set``) or the
preset's sorted MLP (``models/ppo_team3``).

The training scenario is the campaign map (``campaign_scenario``: 6 m x 6 m, POIs uniform
in [1, 5]^2, xi_0 uniform in [0, 10], K_d = 1, rho = 0.4 m) with the three V-C robots
(``three_uav_kd1``'s UAVs and safety distance) started at (3, 2), (3, 3), (3, 4): the
map of the random three-UAV scenarios of ``scripts/central_study.py``, with new random POIs
every episode. The ``team`` preset (``agents/rl/presets.py``) mixes M = 5, 7, 9 and
``three_uav_kd1`` / ``three_uav_kd0`` themselves.

Usage::

    python scripts/rl_team.py --out models/ppo_team3
    python scripts/rl_team.py --policy set --cpu-limit 1050 --out models/ppo_team_set

The run repeats from its file: ``heatmon train --from models/ppo_team3/train_config.json
--out NEW`` (with ``--timesteps`` set to the file's ``timesteps_updated`` when the CPU
budget stopped it). The evaluation against the NMPC and the PTF is
``scripts/central_study.py --learned models/ppo_team3``.
"""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path
from typing import Any

STARTS = ((3.0, 2.0, 1.0), (3.0, 3.0, 1.0), (3.0, 4.0, 1.0))


def team_map(m: int = 5) -> dict[str, Any]:
    """The campaign map with the V-C team and ``m`` random POIs, as a scenario mapping."""
    from heatmon_env.scenario import load_scenario

    team = load_scenario("three_uav_kd1").model_dump(mode="json", exclude_none=True)
    base = load_scenario("campaign_scenario", **{"pois.random.count": int(m)}).model_dump(
        mode="json", exclude_none=True)
    base["name"] = "team3_campaign"
    base["safety_distance"] = team["safety_distance"]
    base["robots"] = [{**rb, "start": list(s)} for rb, s in zip(team["robots"], STARTS)]
    return base


def team_settings(out: str, seed: int = 0, timesteps: int = 20_000_000,
                  cpu_limit: float | None = None, policy: str | None = None) -> dict[str, Any]:
    """The TrainConfig settings of a team run: the ``team`` preset, optionally another
    CPU budget and network (``"mlp"`` or ``"set"``)."""
    from agents.rl.presets import PRESETS

    preset = json.loads(json.dumps(PRESETS["team"]))  # a deep copy
    if cpu_limit is not None:
        preset["family"]["cpu_limit"] = float(cpu_limit)
    if policy is not None:
        if policy not in ("mlp", "set"):
            raise ValueError(f"policy: must be 'mlp' or 'set', got {policy!r}")
        preset["policy"] = policy
    return {**preset, "config": team_map(), "timesteps": int(timesteps), "seed": int(seed),
            "out": out, "references": None, "progress_bar": False}


def main(argv: list[str] | None = None) -> int:
    from agents.rl.config import make_config
    from agents.rl.train import train_from_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="models/ppo_team3")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=20_000_000,
                    help="decisions (all slots); the CPU budget usually stops it first")
    ap.add_argument("--cpu-limit", type=float, default=None,
                    help="CPU budget [s] (default: the preset's 1800)")
    ap.add_argument("--policy", choices=("mlp", "set"), default=None,
                    help="the network (default: the preset's sorted MLP; 'set': the set"
                         " network of agents.rl.set_policy, POIs and teammates as sets)")
    args = ap.parse_args(argv)
    settings = team_settings(out=args.out, seed=args.seed, timesteps=args.timesteps,
                             cpu_limit=args.cpu_limit, policy=args.policy)
    stopped: list[int] = []  # Ctrl-C / SIGTERM: end learning there, save as at the end
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda num, _frame: stopped.append(num))
    out = train_from_config(make_config(**settings), stop=lambda: bool(stopped))
    meta = json.loads((Path(out) / "train_config.json").read_text())
    print(f"{out}: {meta['timesteps']} decisions, {meta['cpu_time_s']:.0f} s of CPU, best"
          f" geometric-mean selection cost {meta['heat_eval']['best_geo_mean']:.1f} at"
          f" {meta['heat_eval']['best_steps']} decisions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
