"""The Sec. VII campaign: paired design, executors, resumable SQLite store, statistics."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import campaign_hooks as hooks
import numpy as np
import pandas as pd
import pytest

from agents.base import SolverStats
from heatmon import campaign as cp
from heatmon.campaign.values import _solver_stats

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "heatmon_env" / "configs"  # the packaged configs
HOOKS = ["campaign_hooks"]  # the test simulators, trusted as --allow-hook campaign_hooks


# ----------------------------------------------------------------- a tiny campaign
# ptf and hover on the real rollout (a few simulated seconds each)
def tiny_design(**kw) -> dict:
    d = {
        "name": "tiny",
        "scenario": str(CONFIGS / "campaign_scenario.yaml"),
        "controllers": ["ptf", {"name": "hover", "policy": "hover"}],
        "M": [3, 5],
        "replicates": 2,
        "duration": 2.0,
        "base_seed": 11,
    }
    d.update(kw)
    return d


METRIC_COLS = ["run_id", "controller", "M", "replicate", "seed", *cp.METRICS]


def rows(out) -> pd.DataFrame:
    with sqlite3.connect(out / "results.sqlite") as con:
        return pd.read_sql_query("SELECT * FROM runs ORDER BY run_id", con)


# ----------------------------------------------------------------- design
def test_design_paired_seeds_and_tasks():
    design = cp.load_design(tiny_design(replicates=3, M=[5, 7, 9]))
    tasks = cp.build_tasks(design)
    assert len(tasks) == design.n_runs == 2 * 3 * 3
    assert all(isinstance(t, cp.CampaignTask) for t in tasks)
    assert len({t.run_id for t in tasks}) == len(tasks)
    by_cell = {}
    for t in tasks:
        by_cell.setdefault((t.M, t.replicate), set()).add(t.seed)
        assert t.scenario["pois"]["random"]["count"] == t.M
        assert t.scenario["duration"] == 2.0
    assert all(len(s) == 1 for s in by_cell.values())  # paired: one seed for all controllers
    seeds = [next(iter(s)) for s in by_cell.values()]
    assert len(set(seeds)) == len(seeds)  # distinct scenarios across cells
    assert cp.paired_seed(11, 5, 0) == tasks[0].seed
    # same seed -> same POIs through the env's generator, for every controller
    from heatmon_env import parallel_env

    t5 = [t for t in tasks if t.M == 5 and t.replicate == 1]
    pois = []
    for t in t5:
        env = parallel_env(t.scenario)
        env.reset(seed=t.seed)
        pois.append(env.world.poi_xy.copy())
    np.testing.assert_array_equal(pois[0], pois[1])
    assert pois[0].shape == (5, 2) and np.all((pois[0] >= 1) & (pois[0] <= 5))


def test_task_hash_covers_what_determines_the_result():
    base = {t.run_id: t for t in cp.build_tasks(cp.load_design(tiny_design()))}
    for change in ({"duration": 3.0}, {"base_seed": 12}, {"radius": 0.3},
                   {"controllers": [{"policy": "ptf", "kwargs": {"k": 2.0}}, "hover"]}):
        other = {t.run_id: t for t in cp.build_tasks(cp.load_design(tiny_design(**change)))}
        assert all(other[r].task_hash != base[r].task_hash
                   for r in other if r.startswith("ptf")), change
    again = cp.build_tasks(cp.load_design(tiny_design()), "out", keep_trajectories=True)
    assert [t.task_hash for t in again] == [base[t.run_id].task_hash for t in again]
    assert again[0].trajectory_path == str(Path("out", "trajectories", "ptf-M3-r000.npz"))
    assert cp.CampaignTask.from_dict(again[0].as_dict()) == again[0]


@pytest.mark.parametrize("change, message", [
    ({"replicates": 0}, "replicates: must be >= 1 (got 0)"),
    ({"replicates": True}, "replicates: must be an integer (got True)"),
    ({"M": [5, 5]}, "M: must be distinct integers >= 1, got [5, 5]"),
    ({"M": [3, 0]}, "M[1]: must be >= 1 (got 0)"),
    ({"duration": -1.0}, "duration: must be > 0.0 [s] (got -1.0)"),
    ({"radius": 0}, "radius: must be > 0.0 [m] (got 0)"),
    ({"base_seed": -1}, "base_seed: must be >= 0 (got -1)"),
    ({"controllers": []}, "controllers: must not be empty"),
    ({"controllers": ["ptf", "ptf"]}, "controllers: level names must be unique"),
    ({"controllers": [{"policy": "ptf", "gain": 2}]},
     "controllers[0].gain: unknown key; allowed: kwargs, kwargs_file, name, policy"),
    ({"simulate": "rollout.simulate"}, "simulate: must be 'module:function'"),
    ({"colour": "red"}, "colour: unknown key; allowed: M, base_seed"),
    ({"scenario": "no_such_scenario.yaml"}, "scenario: file not found: no_such_scenario.yaml"),
])
def test_design_errors_name_the_field_and_range(change, message):
    with pytest.raises(cp.CampaignError) as err:
        cp.load_design(tiny_design(**change))
    text = str(err.value)
    assert text.startswith(message) and "\n" not in text


def test_design_errors_in_files(tmp_path):
    with pytest.raises(cp.CampaignError, match=r"controllers\[0\].kwargs_file: file not found"):
        cp.load_design(tiny_design(controllers=[{"policy": "ptf",
                                                 "kwargs_file": str(tmp_path / "no.yaml")}]))
    fixed = dict(tiny_design(), scenario={"area": {"lx": 6, "ly": 6}, "robots": [
        {"kind": "uav", "start": [3, 3, 1]}], "pois": {"positions": [[1, 1]]}})
    with pytest.raises(cp.CampaignError, match=r"^scenario.pois: the campaign needs random"):
        cp.load_design(fixed)
    with pytest.raises(cp.CampaignError, match=r"^config: file not found"):
        cp.load_design(tmp_path / "none.yaml")


def test_shipped_design_resolves_from_any_working_directory(tmp_path, monkeypatch):
    ref = cp.load_design(CONFIGS / "campaign.yaml")
    assert ref.M == [5, 7, 9] and ref.replicates == 30 and ref.duration == 150.0
    assert [c.name for c in ref.controllers] == ["nmpc", "ptf"] and ref.radius == 0.4
    import yaml

    tuned = yaml.safe_load((Path(cp.__file__).parents[2] / "heatmon_env" / "configs"
                            / "ptf_tuned.yaml").read_text())
    assert ref.controllers[1].kwargs == tuned["kwargs"]  # from ptf_tuned.yaml
    assert "v_max" not in tuned["kwargs"]  # the gains are tuned, not the cap
    # relative paths of the design file (scenario, kwargs_file) are read next to it
    copy = tmp_path / "mine" / "campaign.yaml"
    copy.parent.mkdir()
    for name in ("campaign.yaml", "campaign_scenario.yaml", "ptf_tuned.yaml"):
        (copy.parent / name).write_text((CONFIGS / name).read_text())
    monkeypatch.chdir(tmp_path)
    for spec in ("campaign", "mine/campaign.yaml", copy):
        assert cp.load_design(spec).fingerprint() == ref.fingerprint(), spec
    assert cp.load_design("campaign").source == "campaign"  # as given, no machine path
    with pytest.raises(cp.CampaignError, match=r"^config: no packaged config named 'campain'"
                                               r"; available: .*campaign"):
        cp.load_design("campain")
    (copy.parent / "dup.yaml").write_text("replicates: 2\nreplicates: 3\n")
    with pytest.raises(cp.CampaignError, match=r"^config: .*duplicate key 'replicates'"):
        cp.load_design("mine/dup.yaml")


# ----------------------------------------------------------------- executors and store
@pytest.mark.slow
def test_local_processes_and_dask_give_identical_rows(tmp_path):
    from distributed import LocalCluster

    design = cp.load_design(tiny_design())
    s1 = cp.run_campaign(design, tmp_path / "local", workers=2, progress=False,
                         analyze_at_end=False)
    assert s1["complete"] and s1["done"] == 8
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        s2 = cp.run_campaign(design, tmp_path / "dask", scheduler=cluster.scheduler_address,
                             progress=False, analyze_at_end=False)
    assert s2["complete"] and s2["done"] == 8
    a, b = rows(tmp_path / "local"), rows(tmp_path / "dask")
    pd.testing.assert_frame_equal(a[METRIC_COLS], b[METRIC_COLS])
    assert a["error"].isna().all() and np.isfinite(a[list(cp.METRICS)].to_numpy()).all()
    assert (a["qp_failures"] == 0).all() and (a["safety_interventions"] >= 0).all()
    assert (a["wall_time"] > 0).all() and (a.loc[a["controller"] == "hover", "V"] < 1e-6).all()
    assert (a.loc[a["controller"] == "ptf", "V"] > 0.01).all()


@pytest.mark.slow
def test_resume_after_a_failed_run(tmp_path, monkeypatch):
    out = tmp_path / "c"
    design = cp.load_design(tiny_design(simulate="campaign_hooks:fail_once"),
                            allowed_hooks=HOOKS)
    monkeypatch.setenv(hooks.FAULT_VAR, hooks.fault_spec("ptf", 5, cp.paired_seed(11, 5, 1),
                                                         tmp_path / "marker"))
    s1 = cp.run_campaign(design, out, workers=0, progress=False, analyze_at_end=False,
                         allowed_hooks=HOOKS)
    assert s1["done"] == 8 and s1["errors"] == 1 and not s1["complete"]
    first = rows(out)
    bad = first.set_index("run_id").loc["ptf-M5-r001"]
    assert "injected failure" in bad["error"]
    s2 = cp.run_campaign(design, out, workers=0, progress=False, analyze_at_end=False,
                         allowed_hooks=HOOKS)
    assert s2["skipped"] == 7 and s2["done"] == 1 and s2["complete"]
    second = rows(out)
    assert len(second) == 8 and second["run_id"].is_unique and second["error"].isna().all()
    keep = first["run_id"] != "ptf-M5-r001"
    # finished rows were not recomputed (same finish stamp and pid)
    pd.testing.assert_frame_equal(first[keep][["run_id", "finished_at", "pid", "T_f"]],
                                  second[keep][["run_id", "finished_at", "pid", "T_f"]])
    s3 = cp.run_campaign(design, out, workers=0, progress=False, analyze_at_end=False,
                         allowed_hooks=HOOKS)
    assert s3["done"] == 0 and s3["skipped"] == 8


@pytest.mark.slow
def test_resume_after_a_killed_worker(tmp_path, monkeypatch):
    out = tmp_path / "k"
    design = cp.load_design(tiny_design(simulate="campaign_hooks:kill_once"),
                            allowed_hooks=HOOKS)
    monkeypatch.setenv(hooks.FAULT_VAR, hooks.fault_spec("hover", 3, cp.paired_seed(11, 3, 1),
                                                         tmp_path / "marker"))
    s1 = cp.run_campaign(design, out, workers=2, progress=False, allowed_hooks=HOOKS)
    assert s1["lost"] >= 1 and not s1["complete"]
    n1 = len(rows(out))
    assert n1 == s1["done"] < 8
    s2 = cp.run_campaign(design, out, workers=2, progress=False, analyze_at_end=False,
                         allowed_hooks=HOOKS)
    assert s2["complete"] and s2["skipped"] == n1 and s2["done"] == 8 - n1
    r = rows(out)
    assert len(r) == 8 and r["run_id"].is_unique and r["error"].isna().all()
    assert (tmp_path / "marker").read_text() == f"hover:3:{cp.paired_seed(11, 3, 1)}"


def test_changed_design_is_refused(tmp_path):
    out = tmp_path / "c"
    design = cp.load_design(tiny_design(replicates=1, M=[3]))
    cp.run_campaign(design, out, workers=0, progress=False, analyze_at_end=False)
    before = rows(out)
    changed = cp.load_design(tiny_design(replicates=1, M=[3], duration=1.0))
    with pytest.raises(cp.CampaignError, match="different campaign design.*duration"):
        cp.run_campaign(changed, out, workers=0, progress=False)
    assert json.loads((out / "design.json").read_text())["design"]["duration"] == 2.0
    # --force adopts it; every task changed, so every run is redone in place
    s = cp.run_campaign(changed, out, workers=0, progress=False, analyze_at_end=False,
                        force=True)
    assert s["done"] == 2 and s["skipped"] == 0
    after = rows(out)
    assert len(after) == 2 and set(after["task_hash"]).isdisjoint(before["task_hash"])
    assert (after["duration"] == 1.0).all()


def main(argv: list[str]) -> int:
    """The ``heatmon`` command line."""
    from heatmon.cli import main as heatmon

    return heatmon(argv)


@pytest.mark.slow
def test_cli_campaign_and_analyze(tmp_path, capsys):
    import yaml

    cfg = tmp_path / "camp.yaml"
    cfg.write_text(yaml.safe_dump(tiny_design()))
    out = tmp_path / "o"
    code = main(["campaign", "--config", str(cfg), "--out", str(out), "--workers", "0",
                 "--no-progress", "--keep-trajectories"])
    assert code == 0
    assert len(list((out / "trajectories").glob("*.npz"))) == 8
    with np.load(out / "trajectories" / "ptf-M3-r000.npz") as z:
        assert z["p"].shape[1:] == (1, 3) and z["poi_xy"].shape == (3, 2)
    for f in ("report.md", "report.html", "fig10_boxplots.png", "fig11_interaction.png",
              "anova.csv", "simple_effects.csv", "ks.csv", "claims.csv"):
        assert (out / f).stat().st_size > 0
    assert "## Claims of the paper, side by side" in (out / "report.md").read_text()
    rows = cp.load_results(out)
    assert rows["A"].notna().all() and (rows["A"] >= 0).all()  # the smoothness column
    assert main(["campaign", "--config", str(cfg), "--out", str(out), "--workers", "0",
                 "--no-progress", "--replicates", "3"]) == 2
    assert "different campaign design" in capsys.readouterr().err
    assert main(["analyze", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    # no NMPC level in the tiny design: the claims line says there is no comparison
    assert "controller:M" in printed and "Claims: no NMPC / PTF comparison" in printed


# ----------------------------------------------------------------- statistics
def synthetic(rng, effect_ctrl=0.0, effect_m=0.0, interaction=0.0, n=30, sd=1.0):
    recs = []
    for ci, c in enumerate(["nmpc", "ptf"]):
        for mi, m in enumerate([5, 7, 9]):
            mu = effect_ctrl * ci + effect_m * mi + interaction * ci * mi
            for r in range(n):
                recs.append({"controller": c, "M": m, "replicate": r,
                             **{k: mu + sd * rng.standard_normal() for k in cp.METRICS}})
    return pd.DataFrame(recs)


def test_anova_finds_a_planted_effect():
    rng = np.random.default_rng(0)
    df = synthetic(rng, effect_ctrl=0.8, interaction=0.6)
    tab = cp.two_way_anova(df, "V")
    assert list(tab.index) == ["controller", "M", "controller:M", "Residual"]
    assert tab.loc["controller", "p"] < 0.05 and tab.loc["controller:M", "p"] < 0.05
    assert tab.loc["Residual", "df"] == 180 - 6
    # against a hand computation of the interaction F in the balanced design
    g = df.groupby(["controller", "M"])["V"].mean().unstack()
    inter = g.sub(g.mean(axis=1), axis=0).sub(g.mean(axis=0), axis=1) + g.to_numpy().mean()
    ss_ab = 30 * float((inter.to_numpy() ** 2).sum())
    ss_e = float(((df["V"] - df.groupby(["controller", "M"])["V"].transform("mean")) ** 2).sum())
    assert tab.loc["controller:M", "F"] == pytest.approx((ss_ab / 2) / (ss_e / 174), rel=1e-9)


def test_anova_on_null_data_is_mostly_not_significant():
    effects = ["controller", "M", "controller:M"]
    hits = dict.fromkeys(effects, 0)
    for seed in range(20):
        tab = cp.two_way_anova(synthetic(np.random.default_rng(100 + seed)), "T_o")
        for e in effects:
            hits[e] += int(tab.loc[e, "p"] < 0.05)
    assert all(h < 4 for h in hits.values()), hits


def test_simple_main_effects_locate_the_effect_with_holm():
    rng = np.random.default_rng(3)
    df = synthetic(rng, sd=0.5)
    df.loc[(df["controller"] == "ptf") & (df["M"] == 9), "V"] += 1.5  # only at M = 9
    eff = cp.simple_main_effects(df, "V")
    ctrl = eff[eff["compare"] == "controller"].set_index("level")
    assert ctrl.loc[9, "significant"] and not ctrl.loc[5, "significant"]
    assert ctrl.loc[9, "test"] == "paired t" and ctrl.loc[9, "diff"] < 0
    within_ptf = eff[(eff["compare"] == "M") & (eff["level"] == "ptf")]
    assert len(within_ptf) == 3 and within_ptf["test"].eq("Welch t").all()
    assert (eff["p_holm"] >= eff["p"] - 1e-15).all() and eff["p_holm"].le(1).all()
    find = cp.paper_findings(df, eff)
    v9 = find[(find["M"] == 9) & find["claim"].str.startswith("V")].iloc[0]
    assert v9["holds"] and v9["nmpc"] < v9["ptf"]


def test_ks_per_cell():
    rng = np.random.default_rng(5)
    df = synthetic(rng)
    ks = cp.ks_per_cell(df)
    assert len(ks) == 6 * len(cp.METRICS) and ks["p"].between(0, 1).all()
    assert ks["normal"].mean() > 0.8
    df.loc[df["controller"] == "ptf", "V"] = rng.exponential(size=90) ** 3
    ks2 = cp.ks_per_cell(df, ["V"]).set_index(["controller", "M"])
    assert (ks2.loc["ptf", "p"] < 0.05).all()


# ----------------------------------------------------------------- typed rows, solver stats
def test_solver_stats_reads_wall_times_only():
    stats = {"uav_0": SolverStats(steps=3, solves=3, failures=1, solve_time=[1.0, 2.0, 6.0],
                                  solve_cpu_time=[10.0, 20.0, 30.0], iterations=[2, 2, 3],
                                  extra={"solver": "sqp", "cost_terms": [1.0, 2.0]}),
             "uav_1": SolverStats(steps=3)}
    got = _solver_stats(stats)
    assert got["solve_count"] == 3 and got["solver_failures"] == 1
    assert got["solve_time_mean"] == 3.0 and got["solve_time_median"] == 2.0
    assert got["solve_time_max"] == 6.0
    scalars = json.loads(got["stats_json"])
    assert scalars["uav_0.solves"] == 3 and scalars["uav_0.solver"] == "sqp"
    assert scalars["uav_1.solves"] == 0 and "uav_0.cost_terms" not in scalars
    assert scalars["uav_0.solve_cpu_time_mean"] == 20.0
    assert scalars["uav_0.iterations_mean"] == pytest.approx(7 / 3)
    assert "uav_1.iterations_mean" not in scalars
    none = _solver_stats({"uav_0": SolverStats(steps=3)})
    assert none["solve_count"] == 0 and none["solve_time_mean"] is None
    assert none["solver_failures"] is None


@pytest.mark.slow
def test_nmpc_row_counts_each_solve_once(tmp_path):
    hooks.RECORDED.clear()
    design = cp.load_design(tiny_design(controllers=["nmpc"], M=[3], replicates=1,
                                        duration=1.0, simulate="campaign_hooks:recording"),
                            allowed_hooks=HOOKS)
    s = cp.run_campaign(design, tmp_path / "n", workers=0, progress=False,
                        analyze_at_end=False, allowed_hooks=HOOKS)
    assert s["complete"] and s["done"] == 1
    with cp.ResultStore(tmp_path / "n" / "results.sqlite") as store:
        (row,) = store.rows()
    (st,) = hooks.RECORDED[0]["stats"].values()
    assert st.solves == len(st.solve_time) == 20 == len(st.solve_cpu_time)  # 1 s / 0.05 s
    assert row.solve_count == st.solves == row.stats["uav_0.solves"]
    assert row.solve_time_mean == pytest.approx(np.mean(st.solve_time), rel=1e-12)
    assert row.solve_time_max == pytest.approx(max(st.solve_time), rel=1e-12)
    mixed = np.mean(st.solve_time + st.solve_cpu_time)  # what the old reader averaged
    assert row.solve_time_mean != pytest.approx(mixed, rel=1e-9)
    assert row.solver_failures == st.failures == 0


def test_store_round_trips_a_typed_row(tmp_path):
    (task,) = cp.build_tasks(cp.load_design(tiny_design(controllers=["hover"], M=[3],
                                                        replicates=1)))
    row = cp.RunResult.for_task(task, T_f=1.5, V=0.25, solve_count=0,
                                stats_json='{"uav_0.solves": 0}', error=None)
    assert cp.COLUMNS["run_id"] == "TEXT PRIMARY KEY" and cp.COLUMNS["M"] == "INTEGER NOT NULL"
    assert cp.COLUMNS["V"] == "REAL" and list(cp.COLUMNS) == list(row.as_dict())
    with cp.ResultStore(tmp_path / "r.sqlite") as store:
        store.append(row)
        store.append(cp.RunResult.for_task(task, error="RuntimeError: x"))  # replaces
        store.append(row)
        assert store.count() == 1 and store.finished() == {task.run_id: task.task_hash}
        (back,) = store.rows()
    assert back == row and back.ok and back.stats == {"uav_0.solves": 0}
    failed = cp.run_one(dict(task.as_dict(), simulate="campaign_hooks:no_such_function"))
    assert not failed.ok and failed.error.startswith("AttributeError")
    assert failed.run_id == task.run_id and failed.V is None and failed.wall_time >= 0


def test_figures_leave_the_backend_and_pyplot_alone(tmp_path):
    # the caller's backend stays (the old code called matplotlib.use("Agg")), and no figure
    # is registered with pyplot (each figure has its own Agg canvas)
    code = (
        "import matplotlib, numpy as np, pandas as pd\n"
        "matplotlib.use('pdf')\n"
        "from heatmon.campaign import figures\n"
        "rng = np.random.default_rng(0)\n"
        "df = pd.DataFrame([{'controller': c, 'M': m, 'replicate': r, 'T_f': rng.normal(),"
        " 'T_n': rng.normal(), 'T_o': rng.normal(), 'V': rng.normal()}"
        " for c in ('nmpc', 'ptf') for m in (5, 7) for r in range(5)])\n"
        f"a = figures.fig_boxplots(df, {str(tmp_path / 'a.png')!r})\n"
        f"b = figures.fig_interaction(df, {str(tmp_path / 'b.png')!r})\n"
        "import matplotlib.pyplot as plt\n"
        "print(matplotlib.get_backend(), plt.get_fignums(),"
        " open(a, 'rb').read(4) == open(b, 'rb').read(4) == b'\\x89PNG')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["pdf", "[]", "True"]


def test_cli_default_config_resolves_from_another_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["campaign", "--replicates", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "replicates: must be >= 1 (got 0)" in err and "file not found" not in err
