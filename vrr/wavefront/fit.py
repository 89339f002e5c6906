"""The nlopt fit of OSA Zernikes to maps and slopes (long: order support, robust loss, centre).

The model: a map sample is ``W(x, y) = Σ c_j Z_j(u, v)`` and a slope sample is
``(∂W/∂x, ∂W/∂y) = Σ c_j (∂Z_j/∂u, ∂Z_j/∂v) / r`` with ``u = (x − dx)/r``, ``v = (y − dy)/r``,
r the pupil radius (mm) and (dx, dy) the pupil centre (mm); c in µm, slopes in µm/mm = mrad.
Slopes carry no piston, so ``c_0`` is 0 (not fitted). Every fitted coefficient is reported, tilt
included (it is data).

**Loss and solver.** Least squares, or with ``robust=True`` a robust M-estimate: the Huber loss
(threshold 1.345·s), then, from the Huber solution, Tukey's biweight (threshold 4.685·s: residuals
beyond it lose all pull), each with the scale s = 1.4826·median |residual| re-estimated after
every fit until it settles. Huber alone has bounded influence but no rejection: 8 bad lenslets
at the pupil edge (high leverage, random 1–5 mrad errors) left its fits 10 σ off in tests, the
biweight stage brought them within 3 σ. A cluster of neighbours all displaced the same way looks
like a local aberration, and no robust loss removes it. Every loss is minimised by nlopt's L-BFGS
(``LD_LBFGS``) with analytic gradients. The problem is posed in the orthonormal basis of the
column-normalised design matrix (its QR factor), where the least-squares Hessian is the identity,
so the optimiser reaches the linear least-squares solution to rounding (≤ 1e-9 µm on noise-free
data; its gradient is checked) at any conditioning the order check below admits.

**Pupil centre** (``fit_centre=True``). Zernike polynomials through order K, shifted by (dx, dy),
span the same polynomials, so the data misfit is exactly the same for every centre (only the
coefficients change): the residual cannot locate the pupil, and a "joint" nonlinear fit of
coefficients and centre to the misfit alone would return whatever centre it started from. What
locates the pupil is where the data are. The joint objective is therefore the misfit plus a
support term, and it separates exactly: the centre from the support, then the coefficients at
that centre. Samples on a square lattice (map pixels, lenslet arrays): the support term is the
moment Σ |p − d|² of the occupied cells with enclosed holes filled, minimised by their centroid
(a dropout inside the pupil does not move it). Scattered samples: a circle fitted to the edge of
the sampled region (the samples within 0.75 spacing of its convex hull), ``Σ (|p − d| − ρ)²``
over centre d and radius ρ, by nlopt L-BFGS with analytic gradients. Either way the centre is
found to the quantisation of the sampling: about a fifteenth of the lenslet pitch on average and
at worst a sixth (0.026 and 0.063 mm at 0.4 mm pitch over 200 random offsets); for a map it is
the map's own centre. The coefficients are then exactly those of the data about the centre found.
Where the samples cannot locate the pupil the fit refuses: samples near a line (a circle
through them can sit anywhere along its normal: 10⁵ mm away was found) or a centre outside
the samples' bounding box, widened by half a spacing.

**Which points.** Samples farther than r + half a spacing from the centre lie outside the pupil
and are left out, with a warning.

**Supported order (rank deficiency).** The data support order K when (1) they hold more values
than the fit has unknowns and (2) the condition number of the design matrix restricted to the
modes through K, with columns scaled to unit norm, is at most ``COND_MAX`` = 1e3. Asked for more,
:func:`fit` lowers the order to the highest supported one and warns (:class:`FitWarning`, naming
that order); ``strict=True`` refuses instead (:class:`~vrr.errors.VrrInputError` naming it).
Dropping modes can only lower the condition number (interlacing), so the supported orders are
all those up to the highest one. Why 1e3: a well-sampled pupil gives 1–5 through order 6 (a 6 mm
pupil, 0.4 mm lenslets: 1.5; a map 60 samples across: 1.04); sampling too sparse for an order
shows up as exact rank deficiency (10¹⁵–10¹⁶: a minimum-norm or ridge solution would then be
wrong in the low orders) or, just before it, as a near-singular design of some tens to a few
hundred; past 1e3 the worst-resolved combination of modes amplifies the data noise a
thousandfold, which no aberrometer's data survive. (3) Beyond the lowest order, the samples
must spread across the pupil in both directions: their RMS spread along their narrowest
principal axis (:func:`sample_spread`) is at least ``SPREAD_MIN`` = 0.1 of the pupil radius (a
filled pupil: 0.5). Samples near a line support the lowest order only (piston for a map, tilt
for slopes): column normalisation hides what they miss (lenslets 0.05 mm off a line passed (2)
at order 3 with a condition number of ~950 and came out with 20 µm coefficients for a 0.3 µm
eye). A lowered fit never returns low-order coefficients from an unsupported model.

References
----------
- Huber, P. J. (1964). Robust estimation of a location parameter. Ann. Math. Stat. 35, 73–101.
- Beaton, A. E. & Tukey, J. W. (1974). The fitting of power series, meaning polynomials,
  illustrated on band-spectroscopic data. Technometrics 16, 147–185 (the biweight).
- Dai, G.-m. (2008). Wavefront Optics for Vision Correction, ch. 3 (modal reconstruction from
  Shack–Hartmann slopes). SPIE Press.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from vrr.errors import VrrInputError
from vrr.wavefront.measurements import Measurement, nearest_spacing_mm
from vrr.wavefront.zernike import ansi_j_to_nm, n_modes, order_of, zernike_basis

__all__ = ["COND_MAX", "MAX_ORDER", "SPREAD_MIN", "FitWarning", "FitResult", "design_matrix",
           "fit", "supported_order", "sample_spread", "fit_listing", "minimise"]

#: Largest condition number (column-normalised design matrix) an order may have to be fitted.
COND_MAX = 1e3

#: Smallest spread of the samples across their narrowest direction (RMS distance from their mean
#: along the minor principal axis), as a fraction of the pupil radius, for any order beyond the
#: lowest: a filled pupil has 0.5, a half pupil 0.26, three rows of 0.4 mm lenslets over a 6 mm
#: pupil 0.11; samples within about ±0.17 r of a line have less.
SPREAD_MIN = 0.1

#: Largest radial order ``fit`` accepts (231 modes; far beyond any aberrometer).
MAX_ORDER = 20

#: Huber threshold in units of the robust scale: 95 % efficiency for Gaussian noise.
HUBER_K = 1.345

#: Tukey biweight threshold in units of the robust scale: 95 % efficiency for Gaussian noise.
TUKEY_C = 4.685

#: MAD → standard deviation for Gaussian noise.
MAD_TO_SIGMA = 1.4826


class FitWarning(UserWarning):
    """The fit did something the user should know about (lowered the order, left points out)."""


@dataclass(frozen=True, eq=False)
class FitResult:
    """Zernike coefficients fitted to a measurement, and how well the data support them.

    Attributes
    ----------
    coefficients_um : ndarray, float64
        OSA/ANSI coefficients j = 0 … n_modes(max_order) − 1, µm, over ``pupil_mm`` about the
        fitted centre (piston 0 for slopes).
    pupil_mm : float
        Pupil diameter of the fit, mm.
    residual_rms : float
        RMS of the data residuals: µm for a map, mrad (µm/mm) for slopes, over every value used
        (both slope components of every lenslet).
    residual_unit : {'um', 'mrad'}
    max_order : int
        Radial order fitted (the requested one, or lower when the data do not support it).
    requested_order : int
    condition_number : float
        2-norm condition number of the column-normalised design matrix of the fitted modes.
    centre_offset_mm : (float, float)
        Pupil centre used, mm, in the measurement's coordinates ((0, 0) unless fitted).
    warnings : tuple of str
    kind : {'map', 'slopes'}
    n_values, n_used : int
        Values in the measurement, and those inside the pupil that the fit used.
    robust_scale : float or None
        Final robust scale s (unit of the residual) with ``robust=True``.
    """

    coefficients_um: np.ndarray
    pupil_mm: float
    residual_rms: float
    residual_unit: str
    max_order: int
    requested_order: int
    condition_number: float
    centre_offset_mm: tuple = (0.0, 0.0)
    warnings: tuple = ()
    kind: str = "map"
    n_values: int = 0
    n_used: int = 0
    robust_scale: float | None = None
    wavelength_nm: float | None = None
    side: str | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """What ``vrr fit --json`` prints (plain JSON types)."""
        return {
            "coefficients_um": [float(v) for v in self.coefficients_um],
            "pupil_mm": float(self.pupil_mm),
            "residual_rms_um": float(self.residual_rms),
            "max_order": int(self.max_order),
            "condition_number": float(self.condition_number),
            "residual_rms_unit": self.residual_unit,
            "kind": self.kind,
            "requested_max_order": int(self.requested_order),
            "centre_offset_mm": [float(v) for v in self.centre_offset_mm],
            "n_values": int(self.n_values),
            "n_used": int(self.n_used),
            "robust_scale": None if self.robust_scale is None else float(self.robust_scale),
            "wavelength_nm": self.wavelength_nm,
            "eye": self.side,
            "source": self.source,
            "warnings": list(self.warnings),
        }

    def to_record(self, *, wavelength_nm=None, side=None):
        """The fit as a :class:`~vrr.wavefront.coefficients.CoefficientRecord` (for ``write_eye``).

        ``wavelength_nm`` (nm) and ``side`` override the measurement's. The meta data record the
        provenance: the measurement, the order, residual, condition number and centre.
        """
        from vrr.wavefront.coefficients import CoefficientRecord

        unit = self.residual_unit
        what = (f"fitted by vrr fit from {self.source or 'a measurement'} ({self.kind}, "
                f"{self.n_used} values, order {self.max_order}, residual RMS "
                f"{self.residual_rms:.4g} {unit}, condition number {self.condition_number:.3g}, "
                f"centre offset ({self.centre_offset_mm[0]:+.4f}, "
                f"{self.centre_offset_mm[1]:+.4f}) mm)")
        meta = {"provenance": what, f"fit_residual_rms_{unit}": repr(float(self.residual_rms)),
                "fit_condition_number": repr(float(self.condition_number)),
                "fit_centre_offset_mm": (f"{self.centre_offset_mm[0]!r},"
                                         f"{self.centre_offset_mm[1]!r}")}
        if "provenance" in self.meta:
            meta["measurement_provenance"] = self.meta["provenance"]
        if self.warnings:
            meta["fit_warnings"] = " | ".join(self.warnings)
        return CoefficientRecord(
            coefficients_um=self.coefficients_um, pupil_mm=self.pupil_mm,
            wavelength_nm=self.wavelength_nm if wavelength_nm is None else wavelength_nm,
            side=self.side if side is None else side, source="", meta=meta)


# ---------------------------------------------------------------------------------------------
# Design matrix and order support


def _first_mode(kind):
    return 1 if kind == "slopes" else 0


def design_matrix(kind, u, v, max_order, *, radius_mm=1.0, lenslet_mm=None):
    """Design matrix of the fit: rows = measured values, columns = fitted OSA modes.

    Parameters
    ----------
    kind : {'map', 'slopes'}
    u, v : array_like, shape (N,)
        Points normalised to the pupil radius.
    max_order : int
        Highest radial order (modes j < n_modes(max_order); j ≥ 1 for slopes).
    radius_mm : float
        Pupil radius, mm: slope rows are ∂Z/∂u / r (mrad per µm of coefficient).
    lenslet_mm : float, optional
        Slopes only: model each slope as the mean over a lenslet square of this side (mm) about
        the point, by a Gauss–Legendre rule exact for the order (what a spot centroid measures);
        default: the slope at the point.

    Returns
    -------
    ndarray
        (N, M) for a map (unit-RMS Z_j), (2N, M) for slopes (all ∂/∂x rows, then all ∂/∂y rows).
    """
    j = np.arange(_first_mode(kind), n_modes(max_order))
    if kind == "map":
        return np.ascontiguousarray(zernike_basis(j, u, v).T)
    if not lenslet_mm:
        _, dx, dy = zernike_basis(j, u, v, derivatives=True)
        return np.vstack([dx.T, dy.T]) / radius_mm
    # slopes have degree ≤ max_order − 1 per axis: (max_order + 1)//2 + 1 nodes are exact
    t, w = np.polynomial.legendre.leggauss(max(1, (max_order + 1) // 2 + 1))
    t = t * (0.5 * lenslet_mm / radius_mm)
    w = w / 2.0
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    dx = np.zeros((j.size, u.size))
    dy = np.zeros((j.size, u.size))
    for ti, wi in zip(t, w, strict=True):
        for tk, wk in zip(t, w, strict=True):
            _, gx, gy = zernike_basis(j, u + ti, v + tk, derivatives=True)
            dx += wi * wk * gx
            dy += wi * wk * gy
    return np.vstack([dx.T, dy.T]) / radius_mm


def _data_vector(m, inside):
    if m.kind == "map":
        return m.values[inside]
    return np.concatenate([m.values[inside, 0], m.values[inside, 1]])


def _condition(R, k):
    """Condition number of the first k columns, from the leading block of their R factor."""
    s = np.linalg.svd(R[:k, :k], compute_uv=False)
    return math.inf if s[-1] <= s[0] * 1e-300 or s[-1] == 0 else float(s[0] / s[-1])


def sample_spread(u, v) -> float:
    """RMS spread of points along their narrowest direction: the square root of the smaller
    eigenvalue of their covariance (in the units of ``u``, ``v``; a filled unit disc: 0.5).

    Near 0 for points on or near a line, whatever its direction: then no mode that varies across
    the line can be told from one that does not.
    """
    pts = np.column_stack([np.asarray(u, dtype=float).ravel(), np.asarray(v, dtype=float).ravel()])
    if pts.shape[0] < 2:
        return 0.0
    cov = np.cov(pts, rowvar=False, bias=True)
    return float(math.sqrt(max(np.linalg.eigvalsh(cov)[0], 0.0)))


def supported_order(A, kind, max_order, *, cond_max=COND_MAX, points=None,
                    spread_min=SPREAD_MIN):
    """Highest order ≤ ``max_order`` the design matrix supports, its condition number and why
    higher orders are not supported.

    Parameters
    ----------
    A : ndarray
        :func:`design_matrix` through ``max_order``.
    points : (u, v), optional
        The sample points, normalised to the pupil radius. When their spread across their
        narrowest direction (:func:`sample_spread`) is under ``spread_min``, they lie near a
        line and support the lowest order only (piston for a map, tilt for slopes): the column
        normalisation of the condition number hides this (a map's y-tilt column on a jittered
        x-line is tiny but orthogonal to the rest; for slopes defocus and astigmatism differ only
        in ∂W/∂y ∝ y), and fits of such data at condition numbers of 45–950 came out 10–75×
        the true coefficients.

    Returns
    -------
    (order, condition_number, reason) : (int, float, str or None)
        ``order`` is −1 when not even the lowest order (piston for a map, tilt for slopes) is.
        ``reason`` says why ``order + 1`` was refused (None when order == max_order).
    """
    first = _first_mode(kind)
    norms = np.linalg.norm(A, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    R = np.linalg.qr(A / safe, mode="r")
    reason = None
    top = max_order
    if points is not None and max_order > first:
        spread = sample_spread(*points)
        if spread < spread_min:
            top = first
            what = "samples" if kind == "map" else "lenslets"
            reason = (f"the {np.size(points[0])} {what} lie near a line: their spread across it "
                      f"is {100 * spread:.2g} % of the pupil radius, under "
                      f"{100 * spread_min:.0f} %, so modes that differ across it cannot be told "
                      "apart")
    for order in range(top, first - 1, -1):
        k = n_modes(order) - first
        if A.shape[0] <= k:
            reason = (f"{A.shape[0]} values for {k} unknowns at order {order}; a fit needs more "
                      "values than unknowns")
            continue
        cond = math.inf if np.any(norms[:k] == 0) else _condition(R, k)
        if cond <= cond_max:
            return order, cond, reason
        reason = (f"condition number {cond:.2g} at order {order} exceeds {cond_max:g} (the data "
                  "cannot tell those modes apart)")
    return -1, math.inf, reason


# ---------------------------------------------------------------------------------------------
# nlopt solvers


def minimise(f_grad, x0, *, ftol_rel=1e-15, xtol_rel=1e-13, maxeval=None):
    """Minimise with nlopt LD_LBFGS; the best point evaluated (robust to RoundoffLimited)."""
    import nlopt

    n = x0.size
    best = {"f": math.inf, "x": np.array(x0, dtype=float)}

    def objective(x, grad):
        f, g = f_grad(x)
        if grad.size > 0:
            grad[:] = g
        if f < best["f"]:
            best["f"], best["x"] = f, np.array(x)
        return f

    opt = nlopt.opt(nlopt.LD_LBFGS, n)
    opt.set_min_objective(objective)
    opt.set_ftol_rel(ftol_rel)
    opt.set_xtol_rel(xtol_rel)
    opt.set_maxeval(maxeval or 200 + 50 * n)
    try:
        opt.optimize(np.array(x0, dtype=float))
    except nlopt.RoundoffLimited:
        pass  # rounding-limited: the best point evaluated is kept
    except Exception as exc:
        # nlopt's own failures (nlopt.runtime_error & co. are not Python's RuntimeError, and
        # their message is often empty); anything else came from the objective: let it through
        if not (isinstance(exc, RuntimeError) or type(exc).__module__.startswith("nlopt")):
            raise
        if not math.isfinite(best["f"]):
            raise RuntimeError(f"nlopt L-BFGS failed ({_nlopt_message(exc)}) without a finite "
                               f"objective value in {n} unknowns (the objective at the start was "
                               "not finite)") from exc
        # a failed line search: the best point evaluated is kept (callers check optimality)
    return best["x"]


def _nlopt_message(exc):
    """``type: message`` of an nlopt exception, never empty (nlopt often gives no message)."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else f"{type(exc).__name__}, no message"


