"""vrr cohort: eyes rendered on a 2-worker Dask LocalCluster equal single-process
vrr.simulate bit for bit; a rerun resumes without rewriting; failed eyes are recorded and the
rest go on."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from distributed import LocalCluster

import vrr
from vrr.population.cohort import eye_tasks, run_cohort
from vrr.scenes.io import read_image, write_exr_rgbz
from vrr.wavefront.coefficients import CoefficientRecord, write_eye

ROOT = Path(__file__).resolve().parent.parent
#: Small and monochromatic so that a render takes a fraction of a second.
EYE_OPTIONS = dict(pupil_mm=4.0, focus_m=1.0, monochromatic_nm=550.0)
SETTINGS = {"eye_options": EYE_OPTIONS, "render_options": {"step_d": 0.25}, "method": "slices"}


def tiny_scene():
    rng = np.random.default_rng(0)
    rgb = rng.random((20, 28, 3)).astype(np.float32)
    depth = np.where(np.arange(28)[None, :] < 14, 0.5, 3.0) * np.ones((20, 1))
    return vrr.scene_from_arrays(rgb, depth, fov_deg=2.0)


@pytest.fixture(scope="module")
def cluster():
    import logging

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as c:
        yield c


def _mtimes(folder):
    return {p.name: p.stat().st_mtime_ns for p in sorted(Path(folder).glob("*"))}


def test_four_virtual_eyes_on_two_workers_equal_simulate_bit_for_bit(tmp_path, cluster):
    scene = tiny_scene()
    tasks = eye_tasks("virtual:4:3", out=tmp_path)
    result = run_cohort(scene, tasks, out=tmp_path, settings=SETTINGS,
                        scheduler=cluster.scheduler_address)
    assert (result.rendered, result.failed) == (4, 0)
    assert len(cluster.scheduler.workers) == 2
    stack = []
    for t in tasks:
        got, _, _ = read_image(tmp_path / "images" / f"{t.name}.exr")
        eye = vrr.Eye.from_file(tmp_path / "eyes" / f"{t.name}.csv")
        want = vrr.simulate(scene, eye, step_d=0.25, **EYE_OPTIONS)
        np.testing.assert_array_equal(got, want)
        stack.append(want)
    stack = np.array(stack)
    mean, _, _ = read_image(tmp_path / "mean.exr")
    np.testing.assert_allclose(mean, stack.mean(axis=0), rtol=1e-6, atol=1e-7)
    p90, _, _ = read_image(tmp_path / "p90.exr")
    np.testing.assert_allclose(p90, np.percentile(stack, 90, axis=0), rtol=1e-6, atol=1e-7)
    assert (p90 >= mean - 1e-6).all()
    doc = json.loads((tmp_path / "cohort.json").read_text())
    assert [r["eye"] for r in doc["eyes"]] == [t.name for t in tasks]
    assert {r["status"] for r in doc["eyes"]} == {"ok"}
    assert all(r["seconds"] > 0 and r["error"] == "" for r in doc["eyes"])

    # A rerun of the finished cohort renders nothing and rewrites no per-eye output.
    before = _mtimes(tmp_path / "images"), _mtimes(tmp_path / "eyes")
    again = run_cohort(scene, eye_tasks("virtual:4:3", out=tmp_path), out=tmp_path,
                       settings=SETTINGS, scheduler=cluster.scheduler_address)
    assert (again.rendered, again.skipped, again.failed) == (0, 4, 0)
    assert (_mtimes(tmp_path / "images"), _mtimes(tmp_path / "eyes")) == before
    # Resumed after a loss: only the missing eye is rendered, to the same pixels.
    (tmp_path / "images" / "virtual_0002_OD.exr").unlink()
    resumed = run_cohort(scene, eye_tasks("virtual:4:3", out=tmp_path), out=tmp_path,
                         settings=SETTINGS, scheduler=cluster.scheduler_address)
    assert (resumed.rendered, resumed.skipped) == (1, 3)
    got, _, _ = read_image(tmp_path / "images" / "virtual_0002_OD.exr")
    np.testing.assert_array_equal(got, stack[2])
    # Other settings in the same folder are refused before any work.
    other = dict(SETTINGS, eye_options=dict(EYE_OPTIONS, pupil_mm=3.0))
    with pytest.raises(vrr.VrrInputError, match="other settings.*eye_options"):
        run_cohort(scene, eye_tasks("virtual:4:3", out=tmp_path), out=tmp_path,
                   settings=other, scheduler=cluster.scheduler_address)


def test_failed_eyes_are_recorded_and_the_rest_go_on(tmp_path, cluster):
    eyes = tmp_path / "eyes"
    eyes.mkdir()
    (eyes / "a_garbled.csv").write_text("# pupil_mm: 6\nnot a number\n")
    small = CoefficientRecord(np.r_[0, 0, 0, 0, 0.1], pupil_mm=3.0, wavelength_nm=550.0,
                              side="OD")
    write_eye(eyes / "b_small_pupil.csv", small)  # measured over 3 mm, asked for 4
    write_eye(eyes / "c_good.csv", CoefficientRecord(np.r_[0, 0, 0, 0, 0.1], pupil_mm=6.0,
                                                     wavelength_nm=550.0, side="OS"))
    out = tmp_path / "out"
    result = run_cohort(tiny_scene(), eye_tasks(eyes, out=out), out=out, settings=SETTINGS,
                        scheduler=cluster.scheduler_address)
    records = {r["eye"]: r for r in result.records}
    assert result.failed == 2
    assert records["c_good"]["status"] == "ok"
    assert (out / "images" / "c_good.exr").exists()
    for name, phrase in (("a_garbled", "a_garbled.csv"), ("b_small_pupil", "3 mm")):
        rec = records[name]
        assert rec["status"] == "failed" and rec["output"] is None
        assert phrase in rec["error"] and "\n" not in rec["error"]
    assert not (out / "images" / "b_small_pupil.exr").exists()
    doc = json.loads((out / "cohort.json").read_text())
    assert (doc["ok"], doc["failed"]) == (1, 2)
    # A rerun tries the failed eyes again (they have no image) and skips the good one; with
    # force it redoes that one too.
    again = run_cohort(tiny_scene(), eye_tasks(eyes, out=out), out=out, settings=SETTINGS,
                       scheduler=cluster.scheduler_address)
    assert (again.rendered, again.skipped, again.failed) == (0, 1, 2)
    forced = run_cohort(tiny_scene(), eye_tasks(eyes, out=out), out=out, settings=SETTINGS,
                        scheduler=cluster.scheduler_address, force=True)
    assert (forced.rendered, forced.skipped, forced.failed) == (1, 0, 2)


def test_the_command_runs_its_own_local_cluster_and_exits_2_on_failures(tmp_path):
    scene = tiny_scene()
    write_exr_rgbz(tmp_path / "scene.exr", scene.rgb, scene.depth_m, fov_deg=2.0)
    eyes = tmp_path / "eyes"
    eyes.mkdir()
    write_eye(eyes / "good.csv", CoefficientRecord(np.r_[0, 0, 0, 0, 0.1], pupil_mm=6.0,
                                                   wavelength_nm=550.0, side="OD"))
    (eyes / "bad.csv").write_text("# pupil_mm: 6\n1,2,oops\n")
    argv = [sys.executable, "-m", "vrr.cli", "cohort", "--eyes", str(eyes), "--scene",
            str(tmp_path / "scene.exr"), "--pupil-mm", "4", "--focus-m", "1",
            "--monochromatic-nm", "550", "--step-d", "0.25", "--workers", "1", "--explain",
            "--out", str(tmp_path / "out")]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("vrr: error: 1 of 2 eyes failed"), res.stderr
    assert "LocalCluster of 1 worker process(es)" in res.stderr
    assert "vrr cohort: " in res.stderr and "bad failed: " in res.stderr  # a line per eye
    assert "Traceback" not in res.stderr
    (eyes / "bad.csv").unlink()
    res = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "0 rendered, 1 already done" in res.stderr


def test_a_refused_cohort_leaves_no_folders_behind(tmp_path, capsys):
    """Too many virtual eyes is refused before any is drawn, with its own reason (it was an
    'out of memory … a smaller image' message), and the output folder the run would have made
    is not left behind, empty."""
    from vrr.cli.main import main

    out = tmp_path / "study"
    code = main(["cohort", "--eyes", "virtual:100000000", "--scene", "demo:motorcycle",
                 "--pupil-mm", "4", "--focus-m", "3", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "at most 100000 virtual eyes" in err and err.count("\n") == 1, err
    assert not out.exists()
