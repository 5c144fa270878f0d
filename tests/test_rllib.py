"""RLlib on the batched env (agents/rl/rllib): the vector env RLlib's env runners step, and
PPO on a local Ray cluster with two env-runner processes.

The vector env needs no Ray; the training test is skipped without it (the ``rllib`` extra).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.rl.batched import make_batched_vec_env
from agents.rl.rllib.env import HeatmonVectorEnv, RLlibBatchedEnv
from agents.rl.rllib.train import make_rllib_config

PERIODS = 10  # duration 0.5 s at control_dt 0.05 s


def test_vector_env_is_the_batched_env_with_next_step_autoreset():
    """Per slot the SB3 batched env's observations and rewards; the period that ends the
    episodes returns their final observations (truncated), the next step the reset
    observations with reward 0 without advancing the world, then the episode continues."""
    vec = HeatmonVectorEnv("three_uav_kd1", 2, "velocity", overrides={"duration": 0.5})
    ref = make_batched_vec_env("three_uav_kd1", 2, "velocity", monitor=False, duration=0.5)
    assert vec.num_envs == 6 and vec.single_action_space.shape == (3,)
    assert vec.observation_space.shape == (6, *vec.single_observation_space.shape)
    obs, _ = vec.reset(seed=4)
    ref.seed(4)
    np.testing.assert_array_equal(obs, ref.reset())
    rng = np.random.default_rng(0)
    for t in range(1, PERIODS + 1):
        a = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
        obs, rew, term, trunc, _ = vec.step(a)
        r_obs, r_rew, r_done, r_infos = ref.step(a)
        np.testing.assert_allclose(rew, r_rew, rtol=1e-6)
        assert rew.dtype == np.float32 and (rew < 0).all()  # heat is a cost
        assert not term.any() and bool(trunc.all()) == (t == PERIODS) == bool(r_done.all())
        if t < PERIODS:
            np.testing.assert_array_equal(obs, r_obs)
    final = np.stack([i["terminal_observation"] for i in r_infos])
    np.testing.assert_array_equal(obs, final)
    steps_before = vec.batch.world.steps.copy()
    obs, rew, term, trunc, _ = vec.step(np.full((6, 3), 9.0, np.float32))  # ignored
    np.testing.assert_array_equal(obs, r_obs)  # the reset observations
    assert (rew == 0).all() and not term.any() and not trunc.any()
    np.testing.assert_array_equal(vec.batch.world.steps, steps_before)
    a = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
    np.testing.assert_array_equal(vec.step(a)[0], ref.step(a)[0])
    # the slot decisions the world took, and those outside [-1, 1] (the 9.0 was ignored)
    assert vec.slot_steps == 6 * (PERIODS + 1) and vec.actions_outside == 0
    vec.step(np.full((6, 3), 1.5, np.float32))
    assert vec.actions_outside == 6


def test_rllib_env_config_is_checked_in_one_line():
    env = RLlibBatchedEnv({"scenario": "three_uav_kd1", "num_envs": 6,
                           "overrides": {"duration": 0.5}})
    assert (env.n_copies, env.n_agents) == (2, 3)
    with pytest.raises(ValueError, match=r"num_envs_per_env_runner: must be a multiple of the"
                                         r" scenario's 3 agents .*got 4$"):
        RLlibBatchedEnv({"scenario": "three_uav_kd1", "num_envs": 4})
    with pytest.raises(ValueError, match=r"env_config: unknown keys \['seeds'\]"):
        RLlibBatchedEnv({"scenario": "single_uav", "num_envs": 1, "seeds": 3})
    with pytest.raises(ValueError, match="^n_copies: must be an integer >= 1, got 0$"):
        HeatmonVectorEnv("single_uav", 0)


def test_rllib_env_runners_draw_disjoint_seeds():
    """RLlib seeds env runner i with seed + i; runner seed 5 gives its two copies the seeds
    10, 11 and seed 6 the seeds 12, 13 (random POIs: the draws differ)."""
    env = RLlibBatchedEnv({"scenario": "campaign_scenario", "num_envs": 2})
    plain = HeatmonVectorEnv("campaign_scenario", 4)
    o4 = plain.reset(seed=10)[0]  # copies seeded 10 .. 13
    np.testing.assert_array_equal(env.reset(seed=5)[0], o4[:2])
    np.testing.assert_array_equal(env.reset(seed=[6, 6])[0], o4[2:])
    assert len({row.tobytes() for row in o4}) == 4


@pytest.mark.parametrize("settings, message", [
    ({"lr": math.nan}, r"^lr: .*got nan$"),
    ({"gamma": math.inf}, r"^gamma: .*got inf$"),
    ({"n_copies": 0}, r"^n_copies: must be greater than or equal to 1, got 0$"),
    ({"rollouts": 3}, r"^rollouts: unknown setting; allowed: scenario, "),
])
def test_rllib_settings_refuse_bad_values_in_one_line(settings, message):
    with pytest.raises(ValueError, match=message) as err:
        make_rllib_config(scenario="single_uav", **settings)
    assert "\n" not in str(err.value)


def test_only_the_rllib_package_imports_ray():
    root = Path(__file__).resolve().parent.parent
    pattern = re.compile(r"^\s*(import ray\b|from ray\b)", re.MULTILINE)
    found = sorted(str(p.relative_to(root)) for pkg in ("heatmon_env", "agents", "heatmon")
                   for p in (root / pkg).rglob("*.py") if pattern.search(p.read_text()))
    assert found and all(f.startswith("agents/rl/rllib/") for f in found), found


def test_cli_engine_rllib_refuses_the_sb3_only_options(capsys):
    from heatmon.cli import main

    code = main(["train", "--engine", "rllib", "--config", "single_uav", "--timesteps", "10",
                 "--algo", "sac", "--keep", "best"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    want = "heatmon train: error: --engine rllib: --algo, --keep not supported (SB3 path only)"
    assert err == [want]


@pytest.mark.slow  # a Ray cluster's start and two env-runner processes
def test_ppo_on_a_local_cluster_with_two_env_runners(tmp_path):
    """Two iterations of PPO with 2 env-runner processes of B = 2 copies each: every
    iteration samples exactly its train batch, the runners are two other processes whose
    envs took every decision, RLlib sent no action outside the normalised box, and the
    learner's losses are finite."""
    ray = pytest.importorskip("ray", reason="RLlib needs the rllib extra:"
                                            " pip install 'heatmon[rllib]'")
    pytest.importorskip("ray.rllib")
    from agents.rl.rllib.train import train_rllib

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    try:
        summary = train_rllib({"scenario": "three_uav_kd1", "duration": 1.0, "n_copies": 2,
                               "num_env_runners": 2, "rollout_length": 10, "iterations": 2,
                               "minibatch_size": 60, "num_epochs": 2, "net_arch": [16],
                               "out": str(tmp_path / "out")})
    finally:
        ray.shutdown()
    batch = 10 * 2 * 3 * 2  # rollout_length x B x N x runners
    assert summary["train_batch"] == batch
    assert [it["env_steps_sampled"] for it in summary["iterations"]] == [batch, batch]
    runners = summary["env_runners"]
    assert len(runners) == 2 and len({r["pid"] for r in runners} | {os.getpid()}) == 3
    for r in runners:  # 20 decisions of 6 slots each: the 20-period episode, once
        assert (r["slots"], r["slot_steps"], r["actions_outside"]) == (6, 120, 0)
    for it in summary["iterations"]:
        for key in ("total_loss", "policy_loss", "vf_loss", "entropy", "mean_kl_loss"):
            assert math.isfinite(it["learner"][key]), key
    # the first episodes end with the last decision of iteration 2; a return is a cost
    assert math.isnan(summary["iterations"][0]["episode_return_mean"])
    assert summary["iterations"][1]["episode_return_mean"] < 0
    saved = json.loads((tmp_path / "out" / "rllib_train.json").read_text())
    assert saved["iterations"][1]["env_steps_sampled"] == batch
    assert os.path.isdir(summary["checkpoint"])