def _least_squares(Q, b):
    """z minimising ½‖Qz − b‖² (Q with orthonormal columns), by L-BFGS from z = 0.

    The gradient Qᵀ(Qz − b) must vanish to rounding (‖·‖ ≤ 1e-10 ‖b‖); L-BFGS is restarted from
    its best point until it does (an internal error if it never does).
    """

    def f_grad(z):
        r = Q @ z - b
        return 0.5 * float(r @ r), Q.T @ r

    z = np.zeros(Q.shape[1])
    tol = 1e-10 * (float(np.linalg.norm(b)) + 1e-300)
    for _ in range(5):
        z = minimise(f_grad, z)
        if np.linalg.norm(f_grad(z)[1]) <= tol:
            return z
    raise RuntimeError("nlopt L-BFGS did not reach the least-squares optimum")


def _huber(Q, b, z0, k):
    """z minimising Σ Huber_k(Qz − b), from z0; the loss is scaled by 1/k² (values ~ N)."""
    inv = 1.0 / (k * k)

    def f_grad(z):
        r = Q @ z - b
        a = np.abs(r)
        small = a <= k
        loss = np.where(small, 0.5 * r * r, k * a - 0.5 * k * k)
        return float(loss.sum()) * inv, (Q.T @ np.clip(r, -k, k)) * inv

    return minimise(f_grad, z0, ftol_rel=1e-12, xtol_rel=1e-10)


