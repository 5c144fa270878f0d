"""The campaign keeps its promises: one campaign per folder, a store never started over,
hooks and file names inside their trust boundaries, one-line errors."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import campaign_hooks as hooks
import pytest
import yaml

from heatmon import campaign as cp
from heatmon.cli import main as heatmon

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "heatmon_env" / "configs" / "campaign_scenario.yaml")
HOOKS = ["campaign_hooks"]
# the heatmon command in a fresh interpreter (no console script needed)
HEATMON = [sys.executable, "-c",
           "import sys; from heatmon.cli import main; sys.exit(main(sys.argv[1:]))"]


def design(**kw) -> dict:
    d = {"name": "tiny", "scenario": SCENARIO, "controllers": ["hover"], "M": [3],
         "replicates": 2, "duration": 1.0, "base_seed": 3}
    d.update(kw)
    return d


def run(d: dict, out: Path, **kw) -> cp.CampaignSummary:
    kw = {"workers": 0, "progress": False, "analyze_at_end": False, **kw}
    return cp.run_campaign(cp.load_design(d, allowed_hooks=kw.get("allowed_hooks", ())),
                           out, **kw)


def cli(args: list[str], capsys) -> tuple[int, str]:
    code = heatmon([str(a) for a in args])
    return code, capsys.readouterr().err


def one_error_line(err: str, command: str = "campaign") -> str:
    """The one error line of the CLI's stderr (the [campaign] banner aside)."""
    lines = [ln for ln in err.splitlines() if ln.startswith(f"heatmon {command}: error: ")]
    assert len(lines) == 1, err
    assert "Traceback" not in err, err
    return lines[0]


def count_rows(db: Path) -> int:
    with sqlite3.connect(db) as con:
        return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])


# ----------------------------------------------------------------- the store
def test_a_new_store_is_created_complete(tmp_path):
    out = tmp_path / "o"
    assert run(design(), out)["done"] == 2
    files = sorted(p.name for p in out.iterdir())
    assert "results.sqlite" in files and ".lock" in files
    assert not [f for f in files if ".new-" in f]  # the temporary store is gone
    assert count_rows(out / "results.sqlite") == 2
    with pytest.raises(cp.CampaignError, match="no results store here"):
        cp.ResultStore(tmp_path / "none.sqlite", create=False)
    assert not (tmp_path / "none.sqlite").exists()  # a reader never creates one


def _damaged(path: Path) -> None:
    with cp.ResultStore(path) as store:
        for i in range(40):
            store.append(cp.RunResult(run_id=f"r{i}", task_hash="h", controller="c",
                                      policy="p", M=1, replicate=i, seed=1, duration=1.0,
                                      error="x" * 500))
    data = bytearray(path.read_bytes())
    data[4096:8192] = b"\xff" * 4096  # a page of the table overwritten
    path.write_bytes(bytes(data))


def _foreign(path: Path) -> None:
    with sqlite3.connect(path) as con:
        con.execute("CREATE TABLE notes (text)")


@pytest.mark.parametrize("make, what", [
    (lambda p: p.write_bytes(b""), "is empty (0 bytes)"),
    (lambda p: p.write_bytes(b"results of last week\n" * 50), "is not an SQLite database"),
    (_damaged, "is damaged (database disk image is malformed)"),
    (_foreign, "has no table 'runs' (tables: notes)"),
])
def test_an_unreadable_store_is_refused_and_left_alone(tmp_path, capsys, make, what):
    out = tmp_path / "o"
    out.mkdir()
    db = out / "results.sqlite"
    make(db)
    before = db.read_bytes()
    with pytest.raises(cp.CampaignError) as err:
        run(design(), out)
    msg = str(err.value)
    assert msg.startswith(f"{db} {what}: not a readable results store, left as it is;")
    assert "move it" in msg and "\n" not in msg
    assert db.read_bytes() == before  # never overwritten, never started over
    assert not (out / "design.json").exists()  # refused before anything was written
    # the CLI: one line, exit code 2, for the campaign and for the analysis
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(design()))
    code, err_text = cli(["campaign", "--config", cfg, "--out", out, "--workers", "0",
                          "--no-progress"], capsys)
    assert code == 2 and what in one_error_line(err_text)
    code, err_text = cli(["analyze", out], capsys)
    assert code == 2 and what in one_error_line(err_text, "analyze")
    assert db.read_bytes() == before
    # moving it away, as the message says, starts over
    db.rename(out / "old.sqlite")
    assert run(design(), out)["done"] == 2


