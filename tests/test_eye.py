"""The Eye: refraction, rescaling, correction, focus, accommodation — against closed forms."""

import math

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.optics.eye import Eye
from vrr.optics.focus import (
    accommodation_amplitude_d,
    best_focus,
    defocus_coefficient_um,
    strehl_ratio,
)


def _astigmat(cyl_d, axis_deg, pupil_mm=6.0, sphere_eq_d=0.0):
    """Coefficients of a minus-cylinder lens error: J0 = −(C/2)cos 2α, J45 = −(C/2)sin 2α."""
    r2 = (pupil_mm / 2) ** 2
    j0 = -(cyl_d / 2) * math.cos(2 * math.radians(axis_deg))
    j45 = -(cyl_d / 2) * math.sin(2 * math.radians(axis_deg))
    c = np.zeros(6)
    c[5] = -j0 * r2 / (2 * math.sqrt(6))
    c[3] = -j45 * r2 / (2 * math.sqrt(6))
    c[4] = -sphere_eq_d * r2 / (4 * math.sqrt(3))
    return c


@pytest.mark.parametrize("m", [-3.0, -0.5, 1.25, 4.0])
def test_refraction_of_pure_defocus(m):
    eye = Eye(_astigmat(0.0, 90, sphere_eq_d=m), 6.0, 550.0)
    r = eye.refraction()
    assert r["M"] == pytest.approx(m)
    assert r["sphere"] == pytest.approx(m)
    assert r["cylinder"] == pytest.approx(0.0, abs=1e-12)
    assert eye.refraction(paraxial=True)["M"] == pytest.approx(m)


@pytest.mark.parametrize("axis", [180.0, 15.0, 45.0, 90.0, 135.0, 170.0])
def test_refraction_of_pure_astigmatism_at_several_axes(axis):
    eye = Eye(_astigmat(-2.0, axis), 6.0, 550.0)
    r = eye.refraction()
    assert r["cylinder"] == pytest.approx(-2.0)
    assert r["sphere"] == pytest.approx(1.0)
    assert r["M"] == pytest.approx(0.0, abs=1e-12)
    assert r["axis"] == pytest.approx(axis)
    assert 0 < r["axis"] <= 180


def test_paraxial_refraction_adds_higher_radial_orders():
    c = np.zeros(25)
    c[12] = 0.1  # Z₄⁰: M_paraxial = 12√5·c₄⁰/r²
    c[24] = 0.05  # Z₆⁰: −24√7·c₆⁰/r²
    c[13] = 0.08  # Z₄²: J0 paraxial = 6√10·c₄²/r²
    eye = Eye(c, 6.0, 550.0)
    p = eye.refraction(paraxial=True)
    assert p["M"] == pytest.approx((12 * math.sqrt(5) * 0.1 - 24 * math.sqrt(7) * 0.05) / 9)
    assert p["J0"] == pytest.approx(6 * math.sqrt(10) * 0.08 / 9)
    assert eye.refraction()["M"] == 0.0


def test_rescaling_an_eye_matches_the_wavefront():
    from vrr.wavefront.zernike import wavefront

    eye = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    small = eye.at_pupil(4.0)
    assert small.pupil_mm == 4.0
    # the 4 mm coefficients describe the same wavefront (µm) over the central 4 mm of the 6 mm
    rng = np.random.default_rng(11)  # points anywhere in the 4 mm pupil
    r, t = np.sqrt(rng.uniform(0, 1, 200)), rng.uniform(0, 2 * np.pi, 200)
    x, y = r * np.cos(t), r * np.sin(t)  # normalised to the 4 mm pupil
    np.testing.assert_allclose(wavefront(small.coefficients_um, x, y),
                               wavefront(eye.coefficients_um, x * 4 / 6, y * 4 / 6),
                               rtol=0, atol=1e-9)
    # refraction of pure defocus does not depend on the pupil
    d = Eye(_astigmat(0, 90, sphere_eq_d=-2.0), 6.0, 550.0)
    assert d.at_pupil(3.0).refraction()["M"] == pytest.approx(-2.0)
    with pytest.raises(VrrInputError, match=r"must not exceed the measured pupil \(6 mm\)"):
        eye.at_pupil(6.5)


def test_mirror_to_the_other_side():
    eye = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    other = eye.mirrored()
    assert (eye.side, other.side) == ("OD", "OS")
    np.testing.assert_allclose(other.mirrored().coefficients_um, eye.coefficients_um)
    # horizontal coma (j = 8) and x-tilt flip; vertical coma (j = 7) and defocus stay
    assert other.coefficients_um[8] == -eye.coefficients_um[8]
    assert other.coefficients_um[7] == eye.coefficients_um[7]
    assert other.coefficients_um[4] == eye.coefficients_um[4]
    r, ro = eye.refraction(), other.refraction()
    assert ro["J45"] == pytest.approx(-r["J45"]) and ro["J0"] == pytest.approx(r["J0"])


def test_correction_removes_second_order():
    eye = Eye(_astigmat(-1.5, 30, sphere_eq_d=-2.0), 6.0, 550.0)
    r = eye.corrected().refraction()
    assert r["M"] == 0 and r["J0"] == 0 and r["J45"] == 0


