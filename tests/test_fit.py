"""The nlopt Zernike fit: exact on noise-free data, within the noise bound, robust, decentred,
rank-deficient data lowered or refused, and the bundled exports."""

from pathlib import Path

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.optics.eye import Eye
from vrr.wavefront.coefficients import read_coefficients, write_eye
from vrr.wavefront.fit import (
    COND_MAX,
    SPREAD_MIN,
    FitWarning,
    design_matrix,
    fit,
    fit_listing,
    sample_spread,
    support_centre,
    supported_order,
)
from vrr.wavefront.measurements import Measurement, map_to_measurement, read_measurement
from vrr.wavefront.zernike import n_modes, wavefront

ROOT = Path(__file__).resolve().parent.parent
EXPORTS = ROOT / "wavefronts" / "exports"
PUPIL = 6.0
R = PUPIL / 2


def _coefficients(order=6, seed=1, scale=0.3):
    """Random OSA coefficients through ``order`` (µm); seeded so every run tests the same eye."""
    return np.random.default_rng(seed).normal(0.0, scale, n_modes(order))


def _lenslets(pitch=0.4, centre=(0.0, 0.0), radius=R):
    """Centres (mm) of a square lenslet array aligned with the instrument's origin (cells at
    (k + ½)·pitch) whose whole square lies inside the pupil of ``radius`` about ``centre``."""
    k = np.arange(-40, 40) + 0.5
    X, Y = np.meshgrid(k * pitch, k * pitch)
    inside = np.ones(X.shape, dtype=bool)
    for sx in (-0.5, 0.5):
        for sy in (-0.5, 0.5):
            inside &= np.hypot(X + sx * pitch - centre[0], Y + sy * pitch - centre[1]) <= radius
    return X[inside], Y[inside]


def _slopes(c, x, y, centre=(0.0, 0.0)):
    _, dx, dy = wavefront(c, (x - centre[0]) / R, (y - centre[1]) / R, derivatives=True)
    return np.column_stack([dx, dy]) / R  # mrad


def _slope_measurement(c, x, y, *, centre=(0.0, 0.0), noise=0.0, seed=2, **kw):
    v = _slopes(c, x, y, centre)
    if noise:
        v = v + np.random.default_rng(seed).normal(0.0, noise, v.shape)
    return Measurement("slopes", x, y, v, PUPIL, 550.0, **kw)


def _grid_map(c, n=41, noise=0.0, seed=3):
    """n × n map over the pupil, sample centres inside it, NaN outside; row 0 = +y."""
    s = PUPIL / n
    g = (np.arange(n) - (n - 1) / 2) * s
    X, Y = np.meshgrid(g, -g)
    W = wavefront(c, X / R, Y / R)
    if noise:
        W = W + np.random.default_rng(seed).normal(0.0, noise, W.shape)
    W[np.hypot(X, Y) > R] = np.nan
    return W, s


def _sigma(A, noise):
    """Standard deviation of each fitted coefficient, σ·√diag((AᵀA)⁻¹)."""
    return noise * np.sqrt(np.diag(np.linalg.inv(A.T @ A)))


# --- noise-free data: the linear least-squares solution -----------------------------------------


def test_noise_free_map_gives_the_linear_least_squares_solution():
    c = _coefficients()
    W, s = _grid_map(c)
    m = map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL)
    res = fit(m)
    A = design_matrix("map", m.x_mm / R, m.y_mm / R, 6)
    lstsq = np.linalg.lstsq(A, m.values, rcond=None)[0]
    np.testing.assert_allclose(res.coefficients_um, lstsq, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.coefficients_um, c, rtol=0, atol=1e-9)
    assert res.residual_rms < 1e-12 and res.residual_unit == "um"
    assert res.max_order == 6 and res.coefficients_um.size == 28
    assert 1 <= res.condition_number < 1.2
    assert res.coefficients_um.dtype == np.float64