def _tukey(Q, b, z0, c):
    """z minimising Σ Tukey-biweight_c(Qz − b), from z0 (residuals beyond c have no pull)."""
    inv = 6.0 / (c * c)

    def f_grad(z):
        r = Q @ z - b
        t = np.clip(r / c, -1.0, 1.0)
        w = 1.0 - t * t
        loss = (c * c / 6.0) * (1.0 - w**3)
        psi = np.where(np.abs(r) < c, r * w * w, 0.0)
        return float(loss.sum()) * inv, (Q.T @ psi) * inv

    return minimise(f_grad, z0, ftol_rel=1e-12, xtol_rel=1e-10)


def _rescaled(loss, Q, b, z, scale, factor, floor):
    """Minimise ``loss`` with threshold factor·s, re-estimating s = 1.4826·MAD until it settles
    (0.1 %, at most 10 rounds)."""
    for _ in range(10):
        if scale <= floor:
            break  # an exact fit: nothing to down-weight
        z = loss(Q, b, z, factor * scale)
        new = MAD_TO_SIGMA * float(np.median(np.abs(Q @ z - b)))
        done = abs(new - scale) <= 1e-3 * scale
        scale = new
        if done:
            break
    return z, scale


def _solve(A, b, *, robust):
    """Coefficients (fitted modes) minimising the (robust) loss of A c − b; and the robust scale."""
    from scipy.linalg import solve_triangular

    norms = np.linalg.norm(A, axis=0)
    Q, R = np.linalg.qr(A / norms)
    z = _least_squares(Q, b)
    scale = None
    if robust:
        scale = MAD_TO_SIGMA * float(np.median(np.abs(Q @ z - b)))
        floor = 1e-12 * (float(np.sqrt(np.mean(b * b))) + 1e-300)
        z, scale = _rescaled(_huber, Q, b, z, scale, HUBER_K, floor)
        z, scale = _rescaled(_tukey, Q, b, z, scale, TUKEY_C, floor)
    return solve_triangular(R, z) / norms, scale


