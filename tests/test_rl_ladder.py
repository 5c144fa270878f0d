"""The learning ladder's pieces: the time feature, the held-out heat-cost evaluation, the
campaign preset, and the shipped model."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.rl.batched import make_batched_vec_env
from agents.rl.heat_eval import heat_cost
from agents.rl.observation import TIME_FEATURE_INDEX, drop_time_feature

SHIPPED = Path(__file__).resolve().parent.parent / "models" / "ppo_campaign"


def test_time_feature_is_dropped_for_the_learner_only():
    keep = make_batched_vec_env("single_uav", 2, action_hold=2, monitor=False, duration=0.2)
    drop = make_batched_vec_env("single_uav", 2, action_hold=2, monitor=False, duration=0.2,
                                time_feature=False)
    for v in (keep, drop):
        v.seed(3)
        v.reset()
    a = np.full((2, 3), 0.3, np.float32)
    o_k, _, _, _ = keep.step(a)
    o_d, _, _, _ = drop.step(a)
    # the env's layout: t / T after 2 of 4 periods
    np.testing.assert_allclose(o_k[:, TIME_FEATURE_INDEX], 0.5, rtol=1e-6)
    assert np.all(o_d[:, TIME_FEATURE_INDEX] == 0.0)
    mask = np.arange(o_k.shape[1]) != TIME_FEATURE_INDEX
    np.testing.assert_array_equal(o_k[:, mask], o_d[:, mask])
    o_k, _, d_k, i_k = keep.step(a)
    o_d, _, d_d, i_d = drop.step(a)
    assert d_k.all() and d_d.all()
    assert i_k[0]["terminal_observation"][TIME_FEATURE_INDEX] == pytest.approx(1.0)
    assert i_d[0]["terminal_observation"][TIME_FEATURE_INDEX] == 0.0
    x = np.ones((4, 20), np.float32)
    y = drop_time_feature(x)
    assert y[:, TIME_FEATURE_INDEX].sum() == 0 and x.sum() == 80  # a copy


def test_heat_cost_is_the_integral_the_reward_scales():
    venv = make_batched_vec_env("single_poi", 3, monitor=False, duration=2.0)
    sc = venv.batch.scenario
    venv.seed(1000)
    venv.reset()
    a = np.full((3, 3), 0.4, np.float32)
    ret = np.zeros(3)
    for _ in range(sc.n_steps):
        ret += venv.step(a)[1]
    cost = heat_cost(lambda o: np.full((o.shape[0], 3), 0.4, np.float32), "single_poi", 3,
                     1000, action_hold=4, duration=2.0)
    np.testing.assert_allclose(cost, -ret / sc.reward_scale, rtol=1e-5)
    assert np.all(cost > 0)


@pytest.mark.slow
def test_training_keeps_the_best_held_out_model(tmp_path):
    from agents.learned import LearnedPolicy
    from agents.rl.train import train
    from heatmon_env.scenario import load_scenario

    out, logs = tmp_path / "out", tmp_path / "logs"
    config = load_scenario("single_poi", duration=3.0)  # held-out episodes of 3 s
    train(config, "ppo", 512, 0, out, n_envs=4, duration=1.0, n_steps=32,
          batch_size=128, eval_freq=10**6, checkpoint_freq=10**6, progress_bar=False,
          action_hold=5, net_arch=[16, 16], time_feature=False, heat_eval_episodes=2,
          heat_eval_freq=256, keep="best", log_dir=logs)
    meta = json.loads((out / "train_config.json").read_text())
    he = meta["heat_eval"]
    assert meta["keep"] == "best" and meta["time_feature"] is False
    assert he["duration"] == 3.0 and len(he["steps"]) >= 2  # the scenario's T, not 1 s
    assert he["best_heat_cost_mean"] == min(he["heat_cost_mean"])
    assert (out / "model.zip").read_bytes() == (logs / "best" / "model.zip").read_bytes()
    assert not (out / "vecnormalize.pkl").exists()  # the last model's, kept in logs/last
    assert (logs / "last" / "vecnormalize.pkl").is_file()
    assert (out / "learning_curve.png").stat().st_size > 1000  # the heat cost curve
    pol = LearnedPolicy(out)
    o = np.linspace(-1, 1, 12).astype(np.float32)
    o2 = o.copy()
    o2[TIME_FEATURE_INDEX] = 0.77
    np.testing.assert_array_equal(pol.normalize(o), pol.normalize(o2))
    with pytest.raises(ValueError, match="keep"):
        train("single_poi", "ppo", 64, 0, out, keep="best")


def test_preset_and_explicit_options():
    import argparse

    from agents.rl.config import make_config
    from heatmon.cli.train import _settings, register

    def _options(a):  # the TrainConfig the command builds
        return make_config(**_settings(a)).model_dump()

    sub = argparse.ArgumentParser().add_subparsers()
    register(sub)
    parser = sub.choices["train"]
    args = parser.parse_args(["--config", "c", "--timesteps", "1", "--out", "o",
                              "--preset", "campaign", "--gamma", "0.99"])
    opts = _options(args)
    assert opts["gamma"] == 0.99  # given on the command line
    assert opts["action_hold"] == 5 and opts["time_feature"] is False
    assert opts["poi_order"] == "heat"
    assert opts["keep"] == "best" and opts["net_arch"] == [128, 128]
    plain = _options(parser.parse_args(["--config", "c", "--timesteps", "1", "--out", "o"]))
    assert plain["action_hold"] == 1 and plain["gamma"] == 0.99 and plain["keep"] == "last"
    assert plain["poi_order"] == "env"


def test_shipped_model_loads_without_unpickling_and_acts_in_bounds(monkeypatch):
    from agents.learned import LearnedPolicy
    from heatmon_env import parallel_env

    def refuse(*_a, **_k):
        raise AssertionError("unpickling while loading the shipped model")

    import cloudpickle

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(cloudpickle, "loads", refuse)
    assert {p.name for p in SHIPPED.iterdir()} <= {"model.zip", "obs_normalization.npz",
                                                   "train_config.json", "vecnormalize.pkl"}
    pol = LearnedPolicy(SHIPPED)
    monkeypatch.undo()
    cfg = pol.train_config
    # what docs/learned.md says the model is
    assert cfg["scenario"]["name"] == "campaign_scenario"
    assert cfg["scenario"]["pois"]["random"]["count"] == 5
    assert cfg["action_mode"] == "velocity" and cfg["action_hold"] == 5
    assert cfg["time_feature"] is False and cfg["gamma"] == 0.98
    assert cfg["poi_order"] == "heat" and cfg["n_pois"] == 5
    assert cfg["net_arch"] == [128, 128] and cfg["keep"] == "best"
    env = parallel_env("campaign_scenario", action_mode="velocity", duration=2.0)
    obs, infos = env.reset(seed=1234)
    ag = env.possible_agents[0]
    pol.reset(env, ag)
    space = env.action_space(ag)
    for _ in range(20):
        a = pol.act(obs[ag], infos[ag])
        assert space.contains(np.asarray(a, dtype=space.dtype))
        obs, _, _, _, infos = env.step({ag: a})
    env.close()


@pytest.mark.slow
def test_training_without_observation_normalisation_deploys_raw(tmp_path):
    from agents.learned import LearnedPolicy
    from agents.rl.train import train
    from heatmon_env.scenario import load_scenario

    out = tmp_path / "out"
    train(load_scenario("single_poi", duration=1.0), "ppo", 128, 0, out, n_envs=2,
          n_steps=32, batch_size=64, eval_freq=10**6, checkpoint_freq=10**6,
          progress_bar=False, action_hold=5, net_arch=[8], norm_obs=False,
          heat_eval_episodes=1, heat_eval_freq=64, keep="best", log_dir=tmp_path / "logs")
    assert not (out / "obs_normalization.npz").exists()
    pol = LearnedPolicy(out)
    o = np.full(12, 3.0, np.float32)
    np.testing.assert_array_equal(pol.normalize(o), o)  # raw, as trained


def test_shipped_model_is_ten_times_below_hovering_on_held_out_seeds():
    """Step 3's line on the 30 scenarios of docs/learned.md (seeds 1000-1029, used neither
    in training nor in the model selection), through LearnedPolicy's own observation view
    and normalisation, on the batched env (the same costs as the PettingZoo env's)."""
    from agents.learned import LearnedPolicy

    pol = LearnedPolicy(SHIPPED)
    hold = pol.action_hold
    learned = heat_cost(pol.normalized_action, "campaign_scenario", 30, 1000, action_hold=hold)
    hover = heat_cost(lambda o: np.zeros((o.shape[0], 3), np.float32), "campaign_scenario",
                      30, 1000, action_hold=hold)
    assert learned.mean() * 10 <= hover.mean()
    assert np.all(learned < hover)
