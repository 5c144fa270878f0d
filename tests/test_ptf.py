"""The PTF baseline and the hover / random reference policies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import heatmon_env
from agents.base import make_policy
from agents.ptf import PTFConfig, PTFPolicy
from agents.simple import HoverPolicy, RandomPolicy
from heatmon.rollout import simulate

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
CFG = str(CONFIGS / "single_uav.yaml")


def _ptf(**kw) -> tuple[PTFPolicy, dict]:
    env = heatmon_env.parallel_env(CFG, action_mode="velocity", duration=1.0)
    _, infos = env.reset(seed=0)
    pol = PTFPolicy(**kw)
    pol.reset(env, "uav_0", seed=0)
    return pol, infos["uav_0"]


def _info(base: dict, position, xi, poi_xy, t=0.0) -> dict:
    info = dict(base)
    info.update(position=np.asarray(position, float), xi=np.asarray(xi, float),
                poi_xy=np.asarray(poi_xy, float), t=t, others={},
                poi_active=np.ones(len(poi_xy), bool))
    return info


def test_moves_toward_the_hottest_poi():
    pol, base = _ptf(rewards="heat", width=1.0)
    pois = [[2.0, 1.0], [1.0, 2.0]]  # same distance from the robot at (1, 1)
    v = pol.act(None, _info(base, [1.0, 1.0, 1.0], [10.0, 1.0], pois))
    assert v[0] > 0 and abs(v[1]) < 0.2 * v[0]
    v = pol.act(None, _info(base, [1.0, 1.0, 1.0], [1.0, 10.0], pois))
    assert v[1] > 0 and abs(v[0]) < 0.2 * v[1]


def test_moves_toward_the_highest_reward_and_rewards_follow_visits():
    pol, base = _ptf(width=1.0, alpha=0.1, beta=1.0)
    pois = np.array([[2.0, 1.0], [1.0, 2.0]])
    # robot parked on POI 1 for 5 s: its reward drains, POI 2's keeps rising
    for k in range(101):
        pol.act(None, _info(base, [2.0, 1.0, 1.0], [0.0, 0.0], pois, t=0.05 * k))
    w = pol.w.copy()
    # w' = beta (w_min - w) inside rho, w_min = -0.3
    assert w[0] == pytest.approx(-0.3 + 1.3 * np.exp(-5.0), rel=1e-6)
    assert w[1] == pytest.approx(1.0 + 0.1 * 5.0)  # linear rise alpha t
    # from a point equidistant from both, it heads to POI 2 (the higher reward)
    v = pol.act(None, _info(base, [1.5, 1.5, 1.0], [0.0, 0.0], pois, t=5.05))
    assert v[1] > 0 > v[0]


def test_saturating_rise_stays_below_ceiling():
    pol, base = _ptf(rise="saturating", w_max=2.0, w0=0.0, alpha=1.0)
    pois = np.array([[2.0, 1.0], [1.0, 3.0]])
    for k in range(200):
        pol.act(None, _info(base, [0.2, 4.0, 1.0], [0.0, 0.0], pois, t=0.05 * k))
    assert np.all(pol.w <= 2.0) and np.all(pol.w > 1.9)


def test_speed_norm_is_saturated_not_components():
    pol, base = _ptf(k=1e6, width=1.0, v_max=0.7, allow_tight_cap=True)
    rng = np.random.default_rng(0)
    pois = rng.uniform(0.5, 2.0, (5, 2))
    for _ in range(50):
        p = np.r_[rng.uniform(0, 2.5), rng.uniform(0, 4.5), 1.0]
        v = pol.act(None, _info(base, p, np.ones(5), pois))
        assert np.linalg.norm(v[:2]) <= 0.7 + 1e-12
    # diagonal pull: both components below 0.7, the norm exactly at the limit
    v = pol.act(None, _info(base, [0.5, 0.5, 1.0], [1.0], [[1.5, 1.5]]))
    assert np.linalg.norm(v[:2]) == pytest.approx(0.7)
    assert v[0] == pytest.approx(0.7 / np.sqrt(2)) and v[1] == pytest.approx(0.7 / np.sqrt(2))


def test_default_cap_is_the_nmpcs_largest_planar_speed():
    """The cap on ||v_xy|| is sqrt(2) v_xy_max (the NMPC's per-axis box), not v_xy_max."""
    pol, base = _ptf(k=1e6, width=1.0)
    assert pol.v_max == pytest.approx(np.sqrt(2) * 0.7)
    v = pol.act(None, _info(base, [0.5, 0.5, 1.0], [1.0], [[1.5, 1.5]]))
    assert np.linalg.norm(v[:2]) == pytest.approx(np.sqrt(2) * 0.7)
    # on the diagonal the PTF reaches the NMPC's corner speed; along an axis it may
    # exceed the NMPC's 0.7 (the paper: the norm limit is the more permissive one)
    v = pol.act(None, _info(base, [0.5, 0.5, 1.0], [1.0], [[2.5, 0.5]]))
    assert v[0] == pytest.approx(np.sqrt(2) * 0.7) and abs(v[1]) < 1e-9
    assert pol.stats().extra["v_cap"] == pytest.approx(np.sqrt(2) * 0.7)
    # a looser cap is accepted as it is
    assert _ptf(v_max=1.2)[0].v_max == 1.2


def test_tight_cap_refused_unless_allowed():
    with pytest.raises(ValueError, match=r"v_max: must be >= the NMPC's largest planar speed"
                                         r" 0\.9899 m/s .*got 0\.6.*allow_tight_cap=True"):
        _ptf(v_max=0.6)
    pol, _ = _ptf(v_max=0.6, allow_tight_cap=True)  # the earlier variant, reproduced
    assert pol.v_max == 0.6
    cfg = PTFConfig(v_max=0.6)
    assert cfg.cap(0.4) == 0.6  # 0.6 >= sqrt(2) 0.4 = 0.566
    with pytest.raises(ValueError, match="v_max"):
        cfg.cap(0.7)
    assert cfg.cap(0.6, uav=False) == 0.6  # a UGV's speed limit is already a norm
    assert PTFConfig().cap(0.7) == pytest.approx(0.98995, rel=1e-4)


def test_height_hold_and_small_gain_unsaturated():
    pol, base = _ptf(k=0.01)
    v = pol.act(None, _info(base, [0.6, 0.5, 1.5], [1.0] * 5, base["poi_xy"]))
    assert v[2] == pytest.approx(-0.5)  # k_z (z_start - z), z_start = 1.0
    assert 0 < np.linalg.norm(v[:2]) < 0.7


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="k:"):
        PTFPolicy(k=-1)
    with pytest.raises(ValueError, match="width"):
        PTFPolicy(width=0.0)
    with pytest.raises(ValueError, match="rise"):
        PTFPolicy(rise="cubic")
    with pytest.raises(ValueError, match="w_min"):
        PTFPolicy(w_min=5.0)
    with pytest.raises(ValueError, match="width: needs one value per POI"):
        _ptf(width=[0.5, 0.5])
    with pytest.raises(ValueError, match="PTFPolicy: .*k: must be greater than 0.*"
                                         "alpha: must be greater than or equal to 0"):
        PTFPolicy(k=0, alpha=-1)  # every bad field is named