def test_noise_free_slopes_give_the_linear_least_squares_solution_and_no_piston():
    c = _coefficients()
    x, y = _lenslets()
    m = _slope_measurement(c, x, y)
    res = fit(m)
    A = design_matrix("slopes", x / R, y / R, 6, radius_mm=R)
    lstsq = np.linalg.lstsq(A, np.concatenate([m.values[:, 0], m.values[:, 1]]), rcond=None)[0]
    assert res.coefficients_um[0] == 0.0  # piston: not in slope data, not fitted
    np.testing.assert_allclose(res.coefficients_um[1:], lstsq, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.coefficients_um[1:], c[1:], rtol=0, atol=1e-9)
    assert res.residual_unit == "mrad" and res.residual_rms < 1e-12
    assert res.n_used == 2 * x.size
    assert 1 <= res.condition_number < 2  # 148 lenslets, order 6: 1.47


def test_noise_free_spot_file_recovers_the_coefficients(tmp_path):
    c = _coefficients(order=4, seed=5)
    x, y = _lenslets(pitch=0.5)
    spots = _slopes(c, x, y) * 7.0  # µm = mrad × mm
    lines = ["# pupil_diameter_mm: 6", "# wavelength_nm: 555", "# lenslet_focal_mm: 7",
             "x_mm,y_mm,dx_um,dy_um"]
    lines += [",".join(repr(float(v)) for v in row) for row in np.column_stack([x, y, spots])]
    path = tmp_path / "spots.csv"
    path.write_text("\n".join(lines) + "\n")
    res = fit(read_measurement(path), max_order=4)
    np.testing.assert_allclose(res.coefficients_um[1:], c[1:], rtol=0, atol=1e-9)


def test_slope_rows_are_the_derivatives_of_the_map_rows():
    u = np.array([0.1, -0.4, 0.3, 0.7])
    v = np.array([0.2, 0.5, -0.6, 0.0])
    h = 1e-6
    Ax = (design_matrix("map", u + h, v, 5) - design_matrix("map", u - h, v, 5)) / (2 * h)
    Ay = (design_matrix("map", u, v + h, 5) - design_matrix("map", u, v - h, 5)) / (2 * h)
    S = design_matrix("slopes", u, v, 5, radius_mm=2.0)
    np.testing.assert_allclose(S[:4], Ax[:, 1:] / 2.0, rtol=0, atol=1e-7)
    np.testing.assert_allclose(S[4:], Ay[:, 1:] / 2.0, rtol=0, atol=1e-7)


# --- noise: within the bound the noise implies ---------------------------------------------------


def test_noisy_slopes_are_within_four_sigma_of_the_truth():
    c = _coefficients()
    x, y = _lenslets()
    noise = 0.02  # mrad
    res = fit(_slope_measurement(c, x, y, noise=noise))
    A = design_matrix("slopes", x / R, y / R, 6, radius_mm=R)
    sigma = _sigma(A, noise)
    assert np.all(np.abs(res.coefficients_um[1:] - c[1:]) < 4 * sigma)
    dof = A.shape[0] - A.shape[1]
    assert res.residual_rms == pytest.approx(noise * np.sqrt(dof / A.shape[0]), rel=0.15)


def test_noisy_map_is_within_four_sigma_of_the_truth():
    c = _coefficients()
    noise = 0.01  # µm
    W, s = _grid_map(c, noise=noise)
    m = map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL)
    res = fit(m)
    sigma = _sigma(design_matrix("map", m.x_mm / R, m.y_mm / R, 6), noise)
    assert np.all(np.abs(res.coefficients_um - c) < 4 * sigma)
    assert res.residual_rms == pytest.approx(noise, rel=0.1)


# --- maps with holes -------------------------------------------------------------------------


def test_map_with_holes_fits_like_the_whole_map():
    c = _coefficients()
    W, s = _grid_map(c)
    holed = W.copy()
    holed[8:14, 22:27] = np.nan  # a dropout (e.g. a corneal reflex), off centre
    holed[30, 5:9] = np.nan
    m = map_to_measurement(holed, pupil_mm=PUPIL)  # scale from the pupil, holes filled in
    assert m.n_points == np.isfinite(W).sum() - 34
    whole = fit(map_to_measurement(W, pupil_mm=PUPIL))
    np.testing.assert_allclose(fit(m).coefficients_um, whole.coefficients_um, rtol=0, atol=1e-9)
    # with the spacing known the coefficients are the eye's own
    exact = fit(map_to_measurement(holed, sample_mm=s, pupil_mm=PUPIL))
    np.testing.assert_allclose(exact.coefficients_um, c, rtol=0, atol=1e-9)


