"""Quality presets: each one is a setting simulate() accepts and applies, as documented."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.methods import quality
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.scenes import layers as L

EYE = Eye.from_file("wavefronts/isetbio_eye2.csv")
ROOT = Path(__file__).resolve().parents[1]

# What README.md and docs/accuracy.md promise: draft 1/4 D slices and one wavelength per sRGB
# channel (3 in the kernel bank), standard 1/4 D and three per channel (9), high 1/16 D and the
# full spectrum (31, 400–700 nm in 10 nm steps); every preset crops kernels to 0.999 of their
# energy and computes single-precision PSFs.
DOCUMENTED = {"draft": (1 / 4, 1, 3), "standard": (1 / 4, 3, 9), "high": (1 / 16, "spectral", 31)}

# A tilted plane from 1.25 D to 0.75 D of vergence over 32 columns, 2′ pixels, the eye relaxed:
# ΔD from −1.25 to −0.75 D, several slices at any of the steps.
PITCH = 2 * math.pi / 10800 * 2
SCENE = L.layered_scene([L.tilted_plane(L.texture("astronaut", shape=(32, 32)),
                                        depth_first_m=1 / 1.25, depth_last_m=1 / 0.75)],
                        pixel_pitch_rad=PITCH).flatten()
EYE_KW = dict(pupil_mm=3.0, accommodation_d=0.0)


def slice_steps(lines):
    """ΔD/k of every 'slice ΔD … D (k=…)' line of --explain: the slice spacing it used, D."""
    found = [re.match(r"slice ΔD (-?[\d.]+) D \(k=(-?\d+)\)", line) for line in lines]
    return [float(m[1]) / int(m[2]) for m in found if m and int(m[2]) != 0]


@pytest.mark.parametrize("name", list(DOCUMENTED))
def test_a_preset_renders_with_its_documented_settings(name):
    step, per_channel, n_wavelengths = DOCUMENTED[name]
    lines = []
    img = simulate(SCENE, EYE, quality=name, explain=lines.append, **EYE_KW)
    # The same image as the documented settings given one by one, and not the default render.
    by_hand = simulate(SCENE, EYE, step_d=step, crop_energy=0.999,
                       wavelengths_per_channel=per_channel, **EYE_KW)
    np.testing.assert_array_equal(img, by_hand)
    if name != "high":  # high's 1/16 D differs from the default's 1/8 D anyway
        assert np.abs(img - simulate(SCENE, EYE, step_d=step, **EYE_KW)).max() > 1e-4
    # --explain: the slices are the preset's step apart, and its measured error is stated.
    steps = slice_steps(lines)
    assert len(steps) >= 3
    np.testing.assert_allclose(steps, step, rtol=0, atol=1e-3)
    assert any(line.startswith(f"quality {name}:") for line in lines)
    # The kernel bank of a preset's render holds its wavelengths: an EyeOptics built with them
    # is taken (one with the others is refused), and the preset sets its PSF precision.
    optics = EyeOptics(EYE, wavelengths_per_channel=per_channel, **EYE_KW)
    bank = optics.kernel_bank(PITCH, channels=3)
    bank.precision = "double"
    np.testing.assert_allclose(simulate(SCENE, optics, quality=name), img, rtol=0, atol=1e-6)
    assert bank.precision == "single"
    assert bank.wavelengths_nm.size == n_wavelengths
    other = 3 if per_channel != 3 else 1
    with pytest.raises(VrrInputError, match="wavelengths_per_channel"):
        simulate(SCENE, EyeOptics(EYE, wavelengths_per_channel=other, **EYE_KW), quality=name)


def measured_psnr_db():
    """Mean PSNR per preset from docs/accuracy.md's "Quality presets" table (this run's)."""
    text = (ROOT / "docs" / "accuracy.md").read_text()
    table = text.split("## Quality presets", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| (\w+) \| [^|]+ \| [^|]+ \| [^|]+ \| ([\d.]+) dB", table, re.M)
    return {name: float(psnr) for name, psnr in rows}


def test_describe_states_the_psnr_the_accuracy_study_measured():
    measured = measured_psnr_db()
    assert set(measured) == set(DOCUMENTED)
    for name, psnr in measured.items():
        text = quality.describe(name)
        assert text.startswith(f"quality {name}:") and "docs/accuracy.md" in text
        assert f"PSNR {psnr:.1f} dB on average" in text, (name, psnr)
    assert "slices 1/4 D apart" in quality.describe("draft")
    assert "slices 1/16 D apart" in quality.describe("high")
    assert "31 wavelengths" in quality.describe("high")


def test_presets_go_from_cheap_to_accurate():
    # The study's front: each preset costs more and errs less than the one before, on every
    # measure it reports.
    d, s, h = (quality.preset(n) for n in quality.names())
    assert quality.names() == ("draft", "standard", "high")
    assert d.relative_time < s.relative_time < h.relative_time
    assert d.psnr_db < s.psnr_db < h.psnr_db
    assert d.worst_psnr_db < s.worst_psnr_db < h.worst_psnr_db
    assert d.edge_rmse > s.edge_rmse > h.edge_rmse
    assert d.delta_e2000 > s.delta_e2000 > h.delta_e2000


@pytest.mark.parametrize("bad", ["best", "", "Draft", None, 1])
def test_an_unknown_name_is_refused_with_the_valid_ones(bad):
    with pytest.raises(VrrInputError, match="draft, standard, high") as info:
        quality.preset(bad)
    assert repr(bad) in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(VrrInputError, match="draft, standard, high"):
        quality.describe(bad)
    if bad is not None:  # simulate(quality=None) is no preset: its own settings
        with pytest.raises(VrrInputError, match="`quality`.*draft, standard, high"):
            simulate(SCENE, EYE, quality=bad, **EYE_KW)