@pytest.mark.parametrize("kwargs, message", [
    ({"k": -1}, "k: must be greater than 0, got -1"),
    ({"k": float("nan")}, "k: must be a finite number, got nan"),
    ({"alpha": -0.1}, "alpha: must be greater than or equal to 0, got -0.1"),
    ({"beta": float("inf")}, "beta: must be a finite number, got inf"),
    ({"z_ref": float("-inf")}, "z_ref: must be a finite number, got -inf"),
    ({"radius": -1.0}, "radius: must be greater than or equal to 0, got -1.0"),
    ({"heat_scale": 0.0}, "heat_scale: must be greater than 0, got 0.0"),
    ({"width": [0.5, float("nan")]}, "width: must be a finite number > 0 or a non-empty list"),
    ({"width": []}, "width: must be a finite number > 0 or a non-empty list"),
    ({"w0": "cold"}, "w0: must be a finite number, 'heat' or None, got 'cold'"),
    ({"visit": "maybe"}, "visit: must be 'hard' or 'soft', got 'maybe'"),
    ({"w_min": 2.0, "w_max": 2.0}, "w_min: must be < w_max = 2.0, got 2.0"),
    ({"gain": 1.0}, "gain: unknown option; allowed: k, width,"),
])
def test_errors_name_the_field_and_its_range(kwargs, message):
    with pytest.raises(ValueError) as err:
        PTFPolicy(**kwargs)
    assert str(err.value).startswith("PTFPolicy: ")
    assert message in str(err.value)


