"""Named training settings for :func:`agents.rl.train.train` (``heatmon train --preset``).

``campaign``: the settings that train the shipped ``campaign_scenario`` model
(docs/learned.md, "The learning ladder"): 64 copies of the batched env, velocity actions
held for 5 control periods (one decision every 0.25 s), 50 s training episodes with
``t / T`` removed from the observation (the policy is deployed on 150 s episodes),
the POI blocks of the observation sorted hottest first for the learner
(:func:`agents.rl.observation.sort_pois_by_heat`; the random POIs are a set, and the sort
was the change that made this scenario learnable within the budget),
gamma = 0.98 (a horizon of about 50 decisions, 12.5 s), two hidden layers of 128 for
the policy and the value, PPO rollouts of 64 decisions per copy, minibatch 512,
observation and reward normalisation, and the model of the lowest mean heat cost on
16 held-out episodes of the scenario's full length (seeds ``seed + 20000`` ..) kept.
``family``: one model for every M in 3 .. 9 (:mod:`agents.rl.family`): the set network
(:mod:`agents.rl.set_policy`), 16 batched copies per M, decisions every 5 control periods
on 50 s episodes, gamma = 0.98, PPO rollouts of 32 decisions per slot, minibatch 1024,
5 epochs, heads of 128 x 128, 30 min of CPU, the model of the lowest held-out cost
(geometric mean over M = 5, 7, 9, 4 episodes each, every 150 k decisions) kept.
``family_topk``: the same family and budget, read by the sorted MLP on the five hottest
POI tokens (:func:`agents.rl.tokens.heat_view`, ``top_k = 5``; ``VecNormalize`` on the
entries), minibatch 512 and 10 epochs (70 gradient steps per rollout of 3,584 decisions,
about the rate per decision of the ``campaign`` preset), the model selection on 6 episodes
per M every 250 k decisions.
``team``: one shared policy for a three-UAV team (``scripts/rl_team.py`` gives the
scenario: the campaign map with the V-C robots): the sorted MLP on the token layout
(teammates as tokens, each UAV its own observation), random POIs at M = 5, 7, 9 and
``three_uav_kd1`` / ``three_uav_kd0`` themselves, 16 copies each, 30 s training episodes,
the model selection on 60 s episodes of every member (4 each, every 150 k decisions),
minibatch 512 and 10 epochs (150 gradient steps per rollout of 7,680 decisions, about the
rate per decision of the ``campaign`` preset); otherwise the ``family`` settings.

Explicit arguments override a preset's values.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PRESETS"]

PRESETS: dict[str, dict[str, Any]] = {
    "campaign": {
        "n_envs": 64, "action_hold": 5, "duration": 50.0, "time_feature": False,
        "poi_order": "heat",
        "gamma": 0.98, "net_arch": [128, 128], "n_steps": 64, "batch_size": 512,
        "norm_obs": True, "norm_reward": True, "heat_eval_episodes": 16,
        "heat_eval_freq": 100_000, "keep": "best",
    },
    "family": {
        "policy": "set", "action_hold": 5, "duration": 50.0, "gamma": 0.98,
        "net_arch": [128, 128], "n_steps": 32, "batch_size": 1024, "keep": "best",
        "family": {"counts": [3, 4, 5, 6, 7, 8, 9], "eval_counts": [5, 7, 9], "copies": 16,
                   "cpu_limit": 1800.0, "eval_every": 150_000, "eval_episodes": 4,
                   "n_epochs": 5, "width": 64},
    },
    "family_topk": {
        "policy": "mlp", "action_hold": 5, "duration": 50.0, "gamma": 0.98,
        "net_arch": [128, 128], "n_steps": 32, "batch_size": 512, "keep": "best",
        "family": {"counts": [3, 4, 5, 6, 7, 8, 9], "eval_counts": [5, 7, 9], "copies": 16,
                   "cpu_limit": 1800.0, "eval_every": 250_000, "eval_episodes": 6,
                   "n_epochs": 10, "width": 64, "top_k": 5},
    },
    "team": {
        "policy": "mlp", "action_hold": 5, "duration": 30.0, "gamma": 0.98,
        "net_arch": [128, 128], "n_steps": 32, "batch_size": 512, "keep": "best",
        "family": {"counts": [5, 7, 9], "eval_counts": [5, 7, 9], "copies": 16,
                   "cpu_limit": 1800.0, "eval_every": 150_000, "eval_episodes": 4,
                   "n_epochs": 10, "width": 64, "extra": ["three_uav_kd1", "three_uav_kd0"],
                   "eval_duration": 60.0},
    },
}
