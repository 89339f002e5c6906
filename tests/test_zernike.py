"""Zernike polynomials: index round trips, unit RMS to order 20, derivatives, exact rescaling."""

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.wavefront.zernike import (
    ansi_j_to_nm,
    ansi_j_to_noll,
    disc_quadrature,
    mirror_x,
    n_modes,
    nm_to_ansi_j,
    nm_to_noll,
    noll_to_ansi_j,
    noll_to_nm,
    rescale_pupil,
    wavefront,
    zernike_basis,
)

# Noll (1976) Table 1 and ANSI Z80.28 Table 1.
NOLL_TABLE = [(1, 0, 0), (2, 1, 1), (3, 1, -1), (4, 2, 0), (5, 2, -2), (6, 2, 2), (7, 3, -1),
              (8, 3, 1), (9, 3, -3), (10, 3, 3), (11, 4, 0), (12, 4, 2), (13, 4, -2), (14, 4, 4),
              (15, 4, -4)]
ANSI_TABLE = [(0, 0, 0), (1, 1, -1), (2, 1, 1), (3, 2, -2), (4, 2, 0), (5, 2, 2), (6, 3, -3),
              (7, 3, -1), (8, 3, 1), (9, 3, 3), (12, 4, 0), (24, 6, 0)]


@pytest.mark.parametrize(("j", "n", "m"), ANSI_TABLE)
def test_ansi_table(j, n, m):
    assert ansi_j_to_nm(j) == (n, m)
    assert nm_to_ansi_j(n, m) == j


@pytest.mark.parametrize(("j", "n", "m"), NOLL_TABLE)
def test_noll_table(j, n, m):
    assert noll_to_nm(j) == (n, m)
    assert nm_to_noll(n, m) == j


def test_round_trips_to_high_order():
    j = np.arange(n_modes(30))
    n, m = ansi_j_to_nm(j)
    np.testing.assert_array_equal(nm_to_ansi_j(n, m), j)
    noll = ansi_j_to_noll(j)
    assert sorted(noll.tolist()) == list(range(1, j.size + 1))
    np.testing.assert_array_equal(noll_to_ansi_j(noll), j)
    # the closed form of the brief: n = ceil((−3 + √(9 + 8j))/2), m = 2j − n(n + 2)
    n2 = np.ceil((-3 + np.sqrt(9 + 8 * j)) / 2).astype(int)
    np.testing.assert_array_equal(n, n2)
    np.testing.assert_array_equal(m, 2 * j - n2 * (n2 + 2))


@pytest.mark.parametrize("bad", [-1, 1.5, np.nan])
def test_bad_indices(bad):
    with pytest.raises(VrrInputError, match="j"):
        ansi_j_to_nm(bad)


def test_bad_nm():
    with pytest.raises(VrrInputError, match="n − m even"):
        nm_to_ansi_j(3, 0)


def test_unit_rms_and_orthogonality_to_order_20():
    x, y, w = disc_quadrature(40)
    j = np.arange(n_modes(20))
    Z = zernike_basis(j, x, y)
    gram = (Z * w) @ Z.T
    np.testing.assert_allclose(gram, np.eye(j.size), atol=1e-6)


def test_unit_rms_on_a_dense_grid():
    # an independent check without the quadrature: a fine Cartesian grid over the disc
    t = np.linspace(-1, 1, 1201)
    X, Y = np.meshgrid(t, t)
    inside = X**2 + Y**2 <= 1
    Z = zernike_basis([4, 12, 24, 40], X[inside], Y[inside])
    np.testing.assert_allclose(np.sqrt(np.mean(Z**2, axis=1)), 1.0, atol=5e-3)


def test_known_polynomials():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-0.7, 0.7, (2, 20))
    r2 = x * x + y * y
    Z = zernike_basis([4, 5, 7, 12], x, y)
    np.testing.assert_allclose(Z[0], np.sqrt(3) * (2 * r2 - 1), atol=1e-12)
    np.testing.assert_allclose(Z[1], np.sqrt(6) * (x * x - y * y), atol=1e-12)
    np.testing.assert_allclose(Z[2], np.sqrt(8) * (3 * r2 - 2) * y, atol=1e-12)
    np.testing.assert_allclose(Z[3], np.sqrt(5) * (6 * r2 * r2 - 6 * r2 + 1), atol=1e-12)


def test_derivatives_match_finite_differences_to_order_16():
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-0.69, 0.69, (2, 40))
    j = np.arange(n_modes(16))
    _, dx, dy = zernike_basis(j, x, y, derivatives=True)
    h = 1e-6
    fx = (zernike_basis(j, x + h, y) - zernike_basis(j, x - h, y)) / (2 * h)
    fy = (zernike_basis(j, x, y + h) - zernike_basis(j, x, y - h)) / (2 * h)
    scale = np.abs(dx).max()
    np.testing.assert_allclose(dx, fx, atol=1e-6 * scale)
    np.testing.assert_allclose(dy, fy, atol=1e-6 * scale)


def test_derivatives_at_the_origin_are_finite():
    _, dx, dy = zernike_basis(np.arange(n_modes(10)), np.zeros(1), np.zeros(1), derivatives=True)
    assert np.all(np.isfinite(dx)) and np.all(np.isfinite(dy))
    # Z(1,1) = 2x has slope 2 everywhere
    assert dx[2, 0] == pytest.approx(2.0)


def test_nd_input_and_nan():
    x = np.zeros((2, 3, 4))
    assert zernike_basis([0, 4], x, x).shape == (2, 2, 3, 4)
    assert np.isnan(zernike_basis([4], np.array([np.nan]), np.array([0.0]))).all()


def test_rescale_spherical_to_half_radius():
    # Z₄⁰ = 1 on the full pupil, seen over half the radius: c₂⁰ = −0.72618, c₄⁰ = 0.0625
    c = np.zeros(15)
    c[12] = 1.0
    out = rescale_pupil(c, from_mm=6.0, to_mm=3.0)
    assert out[4] == pytest.approx(-0.72618, abs=1e-5)
    assert out[12] == pytest.approx(0.0625, abs=1e-12)
    assert abs(out[0]) > 0  # piston appears, as it must


def test_rescale_is_exact_for_every_order():
    rng = np.random.default_rng(3)
    c = rng.normal(0, 0.1, n_modes(12))
    out = rescale_pupil(c, from_mm=7.0, to_mm=4.2)
    eps = 4.2 / 7.0
    pts = rng.uniform(-0.7, 0.7, (2, 50))
    np.testing.assert_allclose(wavefront(out, *pts), wavefront(c, *(eps * pts)), atol=1e-12)


def test_rescale_to_larger_pupil_is_an_error():
    with pytest.raises(VrrInputError, match=r"must not exceed the measured pupil \(6 mm\); got 7"):
        rescale_pupil(np.ones(6), from_mm=6.0, to_mm=7.0)


def test_mirror_flips_modes_odd_in_x():
    rng = np.random.default_rng(4)
    c = rng.normal(0, 1, n_modes(6))
    x, y = rng.uniform(-0.7, 0.7, (2, 30))
    np.testing.assert_allclose(wavefront(mirror_x(c), x, y), wavefront(c, -x, y), atol=1e-12)
