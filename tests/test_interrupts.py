"""Interrupts and output files: SIGTERM and Ctrl-C leave a consistent, marked partial run;
outputs replace planted symbolic links instead of writing through them; a campaign's
workers die with its main process."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.simple import HoverPolicy
from heatmon import Trajectory, simulate
from heatmon import campaign as cp
from heatmon.cli import main
from heatmon_env.atomic import replacing, write_text

ROOT = Path(__file__).resolve().parent.parent
CFG = str(ROOT / "configs" / "single_uav.yaml")
SCENARIO = str(ROOT / "heatmon_env" / "configs" / "campaign_scenario.yaml")
# the heatmon command in a fresh interpreter (no console script needed)
HEATMON = [sys.executable, "-c",
           "import sys; from heatmon.cli import main; sys.exit(main(sys.argv[1:]))"]
PNG = b"\x89PNG\r\n\x1a\n"


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _wait(pred, timeout: float, what: str, proc: subprocess.Popen | None = None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"{what}: the command exited with {proc.returncode}:"
                        f" {proc.stderr.read() if proc.stderr else ''}")
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def _temporaries(folder: Path) -> list[str]:
    """Files a writer left behind (every name, hidden ones included)."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if ".tmp" in p.name)


def _check_partial_run(out: Path, total_steps: int) -> Trajectory:
    """trajectory.npz and metrics.json of one interrupted run agree with each other."""
    traj = Trajectory.load(out / "trajectory.npz")
    k = traj.n_samples
    assert traj.interrupted and 0 < traj.n_steps < total_steps
    for name in ("t", "p", "v", "p_ref", "xi", "cost", "reward", "control_points",
                 "interventions", "qp_failures"):
        assert getattr(traj, name).shape[0] == k, name
    for kind in traj.min_distance:
        assert traj.min_distance[kind].shape == (k,) and traj.violations[kind].shape == (k,)
    np.testing.assert_allclose(traj.t, np.arange(k) * traj.control_dt, atol=1e-9)
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["interrupted"] is True and rep["steps"] == traj.n_steps
    assert rep["duration"] == pytest.approx(traj.t[-1])
    assert rep["cost_integral"] == pytest.approx(float(np.sum(traj.cost)))
    assert _temporaries(out) == []
    return traj