# ---------------------------------------------------------------------------------------------
# Pupil centre


def _lattice_indices(x, y, spacing):
    """Integer (i, k) with x ≈ (i + ox)·s, y ≈ (k + oy)·s, or None when the points are not on a
    square lattice of pitch s (within 5 % of s)."""
    out = []
    for t in (np.asarray(x) / spacing, np.asarray(y) / spacing):
        offset = np.angle(np.mean(np.exp(2j * np.pi * t))) / (2 * np.pi)
        i = np.round(t - offset)
        if np.max(np.abs(t - offset - i)) > 0.05:
            return None
        out.append((i.astype(np.int64), offset))
    return out


def support_centre(x, y, spacing):
    """Centre (mm) of the region the samples cover: where the pupil is.

    Samples on a square lattice (map pixels, lenslet arrays): the centroid of the occupied lattice
    cells with enclosed holes filled, i.e. the minimiser of the support's moment Σ |p − d|² (a
    dropout inside the pupil does not move it). Scattered samples: the centre of the circle
    fitted to the edge of the region (:func:`edge_circle`).

    Returns None when the samples have no 2-D extent to locate.
    """
    from scipy.ndimage import binary_fill_holes

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if spacing is None:
        spacing = nearest_spacing_mm(x, y)
    if spacing is None or x.size < 3:
        return None
    lattice = _lattice_indices(x, y, spacing)
    if lattice is None:
        circle = edge_circle(x, y, spacing)
        return None if circle is None else circle[:2]
    (i, ox), (k, oy) = lattice
    if np.ptp(i) == 0 or np.ptp(k) == 0:
        return None
    occupied = np.zeros((np.ptp(i) + 3, np.ptp(k) + 3), dtype=bool)
    occupied[i - i.min() + 1, k - k.min() + 1] = True
    ci, ck = np.nonzero(binary_fill_holes(occupied))
    return (float((ci.mean() + i.min() - 1 + ox) * spacing),
            float((ck.mean() + k.min() - 1 + oy) * spacing))


