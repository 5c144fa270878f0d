"""Without a ground station: the network model and the agents' heat estimates.

``communication:`` (``heatmon_env.scenario_comms``), the seeded links and mailboxes
(``heatmon_env.network``), the local integration and the consensus
(``heatmon_env.consensus``), driven by the env (``heatmon_env.comms``).
"""

from __future__ import annotations

import numpy as np
import pytest

import heatmon_env
from agents.base import make_policy
from heatmon_env import ScenarioError, bezier
from heatmon_env.heat import heat_decrement, heat_rise, sigma
from heatmon_env.scenario import load_scenario

SCENARIO = "three_uav_kd1"
AGENTS = ["uav_0", "uav_1", "uav_2"]


def comm(**kw) -> dict:
    return {f"communication.{k}": v for k, v in kw.items()}


def circling(infos: dict, t: float) -> dict:
    """A scripted team: each robot along a straight curve of a turning velocity."""
    out = {}
    for j, (a, info) in enumerate(sorted(infos.items())):
        ang = 1.2 * t + 2.1 * j
        v = np.array([0.5 * np.cos(ang), 0.5 * np.sin(ang), 0.0])
        out[a] = bezier.constant_velocity(info["position"], v, 1.5).ravel()
    return out


def run_scripted(steps: int, seed: int = 0, **over):
    env = heatmon_env.parallel_env(SCENARIO, duration=steps * 0.05, info_mode="structured",
                                   **over)
    obs, infos = env.reset(seed=seed)
    hist = [(obs, infos)]
    while env.agents:
        obs, _, _, _, infos = env.step(circling(infos, env.world.t))
        hist.append((obs, infos))
    return env, hist


def run_nmpc(duration: float, **over):
    """An NMPC episode; also every agent's xi_error at every decision."""
    env = heatmon_env.parallel_env(SCENARIO, duration=duration, **over)
    team = make_policy("nmpc", AGENTS)
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    p, err = [env.world.team.p.copy()], []
    while env.agents:
        err.append(np.stack([infos[a]["xi_error"] for a in AGENTS]))
        obs, _, _, _, infos = env.step(team.act(obs, infos))
        p.append(env.world.team.p.copy())
    return np.array(p), np.array(err)


# ---------------------------------------------------------------------- the paper's setting
def test_ground_station_is_todays_env_bit_for_bit():
    """No section, an explicit ground station, and the network path with parameters
    equivalent to the ideal network: the same observations, infos and trajectory."""
    runs = [run_scripted(30),
            run_scripted(30, overrides=comm(heat_map="ground_station")),
            run_scripted(30, overrides=comm(graph="range", radius=100.0))]
    assert not runs[0][0]._comms.active and runs[2][0]._comms.active
    for env, hist in runs[1:]:
        np.testing.assert_array_equal(env.world.team.p, runs[0][0].world.team.p)
        np.testing.assert_array_equal(env.world.xi, runs[0][0].world.xi)
        for (o, i), (o0, i0) in zip(hist, runs[0][1]):
            for a in AGENTS:
                np.testing.assert_array_equal(o[a], o0[a])
                np.testing.assert_array_equal(i[a]["xi"], i0[a]["xi"])
                for r, other in i[a]["others"].items():
                    ref = i0[a]["others"][r]
                    for key in ("position", "control_points"):
                        np.testing.assert_array_equal(other[key], ref[key])
                    for key in ("issued_at", "age", "position_age"):
                        assert other[key] == ref[key]
    # the paper's timing: at t > 0 the others' curves were issued one period earlier; the
    # ages are whole periods, so a policy offsetting by the age equals one offsetting by dt
    info = runs[0][1][-1][1]["uav_0"]
    assert info["others"]["uav_1"]["age"] == 0.05
    assert info["others"]["uav_1"]["issued_at"] == pytest.approx(info["t"] - 0.05, abs=1e-12)
    assert info["others"]["uav_1"]["position_age"] == 0.0
    assert runs[0][1][0][1]["uav_0"]["others"]["uav_1"]["age"] == 0.0  # the deployment
    np.testing.assert_array_equal(info["xi_error"], 0.0)
    assert "communication" not in load_scenario(SCENARIO).model_dump()  # default not dumped


# ---------------------------------------------------------------------- consensus
def test_complete_graph_follows_the_ground_station_and_the_nmpc_stays_close():
    p_gcs, _ = run_nmpc(6.0)
    p_con, err = run_nmpc(6.0, overrides=comm(heat_map="consensus"))
    # every agent knows every curve: the estimates differ from the true map only by the
    # position interpolation (measured: < 1.5e-3 over 10 s)
    assert np.abs(err).max() < 5e-3
    assert np.abs(err[-1]).max() > 0.0  # a real estimate, not the true map
    assert np.abs(p_con - p_gcs).max() < 2e-3  # [m] (measured: < 1e-4 over 10 s)