# ----------------------------------------------------------------- SIGTERM and Ctrl-C
def test_sigterm_mid_rollout_leaves_a_marked_partial_run(tmp_path):
    out = tmp_path / "run"
    duration = 600.0  # 12000 steps: far more than are simulated before the signal
    proc = subprocess.Popen(
        [*HEATMON, "rollout", "--config", CFG, "--policy", "ptf", "--duration", str(duration),
         "--out", str(out), "--no-progress", "--checkpoint-every", "20"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: (out / "trajectory.npz").exists(), 120, "the first checkpoint", proc)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "Traceback" not in stderr
    assert "[interrupted]" in stdout
    traj = _check_partial_run(out, int(duration / 0.05))
    assert (out / "paths.png").read_bytes().startswith(PNG)  # the figures of the partial run
    assert f"({traj.n_steps} steps" in stdout


def test_sigterm_mid_compare_stops_there_and_writes_the_comparison(tmp_path, monkeypatch,
                                                                   capsys):
    calls = []
    act = HoverPolicy.act

    def terminated_at_step_12(self, observation, info):
        calls.append(1)
        if len(calls) == 12:
            signal.raise_signal(signal.SIGTERM)  # as `kill PID` would, mid-step
        return act(self, observation, info)

    monkeypatch.setattr(HoverPolicy, "act", terminated_at_step_12)
    # the comparison's files replace links planted at their names (targets kept)
    victims = tmp_path.parent / f"{tmp_path.name}-elsewhere"
    content = _plant(tmp_path, ["comparison.md", "comparison.csv", "paths.png"], victims)
    before = signal.getsignal(signal.SIGTERM)
    code = main(["compare", "--config", CFG, "--policies", "hover,ptf", "--duration", "5",
                 "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 128 + signal.SIGTERM and "Traceback" not in err
    assert signal.getsignal(signal.SIGTERM) is before  # the CLI's handlers are restored
    # the step in progress completes, then the run stops; the next policy is not run
    traj = _check_partial_run(tmp_path / "hover", 100)
    assert traj.n_steps == 12
    assert not (tmp_path / "ptf").exists()
    md = (tmp_path / "comparison.md").read_text()
    assert "| hover (interrupted) |" in md and "| ptf" not in md
    _untouched(tmp_path, victims, content)
    assert _temporaries(tmp_path) == []


def test_checkpoints_say_interrupted_until_the_run_is_complete(tmp_path):
    ck = tmp_path / "ck.npz"
    seen: list[tuple[int, bool]] = []

    class Watch(HoverPolicy):  # what a reader finds in the file while the run goes on
        def act(self, observation, info):
            if ck.exists():
                back = Trajectory.load(ck)
                seen.append((back.n_samples, back.interrupted))
            return super().act(observation, info)

    from agents.base import TeamPolicy

    simulate(CFG, TeamPolicy(lambda a: Watch(), ["uav_0"]), duration=1.0, checkpoint=ck,
             checkpoint_every=5)
    assert sorted(set(seen)) == [(6, True), (11, True), (16, True)]
    final = Trajectory.load(ck)
    assert final.n_samples == 21 and not final.interrupted
    assert _temporaries(tmp_path) == []


# ----------------------------------------------------------------- heatmon train
def _signal_during_learning(monkeypatch, step: int, signals: int) -> None:
    """Send this process ``signals`` SIGINTs (Ctrl-C) at env step ``step`` of learning."""
    import agents.rl.train as tr

    real = tr.stop_callback

    def with_ctrl_c(stop):
        cb = real(stop)
        on_step = cb._on_step

        def ctrl_c_then_step() -> bool:
            if cb.n_calls == step:
                for _ in range(signals):
                    signal.raise_signal(signal.SIGINT)
            return on_step()

        cb._on_step = ctrl_c_then_step
        return cb

    monkeypatch.setattr(tr, "stop_callback", with_ctrl_c)


@pytest.mark.parametrize("signals", [1, 2], ids=["ctrl-c", "ctrl-c-twice"])
def test_ctrl_c_in_train_saves_the_model_so_far(tmp_path, monkeypatch, capsys, signals):
    """Once: learning ends after the step; twice: at once (KeyboardInterrupt). Either way
    the model so far and train_config.json (marked interrupted) are saved."""
    pytest.importorskip("stable_baselines3")
    _signal_during_learning(monkeypatch, step=3, signals=signals)
    out = tmp_path / "m"
    code = main(["train", "--config", SCENARIO, "--timesteps", "100000", "--out", str(out),
                 "--n-envs", "4", "--duration", "1", "--net-arch", "8", "--eval-freq",
                 "1000000", "--checkpoint-freq", "1000000", "--no-references",
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 128 + signal.SIGINT
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("heatmon train:")]
    assert len(lines) == 1 and "interrupted after" in lines[0], err
    meta = json.loads((out / "train_config.json").read_text())
    assert meta["interrupted"] is True
    assert 0 < meta["timesteps"] < 100_000 and meta["timesteps_updated"] <= meta["timesteps"]
    assert zipfile.is_zipfile(out / "model.zip")
    assert (out / "obs_normalization.npz").is_file() and (out / "vecnormalize.pkl").is_file()
    assert _temporaries(out) == []


# ----------------------------------------------------------------- output files
def _plant(folder: Path, names: list[str], victims: Path) -> dict[str, bytes]:
    """Symbolic links ``folder/NAME`` -> ``victims/NAME``, the targets holding known bytes."""
    folder.mkdir(parents=True, exist_ok=True)
    victims.mkdir(parents=True, exist_ok=True)
    content = {}
    for name in names:
        target = victims / name
        content[name] = f"precious {name}".encode()
        target.write_bytes(content[name])
        (folder / name).symlink_to(target)
    return content


def _untouched(folder: Path, victims: Path, content: dict[str, bytes]) -> None:
    for name, data in content.items():
        assert (victims / name).read_bytes() == data, name  # the link's target unchanged
        out = folder / name
        assert not out.is_symlink() and stat.S_ISREG(out.lstat().st_mode), name


def test_rollout_replaces_planted_links_instead_of_writing_through(tmp_path):
    out, victims = tmp_path / "run", tmp_path / "elsewhere"
    names = ["paths.png", "heats.png", "metrics.json", "trajectory.npz"]
    content = _plant(out, names, victims)
    assert main(["rollout", "--config", CFG, "--policy", "hover", "--duration", "0.5",
                 "--out", str(out), "--no-progress"]) == 0
    _untouched(out, victims, content)
    assert (out / "paths.png").read_bytes().startswith(PNG)
    assert (out / "heats.png").read_bytes().startswith(PNG)
    assert json.loads((out / "metrics.json").read_text())["steps"] == 10
    assert Trajectory.load(out / "trajectory.npz").n_steps == 10
    assert _temporaries(out) == []


def test_campaign_report_replaces_planted_links(tmp_path):
    out, victims = tmp_path / "c", tmp_path / "elsewhere"
    content = _plant(out, ["report.md", "report.html", "anova.csv", "fig10_boxplots.png"],
                     victims)
    design = {"name": "tiny", "scenario": SCENARIO, "controllers": ["hover", "ptf"],
              "M": [3], "replicates": 3, "duration": 1.0, "base_seed": 3}
    s = cp.run_campaign(cp.load_design(design), out, workers=0, progress=False,
                        analyze_at_end=True)
    assert s["complete"]
    _untouched(out, victims, content)
    assert (out / "report.md").read_text().startswith("# Campaign report: tiny")
    assert _temporaries(out) == []


def test_a_planted_lock_link_is_refused(tmp_path):
    out, victims = tmp_path / "c", tmp_path / "elsewhere"
    content = _plant(out, [".lock"], victims)
    with pytest.raises(cp.CampaignError, match="lock file .*regular file"), cp.FolderLock(out):
        pass
    assert (victims / ".lock").read_bytes() == content[".lock"]


def test_replacing_leaves_nothing_behind_on_an_interrupt(tmp_path):
    path = tmp_path / "metrics.json"
    write_text(path, "old")
    with pytest.raises(KeyboardInterrupt), replacing(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".json" and tmp.exists()
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert path.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["metrics.json"]
    with pytest.raises(IsADirectoryError):
        write_text(tmp_path, "x")
    umask = os.umask(0o022)
    os.umask(umask)
    write_text(tmp_path / "new.md", "text")  # the permissions of a plain new file
    assert stat.S_IMODE((tmp_path / "new.md").stat().st_mode) == 0o666 & ~umask


# ----------------------------------------------------------------- campaign workers
def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (Linux /proc)."""
    found = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            kids = Path(f"/proc/{pid}/task/{task}/children").read_text().split()
        except OSError:
            continue
        for kid in map(int, kids):
            found += [kid, *_children(kid)]
    return found


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"  # a zombie has exited (its new parent reaps it)


def _rows(db: Path, what: str = "COUNT(*)") -> int:
    """Rows of the store (0 before it exists: read-only, never creates the file)."""
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error:
        return 0
    try:
        return int(con.execute(f"SELECT {what} FROM runs").fetchone()[0])
    except sqlite3.Error:
        return 0
    finally:
        con.close()


def _campaign(tmp_path: Path, *executor: str) -> tuple[subprocess.Popen, Path, list[int]]:
    """A campaign of short runs in a subprocess, once each of its two workers has stored a
    run (so both are set up); with its worker processes. Run by run (``--batch 1``): a
    batched group stores its runs together, and 40 batched runs end before a signal."""
    cfg, out = tmp_path / "c.yaml", tmp_path / "o"
    cfg.write_text(yaml.safe_dump({"name": "orphans", "scenario": SCENARIO,
                                   "controllers": ["ptf"], "M": [3], "replicates": 40,
                                   "duration": 20.0, "base_seed": 1}))
    proc = subprocess.Popen([*HEATMON, "campaign", "--config", str(cfg), "--out", str(out),
                             "--batch", "1", *executor, "--no-progress", "--no-analyze"],
                            env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait(lambda: _rows(out / "results.sqlite", "COUNT(DISTINCT pid)") >= 2, 120,
          "a stored run of each worker", proc)
    workers = _children(proc.pid)
    assert len(workers) >= 2
    return proc, out, workers


def _gone(workers: list[int], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(map(_running, workers)):
        time.sleep(0.05)
    alive = [w for w in workers if _running(w)]
    for w in alive:  # leave no process behind, then fail
        os.kill(w, signal.SIGKILL)
    assert not alive, f"worker processes {alive} outlived the campaign"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_campaign_workers_die_with_a_killed_main_process(tmp_path):
    proc, out, workers = _campaign(tmp_path, "--workers", "2")
    proc.kill()  # kill -9: no clean-up of any kind runs in the main process
    proc.communicate(timeout=30)
    _gone(workers, timeout=5)
    # the store holds every run finished before the kill; the rerun resumes from them
    assert _rows(out / "results.sqlite") >= 2


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_sigterm_stops_a_campaign_like_ctrl_c(tmp_path):
    proc, out, workers = _campaign(tmp_path, "--workers", "2")
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "heatmon campaign: interrupted: the finished runs are stored" in err
    assert "Traceback" not in err
    _gone(workers, timeout=5)  # the runs in flight are not waited for
    assert 2 <= _rows(out / "results.sqlite") < 40
    with cp.FolderLock(out):  # released
        pass


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_dask_local_workers_die_with_a_killed_main_process(tmp_path):
    pytest.importorskip("distributed")
    proc, _, workers = _campaign(tmp_path, "--dask-local", "2")
    proc.kill()
    proc.communicate(timeout=30)
    _gone(workers, timeout=5)
