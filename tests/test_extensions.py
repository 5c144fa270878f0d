"""Extensions as plug-ins: every pair and the triple of events, energy and communication run
in the PettingZoo env; the observation's named blocks; measurement noise."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import heatmon_env
from heatmon_env.ext.registry import EXTENSIONS, extension_classes
from heatmon_env.scenario import load_scenario, read_yaml_mapping
from heatmon_env.config_files import packaged_config

DURATION = 1.5  # 30 control periods

# the events of single_uav_events, brought into a short episode
EVENTS = {"max_pois": 6, "add": [{"t": 0.3, "position": [2.0, 2.75], "xi0": 8.0}],
          "move": [{"poi": 2, "t": 0.2, "path": [{"t": 0.8, "position": [0.6, 2.6]}]}],
          "remove": [{"t": 1.0, "poi": 3}]}


def _section(config: str, name: str) -> dict:
    return read_yaml_mapping(packaged_config(config, ValueError), ValueError)[name]


def _scenario(parts: tuple[str, ...]) -> dict:
    """three_uav_battery with the sections ``parts`` (energy, events, communication)."""
    data = read_yaml_mapping(packaged_config("three_uav_battery", ValueError), ValueError)
    data["duration"] = DURATION
    if "energy" not in parts:
        del data["energy"]
    if "events" in parts:
        data["events"] = EVENTS
    if "communication" in parts:
        data["communication"] = _section("three_uav_consensus", "communication")
    return data


COMBOS = [c for k in (2, 3) for c in itertools.combinations(
    ("events", "energy", "communication"), k)]


def _hover(env, obs, infos):
    return {a: np.tile(infos[a]["position"], 4).astype(np.float32) for a in env.agents}


@pytest.mark.parametrize("parts", COMBOS, ids=["+".join(c) for c in COMBOS])
def test_every_pair_and_the_triple_run_in_the_pettingzoo_env(parts):
    env = heatmon_env.parallel_env(_scenario(parts), info_mode="structured")
    lay = env.observation_layout
    n, m = env.n_agents, env.n_pois
    per = 3 + ("events" in parts)
    size = 9 + per * m + 15 * (n - 1) + n * ("energy" in parts)
    assert env.observation_space(env.possible_agents[0]).shape == (size,) == (lay.size,)
    assert ("energy" in lay.blocks) == ("energy" in parts)
    obs, infos = env.reset(seed=3)
    w = env.world
    seen_add = False
    while env.agents:
        for a, o in obs.items():
            assert o.shape == (size,) and np.all(np.isfinite(o))
            if "events" in parts:  # the presence bits are the world's POI mask
                np.testing.assert_array_equal(o[lay.columns("pois", "present")].ravel(),
                                              w.poi_active.astype(np.float32))
                np.testing.assert_array_equal(o[lay.columns("pois")[~w.poi_active]], 0.0)
        if "events" in parts and "communication" in parts and w.poi_active[5] and not seen_add:
            # the added POI's slot: every agent's estimate restarts from its xi0
            seen_add = True
            for a in env.agents:
                assert abs(infos[a]["xi"][5] - w.xi[5]) < 1e-9
        obs, _, _, _, infos = env.step(_hover(env, obs, infos))
    assert seen_add or not ("events" in parts and "communication" in parts)


def test_battery_with_events_resets_and_steps():
    # the combination once refused at reset by a broadcast error (3 entries per POI assumed)
    data = _scenario(("energy", "events"))
    env = heatmon_env.parallel_env(data)
    obs, _ = env.reset(seed=0)
    assert next(iter(obs.values())).shape == (9 + 4 * 6 + 15 * 2 + 3,)
    parallel_api_test(heatmon_env.parallel_env(data), num_cycles=10)


def test_the_layout_names_every_entry_once():
    env = heatmon_env.parallel_env(_scenario(("events", "energy")))
    lay = env.observation_layout
    cols = np.concatenate([lay.columns(b).ravel() for b in lay.blocks])
    np.testing.assert_array_equal(np.sort(cols), np.arange(lay.size))
    assert lay.columns("energy", "fraction").tolist() == [[lay.size - 3]]
    with pytest.raises(KeyError, match="no field 'speed'"):
        lay.columns("pois", "speed")
    with pytest.raises(ValueError, match="'own': already in the layout"):
        lay.add_block("own")


def test_the_world_fields_skip_the_fields_extensions_add():
    plain = heatmon_env.parallel_env("three_uav_kd1").observation_layout
    assert plain.world_columns() == slice(0, plain.size)
    lay = heatmon_env.parallel_env(_scenario(("events", "energy"))).observation_layout
    cols = lay.world_columns()
    present = lay.columns("pois", "present").ravel()
    energy = lay.columns("energy").ravel()
    assert not set(cols) & (set(present) | set(energy))
    assert sorted(set(cols) | set(present) | set(energy)) == list(range(lay.size))
    lo, hi = lay.bounds()
    assert lo.dtype == np.float32 and hi[present].tolist() == [1.0] * 6


def test_the_registry_lists_each_folder_once():
    classes = extension_classes()
    assert [c.section for c in classes] == list(EXTENSIONS)
    assert len(set(EXTENSIONS.values())) == len(EXTENSIONS)


# ---------------------------------------------------------------------- measurement noise
NOISE = {"position": 0.05, "heat": 0.5, "curve": 0.02}


def _run(noise: dict | None, seed: int = 0, steps: int = 20):
    over = {} if noise is None else {"noise": noise}
    env = heatmon_env.parallel_env("three_uav_kd1", info_mode="structured", duration=5.0,
                                   **over)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        acts = {a: (np.tile(env.world.team.p[env._index[a]], 4)
                 + rng.uniform(-0.3, 0.3, 12)).astype(np.float32) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)
        out.append((np.stack(list(obs.values())), env.world.team.p.copy(), env.world.xi.copy(),
                    {a: (i["position"].copy(), np.array(i["xi"]),
                         {r: o["control_points"].copy() for r, o in i["others"].items()})
                     for a, i in infos.items()}))
    return env, out


def test_noise_changes_what_is_told_never_the_world():
    _, clean = _run(None)
    env, noisy = _run(NOISE)
    for (o0, p0, x0, _), (o1, p1, x1, i1) in zip(clean, noisy):
        np.testing.assert_array_equal(p0, p1)  # the same actions move the world the same
        np.testing.assert_array_equal(x0, x1)
        assert not np.array_equal(o0, o1)
    lay = env.observation_layout
    errs = []
    for obs, p, xi, infos in noisy:
        for j, a in enumerate(env.possible_agents):
            pos, told, _ = infos[a]
            errs.append(pos - p[j])
            # the observation is made of the same noisy values as the infos
            np.testing.assert_allclose(obs[j][lay.columns("own", "p")].ravel(), pos,
                                       atol=1e-6)
            np.testing.assert_allclose(obs[j][lay.columns("pois", "xi")].ravel(),
                                       np.clip(told, *env.heat_bounds), atol=1e-4)
    std = np.std(np.concatenate(errs))
    assert 0.04 < std < 0.06  # the stated 0.05 m (180 draws)


def test_noise_is_seeded_and_zero_noise_is_no_noise():
    _, a = _run(NOISE, seed=4, steps=5)
    _, b = _run(NOISE, seed=4, steps=5)
    _, c = _run(NOISE, seed=5, steps=5)
    for x, y, z in zip(a, b, c):
        np.testing.assert_array_equal(x[0], y[0])
        assert not np.array_equal(x[0], z[0])
    _, zero = _run({"position": 0.0, "heat": 0.0, "curve": 0.0}, steps=5)
    _, clean = _run(None, steps=5)
    for x, y in zip(zero, clean):
        np.testing.assert_array_equal(x[0], y[0])


def test_noise_fields_are_checked_in_one_line():
    with pytest.raises(ValueError, match=r"noise\.heat.*>= 0"):
        load_scenario("three_uav_kd1", noise={"heat": -1.0})
    with pytest.raises(ValueError, match=r"noise\.position"):
        load_scenario("three_uav_kd1", noise={"position": float("nan")})
    with pytest.raises(ValueError, match=r"noise: the batched env does not model"):
        heatmon_env.vector_env("three_uav_kd1", 2, noise={"heat": 0.1})
