"""Patient simulation with real eye kernels: exact answers the slicing engine must reproduce."""

import math

import numpy as np
import pytest
from scipy.signal import fftconvolve

from vrr.cli.main import main
from vrr.errors import VrrInputError
from vrr.methods.quality import preset
from vrr.methods.slices import EYE_OPTIONS, simulate
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.optics.focus import AccommodationWarning
from vrr.optics.psf import psf
from vrr.scenes.io import read_image, write_exr_rgbz
from vrr.scenes.scene import demo_scene, scene_from_arrays

PITCH_RAD = 2.0 * math.pi / (180 * 60)  # 2′ pixels
EYE = Eye.from_file("wavefronts/isetbio_eye2.csv")


def render_with_state(s, eye, **kw):
    """simulate() through an explicit EyeOptics: the image, the eye's state and kernel sizes."""
    opts = {k: kw.pop(k) for k in list(kw) if k in EYE_OPTIONS}
    if "quality" in kw:
        opts["wavelengths_per_channel"] = preset(kw["quality"]).wavelengths_per_channel
    optics = EyeOptics(eye, **opts)
    img = simulate(s, optics, **kw)
    channels = s.rgb.shape[2]
    bank = optics.kernel_bank(s.pixel_pitch_rad, channels=channels)
    return img, optics.light(channels)[0], bank.sizes


def scene(rgb, depth):
    rgb = np.asarray(rgb, dtype=np.float32)
    if rgb.ndim == 2:
        rgb = rgb[..., None]
    return scene_from_arrays(rgb, np.asarray(depth, dtype=np.float32), pixel_pitch_rad=PITCH_RAD)