def _edge_points(x, y, spacing):
    """Samples within 0.75 spacing of the convex hull of all samples: the pupil's edge."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.column_stack([x, y])
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return None
    depth = -(pts @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1)
    return depth <= 0.75 * spacing


def edge_circle(x, y, spacing):
    """Circle (cx, cy, ρ), mm, fitted to the edge of the sampled region.

    Geometric fit ``min Σ (|p − c| − ρ)²`` over the edge samples (nlopt L-BFGS, analytic
    gradient), started from the algebraic (Kåsa) fit.

    Returns None when the samples have no 2-D extent or fewer than 5 edge samples.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 5:
        return None
    if spacing is None:
        spacing = nearest_spacing_mm(x, y)
        if spacing is None:
            return None
    edge = _edge_points(x, y, spacing)
    if edge is None or edge.sum() < 5:
        return None
    ex, ey = x[edge], y[edge]
    M = np.column_stack([2 * ex, 2 * ey, np.ones_like(ex)])
    a, b, c = np.linalg.lstsq(M, ex * ex + ey * ey, rcond=None)[0]
    start = np.array([a, b, math.sqrt(max(c + a * a + b * b, 1e-12))])

    def f_grad(p):
        dx, dy = ex - p[0], ey - p[1]
        d = np.maximum(np.hypot(dx, dy), 1e-300)
        e = d - p[2]
        g = np.array([-2.0 * np.sum(e * dx / d), -2.0 * np.sum(e * dy / d), -2.0 * np.sum(e)])
        return float(e @ e), g

    p = minimise(f_grad, start, ftol_rel=1e-14, xtol_rel=1e-12)
    return float(p[0]), float(p[1]), float(abs(p[2]))