# --- decentred pupil ---------------------------------------------------------------------------


def _dense_difference(c_true, centre_true, res):
    """Largest difference (µm) between the true and the fitted wavefront inside both pupils."""
    g = np.linspace(-R, R, 61)
    X, Y = np.meshgrid(g, g)
    dx, dy = res.centre_offset_mm
    both = (np.hypot(X - centre_true[0], Y - centre_true[1]) <= R) & (np.hypot(X - dx, Y - dy) <= R)
    true = wavefront(c_true, (X[both] - centre_true[0]) / R, (Y[both] - centre_true[1]) / R)
    fitted = wavefront(res.coefficients_um, (X[both] - dx) / R, (Y[both] - dy) / R)
    true -= true.mean()
    fitted -= fitted.mean()
    return np.abs(true - fitted).max()


def test_decentred_pupil_is_found_by_fit_centre():
    c = _coefficients()
    c[0] = 0.0
    centre = (0.6, -0.45)
    x, y = _lenslets(centre=centre)
    m = _slope_measurement(c, x, y, centre=centre, spacing_mm=0.4)
    with pytest.warns(FitWarning, match="outside the 6 mm pupil"):
        plain = fit(m)  # assumes the file's origin is the centre: lenslets beyond the pupil
    res = fit(m, fit_centre=True)
    assert res.warnings == ()
    offset = np.subtract(res.centre_offset_mm, centre)
    assert np.hypot(*offset) < 0.4 / 6  # the lattice quantises the pupil edge (fit.py)
    # the fit is exact about the centre it found: the same wavefront to rounding
    assert _dense_difference(c, centre, res) < 1e-9
    err_fit = np.abs(res.coefficients_um - c).max()
    err_plain = np.abs(plain.coefficients_um - c).max()
    assert err_fit < 0.25 * err_plain


def test_fit_centre_ignores_a_dropout_inside_the_pupil():
    centre = (-0.35, 0.22)
    x, y = _lenslets(centre=centre)
    keep = np.hypot(x - centre[0] - 1.3, y - centre[1]) > 1.1  # lenslets lost off centre
    found = support_centre(x[keep], y[keep], 0.4)
    assert np.hypot(found[0] - centre[0], found[1] - centre[1]) < 0.06
    biased = (x[keep].mean(), y[keep].mean())  # what a plain centroid would say
    assert np.hypot(biased[0] - centre[0], biased[1] - centre[1]) > 0.08


def test_fit_centre_on_scattered_samples_fits_the_edge_circle():
    rng = np.random.default_rng(7)
    centre = (0.2, 0.3)
    t = rng.uniform(0, 2 * np.pi, 600)
    rho = R * np.sqrt(rng.uniform(0, 1, t.size))
    rho[:120] = R * rng.uniform(0.97, 1.0, 120)  # a well-sampled edge
    x, y = centre[0] + rho * np.cos(t), centre[1] + rho * np.sin(t)
    found = support_centre(x, y, None)
    assert np.hypot(found[0] - centre[0], found[1] - centre[1]) < 0.03


def test_fit_centre_on_a_map_is_its_own_centre():
    W, s = _grid_map(_coefficients(order=3))
    res = fit(map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL), max_order=3, fit_centre=True)
    np.testing.assert_allclose(res.centre_offset_mm, (0.0, 0.0), atol=1e-12)


def test_fit_centre_needs_an_area():
    m = Measurement("slopes", [0, 1, 2, 3, 4], [0, 0, 0, 0, 0], np.zeros((5, 2)), PUPIL, 550.0)
    with pytest.raises(VrrInputError, match="--fit-centre"):
        fit(m, max_order=1, fit_centre=True)


# --- outliers ------------------------------------------------------------------------------------


