"""A campaign on a real dask cluster: a scheduler and two worker processes on localhost,
started with the README's commands, one worker killed (SIGKILL) in the middle of the
campaign; the campaign completes (rerun when it reports lost runs, as the docs say) and
stores every run exactly once."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from heatmon import campaign as cp

pytestmark = pytest.mark.slow
distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "heatmon_env" / "configs" / "campaign_scenario.yaml")
HEATMON = [sys.executable, "-c",
           "import sys; from heatmon.cli import main; sys.exit(main(sys.argv[1:]))"]
# 120 short runs (about 0.1 s each): both workers are busy for several seconds
DESIGN = {"name": "cluster", "scenario": SCENARIO, "controllers": ["ptf", "hover"],
          "M": [3, 5], "replicates": 30, "duration": 2.0, "base_seed": 5}


def _dask() -> list[str]:
    """The ``dask`` command of this environment (the script beside the interpreter)."""
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dask"]


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _wait(pred, timeout: float, what: str, procs=()):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        for p in procs:
            assert p.poll() is None, f"{what}: {p.args[:3]} exited with {p.returncode}"
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def _rows(db: Path) -> tuple[int, int, int]:
    """(rows, distinct run ids, errored rows) of the store."""
    if not db.exists():
        return 0, 0, 0
    with contextlib.closing(sqlite3.connect(db, timeout=30)) as con:
        return tuple(con.execute(  # type: ignore[return-value]
            "SELECT COUNT(*), COUNT(DISTINCT run_id), COUNT(error) FROM runs").fetchone())


@pytest.fixture
def spawn(tmp_path):
    """Start a process in its own process group; every group is SIGKILLed at the end."""
    started: list[subprocess.Popen] = []

    def start(cmd: list[str], name: str) -> subprocess.Popen:
        log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115 - closed below
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path,
                             env=_env(), start_new_session=True)
        p.log = log  # type: ignore[attr-defined]
        started.append(p)
        return p

    yield start
    for p in started:  # the group: the nanny's worker process too, even if its parent died
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGKILL)
    for p in started:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=30)
        p.log.close()


def test_campaign_survives_a_killed_dask_worker(tmp_path, spawn):
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    # --idle-timeout: a scheduler orphaned by a killed test run exits by itself (the
    # workers follow through --death-timeout); the teardown below kills them otherwise
    sched = spawn([*_dask(), "scheduler", "--host", "127.0.0.1", "--port", "0",
                   "--no-dashboard", "--idle-timeout", "300s",
                   "--scheduler-file", str(sched_file)], "scheduler")
    _wait(lambda: sched_file.exists() and sched_file.stat().st_size > 0, 60,
          "the scheduler file", [sched])
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    workers = [spawn([*_dask(), "worker", address, "--nworkers", "1", "--nthreads", "1",
                      "--no-dashboard", "--name", f"w{i}", "--death-timeout", "60",
                      "--local-directory", str(tmp_path / f"w{i}")], f"worker{i}")
               for i in range(2)]

    cfg = tmp_path / "cluster.yaml"
    cfg.write_text(yaml.safe_dump(DESIGN))
    out = tmp_path / "out"
    db = out / "results.sqlite"
    # groups of two runs: both workers store runs before one is killed (a group of ten
    # could be all the victim ever held)
    command = [*HEATMON, "campaign", "--config", str(cfg), "--out", str(out), "--scheduler",
               address, "--no-progress", "--no-analyze", "--batch", "2"]
    n_runs = cp.load_design(dict(DESIGN)).n_runs
    expected = {t.run_id for t in cp.build_tasks(cp.load_design(dict(DESIGN)))}
    assert n_runs == len(expected) == 120

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)
        pid_of = client.run(os.getpid)  # worker address -> its process id
        # which Popen (process group: the nanny and its worker process) runs each worker
        group = {addr: next(p for p in workers if os.getpgid(pid) == p.pid)
                 for addr, pid in pid_of.items()}
        assert len(group) == 2 and len(set(group.values())) == 2
        campaign = spawn(command, "campaign1")
        _wait(lambda: _rows(db)[0] >= 10, 300, "the first stored runs", [campaign])

        def busy() -> str | None:  # a worker holding a run right now
            return next((a for a, keys in client.processing().items()
                         if a in group and any(str(k).startswith("heatmon-run-") for k in keys)),
                        None)

        victim = _wait(busy, 20, "a busy worker", [campaign])
        assert _rows(db)[0] < n_runs  # mid-campaign
        victim_pid = pid_of[victim]
        os.killpg(group[victim].pid, signal.SIGKILL)  # the nanny and its worker process
        group[victim].wait(timeout=30)
        _wait(lambda: victim not in client.scheduler_info()["workers"], 30,
              "the scheduler to notice the dead worker")

    # generous bounds: a loaded machine is slow, not wrong (the test asserts no timing)
    code = campaign.wait(timeout=600)
    calls = 1
    log1 = (tmp_path / "campaign1.log").read_text()
    while code == 1 and calls < 3:  # lost runs: rerun the same command, as the docs say
        assert "lost" in log1 and "rerun the same command" in log1, log1
        calls += 1
        res = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path,
                             env=_env(), check=False)
        code, log1 = res.returncode, res.stderr
    assert code == 0, log1

    rows, distinct, errored = _rows(db)
    assert rows == distinct == n_runs and errored == 0  # every run stored exactly once
    with contextlib.closing(sqlite3.connect(db)) as con:
        stored = {r[0] for r in con.execute("SELECT run_id FROM runs")}
        pids = {r[0] for r in con.execute("SELECT DISTINCT pid FROM runs")}
    assert stored == expected
    assert victim_pid in pids and len(pids) >= 2  # both workers ran some: the victim too
