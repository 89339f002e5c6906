"""The pupil sampler and the eye's ray bundle: points over the pupil and where each ray lands.

One sampler (a sunflower spiral, equal-area points) and one ray builder serve every ray method:
the ground-truth accumulation (:mod:`vrr.methods.reference`) and Shinya's ray distribution buffer
(:mod:`vrr.methods.shinya`), through :meth:`vrr.optics.camera.Optics.rays`. A ray through pupil
point (x, y) (mm, the pupil axes of docs/conventions.md) lands displaced by the wavefront slope
∇W (µm/mm = mrad): the eye's own aberration plus, per channel, its chromatic defocus −R(λ) and
the depth's defocus ΔD, which the renderer adds (ΔD·(x, y) mrad: the thin-lens parallax).

References
----------
- Vogel, H. (1979). A better way to construct the sunflower head. Math. Biosci. 44, 179–189.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vrr.checks import count
from vrr.optics.chromatic import lca_defocus_d
from vrr.optics.stiles_crawford import sce_mean, sce_rho
from vrr.wavefront.zernike import wavefront

_GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0
_SILVER = math.sqrt(2.0) - 1.0


@dataclass(frozen=True, eq=False)
class Rays:
    """Lens (pupil) samples for the ray methods: n rays, C channels.

    A pixel of defocus ΔD seen through ray m of channel c lands displaced by
    ``(gx[m] + (ΔD + defocus_d[m, c])·ux[m], gy[m] + (ΔD + defocus_d[m, c])·uy[m])`` mrad, in the
    patient view (+x towards column 0, +y towards row 0).

    Attributes
    ----------
    ux, uy : ndarray, float64, shape (n,)
        Lens (pupil) point, mm.
    gx, gy : ndarray, float64, shape (n,)
        Displacement independent of depth (an eye's wavefront slope), mrad; 0 for a thin lens.
    defocus_d : ndarray, float64, shape (n, C)
        Defocus each channel's ray adds to the depth's (chromatic), D.
    weight : ndarray, float64, shape (n, C)
        Weight of each ray in each channel (Stiles–Crawford), mean 1 per channel.
    """

    ux: np.ndarray
    uy: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    defocus_d: np.ndarray
    weight: np.ndarray


def pupil_samples(n, *, seed=0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic, well-spread points over the unit disc, and a third coordinate.

    A Fibonacci (sunflower) spiral, ``r = √((i + ½)/n)``, ``θ = i·golden angle``: n points of equal
    area. ``seed`` > 0 rotates the spiral and shifts its radial strata by a random offset
    (randomised quasi–Monte Carlo: independent replicas for error estimates).

    Parameters
    ----------
    n : int
        Number of points, ≥ 1.
    seed : int
        0: the plain spiral; other values: a replica (``numpy.random.default_rng(seed)``).

    Returns
    -------
    x, y : ndarray, float64, shape (n,)
        Normalised pupil coordinates (multiply by the pupil radius for mm), inside the unit disc.
    xi : ndarray, float64, shape (n,)
        A low-discrepancy coordinate in [0, 1) (a Kronecker sequence) for a further dimension
        (wavelength).
    """
    n = count(n, "n")
    i = np.arange(n, dtype=np.float64)
    if seed == 0:
        shifts = (0.5, 0.0, 0.5)
    else:
        shifts = tuple(np.random.default_rng(seed).random(3))
    r = np.sqrt((i + shifts[0]) / n)
    theta = 2.0 * np.pi * np.mod(i / (_GOLDEN * _GOLDEN) + shifts[1], 1.0)
    xi = np.mod(i * _SILVER + shifts[2], 1.0)
    return r * np.cos(theta), r * np.sin(theta), xi


def lens_rays(n, *, aperture_mm, channels, seed=0) -> Rays:
    """n rays through an aberration-free lens of ``aperture_mm`` (mm): parallax only."""
    x, y, _ = pupil_samples(n, seed=seed)
    r = aperture_mm / 2.0
    zeros = np.zeros(x.size)
    return Rays(x * r, y * r, zeros, zeros, np.zeros((x.size, channels)),
                np.ones((x.size, channels)))


def eye_rays(coefficients_um, *, pupil_mm, data_wavelength_nm, wavelengths_nm, weights, n,
             n_wavelengths=1, seed=0, lca=True, sce=False) -> Rays:
    """Rays of an eye: n pupil points × ``n_wavelengths`` wavelength strata, each channel.

    Parameters
    ----------
    coefficients_um : array_like
        OSA coefficients over the pupil (µm), tilt as the caller wants it, no chromatic defocus.
    pupil_mm : float
        Pupil diameter, mm.
    data_wavelength_nm : float
        The wavelength the coefficients refer to, nm (chromatic defocus is re it).
    wavelengths_nm : array_like, shape (n_w,)
        The spectral grid, nm.
    weights : array_like, shape (C, n_w)
        Each channel's spectral weights; a ray's wavelength is drawn from them by the
        low-discrepancy coordinate ξ of :func:`pupil_samples`, in ``n_wavelengths`` strata
        ``u = (j + ξ)/k`` (k = 1: pupil and wavelength sampled jointly).
    n, n_wavelengths, seed : int
        Pupil points (≥ 1), wavelengths per point (≥ 1), the sampler's replica.
    lca, sce : bool
        Chromatic defocus of each ray's wavelength; Stiles–Crawford weights ``10^(−ρ(λ)r²)``
        over their mean on the pupil (each wavelength keeps unit energy).

    Returns
    -------
    Rays
        ``n·n_wavelengths`` rays (ray s = i·k + j: pupil point i, stratum j).
    """
    k = count(n_wavelengths, "n_wavelengths")
    x, y, xi = pupil_samples(n, seed=seed)
    radius = pupil_mm / 2.0
    _, dwx, dwy = wavefront(np.asarray(coefficients_um, dtype=float), x, y, derivatives=True)
    wl = np.asarray(wavelengths_nm, dtype=float)
    weights = np.asarray(weights, dtype=float)
    u = (np.arange(k)[None, :] + xi[:, None]).ravel() / k
    cdf = np.cumsum(weights, axis=1)
    cdf = cdf / cdf[:, -1:]
    idx = np.stack([np.minimum(np.searchsorted(cdf[ch], u, side="right"), wl.size - 1)
                    for ch in range(weights.shape[0])], axis=1)
    lam = wl[idx]  # (n·k, C): each ray's wavelength in each channel, nm
    chroma = lca_defocus_d(lam, data_wavelength_nm) if lca else np.zeros_like(lam)
    ux, uy = np.repeat(x, k) * radius, np.repeat(y, k) * radius
    if sce:
        rho = np.asarray(sce_rho(lam))
        weight = 10.0 ** (-rho * (ux * ux + uy * uy)[:, None]) / sce_mean(rho, pupil_mm)
    else:
        weight = np.ones_like(lam)
    return Rays(ux, uy, np.repeat(dwx, k) / radius, np.repeat(dwy, k) / radius,
                np.asarray(chroma, dtype=np.float64), np.asarray(weight, dtype=np.float64))


__all__ = ["Rays", "pupil_samples", "lens_rays", "eye_rays"]