def test_robust_fit_ignores_outlying_lenslets():
    c = _coefficients()
    x, y = _lenslets()
    noise = 0.02
    m = _slope_measurement(c, x, y, noise=noise)
    rng = np.random.default_rng(11)
    bad = rng.choice(x.size, 9, replace=False)  # 6 % of the spots mis-detected
    values = np.array(m.values)
    values[bad] += rng.choice([-1, 1], (9, 2)) * rng.uniform(1.0, 3.0, (9, 2))  # 50–150 σ
    spoiled = Measurement("slopes", x, y, values, PUPIL, 550.0)
    A = design_matrix("slopes", x / R, y / R, 6, radius_mm=R)
    sigma = _sigma(A, noise)
    plain = fit(spoiled)
    robust = fit(spoiled, robust=True)
    assert np.abs(plain.coefficients_um[1:] - c[1:]).max() > 10 * sigma.max()
    assert np.all(np.abs(robust.coefficients_um[1:] - c[1:]) < 4 * sigma)
    assert robust.robust_scale == pytest.approx(noise, rel=0.2)


def test_robust_fit_of_noise_free_data_is_exact():
    c = _coefficients()
    W, s = _grid_map(c)
    res = fit(map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL), robust=True)
    np.testing.assert_allclose(res.coefficients_um, c, rtol=0, atol=1e-9)


def test_an_nlopt_failure_never_has_an_empty_message():
    from vrr.wavefront.fit import minimise

    # a non-finite objective makes nlopt raise its own runtime_error, with no message at all
    with pytest.raises(RuntimeError, match=r"nlopt L-BFGS failed \(runtime_error, no message\)"):
        minimise(lambda z: (float("nan"), np.full_like(z, np.nan)), np.zeros(3))
    # a failure after a finite start keeps the best point evaluated (a failed line search)
    z = minimise(lambda z: (float(z @ z) if z[0] < 0.5 else float("nan"), 2 * z - 1),
                  np.zeros(2))
    assert np.all(np.isfinite(z))


def test_large_but_possible_wavefronts_fit_exactly():
    # 9 mm of wavefront is within MAX_WAVEFRONT_UM: the fit is still the least-squares solution
    c = _coefficients(order=3)
    c *= 9e3 / np.nanmax(np.abs(_grid_map(c)[0]))
    W, s = _grid_map(c)
    res = fit(map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL), max_order=3)
    np.testing.assert_allclose(res.coefficients_um, c, rtol=1e-9, atol=1e-6)


# --- rank deficiency -----------------------------------------------------------------------------


def _sparse_array():
    """16 lenslets of 1 mm over the 6 mm pupil: enough for order 4, not for order 5."""
    x, y = _lenslets(pitch=1.0)
    assert x.size == 16
    return x, y


def test_unsupported_order_is_lowered_with_a_warning_and_low_orders_are_right():
    c = _coefficients(order=4)
    x, y = _sparse_array()
    m = _slope_measurement(c, x, y)
    with pytest.warns(FitWarning, match="support Zernike order 4 at most, not 6"):
        res = fit(m)
    assert res.max_order == 4 and res.requested_order == 6
    assert res.coefficients_um.size == n_modes(4)
    assert res.condition_number <= COND_MAX
    np.testing.assert_allclose(res.coefficients_um[1:], c[1:], rtol=0, atol=1e-9)
    assert len(res.warnings) == 1 and "order 4" in res.warnings[0]
    # what lowering avoids: the minimum-norm solution at order 6 is wrong in the low orders
    A = design_matrix("slopes", x / R, y / R, 6, radius_mm=R)
    b = np.concatenate([m.values[:, 0], m.values[:, 1]])
    min_norm = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.abs(min_norm[: n_modes(4) - 1] - c[1:]).max() > 1e-3


def test_strict_refuses_and_names_the_supported_order():
    x, y = _sparse_array()
    m = _slope_measurement(_coefficients(order=4), x, y)
    with pytest.raises(VrrInputError) as info:
        fit(m, strict=True)
    message = str(info.value)
    assert "order 4" in message and "--max-order 4" in message and "\n" not in message
    assert fit(m, max_order=4, strict=True).max_order == 4


def test_too_few_values_for_the_unknowns_is_lowered():
    # 4 lenslets = 8 values: enough for order 2 (5 unknowns), not for order 3 (9)
    x = np.array([-1.0, 1.0, -1.0, 1.0])
    y = np.array([-1.0, -1.0, 1.0, 1.0])
    c = np.array([0, 0.2, -0.1, 0.05, -0.3, 0.15])
    m = _slope_measurement(c, x, y)
    with pytest.warns(FitWarning, match="order 2 at most, not 3 .8 values for 9 unknowns"):
        res = fit(m, max_order=3)
    np.testing.assert_allclose(res.coefficients_um, c, atol=1e-12)
    # one lenslet (2 values, 2 tilt unknowns): nothing can be fitted
    one = Measurement("slopes", [0.0], [0.0], [[0.1, 0.2]], PUPIL, 550.0)
    with pytest.raises(VrrInputError, match="too few data"):
        fit(one, max_order=1)