def test_best_focus_of_a_myope_is_its_refraction():
    eye = Eye(_astigmat(0, 90, sphere_eq_d=-3.0), 6.0, 550.0)
    assert eye.best_focus_d() == pytest.approx(-3.0, abs=0.005)
    c = np.zeros(5)
    c[4] = defocus_coefficient_um(0.8, 4.0)  # +0.8 D of myopic defocus: M = −0.8
    assert best_focus(c, pupil_mm=4.0, wavelength_nm=550.0) == pytest.approx(-0.8, abs=0.005)


def test_best_focus_of_balanced_spherical_aberration_is_zero():
    # Z₄⁰ is balanced against defocus (orthogonal to Z₂⁰): in the Maréchal regime the Strehl
    # ratio is highest where the RMS is least, at no added defocus.
    c = np.zeros(13)
    c[12] = 0.02
    assert best_focus(c, pupil_mm=6.0, wavelength_nm=550.0) == pytest.approx(0.0, abs=0.002)


def test_best_focus_is_the_highest_strehl_of_a_dense_scan():
    # independent of the search's coarse steps and refinement: brute force at 0.005 D
    c = np.zeros(13)
    c[12], c[7] = 0.03, 0.05  # spherical aberration and vertical coma (peak off-axis)
    c[4] = defocus_coefficient_um(0.6, 5.0)
    kw = dict(pupil_mm=5.0, wavelength_nm=550.0)
    grid = np.arange(-1.2, 0.0, 0.005)
    dense = grid[int(np.argmax([strehl_ratio(c, defocus_d=d, **kw) for d in grid]))]
    assert best_focus(c, **kw) == pytest.approx(dense, abs=0.005)


def test_best_focus_of_two_near_equal_peaks_is_the_higher():
    # Strong spherical aberration with coma has two through-focus peaks 0.2 D apart whose
    # heights differ by 2 % (−0.12 D: 0.2315, +0.09 D: 0.2261): the search must refine the
    # higher one, found here by brute force at 0.005 D
    c = np.zeros(13)
    c[12], c[8] = 0.12, 0.05
    kw = dict(pupil_mm=6.0, wavelength_nm=550.0)
    grid = np.arange(-0.3, 0.3, 0.005)
    dense = grid[int(np.argmax([strehl_ratio(c, defocus_d=d, **kw) for d in grid]))]
    assert dense == pytest.approx(-0.12, abs=0.01)  # the case is what it says
    assert best_focus(c, **kw) == pytest.approx(dense, abs=0.005)


def test_myope_at_40cm_keeps_half_a_diopter_of_blur():
    eye = Eye(_astigmat(0, 90, sphere_eq_d=-3.0), 6.0, 550.0)
    a = eye.accommodation_d(0.4, pupil_mm=6.0)
    assert a == 0.0  # cannot relax below zero
    residual = (a - 1 / 0.4) - eye.best_focus_d(6.0)
    assert residual == pytest.approx(0.5, abs=0.005)  # positive = myopic blur


def test_bundled_myope_at_40cm():
    eye = Eye.from_file("wavefronts/case_myope_-3D.csv")
    bf = eye.best_focus_d(6.0)
    assert bf == pytest.approx(-3.0, abs=0.01)
    a = eye.accommodation_d(0.4, pupil_mm=6.0)
    assert a == 0.0
    assert (a - 2.5) - bf == pytest.approx(0.5, abs=0.01)


def test_accommodation_of_an_aberration_free_eye():
    eye = Eye.aberration_free()
    assert eye.accommodation_d(0.5, pupil_mm=4.0) == pytest.approx(2.0)
    assert eye.accommodation_d(math.inf, pupil_mm=4.0) == 0.0
    assert eye.accommodation_d(0.05, pupil_mm=4.0) == 10.0  # default amplitude
    assert eye.accommodation_d(0.25, pupil_mm=4.0, amplitude_d=2.0) == 2.0


def test_hofstetter_amplitude():
    assert accommodation_amplitude_d(20) == pytest.approx(12.5)
    assert accommodation_amplitude_d(60) == pytest.approx(0.5)
    assert accommodation_amplitude_d(70) == 0.0
    with pytest.raises(VrrInputError, match="age"):
        accommodation_amplitude_d(-3)


def test_presbyope_cannot_focus_near():
    eye = Eye.from_file("wavefronts/case_presbyope_60y.csv")
    assert eye.age_years == 60
    a = eye.accommodation_d(0.4, pupil_mm=4.0)
    assert a <= 0.5 + 1e-9  # 18.5 − 0.3·60


def test_rms_and_strehl_of_known_eyes():
    c = np.zeros(13)
    c[4] = 0.1
    c[12] = 0.05
    c[1] = 3.0  # tilt is left out of the RMS
    eye = Eye(c, 6.0, 550.0)
    assert eye.rms_um() == pytest.approx(math.hypot(0.1, 0.05))
    assert eye.hoa_rms_um() == pytest.approx(0.05)
    assert Eye.aberration_free().strehl(5.0) == pytest.approx(1.0, abs=1e-9)
    # Maréchal: S ≈ exp(−(2π σ/λ)²) for small σ
    small = np.zeros(13)
    small[12] = 0.02
    s = Eye(small, 6.0, 550.0).strehl()
    assert s == pytest.approx(math.exp(-(2 * math.pi * 0.02 / 0.55) ** 2), rel=0.01)


