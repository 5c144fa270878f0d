"""``docs/reproduction.md`` states the figures of ``scripts/reproduce_paper.py``: the page is
the rendering of the results file beside it, and one cheap row is recomputed."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


RESULTS = json.loads((ROOT / "docs" / "reproduction" / "results.json").read_text())


def test_the_page_is_the_rendering_of_the_results_beside_it():
    doc = _script("reproduction_doc")
    assert (ROOT / "docs" / "reproduction.md").read_text() == doc.render(RESULTS)
    runner = _script("reproduce_paper")
    for profile in runner.PROFILES:  # both tables, every Sec. V-VI config
        assert sorted(RESULTS["rows"][profile]) == sorted(runner.SCENARIOS)


def test_fig8a_is_checked_by_the_slowest_uavs_speed():
    """Fig. 8a ("the third remains stationary") holds under the paper's rows: the slowest
    UAV's mean speed after the transient is below the page's stated bound."""
    doc = _script("reproduction_doc")
    paper = RESULTS["rows"]["paper"]["three_uav_kd0"]
    ok_paper, text = doc._fig8a(paper)
    ok_default, _ = doc._fig8a(RESULTS["rows"]["default"]["three_uav_kd0"])
    assert ok_paper and min(paper["V_robot_late"]) < doc.FIG8A_BOUND
    page = (ROOT / "docs" / "reproduction.md").read_text()
    said = "with the paper's rows only" if not ok_default else "reproduced with both"
    assert said in page and text in page and f"bound {doc.FIG8A_BOUND} m/s" in page


def test_the_quick_row_recomputes(tmp_path, monkeypatch):
    runner = _script("reproduce_paper")
    chk = RESULTS["check"]
    assert {k: chk[k] for k in ("config", "profile", "duration")} == runner.CHECK
    monkeypatch.chdir(ROOT)  # the script names configs/<name>.yaml
    m = runner.rollout(chk["config"], chk["profile"], chk["duration"], tmp_path / "run",
                       reuse=False)
    assert m is not None
    for key, value in chk["row"].items():
        assert m[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
