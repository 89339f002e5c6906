"""Virtual eyes: a large sample gives back the Indiana statistics within their standard errors,
right eyes are mirrored left eyes, and draws are reproducible by seed."""

import numpy as np
import pytest
from scipy import stats

from vrr.errors import VrrInputError
from vrr.wavefront.coefficients import read_coefficients
from vrr.wavefront.population import PopulationModel, write_virtual_eyes
from vrr.wavefront.zernike import mirror_x

N = 20_000


@pytest.fixture(scope="module")
def model():
    return PopulationModel.indiana()


def test_the_packaged_statistics_are_the_6mm_indiana_ones(model):
    assert model.mean_um.shape == (36,) and model.covariance_um2.shape == (36, 36)
    # Two values read off the source files: the mean defocus and the variance of piston.
    assert model.mean_um[4] == pytest.approx(0.3349752, abs=1e-12)
    assert model.covariance_um2[0, 0] == pytest.approx(0.96639245**2, rel=1e-6)
    assert np.linalg.eigvalsh(model.covariance_um2).min() > 0


def _mean_within_errors(sample, mean, cov):
    n = sample.shape[0]
    diff = sample.mean(axis=0) - mean
    se = np.sqrt(np.diag(cov) / n)
    # Each coefficient within 4 standard errors, and jointly: Hotelling's n·dᵀS⁻¹d ~ χ²(K).
    t2 = n * diff @ np.linalg.solve(cov, diff)
    return np.abs(diff / se).max(), t2, stats.chi2.ppf(0.999, mean.size)


def test_a_large_sample_gives_back_the_mean_and_covariance(model):
    draws = model.draw_os(N, seed=11)
    worst, t2, limit = _mean_within_errors(draws, model.mean_um, model.covariance_um2)
    assert worst < 4.0 and t2 < limit
    s = model.covariance_um2
    sample_cov = np.cov(draws, rowvar=False)
    # The standard error of a sample covariance of normals: √((S_jk² + S_jj·S_kk)/(n − 1)).
    se = np.sqrt((s**2 + np.outer(np.diag(s), np.diag(s))) / (N - 1))
    z = np.abs(sample_cov - s) / se
    assert z.max() < 4.5, f"covariance off by {z.max():.1f} standard errors"


def test_the_check_sees_a_wrong_orientation(model):
    # Mirrored draws (OD orientation) do not have the OS statistics: x-tilt, for one, is off
    # by about 25 standard errors. The test above can fail.
    draws = np.array([mirror_x(c) for c in model.draw_os(N, seed=11)])
    worst, t2, limit = _mean_within_errors(draws, model.mean_um, model.covariance_um2)
    assert worst > 10 and t2 > limit


def test_right_eyes_are_the_left_eye_draws_mirrored(model):
    eyes = model.eyes(6, seed=3)
    draws = model.draw_os(6, seed=3)
    assert [e.side for e in eyes] == ["OD", "OS"] * 3
    for e, c in zip(eyes, draws, strict=True):
        want = mirror_x(c) if e.side == "OD" else c
        np.testing.assert_array_equal(e.coefficients_um, want)
        assert e.pupil_mm == 6.0 and e.wavelength_nm == 550.0
    od = model.eyes(4, seed=3, sides="OD")
    np.testing.assert_array_equal(od[1].coefficients_um, mirror_x(draws[1]))


def test_draws_are_reproducible_by_seed(model):
    a, b = model.draw_os(50, seed=7), model.draw_os(50, seed=7)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(model.draw_os(5, seed=7), a[:5])
    assert not np.array_equal(model.draw_os(50, seed=8), a)
    with pytest.raises(VrrInputError, match="seed"):
        model.draw_os(5, seed=-1)


def test_virtual_eyes_are_written_as_vrr_eye_files(tmp_path, model):
    paths = write_virtual_eyes(tmp_path, 3, seed=5)
    assert [p.name for p in paths] == ["virtual_0000_OD.csv", "virtual_0001_OS.csv",
                                       "virtual_0002_OD.csv"]
    for p, e in zip(paths, model.eyes(3, seed=5), strict=True):
        rec = read_coefficients(p)
        np.testing.assert_array_equal(rec.coefficients_um, e.coefficients_um)
        assert (rec.side, rec.pupil_mm, rec.wavelength_nm) == (e.side, 6.0, 550.0)
        assert "Indiana" in rec.meta["provenance"]
    stamps = [p.stat().st_mtime_ns for p in paths]
    write_virtual_eyes(tmp_path, 3, seed=5)  # the same eyes: nothing rewritten
    assert [p.stat().st_mtime_ns for p in paths] == stamps
    with pytest.raises(VrrInputError, match="different eye"):
        write_virtual_eyes(tmp_path, 3, seed=6)