@pytest.mark.parametrize("deployment_known", [False, True])
def test_isolated_agent_integrates_its_own_information_only(deployment_known):
    """Nothing received: the agent integrates (4)-(6) from its own position alone (and,
    when the deployment is known, the others held at their starts while that news is no
    older than max_age = T_f = 1.5 s)."""
    env, hist = run_scripted(40, overrides=comm(heat_map="consensus", graph="fixed", edges=[],
                                                deployment_known=deployment_known))
    net = env._comms.network
    assert not net.received.any() and not any(tr.in_range for tr in net.log)
    w = env.world
    g = w.heat_params
    n_sub, dt, period = 10, 0.005, 0.05
    s = (np.arange(2 * n_sub + 1) * dt / 2 / period)[:, None]
    for a in AGENTS:
        starts = np.array([o["position"][:2] for o in hist[0][1][a]["others"].values()])
        xi = w.xi0.copy()
        for k in range(1, len(hist)):
            i0, i1 = hist[k - 1][1][a], hist[k][1][a]
            p0, v0, p1, v1 = (np.asarray(x)[:2] for x in (
                i0["position"], i0["velocity"], i1["position"], i1["velocity"]))
            # own path: cubic Hermite of the measured ends
            path = ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * period * v0
                    + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * period * v1)
            held = starts if deployment_known and k * period <= 1.5 + 1e-9 else starts[:0]

            def rate(x, q, path=path, held=held):  # (4)-(6), (36) over the robots it knows
                xy = np.vstack([path[q][None], held])
                l = np.linalg.norm(w.poi_xy[:, None, :] - xy[None], axis=2)  # (M, known)
                sig = sigma(x, g["k_sigma"], g["sigma_min"], g["sigma_max"])
                return heat_rise(l.min(axis=1), g["k_r"], g["l_max"]) + heat_decrement(
                    x, l, l.min(axis=1), sig, g["k_d"])

            for q in range(0, 2 * n_sub, 2):  # classical RK4 at dt
                k1 = rate(xi, q)
                k2 = rate(xi + dt / 2 * k1, q + 1)
                k3 = rate(xi + dt / 2 * k2, q + 1)
                k4 = rate(xi + dt * k3, q + 2)
                xi = xi + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            np.testing.assert_allclose(i1["xi"], xi, rtol=0, atol=1e-10)
            for other in i1["others"].values():  # only the deployment is known of the others
                assert other["issued_at"] == 0.0 and other["age"] == pytest.approx(i1["t"])
        assert np.abs(hist[-1][1][a]["xi_error"]).max() > 0.1  # it misses the others' visits


def test_observation_carries_the_estimate_and_the_received_curves():
    env, hist = run_scripted(20, overrides=comm(heat_map="consensus", delay=2))
    obs, infos = hist[-1]
    m = env.n_pois
    for j, a in enumerate(AGENTS):
        xi_obs = obs[a][9:9 + 3 * m].reshape(m, 3)[:, 2]
        np.testing.assert_allclose(xi_obs, infos[a]["xi"].astype(np.float32))
        assert np.abs(infos[a]["xi"] - env.world.xi).max() > 0  # the estimate, not the truth
        p = infos[a]["position"]
        for q, r in enumerate(k for k in range(3) if k != j):  # others, scenario order
            other = infos[a]["others"][AGENTS[r]]
            base = 9 + 3 * m + 15 * q
            np.testing.assert_allclose(obs[a][base:base + 3], other["position"] - p, atol=1e-5)
            np.testing.assert_allclose(obs[a][base + 3:base + 15],
                                       (other["control_points"] - p).ravel(), atol=1e-5)
            assert np.abs(other["position"] - env.world.team.p[r]).max() > 1e-3  # old news
            assert other["age"] == pytest.approx(0.15)  # issued, one period, two of delay
            assert other["position_age"] == pytest.approx(0.10)


def test_consensus_spreads_what_a_chain_end_cannot_hear():
    """uav_0 - uav_1 - uav_2: the ends never hear each other; the consensus through the
    middle brings the ends' estimates closer to the truth."""
    chain = {"heat_map": "consensus", "graph": "fixed", "edges": [["uav_0", "uav_1"], [1, 2]]}
    errs = {}
    for gain in (0.0, 2.0):
        _, hist = run_scripted(120, overrides=comm(consensus_gain=gain, **chain))
        errs[gain] = np.array([[np.abs(i[a]["xi_error"]).mean() for a in AGENTS]
                               for _, i in hist])
    ends = [0, 2]
    assert errs[2.0][:, ends].mean() < 0.8 * errs[0.0][:, ends].mean()
    assert errs[0.0][:, 1].max() < 0.05  # the middle hears everyone ...
    # ... and an average consensus pulls it towards the ends (measured: 0.003 -> 0.36)
    assert errs[2.0][:, 1].mean() > 10 * errs[0.0][:, 1].mean()