def test_config_model_and_keywords_agree():
    cfg = PTFConfig(k=2.0, width=[0.4, 0.6], w0="heat", beta=4)
    assert cfg.beta == 4.0 and isinstance(cfg.beta, float)
    pol = PTFPolicy(cfg, beta=1.0)  # keywords override the model's fields
    assert pol.config == cfg.model_copy(update={"beta": 1.0})
    assert pol.config == PTFPolicy(k=2.0, width=[0.4, 0.6], w0="heat", beta=1.0).config
    assert PTFPolicy().config == PTFConfig()  # the documented defaults
    with pytest.raises(ValueError, match="frozen"):
        cfg.k = 3.0  # a validated config stays valid


def test_closed_loop_visits_pois_within_speed_limit():
    traj = simulate(CFG, "ptf", duration=15.0, seed=0)
    m = traj.metrics()
    assert m.T_n > 0.05  # some POI gets covered
    assert np.sum(m.T_n_i > 0) >= 2  # and it moves on to another
    speed = np.linalg.norm(traj.v[:, 0, :2], axis=-1)
    # the tracker follows the norm-saturated command (cap sqrt(2) v_xy_max by default)
    assert speed.max() <= np.sqrt(2) * 0.7 * 1.05
    assert np.allclose(traj.p[-1, 0, 2], 1.0, atol=0.05)


@pytest.mark.slow
def test_several_robots():
    traj = simulate(str(CONFIGS / "three_uav_kd1.yaml"), "ptf", duration=8.0, seed=0)
    assert traj.p.shape[1] == 3
    d = np.linalg.norm(traj.p[:, :, None, :2] - traj.p[:, None, :, :2], axis=-1)
    off = d[:, ~np.eye(3, dtype=bool)]
    assert off.min() > 0.2  # repulsion and the safety layer keep them apart
    assert traj.policy_stats["uav_0"].steps == 160


def test_hover_holds_and_random_is_seeded():
    traj = simulate(CFG, "hover", duration=2.0, seed=0)
    assert np.max(np.abs(traj.p - traj.p[0])) < 1e-6
    traj_b = simulate(CFG, make_policy("hover", ["uav_0"], action_mode="bezier"), duration=1.0)
    assert np.max(np.abs(traj_b.p - traj_b.p[0])) < 1e-6
    env = heatmon_env.parallel_env(CFG, action_mode="velocity", duration=1.0)
    env.reset(seed=0)
    a, b = RandomPolicy(), RandomPolicy()
    a.reset(env, "uav_0", seed=4)
    b.reset(env, "uav_0", seed=4)
    xs = np.array([a.act(None, {}) for _ in range(20)])
    assert np.array_equal(xs, np.array([b.act(None, {}) for _ in range(20)]))
    space = env.action_space("uav_0")
    assert np.all(xs >= space.low) and np.all(xs <= space.high)
    with pytest.raises(ValueError, match="action_mode"):
        HoverPolicy(action_mode="torque")


def test_tuning_script_tunes_gains_not_the_cap(capsys):
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "tune_ptf.py"
    spec = importlib.util.spec_from_file_location("tune_ptf", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert "v_max" not in mod.TUNABLE and {"k", "beta"} <= set(mod.TUNABLE)
    with pytest.raises(SystemExit) as err:
        mod.main(["--param", "v_max"])
    assert err.value.code == 2 and "invalid choice: 'v_max'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main(["--fixed", "allow_tight_cap=true", "--target-v", "0.5"])
    assert "allow_tight_cap" in capsys.readouterr().err