def test_coarse_map_is_lowered():
    c = _coefficients(order=3)
    W, s = _grid_map(c, n=5)  # 21 samples: fewer than the 28 unknowns of order 6
    with pytest.warns(FitWarning, match="order 4 at most, not 6"):
        res = fit(map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL))
    assert res.max_order == 4
    np.testing.assert_allclose(res.coefficients_um[:10], c, rtol=0, atol=1e-9)


def test_supported_order_uses_the_condition_number_threshold():
    x, y = _lenslets(pitch=0.6)
    A = design_matrix("slopes", x / R, y / R, 8, radius_mm=R)
    order, cond, reason = supported_order(A, "slopes", 8)
    assert order == 8 and cond < 100 and reason is None  # 60 lenslets, order 8: ~63
    order, cond, reason = supported_order(A, "slopes", 8, cond_max=10)
    assert order == 6 and cond <= 10 and "exceeds 10" in reason


def _near_line(seed=2, jitter=0.05, angle_deg=0.0):
    """15 lenslets 0.4 mm apart along a line through the centre, each jittered ``jitter`` mm
    (Gaussian, seeded) across it, the line at ``angle_deg`` to x."""
    rng = np.random.default_rng(seed)
    t = np.arange(-2.8, 2.81, 0.4)
    d = rng.normal(0.0, jitter, t.size)
    a = np.radians(angle_deg)
    return t * np.cos(a) - d * np.sin(a), t * np.sin(a) + d * np.cos(a)


@pytest.mark.parametrize("angle", [0.0, 90.0, 37.0])
def test_near_collinear_lenslets_support_only_tilt(angle):
    # lenslets 0.05 mm off a line were fitted at order 3, condition number ~950, with
    # coefficients of 20 µm for a truth of 0.3: the condition number (of unit-norm columns)
    # passed them. The samples' spread across the line (1-2 % of the radius) does not.
    c = _coefficients(order=4, seed=0, scale=0.2)
    c[0] = 0.0
    x, y = _near_line(angle_deg=angle)
    m = _slope_measurement(c, x, y, noise=0.02, seed=2)
    A = design_matrix("slopes", x / R, y / R, 6, radius_mm=R)
    assert supported_order(A, "slopes", 6)[0] >= 2  # what the condition number alone allows
    assert sample_spread(x / R, y / R) < 0.2 * SPREAD_MIN
    with pytest.warns(FitWarning, match=r"order 1 at most, not 6 \(the 15 lenslets lie near a "
                                        r"line: their spread across it is 1.\d* % of the pupil"):
        res = fit(m)
    assert res.max_order == 1 and res.coefficients_um.size == 3
    assert res.condition_number < 1.5
    assert np.abs(res.coefficients_um).max() < 1.0  # tilt (+ what the line sees of the rest)
    with pytest.raises(VrrInputError, match="--max-order 1"):
        fit(m, strict=True)
    assert fit(m, max_order=1, strict=True).max_order == 1  # tilt is measured on a line too


def test_fit_centre_is_refused_on_near_collinear_samples():
    # a circle through lenslets 0.05 mm off a line put the centre at -120 to -600 mm
    for seed in range(4):
        x, y = _near_line(seed=seed)
        m = _slope_measurement(np.array([0, 0.1, 0.2, 0.0, 0.3]), x, y)
        with pytest.raises(VrrInputError, match="cannot find the pupil centre: the 15 lenslets "
                                                "lie near a line") as info:
            fit(m, fit_centre=True)
        assert "--fit-centre" in str(info.value) and "\n" not in str(info.value)


