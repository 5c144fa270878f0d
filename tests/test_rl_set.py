"""The set network (POIs and teammates as sets), its layout, family training and the
typed training settings (TrainConfig, ``heatmon train --from``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.rl.config import make_config, read_config
from agents.rl.tokens import TokenLayout, env_shape, heat_view, sort_tokens_by_heat

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = str(ROOT / "configs" / "campaign_scenario.yaml")


def _tokens(rng: np.random.Generator, layout: TokenLayout, m: int, n: int) -> np.ndarray:
    """Random observations in ``layout`` with ``m`` POIs and ``n`` agents present."""
    o = np.zeros((5, layout.size), np.float32)
    o[:, :9] = rng.normal(size=(5, 9))
    _own, pois, mates = layout.split(o)
    pois = rng.normal(size=pois.shape).astype(np.float32)
    pois[..., 2] = rng.uniform(0, 10, pois.shape[:-1])
    pois[..., 3] = np.arange(layout.m_max) < m
    pois[..., :3] *= pois[..., 3:]
    mates = rng.normal(size=mates.shape).astype(np.float32)
    mates[..., -1] = np.arange(layout.n_max - 1) < n - 1
    mates[..., :-1] *= mates[..., -1:]
    o[:, 9:9 + 4 * layout.m_max] = pois.reshape(5, -1)
    o[:, 9 + 4 * layout.m_max:] = mates.reshape(5, -1)
    return o


def _extractor(layout: TokenLayout, seed: int = 0):
    import torch
    from gymnasium import spaces

    from agents.rl.set_policy import SetExtractor

    torch.manual_seed(seed)
    box = spaces.Box(-np.inf, np.inf, (layout.size,), np.float32)
    return SetExtractor(box, layout.m_max, layout.n_max, width=16)


def _features(ext, o: np.ndarray) -> np.ndarray:
    import torch

    with torch.no_grad():
        return ext(torch.as_tensor(o)).numpy()


def test_features_do_not_depend_on_the_order_of_pois_or_teammates():
    pytest.importorskip("stable_baselines3")
    layout = TokenLayout(6, 4)
    ext = _extractor(layout)
    o = _tokens(np.random.default_rng(1), layout, 5, 3)
    _, pois, mates = layout.split(o.copy())
    p = o.copy()
    p[:, 9:33] = pois[:, [4, 2, 5, 0, 3, 1]].reshape(5, -1)
    p[:, 33:] = mates[:, [2, 0, 1]].reshape(5, -1)
    assert not np.array_equal(o, p)
    f, g = _features(ext, o), _features(ext, p)
    assert np.max(np.abs(f - g)) < 1e-5 * max(1.0, np.max(np.abs(f)))
    moved = o.copy()  # a change of a POI's heat does change them
    moved[:, 11] += 3.0
    assert np.max(np.abs(_features(ext, moved) - f)) > 1e-3


def test_one_set_of_weights_serves_three_and_nine_pois():
    pytest.importorskip("stable_baselines3")
    small, large = TokenLayout(3), TokenLayout(9)
    a, b = _extractor(small, 0), _extractor(large, 1)
    b.load_state_dict(a.state_dict())  # the weights do not depend on m_max
    env3 = np.random.default_rng(2).normal(size=(4, 9 + 3 * 3)).astype(np.float32)
    f3 = _features(a, small.convert(env3, 3, 1))
    f3_large = _features(b, large.convert(env3, 3, 1))
    np.testing.assert_allclose(f3, f3_large, rtol=1e-5, atol=1e-6)  # padding changes nothing
    env9 = np.random.default_rng(3).normal(size=(4, 9 + 3 * 9)).astype(np.float32)
    f9 = _features(b, large.convert(env9, 9, 1))
    assert np.all(np.isfinite(f9)) and np.max(np.abs(f9[:, 16:] - f3_large[:, 16:])) > 1e-3


def test_an_absent_poi_changes_nothing_and_an_empty_set_is_finite():
    pytest.importorskip("stable_baselines3")
    layout = TokenLayout(4)
    ext = _extractor(layout)
    o = _tokens(np.random.default_rng(4), layout, 2, 1)
    junk = o.copy()
    junk[:, 9 + 4 * 3:9 + 4 * 3 + 3] = [5.0, -5.0, 99.0]  # present = 0: masked out
    np.testing.assert_allclose(_features(ext, junk), _features(ext, o), atol=1e-6)
    empty = o.copy()
    empty[:, 9:] = 0.0
    assert np.all(np.isfinite(_features(ext, empty)))


def test_layout_reads_the_env_observation_and_its_event_mask():
    layout = TokenLayout(4, 2)
    # one agent of two, 3 POIs with the events' mask bit: [dx, dy, xi, mask]
    obs = np.concatenate([np.arange(9.0), [1, 2, 3, 1, 4, 5, 6, 0, 7, 8, 9, 1],
                          np.arange(15.0) + 100]).astype(np.float32)
    assert env_shape(obs.size, 3, 2) is True and env_shape(9 + 9 + 15, 3, 2) is False
    t = layout.convert(obs, 3, 2, poi_mask=True, time_feature=False)
    _, pois, mates = layout.split(t)
    np.testing.assert_array_equal(pois, [[1, 2, 3, 1], [0, 0, 0, 0], [7, 8, 9, 1], [0, 0, 0, 0]])
    np.testing.assert_array_equal(mates[0], np.r_[np.arange(15.0) + 100, 1.0])
    assert t[8] == 0.0 and t[7] == 7.0  # t / T dropped, the rest kept
    s = sort_tokens_by_heat(t, layout)
    np.testing.assert_array_equal(layout.split(s)[1][:, 2], [9, 3, 0, 0])
    with pytest.raises(ValueError, match="do not fit a set layout"):
        layout.convert(np.zeros(9 + 15), 5, 1)


def test_the_top_k_view_keeps_the_hottest_pois_in_any_order():
    rng = np.random.default_rng(3)
    layout = TokenLayout(9, 2)
    o = _tokens(rng, layout, 7, 2)
    v = heat_view(o, layout, 5)
    small = TokenLayout(5, 2)
    assert v.shape == (5, small.size)
    _, pois, mates = small.split(v)
    _, src, src_mates = layout.split(o)
    hottest = -np.sort(-np.where(src[..., 3] > 0.5, src[..., 2], -np.inf), axis=-1)[:, :5]
    np.testing.assert_array_equal(pois[..., 2], hottest)  # the five hottest, hottest first
    np.testing.assert_array_equal(mates, src_mates)  # own state and teammates kept
    np.testing.assert_array_equal(v[:, :9], o[:, :9])
    perm = rng.permutation(9)
    shuffled = o.copy()
    shuffled[:, 9:9 + 36] = src[:, perm].reshape(5, -1)
    np.testing.assert_array_equal(heat_view(shuffled, layout, 5), v)  # order of POIs: none
    few = heat_view(_tokens(rng, layout, 3, 2), layout, 5)  # M < K: padding tokens
    np.testing.assert_array_equal(small.split(few)[1][..., 3], [[1, 1, 1, 0, 0]] * 5)
    with pytest.raises(ValueError, match=r"top_k: must be an integer in \[1, 9\]"):
        heat_view(o, layout, 10)


# ------------------------------------------------------------------ TrainConfig
@pytest.mark.parametrize(("settings", "says"), [
    ({"gamma": float("nan")}, "gamma: must be a finite number in (0, 1], got nan"),
    ({"timesteps": 0}, "timesteps: must be an integer >= 1, got 0"),
    ({"learning_rate": float("inf")}, "learning_rate: must be a finite number > 0, got inf"),
    ({"family": {"counts": [3, 0]}},
     "family.counts: must be a non-empty list of POI counts in [1, 64], got [3, 0]"),
    ({"family": {"cpu_limit": -5}}, "family.cpu_limit: must be a finite number > 0 [s], got -5"),
    ({"policy": "set", "algo": "sac"}, ("policy: the set network and family training need algo"
                                       " 'ppo', the batched env and action_mode 'velocity'")),
    ({"policy": "set", "family": {"top_k": 5}},
     "family.top_k: needs policy 'mlp' (the sorted view), got policy 'set'"),
    ({"policy": "mlp", "family": {"top_k": 0}}, "family.top_k: must be an integer >= 1, got 0"),
])
def test_a_bad_setting_is_one_line_naming_field_and_range(settings, says):
    with pytest.raises(ValueError) as err:
        make_config(config="single_uav", **settings)
    assert str(err.value) == says and "\n" not in str(err.value)


def test_settings_round_trip_through_train_config_json(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.rl.train import train

    out = tmp_path / "a"
    train("single_uav", "ppo", 64, 3, out, n_envs=2, duration=1.0, n_steps=32,
          batch_size=32, eval_freq=10**6, checkpoint_freq=10**6, progress_bar=False,
          references=None, gamma=0.95)
    cfg = read_config(out / "train_config.json")
    assert (cfg.seed, cfg.gamma, cfg.timesteps, cfg.duration) == (3, 0.95, 64, 1.0)
    assert isinstance(cfg.config, dict) and cfg.config["name"] == "single_uav"
    again = make_config(**json.loads(json.dumps(cfg.model_dump(mode="json"))))
    assert again == cfg  # the dump is the config


def test_cli_from_reproduces_the_run_and_keeps_the_source(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from heatmon.cli import main

    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["train", "--config", "single_uav", "--timesteps", "64", "--n-envs", "2",
                 "--duration", "1", "--n-steps", "32", "--batch-size", "32",
                 "--no-references", "--no-progress", "--out", str(a)]) == 0
    assert main(["train", "--from", str(a / "train_config.json"), "--out", str(b)]) == 0
    wa, wb = (PPO.load(d / "model.zip").policy.state_dict() for d in (a, b))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    capsys.readouterr()
    assert main(["train", "--from", str(a / "train_config.json"), "--out", str(a)]) != 0
    assert "--out: give a folder other than" in capsys.readouterr().err


def test_a_family_model_deploys_at_any_m_it_holds(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.rl.train import train
    from heatmon.rollout import simulate

    out = tmp_path / "fam"
    train(CAMPAIGN, "ppo", 64, 0, out, policy="set", n_steps=8, batch_size=16,
          overrides={"duration": 0.5}, action_hold=1, progress_bar=False,
          family={"counts": [2, 4], "eval_counts": [3], "copies": 2, "eval_episodes": 1,
                  "eval_every": 10**6, "width": 8}, net_arch=[8])
    meta = json.loads((out / "train_config.json").read_text())
    assert meta["set_layout"] == {"m_max": 4, "n_max": 1} and meta["train"]["policy"] == "set"
    costs = [float(np.sum(simulate(CAMPAIGN, f"learned:{out}", duration=0.5, seed=1,
                                   **{"pois.random.count": m}).cost)) for m in (2, 3, 4)]
    assert all(np.isfinite(costs)) and costs[0] < costs[2]  # more POIs, more heat
    with pytest.raises(ValueError, match="at most 4 and 1"):
        simulate(CAMPAIGN, f"learned:{out}", duration=0.5, seed=1, **{"pois.random.count": 5})


def test_a_top_k_family_model_deploys_at_every_m_it_holds(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.learned import LearnedPolicy
    from agents.rl.train import train
    from heatmon.rollout import simulate

    out = tmp_path / "topk"
    train(CAMPAIGN, "ppo", 64, 0, out, policy="mlp", n_steps=8, batch_size=16,
          overrides={"duration": 0.5}, action_hold=1, progress_bar=False,
          family={"counts": [2, 5], "eval_counts": [3], "copies": 2, "eval_episodes": 1,
                  "eval_every": 10**6, "top_k": 3}, net_arch=[8])
    meta = json.loads((out / "train_config.json").read_text())
    assert (meta["top_k"], meta["set_layout"], meta["observation_shape"]) == (
        3, {"m_max": 5, "n_max": 1}, [9 + 4 * 3])
    costs = [float(np.sum(simulate(CAMPAIGN, f"learned:{out}", duration=0.5, seed=1,
                                   **{"pois.random.count": m}).cost)) for m in (2, 4, 5)]
    assert all(np.isfinite(costs)) and costs[0] < costs[2]  # more POIs, more heat
    pol = LearnedPolicy(out)
    obs = np.random.default_rng(0).uniform(0, 5, (4, 9 + 3 * 4)).astype(np.float32)
    a = pol.batch_actions(obs, 4, 1)
    b = pol.batch_actions(obs[:, np.r_[0:9, 12:21, 9:12]], 4, 1)  # two POIs swapped
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="at most 5 and 1"):
        simulate(CAMPAIGN, f"learned:{out}", duration=0.5, seed=1, **{"pois.random.count": 6})
    bad = dict(meta, top_k=6)
    (out / "train_config.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"top_k: needs policy 'mlp' and must be in \[1, 5\]"):
        LearnedPolicy(out)


def test_the_shipped_family_model_acts_at_every_m_and_refuses_ten():
    pytest.importorskip("stable_baselines3")
    from agents.learned import LearnedPolicy
    from heatmon.rollout import simulate

    model = ROOT / "models" / "ppo_family"
    pol = LearnedPolicy(model)
    assert (pol.train_config["policy"], pol.train_config["set_layout"]) == (
        "set", {"m_max": 9, "n_max": 1})
    assert pol.train_config["cpu_time_s"] <= 1800 + 60  # trained within the 30 min budget
    for m in (3, 6, 9):
        cost = float(np.sum(simulate(CAMPAIGN, f"learned:{model}", duration=1.0, seed=2,
                                     **{"pois.random.count": m}).cost))
        assert np.isfinite(cost) and cost > 0
    with pytest.raises(ValueError, match="at most 9 and 1"):
        simulate(CAMPAIGN, f"learned:{model}", duration=0.5, seed=1, **{"pois.random.count": 10})