def texture(h, w, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.1, 0.9, (h // 4 + 1, w // 4 + 1, 3))
    return np.kron(base, np.ones((4, 4, 1)))[:h, :w].astype(np.float32)


def test_plane_equals_convolution_with_the_vrr_psf_patient_kernel(tmp_path, capsys):
    # A = 1.5 D, plane at 0.5 m → ΔD = 1.5 − 2 = −0.5 D, a multiple of the 1/8 D step.
    rgb = texture(48, 56)
    img, state, sizes = render_with_state(scene(rgb, np.full((48, 56), 0.5)), EYE, pupil_mm=4.0,
                                          accommodation_d=1.5, monochromatic_nm=550.0,
                                          crop_energy=1.0)
    (d, size), = sizes.items()
    assert d == pytest.approx(-0.5)
    out = tmp_path / "k.npy"
    code = main(["psf", "--eye", "wavefronts/isetbio_eye2.csv", "--pupil-mm", "4",
                 "--wavelength-nm", "550", "--defocus-d", "-0.5", "--view", "patient",
                 "--pixel-arcmin", "2", "--size", str(size), "--aliasing", "kernel",
                 "--out", str(out)])
    capsys.readouterr()
    assert code == 0
    k = np.load(out)
    r = size // 2
    for c in range(3):
        ref = fftconvolve(np.pad(rgb[..., c], r, mode="edge"), k, mode="valid")
        np.testing.assert_allclose(img[..., c], ref, atol=2e-5)


@pytest.mark.parametrize("lca", [True, False])
def test_white_world_stays_white_over_random_depths(lca):
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.3, 4.0, (40, 40))
    img = simulate(scene(np.ones((40, 40, 3)), depth), EYE, pupil_mm=5.0, focus_m=1.0, lca=lca)
    assert img.dtype == np.float32 and img.shape == (40, 40, 3)
    np.testing.assert_allclose(img, 1.0, atol=1e-5)  # frame edges included


def _bar_scene(bar_depth, back_depth, back_rgb=None):
    h, w = 40, 60
    mask = np.zeros((h, w), bool)
    mask[:, 26:34] = True
    rgb = np.ones((h, w, 3), np.float32) if back_rgb is None else back_rgb.copy()
    rgb[mask] = 0.0
    depth = np.where(mask, bar_depth, back_depth)
    return scene(rgb, depth), mask


@pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")  # same window as the render
def test_in_focus_black_bar_over_blurred_white_background():
    # Fixating the bar at 0.5 m; the background at 4 m is 1.75 D out of focus. The bar is seen
    # through the in-focus PSF (4 mm, λ/D = 0.48′: not a delta at 2′ pixels), so the exact image
    # is 1 − (in-focus PSF ⊛ bar): the blurred background neither bleeds over the bar (no bright
    # halo) nor leaves a gap beside it (no dark halo).
    s, mask = _bar_scene(0.5, 4.0)
    eye = Eye.aberration_free()
    img, state, sizes = render_with_state(s, eye, pupil_mm=4.0, focus_m=0.5, monochromatic_nm=555.0,
                          crop_energy=1.0)
    size = sizes[0.0]
    k0 = psf(eye, pupil_mm=4.0, wavelength_nm=555.0, pixel_arcmin=2.0, size=size, view="patient")
    expected = 1.0 - fftconvolve(np.pad(mask.astype(float), size // 2, mode="edge"), k0,
                                 mode="valid")
    np.testing.assert_allclose(img[..., 0], expected, atol=1e-4)
    assert img[:, 28:32].max() < 3e-3  # the bar stays black: only the diffraction tail
    assert img.max() <= 1.0 + 1e-6  # no bright halo
    np.testing.assert_allclose(img[:, [22, 23, 36, 37]], 1.0, atol=3e-3)  # no dark halo


@pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")
def test_blurred_black_bar_over_in_focus_white_background():
    s, mask = _bar_scene(0.4, 2.0)
    eye = Eye.aberration_free()
    img, state, sizes = render_with_state(s, eye, pupil_mm=4.0, focus_m=2.0, monochromatic_nm=555.0,
                          crop_energy=1.0)
    size = sizes[round(0.5 - 2.5, 9)]
    k = psf(eye, pupil_mm=4.0, wavelength_nm=555.0, pixel_arcmin=2.0, size=size, defocus_d=-2.0,
                view="patient")
    r = size // 2
    blurred = fftconvolve(np.pad(mask.astype(float), r, mode="edge"), k, mode="valid")
    np.testing.assert_allclose(img[..., 0], 1.0 - blurred, atol=1e-3)


def test_depth_ramp_shows_no_seams():
    # a uniform and a smooth surface receding from 0.5 m to 3 m across the image
    h, w = 24, 120
    z = np.broadcast_to(1.0 / np.linspace(2.0, 1 / 3, w), (h, w))
    flat = simulate(scene(np.full((h, w, 3), 0.6), z), EYE, pupil_mm=4.0, focus_m=1.0)
    np.testing.assert_allclose(flat, 0.6, atol=1e-5)
    x = np.linspace(0, 1, w)
    smooth = np.broadcast_to((0.5 + 0.3 * x)[None, :, None], (h, w, 3)).astype(np.float32)
    out = simulate(scene(smooth, z), EYE, pupil_mm=4.0, focus_m=1.0)
    row = out[h // 2, 10:-10, 1]
    steps = np.diff(row)
    assert np.all(steps > 0)  # monotonic: no band or seam
    assert steps.max() < 3 * np.diff(smooth[h // 2, 10:-10, 1]).max()


@pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")  # same window as the render
def test_focus_at_infinity_and_infinite_depth():
    # an aberration-free eye focused at infinity sees a scene at infinity with its in-focus PSF
    s = scene(texture(16, 16), np.full((16, 16), np.inf))
    eye = Eye.aberration_free()
    img, state, sizes = render_with_state(s, eye, pupil_mm=2.0, focus_m=math.inf,
    monochromatic_nm=555.0,
                          crop_energy=1.0)
    assert state.accommodation_d == 0.0
    (d, size), = sizes.items()
    assert d == 0.0
    k = psf(eye, pupil_mm=2.0, wavelength_nm=555.0, pixel_arcmin=2.0, size=size, view="patient")
    ref = fftconvolve(np.pad(s.rgb[..., 0], size // 2, mode="edge"), k, mode="valid")
    np.testing.assert_allclose(img[..., 0], ref, atol=2e-5)


def test_nan_depth_is_filled_by_the_loader_and_never_reaches_the_output(tmp_path):
    depth = np.full((12, 12), 2.0, np.float32)
    depth[3:5, 3:9] = np.nan
    depth[7, 7] = np.inf
    path = tmp_path / "s.exr"
    rgb = texture(12, 12)
    import OpenImageIO  # noqa: F401  (the EXR goes through it)

    d2 = depth.copy()
    d2[3:5, 3:9] = 2.0  # writer refuses NaN; write a valid file, then load with a NaN depth .npy
    write_exr_rgbz(path, rgb, d2, fov_deg=20.0)
    npy = tmp_path / "d.npy"
    np.save(npy, depth)
    from vrr.scenes.scene import load_scene

    s = load_scene(path, depth=npy)
    assert s.filled[3:5, 3:9].all()
    img = simulate(s, EYE, pupil_mm=3.0, focus_m=1.0)
    assert np.all(np.isfinite(img))


def test_one_depth_scene_and_a_one_pixel_image():
    img = simulate(scene(np.full((1, 1, 3), 0.25), np.ones((1, 1))), EYE, pupil_mm=3.0,
                   focus_m=0.3)
    np.testing.assert_allclose(img, 0.25, atol=1e-6)
    grey = simulate(scene(np.full((5, 7), 0.5), np.ones((5, 7))), EYE, pupil_mm=3.0, focus_m=2.0)
    assert grey.shape == (5, 7, 1)
    np.testing.assert_allclose(grey, 0.5, atol=1e-6)


def test_myope_sees_near_better_than_far():
    eye = Eye.from_file("wavefronts/case_myope_-3D.csv")
    rgb = texture(40, 40, seed=3)
    near = simulate(scene(rgb, np.full((40, 40), 1 / 3.0)), eye, pupil_mm=4.0, focus_m=1 / 3.0)
    far = simulate(scene(rgb, np.full((40, 40), 5.0)), eye, pupil_mm=4.0, focus_m=5.0)
    corrected = simulate(scene(rgb, np.full((40, 40), 5.0)), eye, pupil_mm=4.0, focus_m=5.0,
                         correct=True)

    def sharpness(img):
        return float(np.abs(np.diff(img[..., 1], axis=1)).mean())

    assert sharpness(near) > 2 * sharpness(far)
    assert sharpness(corrected) > 2 * sharpness(far)


def test_motorcycle_demo_renders():
    s = demo_scene("motorcycle")
    with pytest.warns(AccommodationWarning, match=r"0\.4 m .* amplitude of 0\.5 D .*cannot reach"):
        img = simulate(s, Eye.from_file("wavefronts/case_presbyope_60y.csv"), pupil_mm=3.0,
                       focus_m=0.4)
    assert img.shape == s.rgb.shape and img.dtype == np.float32
    assert np.all(np.isfinite(img))
    assert img.min() >= 0 and img.max() <= s.rgb.max() + 1e-6
    assert np.abs(img - s.rgb).mean() > 0.005  # a 60-year-old cannot focus at 40 cm


def test_api_errors():
    s = scene(np.ones((4, 4, 3)), np.ones((4, 4)))
    with pytest.raises(VrrInputError, match="exactly one of"):
        simulate(s, EYE, pupil_mm=3.0)
    with pytest.raises(VrrInputError, match="measured pupil"):
        simulate(s, EYE, pupil_mm=7.0, focus_m=1.0)
    with pytest.raises(VrrInputError, match="monochromatic_nm"):
        simulate(s, EYE, pupil_mm=3.0, focus_m=1.0, monochromatic_nm=1500)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_simulate_writes_png_and_exr_and_explains(tmp_path, capsys):
    png, exr = tmp_path / "o.png", tmp_path / "o.exr"
    args = ["simulate", "--scene", "demo:motorcycle", "--eye", "wavefronts/case_astigmat.csv",
            "--pupil-mm", "3", "--focus-m", "3", "--quiet"]
    code, _, err = run(capsys, *args, "--explain", "--out", str(png))
    assert code == 0, err
    assert "slice" in err and "accommodation" in err
    pix, _, meta = read_image(png)
    assert pix.shape == (500, 741, 3) and meta["encoding"] == "srgb"
    code, _, err = run(capsys, *args, "--out", str(exr))
    assert code == 0, err
    lin, _, meta = read_image(exr)
    assert meta["encoding"] == "linear" and np.all(np.isfinite(lin))
    code, _, err = run(capsys, *args, "--out", str(png))
    assert code == 2 and "--force" in err


def test_cli_simulate_user_errors(tmp_path, capsys):
    rgb = tmp_path / "rgb.png"
    from vrr.scenes.io import write_image

    write_image(rgb, np.full((8, 8, 3), 0.5, np.float32))
    depth = tmp_path / "d.npy"
    np.save(depth, np.ones((8, 8), np.float32))
    code, _, err = run(capsys, "simulate", "--scene", str(rgb), "--depth", str(depth),
                       "--pupil-mm", "3", "--focus-m", "1", "--out", str(tmp_path / "o.png"))
    assert code == 2 and "--fov-deg" in err and err.count("\n") == 1
    code, _, err = run(capsys, "simulate", "--scene", str(rgb), "--depth", str(depth),
                       "--fov-deg", "10", "--pupil-mm", "3", "--focus-m", "1", "--out", str(rgb),
                       "--force")
    assert code == 2 and "input" in err
    code, _, err = run(capsys, "simulate", "--scene", str(rgb), "--depth", str(depth),
                       "--fov-deg", "10", "--pupil-mm", "3", "--focus-m", "-1",
                       "--out", str(tmp_path / "o.png"))
    assert code == 2 and "--focus-m" in err
    code, _, err = run(capsys, "simulate", "--scene", str(rgb), "--depth", str(depth),
                       "--fov-deg", "10", "--pupil-mm", "3", "--focus-m", "1", "--age", "200",
                       "--out", str(tmp_path / "o.png"))
    assert code == 2 and "age" in err
    assert not (tmp_path / "o.png").exists()


def test_cli_tiles_when_the_memory_budget_needs_it(tmp_path, capsys):
    base = ["simulate", "--scene", "demo:motorcycle", "--pupil-mm", "3", "--focus-m", "3",
            "--quiet", "--monochromatic-nm", "555"]
    whole, tiled = tmp_path / "whole.exr", tmp_path / "tiled.exr"
    assert run(capsys, *base, "--out", str(whole))[0] == 0
    code, _, err = run(capsys, *base, "--max-memory-gb", "0.05", "--explain", "--out", str(tiled))
    assert code == 0 and "tiles:" in err
    np.testing.assert_allclose(read_image(tiled)[0], read_image(whole)[0], atol=1e-5)
    code, _, err = run(capsys, *base, "--max-memory-gb", "0.001", "--out", str(tmp_path / "x.exr"))
    assert code == 2 and "--max-memory-gb" in err and "MiB" in err


@pytest.mark.parametrize("method", ["slices", "potmesil", "rokita", "shinya"])
def test_cli_thin_lens_camera_with_every_method(tmp_path, capsys, method):
    out = tmp_path / f"{method}.exr"
    code, _, err = run(capsys, "simulate", "--scene", "demo:motorcycle", "--optics", "thinlens",
                       "--aperture-mm", "6", "--focus-m", "2.5", "--method", method, "--quiet",
                       "--out", str(out))
    assert code == 0, err
    img = read_image(out)[0]
    assert img.shape == (500, 741, 3) and np.all(np.isfinite(img))


def test_cli_optics_options_are_checked(tmp_path, capsys):
    base = ["simulate", "--scene", "demo:motorcycle", "--out", str(tmp_path / "o.png")]
    code, _, err = run(capsys, *base, "--optics", "thinlens", "--aperture-mm", "4")
    assert code == 2 and "--focus-m" in err
    code, _, err = run(capsys, *base, "--optics", "thinlens", "--aperture-mm", "4",
                       "--focus-m", "2", "--pupil-mm", "3")
    assert code == 2 and "--pupil-mm" in err and "thinlens" in err
    code, _, err = run(capsys, *base, "--focus-m", "2")
    assert code == 2 and "--pupil-mm is required" in err
    code, _, err = run(capsys, *base, "--pupil-mm", "3", "--focus-m", "2", "--idf", "airy")
    assert code == 2 and "--idf" in err
    code, _, err = run(capsys, *base, "--pupil-mm", "3", "--focus-m", "2", "--method", "magic")
    assert code == 2 and "magic" in err


@pytest.mark.parametrize("quality", ["draft", "standard", "high"])
def test_quality_presets_render_close_to_the_default(quality):
    z = np.broadcast_to(1.0 / np.linspace(2.0, 0.5, 32), (24, 32))  # a plane, 0.5 → 2 m
    s = scene(texture(24, 32), z)
    default = simulate(s, EYE, pupil_mm=4.0, focus_m=1.0)
    img, state, sizes = render_with_state(s, EYE, pupil_mm=4.0, focus_m=1.0, quality=quality)
    assert any(f"quality {quality}" in n for n in state.notes)
    assert np.abs(img - default).mean() < 0.01  # the study's error scale, not a new render
    with pytest.raises(VrrInputError, match="quality"):
        simulate(s, EYE, pupil_mm=4.0, focus_m=1.0, quality="best")


def test_one_wavelength_per_channel_keeps_a_white_world_white():
    rng = np.random.default_rng(3)
    s = scene(np.ones((20, 20, 3)), rng.uniform(0.3, 3.0, (20, 20)))
    img = simulate(s, EYE, pupil_mm=5.0, focus_m=1.0, wavelengths_per_channel=1)
    np.testing.assert_allclose(img, 1.0, atol=1e-5)