def test_analyze_names_a_missing_store_or_design_in_one_line(tmp_path, capsys):
    code, err = cli(["analyze", tmp_path / "nowhere"], capsys)
    assert code == 2 and one_error_line(err, "analyze").endswith("no such campaign folder")
    (tmp_path / "empty").mkdir()
    code, err = cli(["analyze", tmp_path / "empty"], capsys)
    assert code == 2 and "no results.sqlite (run `heatmon campaign" in one_error_line(
        err, "analyze")
    out = tmp_path / "o"
    run(design(), out)
    (out / "design.json").write_text("{not json")
    code, err = cli(["analyze", out], capsys)
    assert code == 2 and "design.json: unreadable design file" in one_error_line(
        err, "analyze")


# ----------------------------------------------------------------- one campaign per folder
def test_a_second_campaign_into_a_locked_folder_is_refused_at_once(tmp_path):
    out = tmp_path / "o"
    with cp.FolderLock(out) as lock:
        assert lock.held and lock.holder()["pid"] == os.getpid()
        t0 = time.perf_counter()
        with pytest.raises(cp.CampaignError) as err:
            run(design(), out)
        assert time.perf_counter() - t0 < 5  # at once, no waiting for the holder
    msg = str(err.value)
    assert msg.startswith(f"{out} is in use by another campaign (pid {os.getpid()} on"
                          f" {socket.gethostname()}, started ")
    assert "use another --out" in msg and "\n" not in msg
    assert not (out / "results.sqlite").exists() and not (out / "design.json").exists()
    assert (out / ".lock").read_text() == ""  # released: the holder's details are gone
    assert run(design(), out)["done"] == 2  # the lock was released with the context


def test_an_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    with pytest.raises(cp.CampaignError, match=r"notes.txt: not a folder \(the output of a"):
        run(design(), f)
    assert f.read_text() == "mine"


