"""The learned three-UAV team: the shipped model deploys on ``three_uav_kd1``, family
training takes scenarios of their own POIs beside the counts, and the price-of-
decentralisation study reads and reports the learned rows."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
TEAMS = (ROOT / "models" / "ppo_team3", ROOT / "models" / "ppo_team_set")  # MLP, set network
SCRIPTS = ROOT / "scripts"


@pytest.mark.parametrize("team", TEAMS, ids=lambda p: p.name)
def test_shipped_team_deploys_on_three_uav_kd1_each_uav_on_its_own_view(team):
    pytest.importorskip("stable_baselines3")
    from agents.learned import LearnedPolicy
    from heatmon_env import parallel_env

    cfg = json.loads((team / "train_config.json").read_text())
    assert cfg["set_layout"]["n_max"] == 3 and cfg["set_layout"]["m_max"] >= 5
    assert cfg["family_extra"] == ["three_uav_kd1", "three_uav_kd0"]
    env = parallel_env("three_uav_kd1", action_mode="velocity", duration=1.0)
    obs, infos = env.reset(seed=0)
    shared = LearnedPolicy(team)  # one load (a few seconds); one copy per UAV
    pols = {ag: copy.deepcopy(shared) for ag in env.possible_agents}
    for ag, pol in pols.items():
        pol.reset(env, ag)
    for _ in range(10):
        acts = {}
        for ag, pol in pols.items():
            assert pol.normalize(obs[ag]).shape == tuple(cfg["observation_shape"])
            acts[ag] = pol.act(obs[ag], infos[ag])
            space = env.action_space(ag)
            assert space.contains(np.asarray(acts[ag], dtype=space.dtype))
        obs, _, _, _, infos = env.step(acts)
    # one set of weights, three observations: the UAVs do not all fly the same way
    a = np.array([acts[ag] for ag in env.possible_agents])
    assert np.ptp(a, axis=0).max() > 1e-3
    env.close()


def test_family_training_takes_extra_scenarios_and_selects_on_them(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    monkeypatch.syspath_prepend(str(SCRIPTS))
    import rl_team

    from agents.rl.train import train

    out = tmp_path / "team"
    train(rl_team.team_map(), "ppo", 48, 0, out, policy="mlp", n_steps=4, batch_size=16,
          duration=0.5, action_hold=1, progress_bar=False, references=None,
          family={"counts": [5], "eval_counts": [5], "copies": 1, "eval_episodes": 1,
                  "eval_every": 10**6, "extra": ["three_uav_kd1"], "eval_duration": 0.5},
          net_arch=[8])
    meta = json.loads((out / "train_config.json").read_text())
    assert meta["family_extra"] == ["three_uav_kd1"]
    assert meta["set_layout"] == {"m_max": 5, "n_max": 3}  # kd1's five POIs
    assert set(meta["heat_eval"]["costs"]) == {"5", "three_uav_kd1"}
    assert meta["heat_eval"]["duration"] == 0.5
    extra = meta["train"]["family"]["extra"]  # written out: the file alone rebuilds it
    assert isinstance(extra[0], dict) and extra[0]["name"] == "three_uav_kd1"
    with pytest.raises(ValueError, match="family.eval_duration: must be a finite number"):
        train(rl_team.team_map(), "ppo", 48, 0, out, policy="mlp",
              family={"eval_duration": float("nan")})


def test_team_settings_swap_only_the_network(monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPTS))
    import rl_team

    from agents.rl.config import make_config
    from agents.rl.presets import PRESETS

    mlp = make_config(**rl_team.team_settings("team_mlp"))
    net = make_config(**rl_team.team_settings("team_set", policy="set", cpu_limit=1050))
    assert (mlp.policy, net.policy) == ("mlp", "set")
    assert net.family.cpu_limit == 1050.0 and mlp.family.cpu_limit == 1800.0
    assert (net.batch_size, net.family.n_epochs) == (512, 10)  # the team preset's rate
    assert net.family.extra == mlp.family.extra == ["three_uav_kd1", "three_uav_kd0"]
    assert PRESETS["team"]["policy"] == "mlp"  # the preset itself is not changed
    with pytest.raises(ValueError, match="policy: must be 'mlp' or 'set', got 'cnn'"):
        rl_team.team_settings("x", policy="cnn")


def _row(group, scenario, policy, cost, duration):
    return {"group": group, "scenario": scenario, "policy": policy, "horizon": None,
            "duration": duration, "heat_cost": cost, "T_f": 5.0, "T_n": 0.3, "T_o": 0.4,
            "V": 0.5, "failures": 0, "solve_cpu_median": None, "cpu_time": 1.0}


def test_central_study_reports_the_learned_rows(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPTS))
    import central_study

    learned = "learned:models/x"
    costs = {"nmpc": 600.0, "central": 650.0, "ptf": 500.0, learned: 400.0}
    rows = [_row("V-C", sc, p, c * (1 + k), 60.0) for k, sc in
            enumerate(("three_uav_kd1", "three_uav_kd0")) for p, c in costs.items()]
    rows += [_row("random", f"team_M{m}_r0", p, c * f, 20.0)
             for m, f in ((5, 1.0), (7, 2.0), (9, 3.0)) for p, c in costs.items()]
    rows.append(_row("random", "team_M9_r0", "learned:models/other", 1.0, 20.0))  # not asked
    out = tmp_path / "central.md"
    out.with_suffix(".runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    doc = tmp_path / "decentralised.md"
    doc.write_text("# Decentralised\n\nkept text\n")
    argv = ["--out", str(out), "--report-only", "--learned", "models/x", "--replicates", "1",
            "--vc-duration", "60", "--random-duration", "20"]
    for _ in range(2):  # the second call replaces the section, never duplicates it
        assert central_study.main(argv) == 0
    page = out.read_text()
    assert "| three_uav_kd1 | learned (`models/x`) | 400 |" in page
    # learned / NMPC on kd1: 400 / 600; the random mean: 800 against 1200 and 1000
    assert "| three_uav_kd1 | **400** | 600 | 650 | 500 | 0.67 | 0.80 | yes / yes |" in page
    assert "| random, all M (3, mean) | **800** | 1200 | 1300 | 1000 | 0.67" in page
    assert "3/3 / 3/3 |" in page
    assert ("below both the decentralised NMPC's and the PTF's on `three_uav_kd1` and on the"
            " mean of the random scenarios") in page
    text = doc.read_text()
    assert text.startswith("# Decentralised\n\nkept text\n")
    assert text.count(central_study.BEGIN) == 1 and text.count(central_study.END) == 1
    assert "--learned models/x" in text and "| three_uav_kd1 | **400** |" in text
    summary = json.loads(out.with_suffix(".json").read_text())["summary"]["learned"]
    assert summary["random"]["all"]["below"] == {"nmpc": 3, "central": 3, "ptf": 3}
