"""Every notebook in notebooks/ runs headless to the end without errors."""

from __future__ import annotations

import shutil

import pytest

from conftest import ROOT

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
# Notebooks that solve torque OCPs (the OCP notebook; the reproduction solves the start-stop
# comparison, whose strategies include the OCP's) take a minute or more: the slow tier runs them.
SOLVE_OCPS = {"torque-ocp", "paper-reproduction"}
TIERED = [pytest.param(p, marks=pytest.mark.slow) if p.stem in SOLVE_OCPS else p
          for p in NOTEBOOKS]


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= {"interactive-tuning.ipynb", "torque-ocp.ipynb",
                                           "paper-reproduction.ipynb"}


@pytest.mark.parametrize("path", TIERED, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path, monkeypatch):
    # Run a copy beside a link to problems/, so outputs (gains.json, results/) land in tmp.
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    work = tmp_path / "notebooks" / path.name
    shutil.copy(path, work)
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(work, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(work.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


def test_no_notebook_names_a_vehicle_file():
    """The notebooks find the catalogue from the repository, and the vehicle comes from the
    problem file they open: no path of the reference vehicle, none relative to the notebook."""
    for path in NOTEBOOKS:
        text = path.read_text()
        assert "reference-vehicle" not in text, path.name
        assert "../problems" not in text, path.name
