"""A user's mistakes on the command line: one line on stderr naming the file or flag, exit 2.

Never a traceback, an "internal error" (exit 1), a hang or a partial file left behind. Each test
is a mistake an audit found, on a tiny scene so that it is cheap.
"""

import functools
import os
import signal
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
from conftest import write_uint16_png

from vrr.cli import main
from vrr.errors import VrrInputError
from vrr.scenes.io import write_exr_rgbz, write_image
from vrr.scenes.scene import scene_from_arrays

#: A cheap aberration-free render: one wavelength, 2° over 16 px.
CHEAP = ["--monochromatic-nm", "555", "--quiet"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys, *argv):
    """Run ``vrr argv`` and return its one-line error (asserting exit 2, one line, no trace)."""
    code, _, err = run(capsys, *argv)
    assert code == 2, err
    assert err.startswith("vrr: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and "internal error" not in err
    return err


@pytest.fixture
def exr(tmp_path):
    """A 16×12 EXR scene, 1–4 m across, 2° wide: ``exr(depth=…, rgb=…)`` writes another."""

    def make(depth=None, rgb=None, name="scene.exr"):
        rng = np.random.default_rng(0)
        rgb = rng.uniform(0.1, 0.9, (12, 16, 3)) if rgb is None else rgb
        depth = np.broadcast_to(np.linspace(1, 4, 16), (12, 16)) if depth is None else depth
        return write_exr_rgbz(tmp_path / name, np.asarray(rgb, np.float32),
                              np.asarray(depth, np.float32), fov_deg=2.0)

    return make


def simulate_args(scene, out, *extra):
    return ["simulate", "--scene", scene, "--out", out, *CHEAP, *extra]


# --- 1. values no eye or scene can have --------------------------------------------------------

def test_colour_brighter_than_any_scene_is_refused(exr, tmp_path, capsys):
    scene = exr(rgb=np.full((12, 16, 3), 3e38), depth=np.full((12, 16), 3e38))
    err = refused(capsys, *simulate_args(scene, tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2"))
    assert "scene.exr" in err and "exceed" in err


def test_depth_nearer_than_a_centimetre_is_refused_with_its_count(exr, tmp_path, capsys):
    scene = exr(depth=np.full((12, 16), 1e-30))
    err = refused(capsys, *simulate_args(scene, tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2"))
    assert "scene.exr: 192 pixel(s) nearer than 1 cm" in err and "--depth-scale-m" in err


@pytest.mark.parametrize(("extra", "flag"), [
    (["--pupil-mm", "1e9", "--focus-m", "2"], "--pupil-mm"),
    (["--pupil-mm", "1e-9", "--focus-m", "2"], "--pupil-mm"),
    (["--pupil-mm", "3", "--focus-m", "2", "--step-d", "1e9"], "--step-d"),
    (["--pupil-mm", "3", "--accommodation-d", "1e9"], "--accommodation-d"),
    (["--pupil-mm", "3", "--focus-m", "2", "--accommodation-max-d", "1e9"],
     "--accommodation-max-d"),
    (["--optics", "thinlens", "--aperture-mm", "1e9", "--focus-m", "2"], "--aperture-mm"),
])
def test_values_beyond_any_eye_are_refused_naming_the_flag(exr, tmp_path, capsys, extra, flag):
    argv = ["simulate", "--scene", exr(), "--out", tmp_path / "o.png", "--quiet", *extra]
    if "--optics" not in extra:
        argv += ["--monochromatic-nm", "555"]
    assert flag in refused(capsys, *argv)
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("pupil", ["1e9", "1e-9"])
def test_psf_pupil_beyond_any_eye_is_refused(tmp_path, capsys, pupil):
    err = refused(capsys, "psf", "--pupil-mm", pupil, "--wavelength-nm", "555",
                  "--pixel-arcmin", "1", "--size", "41", "--out", tmp_path / "p.npy")
    assert "--pupil-mm" in err


def test_a_psf_array_beyond_any_memory_is_refused_before_it_is_allocated(tmp_path, capsys):
    err = refused(capsys, "psf", "--pupil-mm", "3", "--wavelength-nm", "555",
                  "--pixel-arcmin", "1", "--size", "1000000000", "--out", tmp_path / "p.npy")
    assert "--size 1000000000" in err and "TiB" in err


def test_a_field_of_view_that_makes_the_blur_absurd_is_refused(exr, tmp_path, capsys):
    err = refused(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2", "--fov-deg", "1e-9"))
    assert "px across" in err and "--fov-deg" in err and "16×12" in err


def test_an_output_folder_that_cannot_be_written(exr, tmp_path, capsys):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        out = folder / "o.png"
        if os.access(folder, os.W_OK):  # root writes anywhere: a folder no one can write in
            out = "/proc/vrr-misuse-test.png"
        err = refused(capsys, *simulate_args(exr(), out, "--pupil-mm", "3", "--focus-m", "2"))
        assert str(out) in err
        assert os.listdir(folder) == []
    finally:
        folder.chmod(0o700)


def test_an_output_whose_parent_is_a_file(exr, tmp_path, capsys):
    scene = exr()
    err = refused(capsys, *simulate_args(scene, scene / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2"))
    assert "not a folder" in err


# --- 2. scenes whose kernels cannot fit ----------------------------------------------------------

def test_millimetre_depths_down_to_2mm_are_refused_at_once(tmp_path, capsys):
    # the audit's hang: 64×48, a 16-bit depth PNG spanning 2 mm–65 m, ran for over 10 minutes
    write_image(tmp_path / "c.png", np.full((48, 64, 3), 0.5, np.float32))
    write_uint16_png(tmp_path / "d.png", np.linspace(2, 65000, 48 * 64).reshape(48, 64))
    start = time.perf_counter()
    err = refused(capsys, "simulate", "--scene", tmp_path / "c.png", "--depth",
                  tmp_path / "d.png", "--depth-scale-m", "0.001", "--fov-deg", "40",
                  "--pupil-mm", "3", "--focus-m", "2", "--quiet", "--out", tmp_path / "o.png")
    assert time.perf_counter() - start < 30
    assert "d.png" in err and "nearer than 1 cm" in err and "--depth-scale-m" in err


def test_kernels_beyond_the_memory_budget_are_refused_before_they_are_made(exr, tmp_path,
                                                                            capsys):
    depth = np.full((12, 16), 2.0)
    depth[:4, :4] = 0.01  # 100 D: each PSF needs 1.5 GiB of FFT buffers at 3 mm
    start = time.perf_counter()
    err = refused(capsys, "simulate", "--scene", exr(depth=depth), "--pupil-mm", "3",
                  "--focus-m", "2", "--fov-deg", "40", "--max-memory-gb", "0.5", "--quiet",
                  "--out", tmp_path / "o.png")
    assert time.perf_counter() - start < 30
    assert "depth 0.01 m" in err and "ΔD -99" in err
    assert "--max-memory-gb" in err and "--pupil-mm" in err and "`" not in err


def test_the_api_refuses_near_depths_and_absurd_blur():
    from vrr.methods.slices import simulate

    near = scene_from_arrays(np.ones((4, 4, 3)), np.full((4, 4), 0.005), fov_deg=2.0)
    with pytest.raises(VrrInputError, match=r"16 pixel\(s\) nearer than 1 cm"):
        simulate(near, pupil_mm=3.0, focus_m=1.0, monochromatic_nm=555)
    tiny = scene_from_arrays(np.ones((4, 4, 3)), np.full((4, 4), 1.0), fov_deg=1e-9)
    with pytest.raises(VrrInputError, match="px across.*`fov_deg`"):
        simulate(tiny, pupil_mm=3.0, focus_m=2.0, monochromatic_nm=555)


def test_kernels_that_fit_but_cost_minutes_are_announced():
    from vrr.methods.slices import SlowRenderWarning, check_blur
    from vrr.optics.eye_optics import EyeOptics

    depth = np.full((12, 16), 2.0)
    depth[:4, :4] = 0.01
    scene = scene_from_arrays(np.ones((12, 16, 3)), depth, fov_deg=40.0)
    optics = EyeOptics(pupil_mm=3.0, focus_m=2.0)  # 31 wavelengths a channel
    with pytest.warns(SlowRenderWarning, match=r"ΔD -99.*\(depth 0.01 m\).*may take minutes"):
        check_blur(scene, optics, step_d=0.125, max_memory_bytes=2**36)


# --- 3. one line, whatever the libraries say ---------------------------------------------------

def _png_chunk(kind, data):
    body = kind + data
    return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)


def _broken_images(tmp_path):
    huge = tmp_path / "huge.png"  # declares 100000×100000
    header = struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
    huge.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
                     + _png_chunk(b"IDAT", zlib.compress(b"\0" * 100)) + _png_chunk(b"IEND", b""))
    rng = np.random.default_rng(1)
    paths = [huge]
    for name in ("cut.png", "cut.tif"):
        whole = write_image(tmp_path / ("whole" + name[3:]), rng.uniform(0, 1, (64, 64, 3)))
        data = whole.read_bytes()
        (tmp_path / name).write_bytes(data[:len(data) // 2])
        paths.append(tmp_path / name)
    return paths


@pytest.mark.parametrize("which", [0, 1, 2], ids=["100000x100000.png", "cut.png", "cut.tif"])
def test_broken_images_give_one_line_even_from_libpng(tmp_path, capfd, which):
    path = _broken_images(tmp_path)[which]
    code = main(["simulate", "--scene", str(path), "--fov-deg", "40", "--pupil-mm", "3",
                 "--focus-m", "2", "--quiet", "--out", str(tmp_path / "o.png")])
    _, err = capfd.readouterr()  # file-descriptor level: what libpng prints itself included
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("vrr: error: ") and path.name in err, err


def test_a_multi_line_error_from_anywhere_is_printed_on_one_line(exr, tmp_path, capsys,
                                                                  monkeypatch):
    import vrr.scenes.scene

    def broken(*args, **kwargs):
        raise VrrInputError("scene.exr: first line\nsecond line\n  third")

    monkeypatch.setattr(vrr.scenes.scene, "load_scene", broken)
    err = refused(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2"))
    assert err == "vrr: error: scene.exr: first line second line third\n"


# --- 4. interrupted and killed writes ----------------------------------------------------------

_SLOW_WRITER = r"""
import sys, time
import numpy as np
from vrr.cli import main

def slow_save(path, array):
    with open(path, "wb") as fh:
        fh.write(b"half a file")
    print("writing", flush=True)
    time.sleep(60)

np.save = slow_save
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    out = tmp_path / "p.npy"
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_WRITER, "psf", "--pupil-mm", "3", "--wavelength-nm", "555",
         "--pixel-arcmin", "1", "--size", "81", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "writing\n"
        assert len(os.listdir(tmp_path)) == 1  # the temporary file, being written
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 143
    assert err == "vrr: terminated\n"
    assert os.listdir(tmp_path) == []


def test_stale_temporary_files_of_killed_runs_are_removed(tmp_path, capsys):
    stale = tmp_path / ".p.vrr-tmp-abcd1234.npy"
    fresh = tmp_path / ".q.vrr-tmp-efgh5678.npy"  # another run's, being written now
    other = tmp_path / ".p.notvrr.npy"
    for f in (stale, fresh, other):
        f.write_bytes(b"partial")
    an_hour_ago = time.time() - 3600
    os.utime(stale, (an_hour_ago, an_hour_ago))
    os.utime(other, (an_hour_ago, an_hour_ago))
    code, _, err = run(capsys, "psf", "--pupil-mm", "3", "--wavelength-nm", "555",
                       "--pixel-arcmin", "1", "--size", "41", "--out", tmp_path / "p.npy")
    assert code == 0, err
    assert sorted(os.listdir(tmp_path)) == sorted([fresh.name, other.name, "p.npy"])


def test_a_dangling_symlink_at_the_output_needs_force(tmp_path, capsys):
    out = tmp_path / "p.npy"
    out.symlink_to(tmp_path / "nowhere.npy")
    argv = ["psf", "--pupil-mm", "3", "--wavelength-nm", "555", "--pixel-arcmin", "1",
            "--size", "41", "--out", out]
    assert "--force" in refused(capsys, *argv)
    assert out.is_symlink()
    assert run(capsys, *argv, "--force")[0] == 0
    assert not out.is_symlink() and np.load(out).shape == (41, 41)


# --- 5. what no eye can do --------------------------------------------------------------------

def test_accommodation_beyond_any_eye_is_refused(exr, tmp_path, capsys):
    err = refused(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                         "--accommodation-d", "50"))
    assert "--accommodation-d" in err and "at most 25 D" in err


def test_a_fixation_nearer_than_4cm_is_refused(exr, tmp_path, capsys):
    err = refused(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "0.01"))
    assert "--focus-m" in err and "0.04 m" in err and "`" not in err


def test_a_fixation_beyond_the_amplitude_warns_that_the_eye_cannot_reach_it(exr, tmp_path,
                                                                          capsys):
    code, _, err = run(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                              "--focus-m", "0.4", "--age", "60"))
    assert code == 0, err
    assert err.count("\n") == 1 and err.startswith("vrr: warning: fixating 0.4 m")
    assert "cannot reach" in err and "clamped to 0.5 D" in err


def test_eye_state_refuses_and_warns_in_the_api():
    from vrr.optics.eye import Eye
    from vrr.optics.focus import AccommodationWarning, eye_state

    eye = Eye.aberration_free()
    with pytest.raises(VrrInputError, match="`accommodation_d` must be at most 25 D"):
        eye_state(eye, pupil_mm=3.0, accommodation_d=50)
    with pytest.raises(VrrInputError, match="`focus_m` must be at least 0.04 m"):
        eye_state(eye, pupil_mm=3.0, focus_m=0.01)
    with pytest.raises(VrrInputError, match="`pupil_mm` must be at most 10 mm"):
        eye_state(eye, pupil_mm=1e9, focus_m=1.0)
    with pytest.warns(AccommodationWarning, match="cannot reach it; A is clamped to 2 D"):
        a, _, amp = eye_state(eye, pupil_mm=3.0, focus_m=0.1, accommodation_max_d=2.0)
    assert a == amp == 2.0


# --- 6. the command line itself ----------------------------------------------------------------

def test_options_the_method_does_not_use_are_refused(exr, tmp_path, capsys):
    base = simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3", "--focus-m", "2")
    err = refused(capsys, *base, "--method", "shinya", "--step-d", "0.5", "--tile-px", "64")
    assert "--step-d, --tile-px" in err and "shinya" in err
    assert "--max-memory-gb" in refused(capsys, *base, "--method", "rokita",
                                        "--max-memory-gb", "1")


def test_a_step_given_to_potmesil_is_the_step_it_uses(exr, tmp_path, capsys, monkeypatch):
    from vrr import methods

    calls = []
    real = methods.METHODS["potmesil"]

    @functools.wraps(real)
    def spy(scene, optics, **options):
        calls.append(options)
        return real(scene, optics, **options)

    monkeypatch.setitem(methods.METHODS, "potmesil", spy)
    code, _, err = run(capsys, "simulate", "--scene", exr(), "--optics", "thinlens",
                       "--aperture-mm", "4", "--focus-m", "2", "--method", "potmesil",
                       "--step-d", "0.125", "--quiet", "--out", tmp_path / "o.png")
    assert code == 0, err
    assert calls[0]["step_d"] == 0.125


def test_version_and_bare_usage(capsys):
    code, out, err = run(capsys, "--version")
    assert code == 0 and out == "vrr 0.1.0\n"
    code, out, err = run(capsys)
    assert code == 2 and out == ""
    assert "vrr COMMAND --help" in err and "simulate" in err and len(err.splitlines()) <= 6


def test_errors_name_the_flag_not_the_parameter(exr, tmp_path, capsys):
    err = refused(capsys, *simulate_args(exr(), tmp_path / "o.png", "--pupil-mm", "3",
                                         "--focus-m", "2", "--age", "200"))
    assert "--age must be" in err and "`" not in err


def test_explain_says_neither_nothing_nor_a_warning_twice(exr, tmp_path, capsys):
    scene = exr(depth=np.full((12, 16), 2.0))
    code, _, err = run(capsys, *simulate_args(scene, tmp_path / "a.png", "--pupil-mm", "3",
                                              "--focus-m", "2", "--explain"))
    assert code == 0, err
    assert "slice plan" in err and "skipped no slice" not in err
    code, _, err = run(capsys, "simulate", "--scene", scene, "--optics", "thinlens",
                       "--aperture-mm", "4", "--focus-m", "2", "--method", "reference",
                       "--explain", "--quiet", "--out", tmp_path / "b.png")
    assert code == 0, err
    assert err.count("a plain RGB-D image") == 1 and "vrr: warning: scene: a plain" in err


@pytest.mark.parametrize("command", ["simulate", "compare"])
def test_an_existing_output_is_named_before_any_work(tmp_path, command):
    # before: the scene and the renderers (scipy, skimage; 1.4 s) were loaded first
    out = tmp_path / "o.png"
    out.write_bytes(b"precious")
    probe = ("import sys; from vrr.cli import main; code = main(sys.argv[1:]); "
             "print('vrr.methods' in sys.modules, 'skimage' in sys.modules); sys.exit(code)")
    res = subprocess.run([sys.executable, "-c", probe, command, "--scene", "demo:motorcycle",
                          "--pupil-mm", "3", "--focus-m", "2", "--out", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr == f"vrr: error: {out}: already exists; pass --force to replace it\n"
    assert res.stdout == "False False\n"  # neither the renderers nor the scene were loaded
    assert out.read_bytes() == b"precious"


# --- 7. the README's outputs are not committed by accident -------------------------------------

def test_the_readme_outputs_are_ignored_by_git():
    names = ["myope_sees.png", "my_eye.csv", "seen.png", "shinya.png", "compare.png",
             "out/seen.png"]
    try:
        res = subprocess.run(["git", "check-ignore", *names], capture_output=True, text=True,
                             cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    except OSError:
        pytest.skip("git is not installed")
    if res.returncode == 128:
        pytest.skip("not a git checkout")
    assert res.stdout.split() == names



@pytest.mark.parametrize("command", ["eye", "psf"])
def test_coefficients_beyond_any_eye_are_refused_not_overflowed(tmp_path, capsys, command):
    # 1e308 µm of defocus overflowed the best-focus search: "cannot convert float NaN to integer"
    eye = tmp_path / "eye.txt"
    eye.write_text("0\n0\n0\n0\n1e308\n")
    given = ["--eye-pupil-mm", "6", "--eye-wavelength-nm", "550", "--pupil-mm", "4"]
    argv = ["eye", str(eye), *given] if command == "eye" else [
        "psf", "--eye", str(eye), *given, "--wavelength-nm", "550", "--pixel-arcmin", "1",
        "--size", "33", "--out", str(tmp_path / "p.npy")]
    err = refused(capsys, *argv)
    assert "j = 4" in err and "units" in err


def test_a_defocus_beyond_any_depth_is_refused(tmp_path, capsys):
    from vrr.optics.psf import psf_from_coefficients

    err = refused(capsys, "psf", "--pupil-mm", "4", "--wavelength-nm", "550",
                  "--pixel-arcmin", "1", "--size", "33", "--defocus-d", "1e308",
                  "--out", str(tmp_path / "p.npy"))
    assert "--defocus-d" in err
    with pytest.raises(VrrInputError, match="coefficients_um"):
        psf_from_coefficients([0, 0, 0, 0, 1e308], pupil_mm=4.0, wavelength_nm=550.0,
                              pixel_arcmin=1.0, size=33)


def test_a_writer_given_its_arguments_swapped_names_the_file_name(tmp_path):
    """write_image(path, pixels) and write_npy_lightfield(path, lightfield) called the other way
    round say which argument is the file name, instead of failing inside pathlib."""
    import numpy as np

    import vrr

    with pytest.raises(VrrInputError, match="`path` must be a file name.*ndarray"):
        vrr.write_image(np.zeros((2, 2, 3)), str(tmp_path / "x.png"))
    field = vrr.LightField(np.zeros((1, 1, 2, 2, 3), np.float32), 1.0, 0.01, 2.0)
    with pytest.raises(VrrInputError, match="`path` must be a file name.*LightField"):
        vrr.write_npy_lightfield(field, str(tmp_path / "x.npy"))
    assert not list(tmp_path.iterdir())


def test_an_eye_file_that_is_no_file_name_is_named():
    import vrr

    for bad in (None, 3):
        with pytest.raises(VrrInputError, match="`path` must be a file name"):
            vrr.Eye.from_file(bad)
    eye = vrr.Eye.from_file("wavefronts/case_myope_-3D.csv")
    with pytest.raises(VrrInputError, match="`pupil_mm`"):
        eye.refraction(pupil_mm=[4.0, 5.0])


def test_a_folder_given_as_a_scene_says_it_is_a_folder(tmp_path, capsys):
    folder = tmp_path / "scene.png"
    folder.mkdir()
    err = refused(capsys, "simulate", "--scene", str(folder), "--pupil-mm", "4",
                  "--focus-m", "3", "--out", str(tmp_path / "o.png"))
    assert "is a folder; give an image file" in err


def test_a_light_field_prints_its_geometry_not_its_views():
    import numpy as np

    import vrr

    text = repr(vrr.LightField(np.zeros((3, 3, 4, 5, 3), np.float32), 2.0, 0.01, 2.0))
    assert text.startswith("LightField(3×3 views of 5×4 px") and len(text) < 200


def test_api_requests_that_cannot_be_met_name_the_parameter(tmp_path):
    """An empty wavelength list, a light field larger than the machine's memory, a side-car
    whose view count is not its array's: one VrrInputError each, naming what to change."""
    import json

    import numpy as np

    import vrr
    from vrr.lightfield.formats import read_npy_lightfield
    from vrr.scenes.layers import layered_scene, plane, texture

    eye = vrr.Eye.from_file("wavefronts/case_myope_-3D.csv")
    with pytest.raises(VrrInputError, match="`wavelengths_nm` is empty"):
        vrr.PsfBank(eye, pupil_mm=4.0, wavelengths_nm=[], pixel_arcmin=1.0)
    scene = layered_scene([plane(texture("brick", shape=(8, 8)), depth_m=2.0)],
                          pixel_pitch_rad=0.01)
    with pytest.raises(VrrInputError, match=r"`views` 10001×10001: .* GiB, more than"):
        vrr.lightfield_from_layers(scene, views=10001, baseline_mm=1.0, focus_distance_m=2.0)
    field = vrr.LightField(np.zeros((3, 3, 4, 5, 3), np.float32), 1.0, 0.01, 2.0)
    path = vrr.write_npy_lightfield(tmp_path / "f.npy", field)
    side = tmp_path / "f.json"
    meta = json.loads(side.read_text())
    assert meta["views"] == [3, 3]
    side.write_text(json.dumps(dict(meta, views=[7, 7])))
    with pytest.raises(VrrInputError, match=r"views \[7, 7\], but f.npy holds 3×3 views"):
        read_npy_lightfield(path)


def test_a_negative_value_after_a_flag_is_shown_how_to_write(tmp_path, capsys):
    """argparse takes "-1,-1" after --position-mm for a flag: the message says how to write it."""
    err = refused(capsys, "lightfield", "view", str(tmp_path / "lf.npy"), "--position-mm",
                  "-1,-1", "--out", str(tmp_path / "v.png"))
    assert "--position-mm: expected one argument; a negative value is written " \
           "--position-mm=VALUE (e.g. --position-mm=-1,2)" in err
