"""Infos made on first read, and the world's period turning compiled.

The default env's infos (:mod:`heatmon_env.info_lazy`) cost a snapshot per step and are
built only when read; read late they still hold their own step's values, and they equal
the infos of an env whose infos are read at once. The world's fused period runs
interpreted for ``jit_after`` periods, then compiled (:mod:`heatmon_env.period_compiled`);
without a compiler it stays interpreted and says so.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from heatmon_env import compiled
from heatmon_env.heatmon_v0 import parallel_env
from heatmon_env.info_lazy import LazyInfo
from heatmon_env.scenario import load_scenario
from heatmon_env.world import World


def _curves(w, rng):
    return np.stack([w.team.p] * 4, axis=1) + rng.normal(0.0, 0.3, (w.n, 4, 3))


def _same(a, b, where):
    assert a.keys() == b.keys(), where
    for k in a:
        if isinstance(a[k], dict):
            _same(a[k], b[k], f"{where}.{k}")
        else:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=f"{where}.{k}")


@pytest.mark.parametrize("mode", ["arrays", "structured"])
def test_infos_read_late_hold_their_own_step(mode):
    lazy, eager = (parallel_env("three_uav_kd1", info_mode=mode) for _ in range(2))
    rng = np.random.default_rng(3)
    kept = [lazy.reset(seed=1)[1]]
    ref = [{a: dict(i) for a, i in eager.reset(seed=1)[1].items()}]  # read at once
    for _ in range(5):
        acts = {a: rng.uniform(0.5, 2.0, 12) for a in lazy.agents}
        kept.append(lazy.step(acts)[4])
        ref.append({a: dict(i) for a, i in eager.step(acts)[4].items()})
    assert isinstance(kept[2]["uav_0"], LazyInfo) and not kept[2]["uav_0"].is_built
    for k, (got, want) in enumerate(zip(kept, ref)):  # read only now, after every step
        for a in want:
            _same(got[a], want[a], f"step {k} {a}")
    assert kept[3]["uav_0"]["t"] == pytest.approx(3 * 0.05)


def test_lazy_info_behaves_as_a_dict():
    env = parallel_env("single_uav")
    _, infos = env.reset(seed=0)
    info = infos["uav_0"]
    plain = pickle.loads(pickle.dumps(info))
    assert type(plain) is dict and type(copy.copy(info)) is dict
    assert set(plain) == set(info) and "xi" in info and len(info) == len(plain)
    assert {**info}.keys() == plain.keys() and info.get("missing", 7) == 7
    info["mine"] = 1.0  # a write keeps what was there
    assert info["mine"] == 1.0 and "position" in info


def test_unread_infos_are_never_built():
    env = parallel_env("three_uav_kd1")
    env.reset(seed=0)
    for _ in range(3):
        infos = env.step({a: env.action_space(a).sample() for a in env.agents})[4]
    assert env._infos._structured is None and not any(i.is_built for i in infos.values())
    assert env.structured_infos["uav_1"]["others"]["uav_0"]["position"].shape == (3,)


def test_backend_is_checked():
    with pytest.raises(ValueError, match=r"backend: must be one of \('auto', 'compiled', 'vm'\)"):
        World(load_scenario("single_uav"), backend="fortran")
    with pytest.raises(ValueError, match=r"jit_after: must be >= 0, got -1"):
        World(load_scenario("single_uav"), jit_after=-1)


def _run(w, steps, seed=0):
    rng = np.random.default_rng(seed)
    w.reset(np.random.default_rng(0))
    for _ in range(steps):
        w.step(_curves(w, rng))
    return w.team.p.copy(), w.xi.copy()


def test_without_a_compiler_the_period_stays_interpreted_and_warns(monkeypatch, tmp_path):
    monkeypatch.setenv("HEATMON_CACHE", str(tmp_path))  # nothing cached
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    sc = load_scenario("single_uav")
    w = World(sc, jit_after=2)
    with pytest.warns(RuntimeWarning, match="runs interpreted by CasADi.*no C compiler"):
        p, xi = _run(w, 6)
    assert w.backend == "vm" and "no C compiler" in w._compiler.fallback
    p_vm, xi_vm = _run(World(sc, backend="vm"), 6)
    np.testing.assert_array_equal(p, p_vm)
    np.testing.assert_array_equal(xi, xi_vm)


def test_auto_turns_compiled_after_jit_after_periods_with_the_same_result(monkeypatch, tmp_path):
    monkeypatch.setenv("HEATMON_CACHE", str(tmp_path))  # it must compile, in the background
    sc = load_scenario("single_uav_nofly")
    w = World(sc, jit_after=3)
    rng = np.random.default_rng(5)
    w.reset(np.random.default_rng(0))
    ref = World(sc, backend="vm")
    ref.reset(np.random.default_rng(0))
    seen = []
    for k in range(12):
        if k == 6 and w._compiler._thread is not None:
            w._compiler._thread.join()  # the compiler has finished: the next period takes it
        cp = _curves(w, rng)
        w.step(cp)
        ref.step(cp)
        seen.append(w.backend)
    assert seen[:3] == ["vm"] * 3 and seen[-1] == "compiled"
    np.testing.assert_array_equal(w.team.p, ref.team.p)
    np.testing.assert_array_equal(w.xi, ref.xi)
    assert w._compiler.fallback is None


def test_json_of_an_unread_info_is_its_entries_not_empty():
    import json

    env = parallel_env("single_uav")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    info = infos[env.agents[0]]
    assert isinstance(info, LazyInfo) and not info.is_built
    text = json.dumps(info, default=str)
    assert info.is_built
    decoded = json.loads(text)
    assert decoded["t"] == str(info["t"]) and "__heatmon_info_pending__" not in decoded
    assert set(decoded) == set(info)