# ---------------------------------------------------------------------------------------------
# The fit


def _fitted_centre(m, r, where, what):
    """The pupil centre (mm) from where the samples are (:func:`support_centre`), bounded to them.

    Refused when it cannot be determined: samples near a line (spread across it under
    ``SPREAD_MIN`` of the pupil radius: a circle through them can be anywhere along the normal,
    and was found 10⁵ mm away) or a centre outside the samples' bounding box widened by half a
    spacing (the samples then do not surround the pupil they are said to cover).
    """
    spread = sample_spread(m.x_mm / r, m.y_mm / r)
    if m.n_points >= 3 and spread < SPREAD_MIN:
        raise VrrInputError(f"{where}: cannot find the pupil centre: the {m.n_points} {what} lie "
                            f"near a line (spread across it {100 * spread:.2g} % of the pupil "
                            f"radius, under {100 * SPREAD_MIN:.0f} %), which does not say where "
                            "the pupil is; leave out --fit-centre")
    centre = support_centre(m.x_mm, m.y_mm, m.spacing_mm)
    if centre is None:
        raise VrrInputError(f"{where}: cannot find the pupil centre: the samples cover no "
                            "area (too few, or all on a line); leave out --fit-centre")
    margin = 0.5 * (m.spacing_mm or 0.0)
    lo = (m.x_mm.min() - margin, m.y_mm.min() - margin)
    hi = (m.x_mm.max() + margin, m.y_mm.max() + margin)
    if not all(a - 1e-9 <= c <= b + 1e-9 for a, c, b in zip(lo, centre, hi, strict=True)):
        raise VrrInputError(f"{where}: cannot find the pupil centre: the one fitted, "
                            f"({centre[0]:+.3f}, {centre[1]:+.3f}) mm, lies outside the region "
                            f"the {what} cover (x {lo[0]:+.3f} to {hi[0]:+.3f}, y {lo[1]:+.3f} to "
                            f"{hi[1]:+.3f} mm), so they do not locate the pupil; leave out "
                            "--fit-centre")
    return centre