def test_keratoconus_case_has_large_vertical_coma():
    eye = Eye.from_file("wavefronts/case_keratoconus_like.csv")
    assert abs(eye.coefficients_um[7]) >= 1.0
    assert eye.strehl(6.0) < 0.05


def test_astigmat_case():
    r = Eye.from_file("wavefronts/case_astigmat.csv").refraction()
    assert r["cylinder"] == pytest.approx(-2.0, abs=0.01)


def _unknown_side_eyes(tmp_path):
    bare = tmp_path / "bare.txt"
    bare.write_text("0\n0\n0\n0.1\n0.2\n-0.05\n0\n0\n0.08\n")
    return [Eye.from_file("wavefronts/isetbio_eye2.csv"),
            Eye.from_file("wavefronts/sampleZernikeCoeffs.tsv", eye_index=3, pupil_mm=6.0,
                          wavelength_nm=550.0),
            Eye.from_file(bare, pupil_mm=6.0, wavelength_nm=550.0)]


def test_an_eye_whose_side_is_not_recorded_is_side_unknown(tmp_path):
    # these eyes were shown as OD, and --eye-side OS then mirrored them
    eyes = _unknown_side_eyes(tmp_path)
    assert eyes[-1].summary(2.0)["side"] is None  # (vrr eye --json: null)
    for eye in eyes:
        assert eye.side is None and eye.side_label == "side unknown"
        assert "side unknown" in repr(eye) and "OD" not in repr(eye)
        flipped = eye.mirrored()  # asked for explicitly: the data mirror, the side stays unknown
        assert flipped.side is None and flipped.coefficients_um[8] == -eye.coefficients_um[8]
        for side in ("OS", "od"):  # taken as that side: labelled, the data unchanged
            labelled = eye.as_side(side)
            assert labelled.side == side.upper()
            np.testing.assert_array_equal(labelled.coefficients_um, eye.coefficients_um)
    assert Eye(np.zeros(6), 6.0, 550.0, None).side is None
    assert Eye(np.zeros(6), 6.0, 550.0).side == "OD"  # the constructor's default is unchanged


def test_an_eye_of_known_side_is_still_mirrored():
    od = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    assert od.side == "OD" and "OD" in repr(od)
    os_ = od.as_side("OS")
    assert os_.side == "OS" and os_.coefficients_um[8] == -od.coefficients_um[8]
    assert od.as_side("OD") is od
    from_file = Eye.from_file("wavefronts/indiana_60_OD_r00.csv", side="OS")
    np.testing.assert_array_equal(from_file.coefficients_um, os_.coefficients_um)
    unknown = Eye.from_file("wavefronts/isetbio_eye2.csv", side="OS")
    np.testing.assert_array_equal(unknown.coefficients_um,
                                  Eye.from_file("wavefronts/isetbio_eye2.csv").coefficients_um)
    assert unknown.side == "OS"


def test_an_eye_of_unknown_side_still_simulates_and_explains():
    from vrr.methods.slices import simulate
    from vrr.scenes.scene import scene_from_arrays

    eye = Eye.from_file("wavefronts/isetbio_eye2.csv")
    lines = []
    s = scene_from_arrays(np.full((16, 16, 3), 0.5, np.float32), np.ones((16, 16), np.float32),
                          pixel_pitch_rad=2.0 * math.pi / (180 * 60))
    img = simulate(s, eye, pupil_mm=2.0, focus_m=1.0, monochromatic_nm=550.0,
                   explain=lines.append)
    assert img.shape == (16, 16, 3) and lines[0].startswith("eye: wavefronts/isetbio_eye2.csv")


@pytest.mark.parametrize(("kw", "match"), [
    (dict(pupil_mm=-1.0), "pupil_mm"),
    (dict(wavelength_nm=100.0), "wavelength_nm"),
    (dict(side="left"), "side"),
    (dict(coefficients_um=[0, np.nan]), "finite"),
])
def test_bad_eye_parameters(kw, match):
    args = dict(coefficients_um=np.zeros(6), pupil_mm=6.0, wavelength_nm=550.0, side="OD")
    args.update(kw)
    with pytest.raises(VrrInputError, match=match):
        Eye(**args)


def test_coefficients_for_drops_tilt_and_adds_lca():
    c = np.zeros(6)
    c[1:3] = 1.0
    eye = Eye(c, 6.0, 550.0)
    out = eye.coefficients_for(6.0, wavelength_nm=450.0)
    assert out[1] == out[2] == 0.0
    assert out[4] == pytest.approx(defocus_coefficient_um(0.7994, 6.0), rel=1e-3)
    assert eye.coefficients_for(6.0, keep_tilt=True)[2] == 1.0