def test_fit_centre_is_bounded_to_the_samples(monkeypatch):
    import vrr.wavefront.fit

    x, y = _lenslets()
    m = _slope_measurement(np.array([0, 0.1, 0.2, 0.0, 0.3]), x, y, spacing_mm=0.4)
    monkeypatch.setattr(vrr.wavefront.fit, "support_centre", lambda *a: (-208195.0, 0.1))
    with pytest.raises(VrrInputError, match=r"the one fitted, \(-208195.000, \+0.100\) mm, lies "
                                            r"outside the region the lenslets cover \(x -2.800 to "
                                            r"\+2.800"):
        fit(m, fit_centre=True)
    # a corner: inside
    monkeypatch.setattr(vrr.wavefront.fit, "support_centre", lambda *a: (2.7, -2.7))
    with pytest.warns(FitWarning, match="lie outside the 6 mm pupil about"):
        assert fit(m, fit_centre=True, max_order=1).centre_offset_mm == (2.7, -2.7)


def test_near_collinear_map_supports_only_piston():
    # a map's y-tilt column on three rows of samples is tiny but orthogonal to the rest, so the
    # condition number (unit-norm columns) passes order 1 and more
    c = np.array([0.2, 0.1, -0.3, 0.05, 0.2, 0.1])
    x = np.tile(np.linspace(-2.9, 2.9, 59), 3)
    y = np.repeat([-0.1, 0.0, 0.1], 59)
    m = Measurement("map", x, y, wavefront(c, x / R, y / R), PUPIL, 550.0)
    A = design_matrix("map", x / R, y / R, 2)
    assert supported_order(A, "map", 2)[0] >= 1
    with pytest.warns(FitWarning, match="order 0 at most, not 2 .*177 samples lie near a line"):
        res = fit(m, max_order=2)
    assert res.max_order == 0


def test_spread_of_well_sampled_pupils_is_far_above_the_floor():
    x, y = _lenslets()
    assert sample_spread(x / R, y / R) == pytest.approx(0.46, abs=0.01)  # 148 lenslets
    x, y = _sparse_array()
    assert sample_spread(x / R, y / R) > 3 * SPREAD_MIN
    W, s = _grid_map(np.zeros(1), n=5)
    m = map_to_measurement(W, sample_mm=s, pupil_mm=PUPIL)
    assert sample_spread(m.x_mm / R, m.y_mm / R) > 3 * SPREAD_MIN


# --- lenslet averaging ---------------------------------------------------------------------------


def test_lenslet_averaged_slopes_fit_exactly_with_the_lenslet_model():
    c = np.zeros(n_modes(4))
    c[7] = -2.0  # vertical coma: lenslet averaging shifts its mean y-slope (a tilt bias)
    c[12] = 0.3
    pitch = 0.4
    x, y = _lenslets(pitch=pitch)
    t, w = np.polynomial.legendre.leggauss(6)
    avg = np.zeros((x.size, 2))
    for ti, wi in zip(t * pitch / 2, w / 2, strict=True):
        for tk, wk in zip(t * pitch / 2, w / 2, strict=True):
            avg += wi * wk * _slopes(c, x + ti, y + tk)
    m = Measurement("slopes", x, y, avg, PUPIL, 550.0)
    exact = fit(m, max_order=4, lenslet_mm=pitch)
    np.testing.assert_allclose(exact.coefficients_um[1:], c[1:], rtol=0, atol=1e-9)
    point = fit(m, max_order=4)
    bias = point.coefficients_um[1] - c[1]
    assert bias == pytest.approx(-0.05, abs=0.005)  # the size quoted in the docstring
    with pytest.raises(VrrInputError, match="slopes"):
        fit(map_to_measurement(_grid_map(c)[0], pupil_mm=PUPIL), lenslet_mm=0.4)


# --- results -------------------------------------------------------------------------------------