def _warn(found, message):
    found.append(message)
    warnings.warn(message, FitWarning, stacklevel=3)


def fit(measurement: Measurement, *, max_order: int = 6, robust: bool = False,
        fit_centre: bool = False, strict: bool = False, cond_max: float = COND_MAX,
        lenslet_mm: float | None = None) -> FitResult:
    """Fit OSA Zernike coefficients (µm) to a wavefront map or to slopes.

    Parameters
    ----------
    measurement : Measurement
        Heights (µm) or slopes (mrad) at points (mm); its ``pupil_mm`` is the fit's pupil.
    max_order : int
        Highest radial order to fit (≥ 0 for a map, ≥ 1 for slopes; ≤ ``MAX_ORDER``).
    robust : bool
        Huber loss with a MAD scale, re-estimated until it settles (outliers down-weighted).
    fit_centre : bool
        Find the pupil centre offset (dx, dy), mm, from the region the samples cover, jointly
        with the coefficients (see the module docstring: the misfit alone cannot locate it).
        Refused when the samples cannot locate it: near a line (``SPREAD_MIN``), or a centre
        outside their bounding box (widened by half a spacing).
    strict : bool
        Refuse (``VrrInputError``) instead of lowering the order when the data do not support it.
    cond_max : float
        Condition-number threshold of a supported order (default ``COND_MAX`` = 1e3).
    lenslet_mm : float, optional
        Slopes only: treat each slope as the mean over a lenslet square of this side, mm (e.g.
        the header's ``lenslet_pitch_mm``), instead of the slope at the lenslet centre (the file
        convention). Lenslet averaging biases point-slope fits of strong aberrations: 2 µm of
        coma over 6 mm with 0.4 mm lenslets shifts the fitted y-tilt by 0.05 µm.

    Returns
    -------
    FitResult
        Coefficients j = 0 … n_modes(order) − 1 (``order`` ≤ ``max_order``), residual RMS (µm
        for maps, mrad for slopes), condition number, centre, warnings.

    Warns
    -----
    FitWarning
        When the order is lowered or samples outside the pupil are left out (also in
        ``FitResult.warnings``).

    Raises
    ------
    VrrInputError
        Bad order; too few data for even the lowest order; with ``strict``, an unsupported order.
    """
    m = measurement
    where = m.source or "measurement"
    first = _first_mode(m.kind)
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)):
        raise VrrInputError(f"--max-order must be a whole number; got {max_order!r}")
    max_order = int(max_order)
    if not first <= max_order <= MAX_ORDER:
        raise VrrInputError(f"--max-order must be within {first}..{MAX_ORDER} for "
                            f"{'slopes' if first else 'a map'}; got {max_order}")
    if not (math.isfinite(cond_max) and cond_max >= 1):
        raise VrrInputError(f"`cond_max` must be a finite number ≥ 1; got {cond_max}")
    found = []
    r = m.pupil_mm / 2.0
    centre = (0.0, 0.0)
    what = "lenslets" if m.kind == "slopes" else "samples"
    if fit_centre:
        centre = _fitted_centre(m, r, where, what)
    u = (m.x_mm - centre[0]) / r
    v = (m.y_mm - centre[1]) / r
    tol = 0.5 * (m.spacing_mm or 0.0) / r
    inside = np.hypot(u, v) <= 1.0 + tol + 1e-9
    if not inside.any():
        raise VrrInputError(f"{where}: no {what} lie inside the {m.pupil_mm:g} mm pupil about "
                            f"({centre[0]:+.3f}, {centre[1]:+.3f}) mm; check --pupil-mm")
    if not inside.all():
        hint = "" if fit_centre else "; --fit-centre finds a decentred pupil"
        _warn(found, f"{where}: {int((~inside).sum())} of {inside.size} {what} lie outside the "
                     f"{m.pupil_mm:g} mm pupil about ({centre[0]:+.3f}, {centre[1]:+.3f}) mm and "
                     f"are left out (a larger --pupil-mm includes them{hint})")
    if lenslet_mm is not None:
        if m.kind != "slopes":
            raise VrrInputError(f"{where}: lenslet averaging applies to slopes, not a {m.kind}")
        if not (math.isfinite(lenslet_mm) and lenslet_mm > 0):
            raise VrrInputError(f"`lenslet_mm` must be > 0 mm; got {lenslet_mm}")
    A_full = design_matrix(m.kind, u[inside], v[inside], max_order, radius_mm=r,
                           lenslet_mm=lenslet_mm)
    b = _data_vector(m, inside)
    order, cond, reason = supported_order(A_full, m.kind, max_order, cond_max=cond_max,
                                          points=(u[inside], v[inside]))
    lowest = "piston" if first == 0 else "tilt"
    if order < 0:
        raise VrrInputError(f"{where}: too few data to fit even order {first} ({lowest}): "
                            f"{reason}")
    if order < max_order:
        count = n_modes(order)
        message = (f"{where}: the data support Zernike order {order} at most, not {max_order} "
                   f"({reason})")
        if strict:
            raise VrrInputError(f"{message}; use --max-order {order}")
        _warn(found, f"{message}; fitted order {order} ({count} coefficients)")
    k = n_modes(order) - first
    coeffs, scale = _solve(A_full[:, :k], b, robust=robust)
    residual = A_full[:, :k] @ coeffs - b
    c = np.zeros(n_modes(order))
    c[first:] = coeffs
    return FitResult(
        coefficients_um=c, pupil_mm=m.pupil_mm,
        residual_rms=float(np.sqrt(np.mean(residual * residual))),
        residual_unit="um" if m.kind == "map" else "mrad", max_order=order,
        requested_order=max_order, condition_number=cond,
        centre_offset_mm=(float(centre[0]), float(centre[1])), warnings=tuple(found),
        kind=m.kind, n_values=m.n_values, n_used=int(b.size), robust_scale=scale,
        wavelength_nm=m.wavelength_nm, side=m.side, source=m.source, meta=dict(m.meta))