def test_the_lock_of_another_process_refuses_then_dies_with_it(tmp_path, capsys):
    out = tmp_path / "o"
    code = ("import sys, time; from heatmon.campaign import FolderLock;"
            " FolderLock(sys.argv[1]).acquire(); print('locked', flush=True); time.sleep(120)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        cfg = tmp_path / "c.yaml"
        cfg.write_text(yaml.safe_dump(design()))
        args = ["campaign", "--config", cfg, "--out", out, "--workers", "0", "--no-progress",
                "--no-analyze"]
        code, err = cli(args, capsys)
        line = one_error_line(err)
        assert code == 2
        assert f"{out} is in use by another campaign (pid {holder.pid} on" in line
        assert not (out / "results.sqlite").exists()  # nothing was computed
        holder.kill()  # SIGKILL: no clean-up runs, the OS drops the lock
        holder.wait(timeout=30)
        code, err = cli(args, capsys)
        assert code == 0, err
        assert count_rows(out / "results.sqlite") == 2
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait(timeout=30)
        holder.stdout.close()


def test_ctrl_c_keeps_finished_runs_and_releases_the_lock(tmp_path, monkeypatch):
    out = tmp_path / "o"
    d = design(replicates=3, simulate="campaign_hooks:interrupt_once")
    monkeypatch.setenv(hooks.FAULT_VAR, hooks.fault_spec("hover", 3, cp.paired_seed(3, 3, 1),
                                                         tmp_path / "marker"))
    with pytest.raises(KeyboardInterrupt):
        run(d, out, allowed_hooks=HOOKS)
    assert count_rows(out / "results.sqlite") == 1  # the run before the interrupt is kept
    with cp.FolderLock(out):  # released on the way out
        pass
    s = run(d, out, allowed_hooks=HOOKS)
    assert s["skipped"] == 1 and s["done"] == 2 and s["complete"]


def test_stop_ends_the_campaign_after_a_stored_run(tmp_path):
    out = tmp_path / "o"
    with pytest.raises(KeyboardInterrupt):
        run(design(replicates=3), out, stop=lambda: True, batch=1)
    assert count_rows(out / "results.sqlite") == 1
    s = run(design(replicates=3), out, stop=lambda: False, batch=1)
    assert s["skipped"] == 1 and s["done"] == 2


def test_stop_ends_a_batched_campaign_after_a_stored_group(tmp_path):
    out = tmp_path / "o"
    with pytest.raises(KeyboardInterrupt):  # the first group's runs are all stored
        run(design(replicates=3), out, stop=lambda: True, batch=2)
    assert count_rows(out / "results.sqlite") == 2
    s = run(design(replicates=3), out, stop=lambda: False, batch=2)
    assert s["skipped"] == 2 and s["done"] == 1


@pytest.mark.slow
def test_cli_ctrl_c_exits_130_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "o"
    cfg = tmp_path / "c.yaml"
    # runs of about a second each: the interrupt comes in the middle of one
    cfg.write_text(yaml.safe_dump(design(controllers=["ptf"], M=[3, 5], replicates=3,
                                         duration=150.0)))
    # run by run (--batch 1): a batched group of three would be the run in progress
    args = [*HEATMON, "campaign", "--config", str(cfg), "--out", str(out), "--workers", "0",
            "--no-progress", "--no-analyze", "--batch", "1"]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        db = out / "results.sqlite"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists() and count_rows(db) >= 1:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert proc.returncode == 130, err
    # the run in progress finished and was stored, then the campaign stopped
    assert "heatmon campaign: interrupted: the finished runs are stored" in err
    assert "Traceback" not in err
    kept = count_rows(out / "results.sqlite")
    assert 1 <= kept < 6
    with cp.FolderLock(out):
        pass
    # the rerun batched (the default): the same rows
    res = subprocess.run(args[:-2], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert f"{kept} already finished" in res.stderr
    assert count_rows(out / "results.sqlite") == 6


# ----------------------------------------------------------------- hooks
@pytest.fixture
def trace_module(tmp_path, monkeypatch):
    """A module that leaves a file behind when it is imported."""
    mark = tmp_path / "imported"
    (tmp_path / "mods").mkdir()
    (tmp_path / "mods" / "tracehook.py").write_text(
        f"open({str(mark)!r}, 'w').close()\n"
        "from heatmon.rollout import simulate as sim\n"
        "def simulate(*a, **k):\n    return sim(*a, **k)\n")
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    yield mark
    sys.modules.pop("tracehook", None)


@pytest.mark.parametrize("key", ["simulate", "metrics"])
def test_a_hook_outside_the_allow_list_is_refused_before_import(tmp_path, key, trace_module):
    d = design(**{key: "tracehook:simulate"})
    with pytest.raises(cp.CampaignError) as err:
        cp.load_design(d)
    msg = str(err.value)
    assert msg == (f"{key}: hook 'tracehook:simulate' is not allowed: a campaign file runs"
                   f" only {cp.DEFAULT_HOOKS[key]} unless you trust the module it names; to"
                   " trust 'tracehook', pass --allow-hook tracehook (in Python:"
                   " allowed_hooks=['tracehook'])")
    # a design made in code is checked again by run_campaign, before anything is written
    made = cp.CampaignDesign.model_validate(design(**{key: "tracehook:simulate"}))
    with pytest.raises(cp.CampaignError, match=f"^{key}: hook 'tracehook:simulate' is not"):
        cp.run_campaign(made, tmp_path / "o", workers=0, progress=False)
    assert not trace_module.exists() and "tracehook" not in sys.modules
    assert not (tmp_path / "o").exists()
    # trusted by module or by exact target
    for allowed in (["tracehook"], ["tracehook:simulate"]):
        assert getattr(cp.load_design(d, allowed_hooks=allowed), key) == "tracehook:simulate"
    with pytest.raises(cp.CampaignError, match="hook 'tracehook:simulate' is not allowed"):
        cp.load_design(d, allowed_hooks=["tracehook:other", "tracehook.sub", "trace"])


def test_allowed_hook_runs_and_bad_entries_are_named(tmp_path, trace_module):
    s = run(design(simulate="tracehook:simulate"), tmp_path / "o", allowed_hooks=["tracehook"])
    assert s["complete"] and trace_module.exists()
    for bad in ("os; rm -rf x", "a:b:c", "", "mod:"):
        with pytest.raises(cp.CampaignError,
                           match=r"^allowed_hooks \(--allow-hook\): .* is not a module name"):
            cp.load_design(design(), allowed_hooks=[bad])
    assert cp.load_design(design()).simulate == "heatmon.rollout:simulate"  # defaults allowed


def test_cli_allow_hook(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(design(simulate="campaign_hooks:recording")))
    args = ["campaign", "--config", cfg, "--out", tmp_path / "o", "--workers", "0",
            "--no-progress", "--no-analyze"]
    code, err = cli(args, capsys)
    line = one_error_line(err)
    assert code == 2
    assert "simulate: hook 'campaign_hooks:recording' is not allowed" in line
    assert "--allow-hook campaign_hooks" in line
    assert not (tmp_path / "o").exists()
    code, err = cli([*args, "--allow-hook", "campaign_hooks"], capsys)
    assert code == 0, err
    assert count_rows(tmp_path / "o" / "results.sqlite") == 2


# ----------------------------------------------------------------- names and paths
@pytest.mark.parametrize("name", ["../../x", "a/b", "a\\b", "..", "a..b", ".hidden", "-rf",
                                  "x\n", "a b", "run:1", "é", "x" * 65])
def test_unsafe_controller_names_are_refused(name):
    with pytest.raises(cp.CampaignError) as err:
        cp.load_design(design(controllers=[{"name": name, "policy": "hover"}]))
    msg = str(err.value)
    assert msg.startswith("controllers[0].name: must be 1-64 letters, digits, '_', '.' or"
                          " '-', starting with a letter or digit, without '..'")
    assert msg.endswith(f"(it names run ids and files; got {name!r})")
    with pytest.raises(cp.CampaignError, match=r"^name: must be 1-64 letters"):
        cp.load_design(design(name=name))


def test_safe_names_are_accepted():
    d = cp.load_design(design(name="sec7.v2", controllers=[
        "hover", {"name": "ptf-0.6_b4", "policy": "ptf"}, {"name": "9lives", "policy": "hover"}]))
    assert [c.name for c in d.controllers] == ["hover", "ptf-0.6_b4", "9lives"]


def test_cli_keep_trajectories_never_writes_outside_out(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(design(controllers=[{"name": "../../x", "policy": "hover"}])))
    work = tmp_path / "work"
    out = work / "a" / "b" / "out"
    before = sorted(tmp_path.rglob("*"))
    code, err = cli(["campaign", "--config", cfg, "--out", out, "--workers", "0",
                     "--no-progress", "--keep-trajectories"], capsys)
    assert code == 2 and "controllers[0].name: must be" in one_error_line(err)
    assert sorted(tmp_path.rglob("*")) == before  # nothing written anywhere


def test_a_symlink_out_of_the_folder_is_refused(tmp_path):
    out = tmp_path / "o"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out.mkdir()
    (out / "trajectories").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(cp.CampaignError) as err:
        run(design(), out, keep_trajectories=True)
    msg = str(err.value)
    assert msg.startswith(f"trajectory file {out.resolve() / 'trajectories'}")
    assert "resolves outside" in msg and "inside its output folder" in msg
    assert list(elsewhere.iterdir()) == [] and not (out / "results.sqlite").exists()
    (out / "trajectories").unlink()
    assert run(design(), out, keep_trajectories=True)["done"] == 2
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == [
        "hover-M3-r000.npz", "hover-M3-r001.npz"]


def test_inside():
    assert cp.inside("out", "out/trajectories/a.npz") == Path("out/trajectories/a.npz")
    with pytest.raises(cp.CampaignError, match=r"^path out/\.\./x resolves outside out"):
        cp.inside("out", "out/../x")
    with pytest.raises(cp.CampaignError, match="resolves outside"):
        cp.inside("out", "/elsewhere/x")
