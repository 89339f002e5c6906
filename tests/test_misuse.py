"""A user's mistakes on the command line: one line on stderr naming the file or flag, exit 2.

Never a traceback, an "internal error" (exit 1), a hang or a partial file left behind. Each test
is a mistake an audit found, on a tiny scene so that it is cheap.
"""

import os
import struct
import time
import zlib

import numpy as np
import OpenImageIO as oiio
import pytest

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

def _uint16_png(path, counts):
    counts = np.asarray(counts, dtype=np.uint16)
    spec = oiio.ImageSpec(counts.shape[1], counts.shape[0], 1, "uint16")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(counts[:, :, np.newaxis])
    out.close()


def test_millimetre_depths_down_to_2mm_are_refused_at_once(tmp_path, capsys):
    # the audit's hang: 64×48, a 16-bit depth PNG spanning 2 mm–65 m, ran for over 10 minutes
    write_image(tmp_path / "c.png", np.full((48, 64, 3), 0.5, np.float32))
    _uint16_png(tmp_path / "d.png", np.linspace(2, 65000, 48 * 64).reshape(48, 64))
    start = time.perf_counter()
    err = refused(capsys, "simulate", "--scene", tmp_path / "c.png", "--depth",
                  tmp_path / "d.png", "--depth-scale-m", "0.001", "--fov-deg", "40",
                  "--pupil-mm", "3", "--focus-m", "2", "--quiet", "--out", tmp_path / "o.png")
    assert time.perf_counter() - start < 30
    assert "d.png" in err and "nearer than 1 cm" in err and "--depth-scale-m" in err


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


# --- 4. interrupted and killed writes ----------------------------------------------------------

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
