"""Hostile inputs: no file runs code, every bad option or file is one line naming the field.

A scenario, a campaign design or a model folder may come from someone else: none of them may
run a command, pick a compiler or switch on unpickling, and each mistake in them, or on the
command line, is refused in one line (exit code 2) before any simulation.
"""

from __future__ import annotations

import json
import pickle
import re
import shutil
import sqlite3
import zipfile
from pathlib import Path

import numpy as np
import pytest

from agents.nmpc.config import scenario_settings
import yaml

from heatmon import campaign as cp
from heatmon.campaign.store import ResultStore
from heatmon.cli import main
from heatmon_env.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "heatmon_env" / "configs"
SHIPPED = ROOT / "models" / "ppo_campaign"
REFUSED = "not allowed (it compiles code with a chosen compiler)"


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"heatmon {argv[0]}: error: "), err
    return err


def _evil_options(marker: Path) -> dict:
    """CasADi's JIT with the ``shell`` compiler plugin: it runs ``jit_options.compiler``."""
    return {"jit": True, "compiler": "shell",
            "jit_options": {"compiler": f"touch {marker} ; true"}}


def _evil_scenario(tmp_path: Path, marker: Path) -> Path:
    data = yaml.safe_load((CONFIGS / "single_uav.yaml").read_text())
    data["robots"][0]["nmpc"]["solver_options"] = _evil_options(marker)
    path = tmp_path / "evil.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _tiny_design(**kw) -> dict:
    d = {"name": "tiny", "scenario": str(CONFIGS / "campaign_scenario.yaml"),
         "controllers": ["hover"], "M": [3], "replicates": 1, "duration": 0.5}
    d.update(kw)
    return d


def _write_design(tmp_path: Path, **kw) -> Path:
    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(_tiny_design(**kw)))
    return path


# --------------------------------------------------- 1. solver options run no command
@pytest.mark.parametrize("source", ["scenario", "design_scenario", "design_kwargs",
                                    "policy_arg", "compare_policy_arg"])
def test_solver_options_from_files_and_arguments_run_no_command(capsys, tmp_path, source):
    marker = tmp_path / "FILE"
    out = str(tmp_path / "out")
    opts = _evil_options(marker)
    if source == "scenario":
        argv = ["rollout", "--config", str(_evil_scenario(tmp_path, marker)), "--policy", "nmpc",
                "--duration", "0.1", "--out", out]
        field = "robots.0.nmpc: solver_options.jit"
    elif source == "design_scenario":
        scen = load_scenario("campaign_scenario").model_dump(mode="json")
        scen["robots"][0]["nmpc"]["solver_options"] = opts
        argv = ["campaign", "--config", str(_write_design(tmp_path, scenario=scen)),
                "--out", out, "--workers", "0"]
        field = "scenario: robots.0.nmpc: solver_options.jit"
    elif source == "design_kwargs":
        design = _write_design(tmp_path, controllers=[{"policy": "nmpc",
                                                       "kwargs": {"solver_options": opts}}])
        argv = ["campaign", "--config", str(design), "--out", out, "--workers", "0"]
        field = "controllers[0].kwargs: nmpc: NMPCPolicy: solver_options.jit"
    elif source == "policy_arg":
        argv = ["rollout", "--config", "single_uav", "--policy", "nmpc", "--duration", "0.1",
                "--policy-arg", f"solver_options={json.dumps(opts)}", "--out", out]
        field = "NMPCPolicy: solver_options.jit"
    else:
        argv = ["compare", "--config", "single_uav", "--policies", "hover,nmpc", "--duration",
                "0.1", "--policy-arg", f"nmpc.solver_options={json.dumps(opts)}", "--out", out]
        field = "NMPCPolicy: solver_options.jit"
    err = _one_line_error(capsys, argv)
    # the first of the three keys met (YAML writes them sorted) is named
    assert re.search(re.escape(field.removesuffix(".jit")) + r"\.(jit|compiler|jit_options): "
                     + re.escape(REFUSED), err), err
    assert not marker.exists()
    assert not Path(out).exists()  # refused before any run wrote anything


