"""The ``heatmon`` command line: user errors are one line and exit code 2, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import heatmon.plots
from heatmon.cli import main

ROOT = Path(__file__).resolve().parent.parent
CFG = str(ROOT / "configs" / "single_uav.yaml")


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize(("argv", "says"), [
    (["rollout", "--config", "no/such.yaml", "--policy", "ptf"], "not found"),
    (["rollout", "--config", CFG, "--policy", "ptf", "--duration", "1e-9"],
     "--duration: must be finite and at least one control period (0.05 s)"),
    (["rollout", "--config", CFG, "--policy", "ptf", "--duration", "nan"], "got nan"),
    (["rollout", "--config", CFG, "--policy", "ptf", "--duration", "inf"], "got inf"),
    (["rollout", "--config", CFG, "--policy", "nmpx", "--duration", "1"], "'nmpx'"),
    (["compare", "--config", CFG, "--policies", "ptf,hover,ptf"], "ptf more than once"),
    (["compare", "--config", CFG, "--policies", " , "], "at least one policy"),
    (["rollout", "--config", CFG, "--policy", "ptf", "--set", "duration"],
     "--set: expected KEY=VALUE"),
    (["compare", "--config", CFG, "--policies", "ptf", "--policy-arg", "k=3"],
     "POLICY.KEY=VALUE"),
])
def test_user_errors_are_one_line_and_exit_2(capsys, tmp_path, argv, says):
    err = _one_line_error(capsys, [*argv, "--out", str(tmp_path / "o")])
    assert err.startswith(f"heatmon {argv[0]}: error: ") and says in err


def test_out_is_checked_before_simulating(capsys, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    called = []
    monkeypatch.setattr("heatmon.cli.rollout.simulate", lambda *a, **k: called.append(1))
    err = _one_line_error(capsys, ["rollout", "--config", CFG, "--policy", "ptf",
                                   "--out", str(blocker / "sub")])
    assert "--out" in err and not called
    err = _one_line_error(capsys, ["rollout", "--config", CFG, "--policy", "ptf",
                                   "--out", str(blocker)])
    assert "not a folder" in err and not called


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        main(["--debug", "rollout", "--config", "no/such.yaml", "--policy", "ptf",
              "--out", str(tmp_path)])


def test_metrics_are_written_before_the_figures(tmp_path, monkeypatch, capsys):
    # an interrupt while the figures are drawn still leaves metrics.json complete
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(heatmon.plots, "plot_rollout", interrupted)  # drawn by draw_figures
    assert main(["rollout", "--config", CFG, "--policy", "hover", "--duration", "0.5",
                 "--out", str(tmp_path), "--no-progress"]) == 130
    # one line, no traceback
    assert capsys.readouterr().err.strip() == "heatmon rollout: interrupted"
    rep = json.loads((tmp_path / "metrics.json").read_text())
    assert rep["steps"] == 10 and rep["V"] == pytest.approx(0.0, abs=1e-9)
    assert (tmp_path / "trajectory.npz").exists() and not (tmp_path / "paths.png").exists()