def fit_listing(record, *, max_order: int = 6) -> FitResult:
    """A coefficient listing (e.g. Zemax) "fitted" to ``max_order``: truncation.

    Zernikes are orthonormal over the continuous pupil, so the least-squares fit of a lower order
    to a listed wavefront is the truncated list, its residual RMS (µm) the root sum of squares of
    the dropped terms and its condition number 1.
    """
    if record.pupil_mm is None:
        raise VrrInputError(f"{record.source}: the listing does not give the pupil diameter in mm;"
                            " pass --pupil-mm")
    c = np.asarray(record.coefficients_um, dtype=float)
    order = min(int(max_order), order_of(c.size))
    keep = np.zeros(n_modes(order))
    keep[: min(c.size, keep.size)] = c[: keep.size]
    dropped = c[keep.size:]
    return FitResult(
        coefficients_um=keep, pupil_mm=record.pupil_mm,
        residual_rms=float(np.sqrt(np.sum(dropped * dropped))), residual_unit="um",
        max_order=order, requested_order=int(max_order), condition_number=1.0,
        kind="listing", n_values=int(c.size), n_used=int(c.size),
        wavelength_nm=record.wavelength_nm, side=record.side, source=record.source,
        meta=dict(record.meta))


def mode_labels(count):
    """(j, n, m) for the first ``count`` OSA modes."""
    j = np.arange(count)
    n, m = ansi_j_to_nm(j)
    return list(zip(j.tolist(), np.atleast_1d(n).tolist(), np.atleast_1d(m).tolist(),
                    strict=True))
