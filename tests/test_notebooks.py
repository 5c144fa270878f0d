"""Every notebook runs top to bottom (at reduced durations, HEATMON_FAST=1)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_notebooks_present_and_stripped():
    names = [p.name for p in NOTEBOOKS]
    assert names == ["01_quickstart.ipynb", "02_reproduce_paper.ipynb",
                     "03_campaign_analysis.ipynb", "04_train_rl.ipynb"]
    for p in NOTEBOOKS:
        nb = nbformat.read(p, as_version=4)
        assert all(c.get("outputs", []) == [] for c in nb.cells if c.cell_type == "code"), p


# what each notebook must show: text in its outputs, and at least this many figures
EXPECTED = {
    "01_quickstart": (["agents: ['uav_0']", "return ", "ptf: return", "nmpc: return"], 0),
    "02_reproduce_paper": (["single_uav: T_n = ", "three_uav_static: T_n = "], 2),
    "03_campaign_analysis": (["controller"], 1),
    "04_train_rl": (["slots, observation", "saved ", "reference nmpc: heat cost",
                     "learned  seed 100", "ptf      seed 100"], 1),
}


def _outputs(nb) -> tuple[str, int]:
    text, images = [], 0
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            text.append(out.get("text", ""))
            data = out.get("data", {})
            text.append(data.get("text/plain", ""))
            images += "image/png" in data
    return "".join(text), images


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("HEATMON_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    # execute() raises on the first failing cell; every code cell must also have run
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.get("execution_count") for c in code)
    text, images = _outputs(nb)
    must_say, n_images = EXPECTED[path.stem]
    missing = [s for s in must_say if s not in text]
    assert not missing, f"{path.name} printed no {missing}"
    assert images >= n_images, f"{path.name} showed {images} figures, expected {n_images}"
