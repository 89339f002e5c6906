"""The comparison notebook runs from top to bottom (so it cannot rot) and writes its figures."""

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parent.parent


def test_compare_methods_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("VRR_FIGURES", str(tmp_path))
    monkeypatch.setenv("VRR_NOTEBOOK_SIZE", "64")
    monkeypatch.setenv("VRR_NOTEBOOK_RAYS", "48")
    monkeypatch.setenv("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    nb = nbformat.read(ROOT / "examples" / "compare_methods.ipynb", as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    for name in ("figure4", "reverse", "tilted", "motorcycle"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert os.environ["VRR_FIGURES"] == str(tmp_path)
