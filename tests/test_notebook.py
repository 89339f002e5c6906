"""The comparison notebook: the committed file is what its generator writes, it runs from top to
bottom from any working directory (so it cannot rot), and running it leaves the checkout alone."""

import importlib.util
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import nbclient
import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "compare_methods.ipynb"
GENERATOR = ROOT / "examples" / "make_compare_notebook.py"
FIGURES = ("figure4", "reverse", "tilted", "motorcycle")
ENV = ("VRR_ROOT", "VRR_FIGURES", "VRR_WRITE_FIGURES")


def _generator():
    spec = importlib.util.spec_from_file_location("make_compare_notebook", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cells(nb):
    return [(cell.cell_type, cell.source) for cell in nb.cells]


def _git_status():
    """``git status --porcelain`` of the checkout, or None without git or outside a checkout."""
    if shutil.which("git") is None:
        return None
    run = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                         capture_output=True, text=True)
    if run.returncode != 0 and "not a git repository" in run.stderr:
        return None
    assert run.returncode == 0, run.stderr
    return run.stdout


def test_committed_notebook_is_what_the_generator_writes(tmp_path):
    out = tmp_path / "compare_methods.ipynb"
    assert _generator().main(["--output", str(out)]) == 0
    committed = nbformat.read(NOTEBOOK, as_version=4)
    assert _cells(committed) == _cells(nbformat.read(out, as_version=4)), \
        "the notebook drifted from its generator: python examples/make_compare_notebook.py --force"
    code = [cell for cell in committed.cells if cell.cell_type == "code"]
    assert all(not cell.outputs and cell.execution_count is None for cell in code), \
        "commit the notebook without outputs"


def _setup(monkeypatch, cwd, **env):
    """Run the notebook's first code cell here, in ``cwd`` with ``env``; its namespace."""
    for name in ENV:
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, str(value))
    monkeypatch.chdir(cwd)
    source = next(s for kind, s in _cells(nbformat.read(NOTEBOOK, as_version=4)) if kind == "code")
    namespace = {}
    exec(compile(source, "setup cell", "exec"), namespace)
    return namespace


def test_setup_finds_the_checkout_from_a_subfolder_and_figures_go_to_a_temporary_folder(
        tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    ns = _setup(monkeypatch, ROOT / "examples")  # `jupyter execute` runs it here
    assert ns["ROOT"] == ROOT
    assert ns["FIGURES"] == tmp_path / "tmp" / "vrr-compare-figures"
    assert not (ROOT / "examples" / "examples").exists()

    repo = tmp_path / "repo"  # going up from the working directory wins over where vrr lives
    (repo / "wavefronts").mkdir(parents=True)
    (repo / "pyproject.toml").touch()
    (repo / "a" / "b").mkdir(parents=True)
    assert _setup(monkeypatch, repo / "a" / "b")["ROOT"] == repo


def test_setup_honours_its_environment(tmp_path, monkeypatch):
    assert _setup(monkeypatch, tmp_path, VRR_WRITE_FIGURES=1)["FIGURES"] == \
        ROOT / "examples" / "figures"
    assert _setup(monkeypatch, tmp_path, VRR_FIGURES=tmp_path / "f")["FIGURES"] == tmp_path / "f"
    assert _setup(monkeypatch, tmp_path, VRR_ROOT=ROOT)["ROOT"] == ROOT
    with pytest.raises(FileNotFoundError, match="VRR_ROOT"):
        _setup(monkeypatch, ROOT, VRR_ROOT=tmp_path)
    with pytest.raises(ValueError, match="not both"):
        _setup(monkeypatch, tmp_path, VRR_FIGURES=tmp_path, VRR_WRITE_FIGURES=1)


def test_notebook_runs_from_elsewhere_and_leaves_the_checkout_alone(tmp_path, monkeypatch):
    before = _git_status()
    cwd, figures = tmp_path / "cwd", tmp_path / "figures"
    cwd.mkdir()
    for name in ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("VRR_FIGURES", str(figures))
    monkeypatch.setenv("VRR_NOTEBOOK_SIZE", "64")
    monkeypatch.setenv("VRR_NOTEBOOK_RAYS", "48")
    monkeypatch.setenv("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    # The kernel inherits this environment: it imports vrr from this checkout.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [
        str(ROOT), os.environ.get("PYTHONPATH")])))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(cwd)}})
    client.execute()

    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    printed = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert f"repository: {ROOT}" in printed  # no VRR_ROOT, not under the checkout: vrr's own
    for name in FIGURES:
        assert (figures / f"{name}.png").stat().st_size > 10_000
    assert list(cwd.iterdir()) == []  # nothing relative to the working directory
    if before is not None:
        assert _git_status() == before