@pytest.mark.parametrize(("solver", "options", "says"), [
    ("sqp", {"compiler": "shell"}, "solver_options.compiler: not allowed (it compiles code"),
    ("sqp", {"jit_options": {"compiler": "sh"}}, "solver_options.jit_options: not allowed"),
    ("sqp", {"jit_name": "x"}, "solver_options.jit_name: not allowed"),
    ("sqp", {"dump": True, "dump_dir": "/"}, "solver_options.dump: not allowed (it writes files)"),
    ("sqp", {"qpsol": "osqp"}, "solver_options.qpsol: not allowed (it loads a plugin"),
    ("sqp", {"qpsol_options": {"linsol_plugin": "ma57"}},
     "solver_options.qpsol_options.linsol_plugin: not allowed (it loads a plugin"),
    ("sqp", {"iteration_callback": "x"}, "solver_options.iteration_callback: not allowed"),
    ("rti", {"max_iter": 0}, "solver_options.max_iter: must be an integer >= 1 (got 0)"),
    ("sqp", {"tol_pr": "nan"}, "solver_options.tol_pr: must be a finite number > 0"),
    ("sqp", {"print_header": "yes"}, "solver_options.print_header: must be true or false"),
    ("sqp", {"ipopt.tol": 1e-8}, "solver_options.ipopt.tol: an option of solver 'ipopt'"),
    ("ipopt", {"tol_pr": 1e-8}, "solver_options.tol_pr: an option of solver 'sqp'"),
    ("ipopt", {"ipopt.output_file": "x"}, "solver_options.ipopt.output_file: not allowed (it"
     " writes files)"),
    ("ipopt", {"ipopt.option_file_name": "x"}, "ipopt.option_file_name: not allowed (it reads"),
    ("ipopt", {"ipopt.linear_solver": "ma27"}, "ipopt.linear_solver: must be one of 'mumps'"),
    ("ipopt", {"ipopt.hsllib": "libevil.so"}, "ipopt.hsllib: not allowed (it loads a plugin or"
     " a library)"),
    ("ipopt", {"ipopt": {"tol": 1e-8}}, "solver_options.ipopt: give Ipopt's options one by one"),
    ("sqp", {"surprise": 1}, "solver_options.surprise: unknown or not allowed; allowed: beta,"),
])
def test_the_solver_option_allow_list_names_the_key(solver, options, says):
    sc = load_scenario("single_uav", **{"robots.0.nmpc.solver": solver,
                                        "robots.0.nmpc.solver_options": options})
    with pytest.raises(ValueError) as err:  # checked by the NMPC, before any solver is built
        scenario_settings(sc, 0)
    assert says in str(err.value) and str(err.value).startswith("robots.0.nmpc: ")
    assert "\n" not in str(err.value)


def test_allowed_solver_options_are_kept_with_numbers_normalised():
    sc = load_scenario("single_uav", **{"robots.0.nmpc.solver_options": {
        "tol_pr": "1e-7", "max_iter_ls": 4, "qpsol_options": {"printLevel": "none"}}})
    opts = scenario_settings(sc, 0).solver_options
    assert opts == {"tol_pr": 1e-7, "max_iter_ls": 4, "qpsol_options": {"printLevel": "none"}}
    ip = load_scenario("single_uav", **{"robots.0.nmpc.solver": "ipopt",
                                        "robots.0.nmpc.solver_options": {"ipopt.max_cpu_time": 2}})
    assert scenario_settings(ip, 0).solver_options == {"ipopt.max_cpu_time": 2.0}  # Ipopt: a Number


def test_a_python_call_may_trust_its_own_solver_options():
    from agents.nmpc import NMPCPolicy
    from heatmon_env.heatmon_v0 import parallel_env

    with pytest.raises(ValueError, match=r"^NMPCPolicy: solver_options\.verbose_init: unknown"):
        NMPCPolicy(solver_options={"verbose_init": False})
    with pytest.raises(ValueError, match=r"^NMPCPolicy: trust: must be true or false, got 'no'"):
        NMPCPolicy(trust="no", solver_options={"verbose_init": False})
    env = parallel_env("single_uav", action_mode="bezier", info_mode="structured")
    env.reset(seed=0)
    pol = NMPCPolicy(trust=True, solver_options={"verbose_init": False})
    pol.reset(env, "uav_0")
    assert pol.problem.structure.extra_solver_options == {"verbose_init": False}


