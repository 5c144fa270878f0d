"""The learner's POI order: hottest first, for training and for LearnedPolicy alike."""

from __future__ import annotations

import numpy as np
import pytest

from agents.rl.observation import POI_START, learner_view, sort_pois_by_heat


def _blocks(o: np.ndarray, m: int) -> np.ndarray:
    return o[..., POI_START:POI_START + 3 * m].reshape(o.shape[:-1] + (m, 3))


def test_blocks_are_sorted_hottest_first_and_nothing_else_moves():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 40)).astype(np.float32)
    m = 5
    y = sort_pois_by_heat(x, m)
    b, c = _blocks(x, m), _blocks(y, m)
    assert np.all(np.diff(c[..., 2], axis=-1) <= 0)  # heats decreasing
    for r in range(7):  # the same blocks, whole (offset travels with its heat)
        assert sorted(map(tuple, b[r])) == sorted(map(tuple, c[r]))
    end = POI_START + 3 * m
    np.testing.assert_array_equal(y[:, :POI_START], x[:, :POI_START])
    np.testing.assert_array_equal(y[:, end:], x[:, end:])
    assert not np.array_equal(x, y)  # the input was not sorted; it is not modified
    np.testing.assert_array_equal(x, rng.__class__(np.random.PCG64(0)).normal(
        size=(7, 40)).astype(np.float32))


def test_equal_heats_keep_the_env_order():
    x = np.zeros(9 + 9, np.float32)
    x[9:18] = [1, 0, 2.0, 2, 0, 2.0, 3, 0, 5.0]
    y = sort_pois_by_heat(x, 3)
    np.testing.assert_array_equal(y[9:18], [3, 0, 5.0, 1, 0, 2.0, 2, 0, 2.0])


@pytest.mark.parametrize("bad", [{"poi_order": "distance"}, {"poi_order": "heat", "n_pois": 9}])
def test_bad_poi_order_is_refused_in_one_line(bad):
    with pytest.raises(ValueError, match="poi_order|n_pois") as e:
        learner_view(np.zeros(24, np.float32), **bad)
    assert "\n" not in str(e.value)


def test_the_batched_wrapper_sorts_every_observation_it_gives():
    pytest.importorskip("stable_baselines3")
    from agents.rl.batched import make_batched_vec_env

    venv = make_batched_vec_env("campaign_scenario", 2, monitor=False, duration=0.2,
                                poi_order="heat")
    raw = make_batched_vec_env("campaign_scenario", 2, monitor=False, duration=0.2)
    for v in (venv, raw):
        v.seed(5)
    o, r = venv.reset(), raw.reset()
    np.testing.assert_array_equal(o, sort_pois_by_heat(r, 5))
    a = np.full((2, 3), 0.5, np.float32)
    for _ in range(4):
        o, _, done, info = venv.step(a)
        r, _, _, rinfo = raw.step(a)
    assert done.all()  # 4 periods: the terminal observation is sorted too
    t = info[0]["terminal_observation"]
    np.testing.assert_array_equal(t, sort_pois_by_heat(rinfo[0]["terminal_observation"], 5))
    assert np.all(np.diff(_blocks(t, 5)[..., 2]) <= 0)
    with pytest.raises(ValueError, match="poi_order"):
        make_batched_vec_env("campaign_scenario", 1, poi_order="nearest")


def test_a_model_trained_on_sorted_pois_is_deployed_on_sorted_pois(tmp_path):
    pytest.importorskip("stable_baselines3")
    import json

    import heatmon_env
    from agents.learned import LearnedPolicy
    from agents.rl.train import train

    out = tmp_path / "m"
    train("campaign_scenario", "ppo", 128, 0, out, n_envs=2, duration=0.5, n_steps=32,
          batch_size=32, eval_freq=10**6, checkpoint_freq=10**6, progress_bar=False,
          net_arch=[8], norm_obs=False, references=None, poi_order="heat")
    meta = json.loads((out / "train_config.json").read_text())
    assert meta["poi_order"] == "heat" and meta["n_pois"] == 5
    pol = LearnedPolicy(path=out)
    env = heatmon_env.parallel_env("campaign_scenario", action_mode="velocity")
    obs, _ = env.reset(seed=11)
    pol.reset(env, "uav_0")
    o = obs["uav_0"]
    assert not np.all(np.diff(_blocks(o, 5)[..., 2]) <= 0)  # this seed's POIs are unsorted
    np.testing.assert_array_equal(pol.normalize(o), sort_pois_by_heat(o, 5))
