"""POIs that come and go (heatmon_env.scenario_events, heatmon_env.events): schema, world,
observations, rewards, metrics, and the NMPC and PTF handling a change by masks."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import heatmon_env
from agents import nmpc
from agents.base import make_policy
from heatmon_env.heat import heat_rate, l_max_for_area, rk4_step
from heatmon_env.metrics import compute_metrics
from heatmon_env.metrics_events import compute_lifetime_metrics
from heatmon_env.scenario import ScenarioError, list_configs, load_scenario

BASE = load_scenario("single_uav").model_dump()


def scenario(events: dict | None, duration: float = 2.0, **changes) -> dict:
    """single_uav with a short duration and the given events section."""
    d = copy.deepcopy(BASE)
    d.update(duration=duration, **changes)
    if events is not None:
        d["events"] = events
    return d


def hold_run(config: dict, seed: int = 0):
    """Closed loop of a robot held at its start (exactly static: it starts at rest)."""
    env = heatmon_env.parallel_env(config)
    obs, infos = env.reset(seed=seed)
    a = env.possible_agents[0]
    act = {a: np.tile(infos[a]["position"], 4)}
    out = [(env.world.t, obs[a].copy(), dict(infos[a]), 0.0)]
    while env.agents:
        obs, rew, _, _, infos = env.step(act)
        out.append((env.world.t, obs[a].copy(), dict(infos[a]), rew[a]))
    return env, out


# ---------------------------------------------------------------------------- schema
@pytest.mark.parametrize(("events", "field", "text"), [
    ({"add": [{"t": float("nan"), "position": [1, 1]}]}, "events.add.0.t", "finite"),
    ({"add": [{"t": 3.0, "position": [1, 1]}]}, "events.add.0.t", "[0, duration = 2]"),
    ({"remove": [{"t": 1.0, "poi": 5}]}, "events.remove.0.poi", "no POI 5"),
    ({"remove": [{"t": 1.0, "poi": 5}], "add": [{"t": 1.5, "position": [1, 1]}]},
     "events.remove.0.t", "after POI 5 appears"),
    ({"remove": [{"t": 1.0, "poi": 1}, {"t": 1.5, "poi": 1}]}, "events.remove.1.poi", "twice"),
    ({"add": [{"t": 1.0, "position": [1, 1]}], "max_pois": 5}, "events.max_pois", ">= 6"),
    ({"add": [{"t": 1.0, "position": [9, 1]}]}, "events.add.0.position", "in the area"),
    ({"move": [{"poi": 0, "t": 1.0, "path": [{"t": 0.5, "position": [1, 1]}]}]},
     "events.move.0.path.0.t", "must be > 1"),
    ({"move": [{"poi": 0, "t": 0.5, "path": [{"t": 1.0, "position": [2.0, 4.0]}]}]},
     "events.move.0.path.0.position", "crosses no_fly_zones.0"),
    ({"remove": [{"t": 0.5, "poi": 0}], "move": [{"poi": 0, "t": 1.0,
                                                  "path": [{"t": 1.5, "position": [1, 1]}]}]},
     "events.move.0.t", "does not exist"),
])
def test_bad_events_refused_in_one_line(events, field, text):
    zone = [{"center": [1.1, 1.9], "radius": 0.3}]  # on the line from POI 0 to [2, 4]
    with pytest.raises(ScenarioError) as err:
        load_scenario(scenario(events, no_fly_zones=zone if "crosses" in text else []))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(field) and text in msg, msg


def test_max_pois_counts_slot_reuse():
    """A removal frees its slot for a later add: M_max 5 is enough, and is used."""
    ev = {"max_pois": 5, "remove": [{"t": 0.5, "poi": 1}],
          "add": [{"t": 1.0, "position": [1.0, 1.0], "xi0": 3.0}]}
    env, out = hold_run(scenario(ev))
    assert env.observation_space("uav_0").shape == (9 + 4 * 5,)
    info = out[-1][2]
    assert info["poi_active"].all() and info["xi"][1] != 0.0
    np.testing.assert_allclose(info["poi_xy"][1], [1.0, 1.0])
    assert env.world.poi_ids[1] == 5  # the added POI's id in the freed slot
    with pytest.raises(ScenarioError, match="events.max_pois: must be >= 6"):
        load_scenario(scenario({**ev, "remove": [{"t": 1.5, "poi": 1}]}))


def test_every_packaged_config_without_events_keeps_its_observation_size():
    for name in list_configs():
        sc = load_scenario(name)
        if sc.events is not None or sc.energy is not None:  # batteries append N entries
            continue
        env = heatmon_env.parallel_env(name)
        m, n = sc.pois.count, len(sc.robots)
        for ag in env.possible_agents:
            assert env.observation_space(ag).shape == (9 + 3 * m + 15 * (n - 1),), name
        assert env.state_space.shape == (7 * n + 3 * m + 1,), name
        assert "events" not in sc.model_dump()


def test_shipped_learned_model_still_fits_its_scenario():
    import json
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[1] / "models" / "ppo_campaign" / "train_config.json"
    if not cfg.exists():
        pytest.skip("no shipped model in this checkout")
    train = json.loads(cfg.read_text())
    env = heatmon_env.parallel_env(train["scenario"])
    assert env.observation_space("uav_0").shape == tuple(train["observation_shape"]) == (24,)


def test_max_pois_default_follows_the_adds():
    ev = {"add": [{"t": 1.0, "position": [1.0, 1.0]}]}
    sc = load_scenario(scenario(ev))
    assert sc.events.max_pois is None and sc.poi_slots == 6
    more = {"events.add": [{"t": 1.0, "position": [1.0, 1.0]}, {"t": 1.5, "position": [2, 1]}]}
    assert load_scenario(sc, **more).poi_slots == 7  # not frozen at the first default


def test_packaged_event_config_loads():
    sc = load_scenario("single_uav_events")
    assert sc.events.max_pois == 6 and sc.poi_slots == 6
    assert heatmon_env.parallel_env("single_uav_events").observation_space("uav_0").shape == (33,)
    with pytest.raises(ValueError, match="events: the batched env does not support"):
        heatmon_env.vector_env("single_uav_events", 2)


# ---------------------------------------------------------------------------- world
def test_added_poi_appears_at_its_step_and_its_heat_follows_4_6():
    pos, xi0 = [1.5, 3.0], 7.0
    env, out = hold_run(scenario({"add": [{"t": 0.52, "position": pos, "xi0": xi0}]}))
    on = 11  # ceil(0.52 / 0.05): the first period boundary at or after t
    col = 9 + 4 * 5  # slot 5's block: mu - p (2), xi, mask
    for k, (t, obs, info, _) in enumerate(out):
        assert obs[col + 3] == (1.0 if k >= on else 0.0), k
        assert bool(info["poi_active"][5]) == (k >= on)
        if k < on:
            assert not obs[col:col + 4].any()
    assert out[on][1][col + 2] == pytest.approx(xi0)
    # the heat from its initial value by RK4 of (4)-(6), (36) at physics_dt, robot static
    sc = env.scenario
    robot = np.array([out[0][2]["position"][:2]])
    poi = np.array([pos])
    hg = sc.heat
    gains = {"k_r": hg.k_r, "k_d": hg.k_d, "k_sigma": hg.k_sigma, "sigma_min": hg.sigma_min,
             "sigma_max": hg.sigma_max, "l_max": l_max_for_area(poi, sc.area.lx, sc.area.ly)}
    xi = np.array([xi0])
    n_phys = (len(out) - 1 - on) * sc.n_substeps
    for _ in range(n_phys):
        xi = rk4_step(lambda x, _s: heat_rate(x, poi, robot, **gains), xi, sc.physics_dt)
    assert out[-1][2]["xi"][5] == pytest.approx(xi[0], rel=1e-10)
    np.testing.assert_allclose(out[-1][1][col:col + 2],
                               np.array(pos) - robot[0], atol=1e-6)


def test_removed_poi_leaves_the_cost():
    """After the removal the reward is that of the scenario without the POI."""
    k_r = 25  # ceil(1.23 / 0.05)
    _, with_removal = hold_run(scenario({"remove": [{"t": 1.23, "poi": 3}]}))
    d = scenario(None)
    d["pois"]["positions"].pop(3)
    _, without = hold_run(d)
    r_a = np.array([o[3] for o in with_removal])
    r_b = np.array([o[3] for o in without])
    np.testing.assert_allclose(r_a[k_r + 1:], r_b[k_r + 1:], rtol=1e-12)
    assert np.all(r_a[1:k_r + 1] < r_b[1:k_r + 1] - 1e-3)  # it cost while it existed
    assert with_removal[k_r][2]["xi"][3] == 0.0 and not with_removal[k_r][2]["poi_active"][3]
    assert with_removal[k_r - 1][2]["poi_active"][3]


def test_moved_poi_observed_position_follows_its_path():
    path = [{"t": 1.0, "position": [2.0, 3.0]}, {"t": 1.6, "position": [0.5, 3.5]}]
    _, out = hold_run(scenario({"move": [{"poi": 2, "t": 0.4, "path": path}]}))
    ts = [0.4, 1.0, 1.6]
    xs, ys = [1.25, 2.0, 0.5], [2.25, 3.0, 3.5]
    robot = out[0][2]["position"][:2]
    for t, obs, info, _ in out:
        want = np.array([np.interp(t, ts, xs), np.interp(t, ts, ys)])
        np.testing.assert_allclose(obs[9 + 4 * 2:9 + 4 * 2 + 2], want - robot, atol=1e-5)
        np.testing.assert_allclose(info["poi_xy"][2], want, atol=1e-12)


# ---------------------------------------------------------------------------- metrics
def test_lifetime_metrics_equal_the_metrics_over_each_lifetime():
    rng = np.random.default_rng(3)
    k, m = 400, 3
    t = np.arange(k) * 0.05
    robot = np.cumsum(rng.normal(0, 0.05, (k, 1, 2)), axis=0) + 1.0
    vel = rng.normal(0, 0.3, (k, 1, 2))
    poi = rng.uniform(0.5, 1.5, (m, 2))
    alive = np.ones((k, m), bool)
    full = compute_metrics(t, robot, vel, poi, 0.3)
    same = compute_lifetime_metrics(t, robot, vel, np.broadcast_to(poi, (k, m, 2)), alive, 0.3)
    for f in ("T_f", "T_n", "T_o", "V", "A"):
        assert getattr(same, f) == pytest.approx(getattr(full, f), rel=1e-12), f
    alive[250:, 1] = False  # POI 1 removed at sample 250
    alive[:100, 2] = False  # POI 2 added at sample 100
    life = compute_lifetime_metrics(t, robot, vel, np.broadcast_to(poi, (k, m, 2)), alive, 0.3)
    cut1 = compute_metrics(t[:250], robot[:250], vel[:250], poi[1:2], 0.3)
    cut2 = compute_metrics(t[100:], robot[100:], vel[100:], poi[2:3], 0.3)
    assert life.T_n_i[1] == pytest.approx(cut1.T_n_i[0]) and life.T_f_i[1] == cut1.T_f_i[0]
    assert life.T_n_i[2] == pytest.approx(cut2.T_n_i[0]) and life.T_f_i[2] == cut2.T_f_i[0]
    assert life.T_n_i[0] == pytest.approx(full.T_n_i[0])
    assert life.T_f == pytest.approx(np.mean(life.T_f_i))
    assert life.series.T_n_i[-1, 1] == life.series.T_n_i[249, 1]  # frozen after removal


def test_rollout_metrics_count_a_removed_poi_over_its_lifetime(tmp_path):
    from heatmon.rollout import simulate
    from heatmon.trajectory import Trajectory

    traj = simulate(scenario({"remove": [{"t": 1.0, "poi": 0}]}, duration=3.0), "ptf", seed=0)
    met = traj.metrics()
    k = 20  # POI 0 exists at samples 0 .. 19
    cut = compute_metrics(traj.t[:k], traj.p[:k, :, :2], traj.v[:k, :, :2],
                          traj.poi_track[0, :1], traj.coverage_radius)
    assert met.T_n_i[0] == pytest.approx(cut.T_n_i[0]) and met.T_f_i[0] == cut.T_f_i[0]
    assert np.all(traj.poi_id[k:, 0] == -1) and np.all(traj.poi_id[:k, 0] == 0)
    back = Trajectory.load(traj.save(tmp_path / "t.npz"))  # the POI record survives a file
    np.testing.assert_array_equal(back.poi_id, traj.poi_id)
    assert back.metrics().T_o == met.T_o and back.metrics().T_f == met.T_f


# ---------------------------------------------------------------------------- policies
def _late_poi_scenario() -> dict:
    """The robot sits among cold POIs; a hot POI appears far away, another is removed."""
    ev = {"add": [{"t": 1.0, "position": [1.25, 3.6], "xi0": 30.0}],
          "remove": [{"t": 3.0, "poi": 0}],
          "move": [{"poi": 1, "t": 0.5, "path": [{"t": 2.5, "position": [1.8, 1.2]}]}]}
    return scenario(ev, duration=7.0, pois={"positions": [[0.8, 0.5], [1.6, 0.8]], "xi0": 0.0})


def test_nmpc_built_once_across_events_and_reaches_the_added_poi(monkeypatch):
    from agents.nmpc import policy as nmpc_policy

    builds = []
    real = nmpc_policy.build_problem
    monkeypatch.setattr(nmpc_policy, "build_problem",
                        lambda st: builds.append(st) or real(st))
    env = heatmon_env.parallel_env(_late_poi_scenario())
    team = make_policy("nmpc", env.possible_agents)
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    pol = team.policies["uav_0"]
    problem, solver_fn = pol.problem, pol.problem.solver
    dist = []
    while env.agents:
        obs, _, _, _, infos = env.step(team.act(obs, infos))
        assert pol.problem is problem and pol.problem.solver is solver_fn
        dist.append(np.linalg.norm(env.world.team.p[0, :2] - [1.25, 3.6]))
    assert len(builds) == 1 and builds[0].m == 3
    dist = np.array(dist)
    assert dist[:19].min() > 2.5  # before the add it stayed by the cold POIs
    assert dist.min() < env.scenario.coverage_radius  # then it went to the added POI
    assert pol.stats().failures == 0


@pytest.mark.parametrize("solver", ["rti", "sqp", "ipopt"])
def test_nmpc_mask_zeroes_an_absent_poi_for_every_solver(solver):
    """A hot slot marked absent acts as no POI; marked present it pulls the robot."""
    env = heatmon_env.parallel_env(_late_poi_scenario())
    obs, infos = env.reset(seed=0)
    a = env.possible_agents[0]
    acts = {}
    for name, xi5, on in (("absent", 0.0, False), ("absent_hot", 40.0, False),
                          ("present", 40.0, True)):
        pol = nmpc.NMPCPolicy(solver=solver)
        pol.reset(env, a)
        info = dict(infos[a])
        xi = info["xi"].copy()
        xi[2] = xi5
        mask = np.array([True, True, on])
        poi = info["poi_xy"].copy()
        poi[2] = [1.25, 3.6]
        info.update(xi=xi, poi_active=mask, poi_xy=poi)
        acts[name] = pol.act(obs[a], info).reshape(4, 3)
        assert pol.stats().failures == 0
    np.testing.assert_allclose(acts["absent_hot"], acts["absent"], atol=1e-6)
    assert acts["present"][3, 1] - acts["absent"][3, 1] > 0.05  # c3 towards the hot POI


def test_ptf_ignores_absent_pois():
    env = heatmon_env.parallel_env(_late_poi_scenario())
    obs, infos = env.reset(seed=0)
    a = env.possible_agents[0]
    outs = {}
    for name, on in (("absent", False), ("present", True)):
        team = make_policy("ptf", env.possible_agents)
        team.reset(env, seed=0)
        info = dict(infos[a])
        poi = info["poi_xy"].copy()
        poi[2] = [1.25, 1.0]
        info.update(poi_active=np.array([False, False, on]), poi_xy=poi)
        outs[name] = team.policies[a].act(obs[a], info)
    assert np.linalg.norm(outs["absent"][:2]) < 1e-9  # nothing exists: no pull
    assert outs["present"][1] > 0.1  # towards the POI straight ahead (y = 1.0)


def test_campaign_run_counts_pois_over_their_lifetimes():
    from heatmon.campaign.runner import run_one
    from heatmon.campaign.tasks import CampaignTask
    from heatmon.campaign.trust import DEFAULT_METRICS, DEFAULT_SIMULATE
    from heatmon.rollout import simulate

    sc = scenario({"remove": [{"t": 1.0, "poi": 0}]}, duration=3.0)
    task = CampaignTask(run_id="r", task_hash="h", controller="ptf", policy="ptf",
                        policy_kwargs={}, M=5, replicate=0, seed=0, duration=3.0, radius=0.5,
                        scenario=sc, simulate=DEFAULT_SIMULATE, metrics=DEFAULT_METRICS)
    row = run_one(task)
    want = simulate(sc, "ptf", seed=0).metrics(0.5)
    assert row.ok and row.T_o == pytest.approx(want.T_o) and row.T_f == pytest.approx(want.T_f)
    other = run_one(CampaignTask(**{**task.as_dict(), "metrics": "heatmon_env.metrics:covered"}))
    assert not other.ok and "cannot count POIs over their lifetimes" in other.error


def test_deadlock_escape_never_targets_an_absent_poi():
    from agents.deadlock import DeadlockConfig, DeadlockMonitor

    # zone over POI 0; POI 2 is the hottest but its slot is empty (ranked -inf): POI 1 instead
    pois = [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]
    mon = DeadlockMonitor(DeadlockConfig(mode="escape", window=1.0, persist=1), pois, radius=0.5,
                          zones=[((0.0, 0.0), 1.0)])
    xi, h = np.array([20.0, 2.0, 50.0]), np.ones(3)
    for k in range(21):  # stalled at the zone's edge, cost rising
        rank = np.where([True, True, False], h * xi**2, -np.inf)
        mon.update(0.05 * k, [0.0, -1.05], [0.0, 0.0], xi * (1 + 0.01 * k), h,
                   priority=rank, intent=0.3)
    assert mon.stats.detections == 1 and mon.target == 1
