"""``--no-figures`` and ``heatmon plot``: figures drawn later are the figures drawn at once."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from heatmon.cli import main

ROOT = Path(__file__).resolve().parent.parent
NOFLY = str(ROOT / "configs" / "single_uav_nofly.yaml")
THREE = str(ROOT / "configs" / "three_uav_kd1.yaml")


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def _same_figures(a: Path, b: Path, names: list[str]) -> None:
    for name in names:
        pa, pb = _pixels(a / name), _pixels(b / name)
        assert pa.shape == pb.shape, name
        assert np.array_equal(pa, pb), f"{name}: {int((pa != pb).any(-1).sum())} pixels differ"


def test_rollout_figures_drawn_later_have_the_same_pixels(tmp_path, capsys):
    args = ["rollout", "--config", NOFLY, "--policy", "ptf", "--duration", "3",
            "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "now")]) == 0
    assert main([*args, "--out", str(tmp_path / "later"), "--no-figures"]) == 0
    later = tmp_path / "later"
    assert sorted(p.name for p in later.iterdir()) == ["metrics.json", "trajectory.npz"]
    assert "figures" not in json.loads((later / "metrics.json").read_text())
    assert main(["plot", str(later)]) == 0
    names = json.loads((tmp_path / "now" / "metrics.json").read_text())["figures"]
    assert {"paths.png", "heats.png", "cost.png", "coverage.png", "cbf_no_fly.png"} <= set(names)
    assert json.loads((later / "metrics.json").read_text())["figures"] == names
    _same_figures(tmp_path / "now", later, names)
    assert "5 figures of ptf on" in capsys.readouterr().out


def test_compare_figures_drawn_later_have_the_same_pixels(tmp_path):
    args = ["compare", "--config", THREE, "--policies", "hover,ptf", "--duration", "2",
            "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "now")]) == 0
    assert main([*args, "--out", str(tmp_path / "later"), "--no-figures"]) == 0
    later = tmp_path / "later"
    assert not list(later.rglob("*.png"))
    assert main(["plot", str(later)]) == 0
    overlays = sorted(p.name for p in (tmp_path / "now").glob("*.png"))
    assert overlays and overlays == sorted(p.name for p in later.glob("*.png"))
    _same_figures(tmp_path / "now", later, overlays)
    for run in ("hover", "ptf"):
        names = sorted(p.name for p in (tmp_path / "now" / run).glob("*.png"))
        assert names == sorted(p.name for p in (later / run).glob("*.png"))
        _same_figures(tmp_path / "now" / run, later / run, names)


def test_plot_refuses_a_folder_without_a_run(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("holds neither trajectory.npz (a run) nor comparison.csv"
                        " (a comparison)") and "\n" not in err


@pytest.mark.parametrize("figures", [False, True])
def test_matplotlib_is_imported_only_when_figures_are_drawn(tmp_path, figures):
    code = (
        "import sys\n"
        "import heatmon.cli.rollout, heatmon.rollout, heatmon.report\n"
        "assert 'matplotlib' not in sys.modules, 'imported by the rollout path'\n"
        "from heatmon.cli import main\n"
        f"rc = main(['rollout', '--config', {NOFLY!r}, '--policy', 'ptf', '--duration', '1',"
        f" '--out', {str(tmp_path / 'run')!r}, '--no-progress',"
        f" {'--figures' if figures else '--no-figures'!r}])\n"
        "print(rc, 'matplotlib' in sys.modules)\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["0", str(figures)]