# ---------------------------------------------------------------------- the network
def test_drops_and_delays_are_reproducible_under_a_seed():
    net = comm(heat_map="consensus", drop_probability=0.3, delay=[[0, 1, 2], [1, 0, 1],
                                                                 [2, 1, 0]], broadcast_period=2)
    a, ha = run_scripted(30, seed=5, overrides=net)
    b, hb = run_scripted(30, seed=5, overrides=net)
    c, _ = run_scripted(30, seed=6, overrides=net)
    assert a._comms.network.log == b._comms.network.log
    assert a._comms.network.log != c._comms.network.log
    for (_, ia), (_, ib) in zip(ha, hb):
        for ag in AGENTS:
            np.testing.assert_array_equal(ia[ag]["xi"], ib[ag]["xi"])
    np.testing.assert_array_equal(a.world.team.p, b.world.team.p)
    counts = a._comms.network.counts()
    assert counts["sent"] == 15 * 6 and 0 < counts["dropped"] < counts["sent"]
    # a broadcast every second period only
    assert {tr.sent_step for tr in a._comms.network.log} == set(range(2, 31, 2))
    # the same seed draws the same numbers at every drop probability (a superset of losses)
    lost = {}
    for p in (0.2, 0.5):
        env, _ = run_scripted(20, seed=5, overrides=comm(drop_probability=p))
        lost[p] = {(t.sent_step, t.sender, t.receiver) for t in env._comms.network.log
                   if t.dropped}
    assert lost[0.2] < lost[0.5]


def test_a_dropped_message_is_never_used():
    env = heatmon_env.parallel_env(SCENARIO, duration=2.0, info_mode="structured",
                                   overrides=comm(heat_map="consensus", drop_probability=0.5,
                                                  delay=1))
    _, infos = env.reset(seed=1)
    comms = env._comms
    used: list[tuple[int, int, int, int]] = []
    correct = comms.estimates.correct

    def spy(step, arrived):
        used.extend((msg.sent_step, msg.sender, j, step) for j, msg in arrived)
        return correct(step, arrived)

    comms.estimates.correct = spy
    while env.agents:
        _, _, _, _, infos = env.step(circling(infos, env.world.t))
        log = {(t.sent_step, t.sender, t.receiver): t for t in comms.network.log}
        for j, a in enumerate(AGENTS):
            for r, other in infos[a]["others"].items():
                k = AGENTS.index(r)
                sent = round((other["issued_at"] + 0.05) / 0.05)  # sent a period after issue
                if other["issued_at"] == 0.0 and not comms.network.received[j, k]:
                    continue  # the deployment, known before any message
                tr = log[(sent, k, j)]
                assert not tr.dropped and tr.delivered_step <= env.world.steps
    assert used, "some heat messages must have arrived"
    for sent, k, j, step in used:
        tr = log[(sent, k, j)]
        assert not tr.dropped and tr.delivered_step == step == sent + 1
    # every message lost: nothing ever reaches a mailbox, the estimates stay local
    _, hi = run_scripted(20, overrides=comm(heat_map="consensus", graph="fixed", edges=[]))
    lost, hl = run_scripted(20, overrides=comm(heat_map="consensus", drop_probability=1.0))
    assert not lost._comms.network.received.any()
    for a in AGENTS:
        np.testing.assert_array_equal(hl[-1][1][a]["xi"], hi[-1][1][a]["xi"])


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize("over, message", [
    ({"drop_probability": 1.5}, r"communication\.drop_probability: must be <= 1"),
    ({"drop_probability": float("nan")}, r"communication\.drop_probability: must be a finite"),
    ({"graph": "range"}, r"communication\.radius: required with graph: range"),
    ({"delay": -1}, r"communication\.delay: must be integers >= 0"),
    ({"delay": [[0, 1], [1, 0]]}, r"communication: delay must be a scalar or a 3 x 3 matrix"),
    ({"broadcast_period": 0}, r"communication\.broadcast_period: must be >= 1"),
    ({"edges": [["uav_0", "uav_9"]]}, r"communication: edges\.0 names no agent 'uav_9'"),
    ({"edges": [[0, 0]]}, r"communication: edges\.0 must join two distinct agents"),
    ({"heat_map": "consensus", "consensus_gain": 20.0},
     r"communication: consensus_gain must be < 13\.33 1/s for 3 agents"),
    ({"heat_map": "consensus", "delay": 6}, r"consensus_gain must be < 1\.607 1/s .* delay 6"),
    ({"heat_map": "gcs"}, r"communication\.heat_map: must be 'ground_station' or 'consensus'"),
    ({"colour": 1}, r"communication\.colour: unknown key"),
])
def test_bad_communication_options_name_the_field(over, message):
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(SCENARIO, **comm(**over))
    assert "\n" not in str(err.value)


def test_consensus_config_is_the_vc_scenario_without_the_gcs():
    a, b = load_scenario("three_uav_consensus"), load_scenario(SCENARIO)
    assert a.communication.heat_map == "consensus" and a.communication.ideal
    da, db = a.model_dump(), b.model_dump()
    da.pop("communication")
    assert {**da, "name": db["name"]} == db