def test_result_becomes_a_record_and_an_eye(tmp_path):
    c = _coefficients(order=4)
    x, y = _lenslets()
    res = fit(_slope_measurement(c, x, y, side="OS", source="scan.csv",
                                 meta={"provenance": "clinic"}), max_order=4)
    rec = res.to_record()
    assert rec.pupil_mm == PUPIL and rec.wavelength_nm == 550.0 and rec.side == "OS"
    assert "scan.csv" in rec.meta["provenance"] and rec.meta["measurement_provenance"] == "clinic"
    path = write_eye(tmp_path / "eye.csv", rec)
    back = read_coefficients(path)
    np.testing.assert_array_equal(back.coefficients_um, res.coefficients_um)
    eye = Eye.from_fit(res)
    assert eye.side == "OS" and eye.pupil_mm == PUPIL
    np.testing.assert_array_equal(eye.coefficients_um, res.coefficients_um)
    od = Eye.from_fit(res, side="OD")  # the other recorded side: mirrored, as Eye.as_side does
    assert od.side == "OD" and od.coefficients_um[8] == -res.coefficients_um[8]
    unknown = fit(_slope_measurement(c, x, y), max_order=4)  # no eye in the file
    assert Eye.from_fit(unknown).side is None and unknown.summary()["eye"] is None
    labelled = Eye.from_fit(unknown, side="OS")
    assert labelled.side == "OS"
    np.testing.assert_array_equal(labelled.coefficients_um, unknown.coefficients_um)
    s = res.summary()
    assert set(s) >= {"coefficients_um", "pupil_mm", "residual_rms_um", "max_order",
                      "condition_number"}
    nowl = Measurement("map", [0.0, 0.5], [0.0, 0.0], [0.0, 0.0], PUPIL)
    with pytest.raises(VrrInputError, match="wavelength"):
        Eye.from_fit(fit(nowl, max_order=0))


def test_listing_truncation_is_the_least_squares_fit():
    from vrr.wavefront.coefficients import CoefficientRecord

    c = _coefficients(order=8)
    rec = CoefficientRecord(c, PUPIL, 550.0, None, source="z.txt")
    res = fit_listing(rec, max_order=6)
    np.testing.assert_array_equal(res.coefficients_um, c[:28])
    assert res.residual_rms == pytest.approx(np.sqrt(np.sum(c[28:] ** 2)))
    assert res.condition_number == 1.0
    assert fit_listing(rec, max_order=10).max_order == 8


@pytest.mark.parametrize(("kw", "needle"), [
    ({"max_order": 0}, "within 1..20"), ({"max_order": 21}, "within 1..20"),
    ({"max_order": 2.5}, "whole number"), ({"max_order": True}, "whole number"),
    ({"cond_max": float("nan")}, "cond_max"), ({"lenslet_mm": -1.0}, "lenslet_mm"),
])
def test_bad_arguments(kw, needle):
    x, y = _lenslets()
    m = _slope_measurement(_coefficients(order=2), x, y)
    with pytest.raises(VrrInputError, match=needle):
        fit(m, **kw)


def test_no_sample_inside_the_pupil():
    m = Measurement("slopes", [5.0, 6.0, 5.0], [5.0, 5.0, 6.0], np.zeros((3, 2)), PUPIL, 550.0)
    with pytest.raises(VrrInputError, match="no lenslets lie inside"):
        fit(m, max_order=1)


# --- the bundled exports -----------------------------------------------------------------------


def _noise(m):
    key = "noise_um" if "noise_um" in m.meta else "noise_mrad"
    value = float(m.meta[key].split()[0])
    if m.meta["read_as"] == "spot displacements":
        value /= float(m.meta["lenslet_focal_mm"])  # µm → mrad
    return value


@pytest.mark.parametrize("name", sorted(p.name for p in EXPORTS.glob("*.csv")))
def test_bundled_exports_fit_their_eyes_within_four_sigma(name):
    """The exports' eyes reach order 7, so fit order 7; slopes with the lenslet model."""
    m = read_measurement(EXPORTS / name)
    eye = "indiana_60_OD_r00.csv" if name.startswith("indiana") else "case_keratoconus_like.csv"
    truth = read_coefficients(ROOT / "wavefronts" / eye).coefficients_um
    lenslet = 0.4 if m.kind == "slopes" else None
    res = fit(m, max_order=7, lenslet_mm=lenslet)
    A = design_matrix(m.kind, m.x_mm / R, m.y_mm / R, 7, radius_mm=R, lenslet_mm=lenslet)
    sigma = _sigma(A, _noise(m))
    first = 1 if m.kind == "slopes" else 0
    assert np.all(np.abs(res.coefficients_um[first:] - truth[first:36]) < 4 * sigma)
    assert res.residual_rms == pytest.approx(_noise(m), rel=0.15)