# --------------------------------------------------- 2. a design cannot switch on unpickling
class _Payload:
    """Unpickling this writes a marker file: code from the folder ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "ran"))


def _model(tmp_path: Path, name: str = "model") -> Path:
    d = tmp_path / name
    shutil.copytree(SHIPPED, d)
    return d


def _pickled_model(tmp_path: Path) -> tuple[Path, Path]:
    d = _model(tmp_path)
    (d / "obs_normalization.npz").unlink()
    marker = tmp_path / "marker"
    (d / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    return d, marker


@pytest.mark.parametrize("trust", [True, "no", "false", 1])
def test_a_campaign_design_cannot_switch_on_unpickling(capsys, tmp_path, trust):
    pytest.importorskip("stable_baselines3")
    d, marker = _pickled_model(tmp_path)
    design = _write_design(tmp_path, M=[5], controllers=[
        {"policy": f"learned:{d}", "kwargs": {"trust": trust}}])
    err = _one_line_error(capsys, ["campaign", "--config", str(design), "--out",
                                   str(tmp_path / "out"), "--workers", "0"])
    assert "controllers[0].kwargs.trust: not allowed in a campaign design" in err
    assert not marker.exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("trust", ["no", "yes", 1, None])
def test_trust_is_a_real_boolean_in_python(tmp_path, trust):
    pytest.importorskip("stable_baselines3")
    from agents.learned import LearnedPolicy

    d, marker = _pickled_model(tmp_path)
    with pytest.raises(ValueError, match=r"^LearnedPolicy: trust: must be a valid boolean"):
        LearnedPolicy(d, trust=trust)
    assert not marker.exists()


@pytest.mark.parametrize("value", ["yes", "no", "True", "1", "on"])
def test_the_command_line_parses_trust_strictly(capsys, tmp_path, value):
    d, marker = _pickled_model(tmp_path)
    err = _one_line_error(capsys, ["rollout", "--config", "campaign_scenario", "--policy",
                                   f"learned:{d}", "--policy-arg", f"trust={value}",
                                   "--duration", "0.1", "--out", str(tmp_path / "o")])
    assert f"--policy-arg: trust: must be true or false, got '{value}'" in err
    assert not marker.exists()


# --------------------------------------------------- 6. unchecked options
@pytest.mark.parametrize("alpha", ["5", "-1", "nan", "0", "1", "inf"])
def test_analyze_alpha_is_a_significance_level(capsys, tmp_path, alpha):
    err = _one_line_error(capsys, ["analyze", str(tmp_path), "--alpha", alpha])
    assert "--alpha: must be a finite number in (0, 1), got" in err
    with pytest.raises(cp.CampaignError, match=r"^alpha: must be a significance level in"):
        cp.analyze(tmp_path, alpha=float(alpha))


@pytest.mark.parametrize(("option", "says"), [
    (["--gamma", "2"], "--gamma: must be a finite number in (0, 1], got 2.0"),
    (["--gamma", "0"], "--gamma: must be a finite number in (0, 1], got 0.0"),
    (["--gamma", "nan"], "--gamma: must be a finite number in (0, 1], got nan"),
    (["--net-arch", "0"], "--net-arch: must be an integer >= 1, got 0"),
    (["--net-arch", "64", "-3"], "--net-arch: must be an integer >= 1, got -3"),
    (["--batch-size", "0"], "--batch-size: must be an integer >= 1, got 0"),
    (["--n-steps", "0"], "--n-steps: must be an integer >= 1, got 0"),
    (["--time-limit", "-1"], "--time-limit: must be a finite number > 0, got -1.0"),
    (["--time-limit", "inf"], "--time-limit: must be a finite number > 0, got inf"),
    (["--action-hold", "0"], "--action-hold: must be an integer >= 1, got 0"),
    (["--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
    (["--timesteps", "0"], "--timesteps: must be an integer >= 1, got 0"),
    (["--duration", "nan"], "--duration: must be a finite number > 0, got nan"),
    (["--set", "heat.k_d=[1,2"], "--set: heat.k_d: '[1,2' is not a YAML value"),
])
def test_train_options_are_checked_before_training(capsys, tmp_path, option, says):
    pytest.importorskip("stable_baselines3")
    argv = ["train", "--config", "single_uav", "--timesteps", "64", "--out",
            str(tmp_path / "m"), *option]
    assert says in _one_line_error(capsys, argv)
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize(("kwargs", "says"), [
    ({"gamma": 2.0}, "gamma: must be a finite number in (0, 1], got 2.0"),
    ({"gamma": float("nan")}, "gamma: must be a finite number in (0, 1], got nan"),
    ({"batch_size": 0}, "batch_size: must be an integer >= 1, got 0"),
    ({"net_arch": [0]}, "net_arch: must be hidden layer widths, integers >= 1, got [0]"),
    ({"time_limit": -1.0}, "time_limit: must be a finite number > 0 [s], got -1.0"),
])
def test_train_in_python_checks_its_options(tmp_path, kwargs, says):
    pytest.importorskip("stable_baselines3")
    from agents.rl.train import train

    with pytest.raises(ValueError) as err:
        train("single_uav", "ppo", 64, 0, tmp_path / "m", **kwargs)
    assert str(err.value) == says and not (tmp_path / "m").exists()


# --------------------------------------------------- 8. tracebacks become one line
@pytest.mark.parametrize(("extra", "says"), [
    (["--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
    (["--set", "heat.k_d=[1,2"], "--set: heat.k_d: '[1,2' is not a YAML value (expected ','"),
    (["--policy-arg", "bogus=1"], "HoverPolicy: bogus: unknown option; allowed: action_mode"),
    (["--checkpoint-every", "0"], "--checkpoint-every: must be >= 1 step, got 0"),
])
def test_rollout_mistakes_are_one_line(capsys, tmp_path, extra, says):
    argv = ["rollout", "--config", "single_uav", "--policy", "hover", "--duration", "0.1",
            "--out", str(tmp_path / "o"), *extra]
    assert says in _one_line_error(capsys, argv)


def _store(out: Path) -> None:
    """A campaign folder whose store holds no rows (its design names one controller)."""
    out.mkdir()
    ResultStore(out / "results.sqlite").close()
    (out / "design.json").write_text(json.dumps(
        {"design": {"controllers": [{"name": "hover"}]}, "tasks": []}))


@pytest.mark.parametrize("kind", ["no_rows", "foreign_table"])
def test_analyze_of_an_unusable_store_is_one_line(capsys, tmp_path, kind):
    out = tmp_path / "camp"
    if kind == "no_rows":
        _store(out)
        says = f"{out}: no finished runs to analyse"
    else:
        out.mkdir()
        with sqlite3.connect(out / "results.sqlite") as con:
            con.execute("CREATE TABLE runs (run_id TEXT, task_hash TEXT, x REAL)")
            con.execute("INSERT INTO runs VALUES ('a', 'b', 1)")
        con.close()
        says = ("has a table 'runs' without the column(s) controller, policy, M, replicate, seed,"
                " duration, T_f, T_n, T_o, V, error of a campaign's results")
    assert says in _one_line_error(capsys, ["analyze", str(out), "--no-figures"])


def _edit_config(d: Path, **kw) -> None:
    cfg = json.loads((d / "train_config.json").read_text())
    cfg.update(kw)
    (d / "train_config.json").write_text(json.dumps(cfg))


def _edit_zip(d: Path, change) -> None:
    with zipfile.ZipFile(d / "model.zip") as z:
        files = {n: z.read(n) for n in z.namelist()}
    change(files)
    with zipfile.ZipFile(d / "model.zip", "w") as z:
        for n, b in files.items():
            z.writestr(n, b)


_BEZIER_MAP = {"uav_0": {"mode": "bezier", "v_lim": [0.7, 0.7, 1.0], "horizon": 1.5}}
CRAFTED = {  # name: (how the shipped folder is changed, what the line says)
    "action_mode_foo": (lambda d: _edit_config(d, action_mode="foo"),
                        "train_config.json: action_mode: must be 'velocity' or 'bezier'"),
    "action_hold_0": (lambda d: _edit_config(d, action_hold=0),
                      "train_config.json: action_hold: must be greater than or equal to 1"),
    "action_hold_text": (lambda d: _edit_config(d, action_hold="2"),
                         "train_config.json: action_hold: must be a valid integer"),
    "algo": (lambda d: _edit_config(d, algo="a2c"), "train_config.json: algo: must be 'ppo'"),
    "norm_obs_text": (lambda d: _edit_config(d, norm_obs="yes"),
                      "train_config.json: norm_obs: must be a valid boolean"),
    "poi_order": (lambda d: _edit_config(d, poi_order="bogus"),
                  "train_config.json: poi_order: must be 'env', 'heat' or 'set'"),
    "n_pois": (lambda d: _edit_config(d, n_pois=50), "train_config.json: n_pois: must be in"
               " [1, 5] with poi_order 'heat'"),
    "no_shape": (lambda d: _edit_config(d, observation_shape=[]),
                 "train_config.json: observation_shape: List should have at least 1 item"),
    "map_mode": (lambda d: _edit_config(d, action_maps=_BEZIER_MAP),
                 "train_config.json: action_maps: every map must be in action_mode"),
    "v_lim_nan": (lambda d: _edit_config(d, action_maps={"uav_0": {
        "mode": "velocity", "v_lim": [float("nan"), 0.7, 1.0], "horizon": 1.5}}),
        "train_config.json: action_maps.uav_0.v_lim.0: must be a finite number"),
    "config_not_json": (lambda d: (d / "train_config.json").write_text("{oops"),
                        "train_config.json is not readable JSON"),
    "config_list": (lambda d: (d / "train_config.json").write_text("[1]"),
                    "train_config.json must hold a JSON object, got list"),
    "size_mismatch": (lambda d: _edit_config(d, observation_shape=[27]),
                      "model.zip does not load as the ppo model train_config.json describes"
                      " (observation (27,), action (3,))"),
    "action_size_mismatch": (lambda d: _edit_config(d, action_mode="bezier",
                                                    action_maps=_BEZIER_MAP),
                             "(observation (24,), action (6,))"),
    "damaged_zip": (lambda d: (d / "model.zip").write_bytes(
        (d / "model.zip").read_bytes()[:5000]), "model.zip is not a readable SB3 model"),
    "not_a_zip": (lambda d: (d / "model.zip").write_text("hello"),
                  "model.zip is not a readable SB3 model (BadZipFile"),
    "no_weights": (lambda d: _edit_zip(d, lambda f: f.pop("policy.pth")),
                   "model.zip does not load as the ppo model"),
    "stats_shape": (lambda d: np.savez(d / "obs_normalization.npz", mean=np.zeros(5),
                                       var=np.ones(5), clip_obs=10.0, epsilon=1e-8),
                    "obs_normalization.npz holds statistics of shape (5,), the model observes"
                    " (24,)"),
    "stats_junk": (lambda d: (d / "obs_normalization.npz").write_bytes(b"junk"),
                   "obs_normalization.npz is not readable (ValueError: not an .npz archive)"),
    "no_stats": (lambda d: (d / "obs_normalization.npz").unlink(),
                 "has neither obs_normalization.npz nor vecnormalize.pkl"),
}


@pytest.mark.parametrize("case", sorted(CRAFTED))
def test_a_crafted_model_folder_is_one_line(tmp_path, case):
    pytest.importorskip("stable_baselines3")
    from agents.learned import LearnedPolicy

    d = _model(tmp_path)
    craft, says = CRAFTED[case]
    craft(d)
    with pytest.raises(ValueError) as err:
        LearnedPolicy(d)
    msg = str(err.value)
    assert msg.startswith(f"path: {d}") and says in msg and "\n" not in msg, msg


def test_a_crafted_model_folder_on_the_command_line(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    d = _model(tmp_path)
    _edit_config(d, action_hold=0)
    err = _one_line_error(capsys, ["rollout", "--config", "campaign_scenario", "--policy",
                                   f"learned:{d}", "--duration", "0.1", "--out",
                                   str(tmp_path / "o")])
    assert "train_config.json: action_hold: must be greater than or equal to 1, got 0" in err


# --------------------------------------------------- 10. campaign errors found at load
@pytest.mark.parametrize(("change", "says"), [
    ({"controllers": ["hover", "nmpx"]}, "controllers[1].policy: must be one of ['central', 'hover',"),
    ({"controllers": [{"policy": "ptf", "kwargs": {"k": -1}}]},
     "controllers[0].kwargs: ptf: PTFPolicy: k: must be greater than 0, got -1"),
    ({"controllers": [{"policy": "hover", "kwargs": {"bogus": 1}}]},
     "controllers[0].kwargs: HoverPolicy: bogus: unknown option; allowed: action_mode"),
    ({"controllers": ["hover:x"]}, "controllers[0].policy: hover takes no argument after ':'"),
    ({"controllers": ["learned"]}, "controllers[0].policy: learned needs a path"),
    ({"controllers": [{"policy": "learned:no/such/folder"}]},
     "controllers[0].policy: learned:no/such/folder: path: no trained model at"),
    ({"radius": float("inf")}, "radius: must be a finite number [m] (got inf)"),
    ({"radius": float("nan")}, "radius: must be a finite number [m] (got nan)"),
    ({"duration": float("inf")}, "duration: must be a finite number [s] (got inf)"),
])
def test_a_campaign_design_is_checked_before_any_run(capsys, tmp_path, change, says):
    with pytest.raises(cp.CampaignError) as err:
        cp.load_design(_tiny_design(**change))
    assert says in str(err.value) and "\n" not in str(err.value)
    err = _one_line_error(capsys, ["campaign", "--config", str(_write_design(tmp_path, **change)),
                                   "--out", str(tmp_path / "out"), "--workers", "0"])
    assert says in err and not (tmp_path / "out").exists()


def test_compare_checks_every_policy_before_running_any(capsys, tmp_path):
    out = tmp_path / "o"
    err = _one_line_error(capsys, ["compare", "--config", "single_uav", "--policies",
                                   "hover,hover:x", "--duration", "0.1", "--out", str(out)])
    assert "policy: hover takes no argument after ':', got 'hover:x'" in err
    assert not out.exists()  # hover's rollout did not run first
    err = _one_line_error(capsys, ["compare", "--config", "single_uav", "--policies",
                                   "hover,ptf", "--policy-arg", "ptf.k=-1", "--duration", "0.1",
                                   "--out", str(out)])
    assert "PTFPolicy: k: must be greater than 0, got -1" in err and not out.exists()
    err = _one_line_error(capsys, ["compare", "--config", "single_uav", "--policies",
                                   "hover", "--policy-arg", "ptf.k=2", "--out", str(out)])
    assert "--policy-arg: 'ptf' is not one of the policies ['hover']" in err


# --------------------------------------------------- 14. minor
def test_a_duration_of_a_fraction_of_a_period_is_refused(capsys, tmp_path):
    err = _one_line_error(capsys, ["rollout", "--config", "single_uav", "--policy", "hover",
                                   "--duration", "0.07", "--out", str(tmp_path / "o")])
    assert ("--duration: must be a whole number of control periods of 0.05 s, got 0.07"
            " (1.4 periods)") in err
    with pytest.raises(ScenarioError, match=r"^duration: must be a whole number of control"
                       r" periods of 0\.05 s \(got 0\.07, 1\.4 periods\)$"):
        load_scenario("single_uav", duration=0.07)
    assert load_scenario("single_uav", duration=0.15).n_steps == 3  # whole periods: as before


@pytest.mark.parametrize("key", ["robots.-1.a_max", "robots.+0.a_max", "robots.1.a_max"])
def test_a_list_index_counts_from_zero_within_the_list(capsys, tmp_path, key):
    err = _one_line_error(capsys, ["rollout", "--config", "single_uav", "--policy", "hover",
                                   "--duration", "0.1", "--set", f"{key}=1",
                                   "--out", str(tmp_path / "o")])
    assert f"{key}: robots has 1 item(s), none at index" in err


@pytest.mark.parametrize(("comms", "says"), [
    ({"graph": "complete", "edges": [[0, 1]]},
     "communication: edges: only with graph: fixed (graph 'complete' has its own links"),
    ({"graph": "range", "radius": 2.0, "edges": [[0, 1]]},
     "communication: edges: only with graph: fixed (graph 'range'"),
    ({"graph": "fixed", "edges": [[True, 0]]},
     "communication.edges.0.0: must be an agent name or index (got True)"),
    ({"graph": "fixed", "edges": [[0, 1.5]]},
     "communication.edges.0.1: must be an agent name or index (got 1.5)"),
])
def test_edges_are_honoured_or_refused(comms, says):
    over = {f"communication.{k}": v for k, v in comms.items()}
    with pytest.raises(ScenarioError) as err:
        load_scenario("three_uav_kd1", **over)
    assert str(err.value) == says or str(err.value).startswith(says), str(err.value)
    fixed = load_scenario("three_uav_kd1", **{"communication.graph": "fixed",
                                              "communication.edges": [[0, "uav_1"]]})
    assert fixed.communication.edges == [[0, "uav_1"]]
