"""OSA/ANSI Zernike polynomials: indices, unit-RMS evaluation, derivatives, pupil rescaling.

Conventions (ANSI Z80.28 / ISO 24157, see the README): single index ``j`` from 0,
``n = ceil((−3 + √(9 + 8j)) / 2)``, ``m = 2j − n(n + 2)``; normalisation ``√(2(n + 1)/(1 + δ_m0))``
(unit RMS over the unit disc); ``cos(mθ)`` for m ≥ 0 and ``sin(|m|θ)`` for m < 0, θ
counter-clockwise from +x. Pupil coordinates are normalised to the radius the coefficients were
measured over.

Evaluation is stable to high order: the radial part is ``R_n^m(ρ) = ρ^|m| P_k^(0,|m|)(2ρ² − 1)``,
``k = (n − |m|)/2``, with the Jacobi polynomial from its three-term recurrence, and the angular part
is ``Re``/``Im`` of ``(x + iy)^|m|``, so the Cartesian derivatives need no division by ρ.

References
----------
- ANSI Z80.28-2017, ISO 24157:2008 (reporting aberrations of the human eye).
- Noll, R. J. (1976). Zernike polynomials and atmospheric turbulence. JOSA 66, 207.
- Schwiegerling, J. (2002). Scaling Zernike expansion coefficients to different pupil sizes.
  JOSA A 19, 1937 (rescaling, done here by exact quadrature).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from vrr.errors import VrrInputError

__all__ = [
    "ansi_j_to_nm",
    "nm_to_ansi_j",
    "noll_to_nm",
    "nm_to_noll",
    "noll_to_ansi_j",
    "ansi_j_to_noll",
    "n_modes",
    "order_of",
    "normalisation",
    "zernike_nm",
    "zernike_nm_der",
    "zernike_basis",
    "wavefront",
    "wavefront_grid",
    "rescale_pupil",
    "mirror_x",
    "rho2_coefficient",
]


def _check_j(j, name="j", start=0):
    j = np.asarray(j)
    if not np.issubdtype(j.dtype, np.integer):
        if not np.all(np.isfinite(j)) or np.any(j != np.round(j)):
            raise VrrInputError(f"`{name}` must be integers; got {j}")
        j = j.astype(np.int64)
    if np.any(j < start):
        raise VrrInputError(f"`{name}` must be ≥ {start}; got {j}")
    return j


def _order_of_count(count):
    """Radial order n of the mode with 0-based position ``count`` in either ordering."""
    # n is the smallest integer with (n + 1)(n + 2)/2 > count; isqrt keeps it exact for large j.
    n = (math.isqrt(8 * count + 1) - 1) // 2
    while (n + 1) * (n + 2) // 2 <= count:
        n += 1
    while n > 0 and n * (n + 1) // 2 > count:
        n -= 1
    return n


def ansi_j_to_nm(j):
    """OSA/ANSI single index j (from 0) → radial order n and azimuthal frequency m.

    Parameters
    ----------
    j : int or array_like of int, ≥ 0

    Returns
    -------
    (n, m) : ints, or int arrays of j's shape
    """
    j = _check_j(j)
    flat = [(_order_of_count(int(v))) for v in j.ravel()]
    n = np.array(flat, dtype=np.int64).reshape(j.shape)
    m = 2 * j - n * (n + 2)
    if n.ndim == 0:
        return int(n), int(m)
    return n, m


def _check_nm(n, m):
    n = np.asarray(n)
    m = np.asarray(m)
    if np.any(n < 0) or np.any(np.abs(m) > n) or np.any((n - m) % 2 != 0):
        raise VrrInputError(f"(n, m) must satisfy n ≥ 0, |m| ≤ n, n − m even; got n={n}, m={m}")
    return n.astype(np.int64), m.astype(np.int64)


def nm_to_ansi_j(n, m):
    """(n, m) → OSA/ANSI single index ``j = (n(n + 2) + m)/2`` (from 0)."""
    n, m = _check_nm(n, m)
    j = (n * (n + 2) + m) // 2
    return int(j) if j.ndim == 0 else j


def _noll_block(n):
    """Noll indices of order n, paired with their m (Noll 1976: even j ↔ cos, odd j ↔ sin)."""
    first = n * (n + 1) // 2 + 1
    mags = [0] if n % 2 == 0 else []
    for a in range(n % 2 if n % 2 else 2, n + 1, 2):
        mags += [a, a]
    out = []
    for i, a in enumerate(mags):
        j = first + i
        out.append((j, a if (a == 0 or j % 2 == 0) else -a))
    return out


def noll_to_nm(j):
    """Noll index (from 1) → (n, m); even j are the cosine (m > 0) terms, odd j the sine terms."""
    j = _check_j(j, start=1)
    ns, ms = [], []
    for v in j.ravel():
        v = int(v)
        n = _order_of_count(v - 1)
        m = dict(_noll_block(n))[v]
        ns.append(n)
        ms.append(m)
    n = np.array(ns, dtype=np.int64).reshape(j.shape)
    m = np.array(ms, dtype=np.int64).reshape(j.shape)
    if n.ndim == 0:
        return int(n), int(m)
    return n, m


def nm_to_noll(n, m):
    """(n, m) → Noll index (from 1)."""
    n, m = _check_nm(n, m)
    out = []
    for nn, mm in zip(n.ravel(), m.ravel(), strict=True):
        out.append(next(j for j, mj in _noll_block(int(nn)) if mj == mm))
    arr = np.array(out, dtype=np.int64).reshape(n.shape)
    return int(arr) if arr.ndim == 0 else arr


def noll_to_ansi_j(j):
    """Noll index (from 1) → OSA/ANSI j (from 0); the polynomials are the same, only reordered."""
    return nm_to_ansi_j(*noll_to_nm(j))


def ansi_j_to_noll(j):
    """OSA/ANSI j (from 0) → Noll index (from 1)."""
    return nm_to_noll(*ansi_j_to_nm(j))


def n_modes(max_order: int) -> int:
    """Number of OSA modes j = 0 … through radial order ``max_order``: (n + 1)(n + 2)/2."""
    if max_order < 0:
        raise VrrInputError(f"`max_order` must be ≥ 0; got {max_order}")
    return (max_order + 1) * (max_order + 2) // 2


def order_of(count: int) -> int:
    """Highest radial order touched by the first ``count`` OSA modes (``count`` ≥ 1)."""
    return _order_of_count(count - 1)


def normalisation(n, m):
    """Unit-RMS factor √(2(n + 1)/(1 + δ_m0)) over the unit disc."""
    n = np.asarray(n, dtype=float)
    m = np.asarray(m)
    return np.sqrt(2.0 * (n + 1.0) / np.where(m == 0, 2.0, 1.0))


def _jacobi_all(kmax, beta, x):
    """P_k^(0, β)(x) and d/dx P_k^(0, β)(x) for k = 0 … kmax, by the three-term recurrence."""
    p = _jacobi_recurrence(kmax, 0, beta, x)
    # d/dx P_k^(α,β) = (k + α + β + 1)/2 · P_(k−1)^(α+1, β+1)
    q = _jacobi_recurrence(max(kmax - 1, 0), 1, beta + 1, x)
    d = [np.zeros_like(x)]
    for k in range(1, kmax + 1):
        d.append(0.5 * (k + beta + 1) * q[k - 1])
    return p, d


def _jacobi_recurrence(kmax, a, b, x):
    out = [np.ones_like(x)]
    if kmax >= 1:
        out.append((a + 1) + (a + b + 2) * (x - 1) / 2)
    for k in range(2, kmax + 1):
        c = 2 * k + a + b
        a1 = 2 * k * (k + a + b) * (c - 2)
        a2 = (c - 1) * (c * (c - 2) * x + a * a - b * b)
        a3 = 2 * (k + a - 1) * (k + b - 1) * c
        out.append((a2 * out[k - 1] - a3 * out[k - 2]) / a1)
    return out


def zernike_basis(j, x, y, *, derivatives=False):
    """Unit-RMS OSA Zernike polynomials (and optionally ∂/∂x, ∂/∂y) at normalised pupil points.

    Parameters
    ----------
    j : sequence of int
        OSA/ANSI indices (from 0).
    x, y : array_like
        Pupil coordinates normalised to the pupil radius (dimensionless; +x to the examiner's right,
        +y up). Points outside the unit disc are evaluated as polynomials (mask them yourself).
    derivatives : bool
        Also return the derivatives with respect to the normalised x and y (divide by the pupil
        radius in mm to get per-mm slopes).

    Returns
    -------
    Z : ndarray, shape (len(j),) + x.shape
    dZdx, dZdy : same shape (only with ``derivatives=True``)
    """
    j = np.atleast_1d(_check_j(j))
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x, y = np.broadcast_arrays(x, y)
    n, m = ansi_j_to_nm(j)
    n = np.atleast_1d(n)
    m = np.atleast_1d(m)
    shape = (len(j),) + x.shape
    Z = np.empty(shape)
    dx = np.empty(shape) if derivatives else None
    dy = np.empty(shape) if derivatives else None
    r2 = x * x + y * y
    t = 2.0 * r2 - 1.0
    u = x + 1j * y
    for a in np.unique(np.abs(m)):
        a = int(a)
        sel = np.flatnonzero(np.abs(m) == a)
        kmax = int(max((n[sel] - a) // 2))
        p, dp = _jacobi_all(kmax, a, t)
        ua = u**a
        ua1 = a * u ** (a - 1) if a > 0 else np.zeros_like(u)
        for i in sel:
            k = (int(n[i]) - a) // 2
            norm = float(normalisation(n[i], m[i]))
            if m[i] >= 0:
                Q, Qx, Qy = ua.real, ua1.real, -ua1.imag
            else:
                Q, Qx, Qy = ua.imag, ua1.imag, ua1.real
            Z[i] = norm * p[k] * Q
            if derivatives:
                dx[i] = norm * (4.0 * x * dp[k] * Q + p[k] * Qx)
                dy[i] = norm * (4.0 * y * dp[k] * Q + p[k] * Qy)
    if derivatives:
        return Z, dx, dy
    return Z


def zernike_nm(n, m, rho, theta):
    """Unit-RMS Zernike Z_n^m at polar pupil points (ρ normalised, θ in radians from +x)."""
    x = np.asarray(rho) * np.cos(theta)
    y = np.asarray(rho) * np.sin(theta)
    return zernike_basis([nm_to_ansi_j(n, m)], x, y)[0]


def zernike_nm_der(n, m, rho, theta):
    """(∂Z/∂x, ∂Z/∂y) of Z_n^m at polar pupil points, per unit normalised coordinate."""
    x = np.asarray(rho) * np.cos(theta)
    y = np.asarray(rho) * np.sin(theta)
    _, dx, dy = zernike_basis([nm_to_ansi_j(n, m)], x, y, derivatives=True)
    return dx[0], dy[0]


def wavefront(coefficients, x, y, *, derivatives=False):
    """Wavefront Σ c_j Z_j at normalised pupil points (units of the coefficients, e.g. µm).

    With ``derivatives=True`` also returns ∂W/∂x, ∂W/∂y per unit normalised coordinate.
    """
    c = np.asarray(coefficients, dtype=float)
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    shape = x.shape
    x = x.ravel()
    y = y.ravel()
    outs = [np.zeros(x.size) for _ in range(3 if derivatives else 1)]
    j = np.flatnonzero(c)
    # Chunks of points keep the basis (modes × points) small for large pupil grids.
    chunk = max(1, 2**22 // max(j.size, 1))
    for s in range(0, x.size if j.size else 0, chunk):
        res = zernike_basis(j, x[s:s + chunk], y[s:s + chunk], derivatives=derivatives)
        res = res if derivatives else (res,)
        for out, r in zip(outs, res, strict=True):
            out[s:s + chunk] = c[j] @ r
    outs = [o.reshape(shape) for o in outs]
    return tuple(outs) if derivatives else outs[0]


@lru_cache(maxsize=32)
def _chebyshev_tensor(coeff_key: bytes):
    """Coefficients B of W(x, y) = Σ B[p, q]·T_p(x)·T_q(y) (Chebyshev, p, q ≤ order), exact.

    W is a polynomial of total degree n, so its values at the (n + 1)² Chebyshev points determine
    B exactly; evaluating that tensor form on a separable grid is two small matrix products.
    """
    c = np.frombuffer(coeff_key, dtype=float)
    n = order_of(c.size)
    k = np.arange(n + 1)
    nodes = np.cos(np.pi * (k + 0.5) / (n + 1))
    X, Y = np.meshgrid(nodes, nodes, indexing="ij")
    vals = wavefront(c, X, Y)
    V = np.polynomial.chebyshev.chebvander(nodes, n)  # V[i, p] = T_p(node_i)
    Vinv = np.linalg.inv(V)
    return Vinv @ vals @ Vinv.T


def wavefront_grid(coefficients, xs, ys):
    """Wavefront Σ c_j Z_j on the separable grid W[i, k] = W(xs[k], ys[i]) (normalised coordinates).

    Equivalent to :func:`wavefront` on ``meshgrid(xs, ys)`` but costs O(order·len(xs)·len(ys))
    through an exact Chebyshev tensor form, instead of O(modes·points).

    Parameters
    ----------
    coefficients : array_like
        OSA coefficients (any unit, e.g. µm).
    xs, ys : 1-D array_like
        Column and row coordinates, normalised to the pupil radius (|x|, |y| ≤ ~1 for accuracy).

    Returns
    -------
    ndarray, shape (len(ys), len(xs))
    """
    c = np.ascontiguousarray(coefficients, dtype=float).ravel()
    xs = np.asarray(xs, dtype=float).ravel()
    ys = np.asarray(ys, dtype=float).ravel()
    if not np.any(c):
        return np.zeros((ys.size, xs.size))
    B = _chebyshev_tensor(c.tobytes())
    n = B.shape[0] - 1
    Tx = np.polynomial.chebyshev.chebvander(xs, n)  # (nx, n + 1)
    Ty = np.polynomial.chebyshev.chebvander(ys, n)
    return Ty @ B.T @ Tx.T


def wavefront_gradient(coefficients, x, y):
    """∂W/∂x and ∂W/∂y of W = Σ c_j Z_j at scattered normalised points, per unit coordinate.

    The same numbers as :func:`wavefront` with ``derivatives=True`` (to round-off), through the
    exact Chebyshev tensor form of :func:`wavefront_grid`: O(order²) per point instead of a
    basis of every mode (a 5 400-point check grid at order 10: ~0.3 ms against ~5 ms).

    Parameters
    ----------
    coefficients : array_like
        OSA coefficients (any unit, e.g. µm).
    x, y : array_like
        Pupil coordinates normalised to the pupil radius (|x|, |y| ≤ ~1 for accuracy).

    Returns
    -------
    dWdx, dWdy : ndarray, the broadcast shape of x and y
    """
    c = np.ascontiguousarray(coefficients, dtype=float).ravel()
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    shape = x.shape
    if not np.any(c) or x.size == 0:
        return np.zeros(shape), np.zeros(shape)
    B = _chebyshev_tensor(c.tobytes())  # B[p, q]: T_p(x)·T_q(y)
    n = B.shape[0] - 1
    if n == 0:
        return np.zeros(shape), np.zeros(shape)
    cheb = np.polynomial.chebyshev
    Tx = cheb.chebvander(x.ravel(), n)
    Ty = cheb.chebvander(y.ravel(), n)
    Bx, By = cheb.chebder(B, axis=0), cheb.chebder(B, axis=1)
    gx, gy = np.empty(x.size), np.empty(x.size)
    # Row blocks of ≤ 2¹⁸ multiply-adds keep OpenBLAS on the calling thread (vrr.optics.psf
    # explains).
    step = max(1, 2**18 // B.size)
    for s in range(0, x.size, step):
        tx, ty = Tx[s:s + step], Ty[s:s + step]
        gx[s:s + step] = np.einsum("iq,iq->i", tx[:, :n] @ Bx, ty)
        gy[s:s + step] = np.einsum("iq,iq->i", tx @ By, ty[:, :n])
    return gx.reshape(shape), gy.reshape(shape)


@lru_cache(maxsize=32)
def disc_quadrature(max_order):
    """Nodes and weights that integrate products of Zernikes through ``max_order`` exactly.

    Gauss–Legendre in t = ρ² (a product R·R' of equal |m| is a polynomial in t of degree ≤ n)
    times a uniform angular grid (exact for frequencies up to 2·max_order). Weights include 1/π,
    so Σ w Z_i Z_k = δ_ik.
    """
    nt = max_order + 2
    nth = 2 * max_order + 3
    t, wt = np.polynomial.legendre.leggauss(nt)
    t = 0.5 * (t + 1.0)
    wt = 0.5 * wt
    theta = 2 * np.pi * np.arange(nth) / nth
    rho = np.sqrt(t)
    x = (rho[:, None] * np.cos(theta)[None, :]).ravel()
    y = (rho[:, None] * np.sin(theta)[None, :]).ravel()
    w = np.repeat(wt / nth, nth)
    return x, y, w


def rescale_pupil(coefficients, *, from_mm, to_mm):
    """Coefficients of the same wavefront over a smaller, concentric pupil (exact for every order).

    The wavefront over the smaller pupil is re-expanded on its own unit disc by a quadrature that is
    exact for polynomials of this degree (equivalent to Schwiegerling's closed form).

    Parameters
    ----------
    coefficients : array_like
        OSA coefficients (any unit, e.g. µm) over a pupil of diameter ``from_mm``.
    from_mm, to_mm : float
        Measured and new pupil diameters, mm; ``to_mm`` must not exceed ``from_mm``.

    Returns
    -------
    ndarray
        Coefficients over ``to_mm`` (same length and unit).
    """
    c = np.asarray(coefficients, dtype=float)
    if not (np.isfinite(from_mm) and from_mm > 0):
        raise VrrInputError(f"`from_mm` must be a positive pupil diameter; got {from_mm}")
    if not (np.isfinite(to_mm) and to_mm > 0):
        raise VrrInputError(f"`pupil_mm` must be a positive pupil diameter; got {to_mm}")
    if to_mm > from_mm * (1 + 1e-12):
        raise VrrInputError(
            f"`pupil_mm` must not exceed the measured pupil ({from_mm:g} mm); got {to_mm:g} "
            "(the data do not cover a larger pupil)")
    if c.size == 0 or to_mm == from_mm:
        return c.copy()
    eps = to_mm / from_mm
    nmax = order_of(c.size)
    x, y, w = disc_quadrature(nmax)
    W = wavefront(c, eps * x, eps * y)
    Z = zernike_basis(np.arange(c.size), x, y)
    return Z @ (w * W)


def mirror_x(coefficients):
    """Left/right mirror of a wavefront (x → −x): flips the sign of the modes odd in x.

    Used to move an eye's data between OD and OS orientation in the same examiner's axes. Z_n^m with
    m ≥ 0 is odd in x for odd m; with m < 0 it is odd in x for even |m|.
    """
    c = np.array(coefficients, dtype=float)
    if c.size == 0:
        return c
    _, m = ansi_j_to_nm(np.arange(c.size))
    odd = np.where(m >= 0, m % 2 == 1, (-m) % 2 == 0)
    c[odd] *= -1.0
    return c


def rho2_coefficient(n, m):
    """Coefficient of ρ² in the radial polynomial R_n^|m| (0 when it has no ρ² term).

    Paraxial refraction is the ρ² curvature of the wavefront at the pupil centre; it picks this
    term of every radial order (R_4^0 = 6ρ⁴ − 6ρ² + 1 → −6).
    """
    a = abs(int(m))
    n = int(n)
    if a > 2 or n < 2 or (n - a) % 2:
        return 0.0
    s = (n - 2) // 2  # the power n − 2s = 2
    if n - 2 * s != 2:
        return 0.0
    num = math.factorial(n - s)
    den = math.factorial(s) * math.factorial((n + a) // 2 - s) * math.factorial((n - a) // 2 - s)
    return float((-1) ** s * num // den)
