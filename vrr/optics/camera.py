"""Optics behind one interface: a thin-lens camera beside a measured eye, for every method.

Every method of :mod:`vrr.methods` takes a scene and an :class:`Optics` and asks it only for

- ``defocus_map(depth_m)``: each pixel's defocus ΔD (D), positive beyond the focus;
- ``blur_diameter_rad(defocus_d)``: the circle of confusion's angular diameter (rad); for an eye,
  of ΔD plus the eye's own defocus (its refraction, which its kernels and rays contain too);
- ``kernel(defocus_d, *, pixel_pitch_rad, channel=None)``: the blur kernel of one defocus at the
  scene's pixel pitch, odd square, centred at (n//2, n//2), non-negative, summing to 1,
  pixel-integrated (each pixel holds the IDF's energy over its area: PSF ⊛ pixel box at integer
  offsets, docs/conventions.md), in the patient's view;
- ``rays(n, *, channels)``: n lens points with the displacement each gives a pixel of defocus ΔD
  (the thin-lens parallax, plus an eye's own aberrations), for the ray methods (Shinya).

Thin lens (:class:`ThinLens`)
    Aperture diameter ``a`` (mm), focused at ``z_f`` (m). A point at depth z has the defocus
    ``ΔD = 1/z_f − 1/z`` (D; the eye's sign convention: positive = farther than the focus) and a
    circle of confusion ``a·|1/z_f − 1/z|`` radians across (Barsky et al.'s companion paper,
    eq. (5), in angle: the image-side diameter over the image distance). A ray through the lens
    point u (mm) meets the object plane displaced by ``ΔD·u`` mrad, the parallax
    :func:`vrr.methods.reference.thin_lens` traces. No chromatic aberration. The intensity
    distribution function (IDF) across the circle is one of :data:`IDFS`:

    - ``'disc'``: uniform (Chen's argument for lenses far from the diffraction limit), rasterised
      with exact sub-pixel area coverage (the disc's area over each pixel, in closed form);
    - ``'gaussian'``: σ = d/4 for a circle d across, the σ whose second moment equals the disc's
      (a uniform disc of radius R has ``E[x²] = R²/4`` per axis), integrated over each pixel
      (differences of the normal CDF, separable); d = 0 gives the 1×1 identity;
    - ``'airy'``: the diffraction-limited PSF of an aberration-free circular pupil of that aperture
      with that defocus at :data:`AIRY_WAVELENGTH_NM`, from
      :func:`vrr.optics.psf.psf_from_coefficients` (its sampling rules and memory budget apply; the
      window holds the diffraction tail to ``TAIL_MARGIN`` λ/D; renderers crop it to their stated
      energy anyway).

Eye
    :class:`vrr.optics.eye_optics.EyeOptics`: a measured eye behind the same interface.

References
----------
- Barsky, B. A., Horn, D. R., Klein, S. A., Pang, J. A., Yu, M. (2003). Camera models and optical
  systems used in computer graphics: part I, object-based techniques (eq. 5) and part II,
  image-based techniques (§2, the IDF). ICCSA 2003, LNCS 2669.
- Potmesil, M., Chakravarty, I. (1981). A lens and aperture camera model for synthetic image
  generation. SIGGRAPH '81, 297–305.
- Chen, Y. C. (1987). Lens effect on synthetic image generation based on light particle theory.
  The Visual Computer 3, 125–136.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
from scipy.special import ndtr

from vrr.checks import finite, number
from vrr.errors import VrrInputError
from vrr.optics.focus import defocus_map
from vrr.optics.psf import (
    ARCMIN,
    TAIL_MARGIN,
    TruncationWarning,
    psf_from_coefficients,
    required_size,
)
from vrr.optics.pupil import Rays, lens_rays

#: Intensity distribution functions across a thin lens's circle of confusion.
IDFS = {
    "disc": "uniform disc (Chen), exact sub-pixel area coverage",
    "gaussian": "Gaussian, σ = d/4 (the disc's second moment), integrated over each pixel",
    "airy": "diffraction-limited PSF of the aberration-free aperture at 550 nm (vrr.optics.psf)",
}

#: Wavelength of the thin lens's diffraction-limited IDF, nm.
AIRY_WAVELENGTH_NM = 550.0

#: The most the circle of confusion may grow between two defocus bins of the per-pixel methods
#: (Potmesil, Rokita) with a thin lens, pixels of diameter; the bins are never wider than
#: :data:`MAX_BIN_STEP_D`.
BIN_DIAMETER_PX = 0.5

#: Widest defocus bin, D: 1/8 D, about the smallest change a human notices (Barsky et al. §4).
MAX_BIN_STEP_D = 0.125


class Optics(ABC):
    """What every rendering method asks of an optical system (module notes)."""

    @property
    @abstractmethod
    def focus_d(self) -> float:
        """Vergence in focus, D: ``1/z_f`` of a thin lens, the accommodation A of an eye."""

    @property
    @abstractmethod
    def aperture_mm(self) -> float:
        """Aperture (pupil) diameter, mm."""

    def defocus_map(self, depth_m) -> np.ndarray:
        """Per-pixel defocus ``ΔD = focus_d − 1/z``, D, float64, the shape of ``depth_m``.

        Domain: depths in metres, > 0, ``+inf`` allowed (1/z = 0), any shape; NaN, 0 or negative
        raise :class:`~vrr.errors.VrrInputError`. Range: ΔD ≤ ``focus_d``, positive beyond focus.
        """
        return defocus_map(depth_m, self.focus_d)

    def blur_diameter_rad(self, defocus_d) -> np.ndarray:
        """Angular diameter of the circle of confusion, ``aperture·|ΔD|``, radians (float64).

        Domain: ΔD in diopters, any shape; NaN gives NaN, ±inf gives inf. An eye
        (:meth:`vrr.optics.eye_optics.EyeOptics.blur_diameter_rad`) adds its own defocus, its
        refraction, to ΔD: ``pupil·|ΔD − best_focus|``, so that every per-pixel method sees the
        defocus its kernels and rays contain (higher-order aberrations not counted).
        """
        return self.aperture_mm * 1e-3 * np.abs(np.asarray(defocus_d, dtype=np.float64))

    def blur_diameter_px(self, defocus_d, *, pixel_pitch_rad) -> np.ndarray:
        """:meth:`blur_diameter_rad` in pixels of ``pixel_pitch_rad`` radians."""
        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")
        return self.blur_diameter_rad(defocus_d) / pitch

    @abstractmethod
    def kernel(self, defocus_d, *, pixel_pitch_rad, channel=None) -> np.ndarray:
        """Blur kernel of defocus ``defocus_d`` (D) at ``pixel_pitch_rad`` (rad per pixel).

        ``channel``: 0..C−1, or None for the one kernel that serves every channel
        (:meth:`shared_kernel`). Returns float32, odd square, centred, non-negative, sum 1.
        """

    @abstractmethod
    def shared_kernel(self, channels: int) -> bool:
        """Whether one kernel per defocus serves all ``channels`` channels (no chromatic blur)."""

    @abstractmethod
    def rays(self, n: int, *, channels: int, seed: int = 0) -> Rays:
        """n lens samples (:func:`vrr.optics.pupil.pupil_samples`) for C channels."""

    @abstractmethod
    def describe(self) -> str:
        """One line for ``--explain``."""

    def default_step_d(self, pixel_pitch_rad) -> float:
        """Defocus bin width of the per-pixel methods, D (:data:`MAX_BIN_STEP_D` here)."""
        return MAX_BIN_STEP_D

    def kernel_for(self, pixel_pitch_rad, *, channels: int = 3) -> Callable:
        """``kernel_for(slice_defocus_d, channel)`` for :func:`vrr.engine.composite.render_slices`.

        ``channels``: the scene's channel count (1 or 3), which decides the shared kernel.
        """
        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")

        def kernel_for(defocus_d, channel):
            return self.kernel(defocus_d, pixel_pitch_rad=pitch, channel=channel)

        return kernel_for


# --------------------------------------------------------------------------------------------
# Thin lens


def disc_kernel(diameter_px) -> np.ndarray:
    """A uniform disc ``diameter_px`` pixels across, integrated exactly over each pixel.

    Each entry is the disc's area over the pixel square centred on that integer offset, from the
    closed-form area of a disc over a rectangle, divided by the disc's area πR². Returns float64,
    (n, n) with n = 2·ceil(R + 1/2) + 1 (a diameter of 0 gives [[1.0]]), summing to 1.
    """
    d = number(diameter_px, "diameter_px", "pixels", positive=False)
    r = d / 2.0
    if r == 0.0:
        return np.ones((1, 1))
    half = int(math.ceil(r + 0.5))
    edges = np.arange(-half - 0.5, half + 1.0)  # pixel i covers [i − ½, i + ½]
    g = _quadrant_area(edges[None, :], edges[:, None], r)
    area = g[1:, 1:] - g[:-1, 1:] - g[1:, :-1] + g[:-1, :-1]
    area = np.clip(area, 0.0, None)
    return area / area.sum()


def _quadrant_area(x, y, r):
    """Signed area of the disc of radius r (centred at 0) over the rectangle [0, x] × [0, y]."""
    ax, ay = np.minimum(np.abs(x), r), np.minimum(np.abs(y), r)
    ax, ay = np.broadcast_arrays(ax, ay)
    # For |X| below x_star the disc's height √(r² − X²) exceeds ay: the rectangle is full there.
    x_star = np.sqrt(np.maximum(r * r - ay * ay, 0.0))
    a = np.minimum(ax, x_star)

    def chord_integral(t):  # ∫₀ᵗ √(r² − X²) dX
        return 0.5 * (t * np.sqrt(np.maximum(r * r - t * t, 0.0))
                      + r * r * np.arcsin(np.clip(t / r, -1.0, 1.0)))

    area = ay * a + chord_integral(ax) - chord_integral(a)
    return np.sign(x) * np.sign(y) * area


def gaussian_kernel(sigma_px) -> np.ndarray:
    """A Gaussian of standard deviation ``sigma_px`` pixels, integrated over each pixel.

    Separable: per axis ``Φ((i + ½)/σ) − Φ((i − ½)/σ)`` (Φ the normal CDF) over ``|i| ≤
    ceil(4σ)``; returns float64 (n, n), renormalised to sum 1 (the cut tails hold < 10⁻⁴);
    σ = 0 gives [[1.0]].
    """
    s = number(sigma_px, "sigma_px", "pixels", positive=False)
    if s == 0.0:
        return np.ones((1, 1))
    half = int(math.ceil(4.0 * s))
    edges = np.arange(-half - 0.5, half + 1.0) / s
    line = np.diff(ndtr(edges))
    k = np.outer(line, line)
    return k / k.sum()


class ThinLens(Optics):
    """A thin-lens camera: aperture ``aperture_mm`` (mm), focused at ``focus_m`` (m), an IDF.

    Parameters
    ----------
    aperture_mm : float
        Aperture diameter, mm, > 0.
    focus_m : float
        Focused distance, m, > 0 (``inf`` allowed: focused at infinity). No accommodation.
    idf : str
        Intensity distribution across the circle of confusion, a key of :data:`IDFS` (default
        'disc').

    The kernels are cached per (defocus, pixel pitch). No chromatic aberration: one kernel
    serves every channel.
    """

    def __init__(self, aperture_mm, focus_m, *, idf: str = "disc"):
        self._aperture = number(aperture_mm, "aperture_mm", "mm")
        self.focus_m = number(focus_m, "focus_m", "metres", allow_inf=True)
        if idf not in IDFS:
            raise VrrInputError(f"`idf` must be one of {', '.join(repr(k) for k in IDFS)}; "
                                f"got {idf!r}")
        self.idf = idf
        self._focus_d = 0.0 if math.isinf(self.focus_m) else 1.0 / self.focus_m
        self._cache: dict[tuple[float, float], np.ndarray] = {}

    def __repr__(self):
        return (f"ThinLens(aperture_mm={self._aperture:g}, focus_m={self.focus_m:g}, "
                f"idf={self.idf!r})")

    @property
    def focus_d(self) -> float:
        return self._focus_d

    @property
    def aperture_mm(self) -> float:
        return self._aperture

    def shared_kernel(self, channels: int) -> bool:
        return True

    def describe(self) -> str:
        return (f"optics: thin lens, aperture {self._aperture:g} mm, focused at {self.focus_m:g} "
                f"m ({self._focus_d:.4g} D), IDF {self.idf}: {IDFS[self.idf]}; no chromatic "
                f"aberration")

    def default_step_d(self, pixel_pitch_rad) -> float:
        """Bins over which the circle grows by :data:`BIN_DIAMETER_PX`, at most 1/8 D wide."""
        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")
        px_per_d = self._aperture * 1e-3 / pitch
        return min(MAX_BIN_STEP_D, BIN_DIAMETER_PX / px_per_d)

    def kernel(self, defocus_d, *, pixel_pitch_rad, channel=None) -> np.ndarray:
        """The IDF over the circle of confusion of ``defocus_d`` (D), float32, sum 1.

        ``pixel_pitch_rad``: radians per pixel. ``channel`` is accepted for the interface and
        changes nothing (no chromatic aberration).
        """
        d = finite(defocus_d, "defocus_d", "diopters")
        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")
        if channel is not None and not (isinstance(channel, int | np.integer) and channel >= 0):
            raise VrrInputError(f"`channel` must be a channel index ≥ 0 or None; got {channel!r}")
        key = (round(d, 12), pitch)
        found = self._cache.get(key)
        if found is not None:
            return found
        diameter = float(self.blur_diameter_rad(d)) / pitch
        if self.idf == "disc":
            k = disc_kernel(diameter)
        elif self.idf == "gaussian":
            k = gaussian_kernel(diameter / 4.0)
        else:
            k = self._airy(d, pitch)
        k = (k / k.sum()).astype(np.float32)
        k.setflags(write=False)
        self._cache[key] = k
        return k

    def _airy(self, d, pitch):
        arcmin = pitch / ARCMIN
        c = np.zeros(5)
        size = required_size(c, pupil_mm=self._aperture, wavelength_nm=AIRY_WAVELENGTH_NM,
                             pixel_arcmin=arcmin, defocus_d=d, margin=TAIL_MARGIN)
        with warnings.catch_warnings():
            # renderers crop kernels to a stated energy anyway (crop_energy)
            warnings.simplefilter("ignore", TruncationWarning)
            return psf_from_coefficients(c, pupil_mm=self._aperture,
                                         wavelength_nm=AIRY_WAVELENGTH_NM, pixel_arcmin=arcmin,
                                         size=size, defocus_d=d, view="patient",
                                         aliasing="kernel")

    def rays(self, n: int, *, channels: int, seed: int = 0) -> Rays:
        return lens_rays(n, aperture_mm=self._aperture, channels=channels, seed=seed)


__all__ = ["Optics", "ThinLens", "IDFS", "AIRY_WAVELENGTH_NM",
           "BIN_DIAMETER_PX", "MAX_BIN_STEP_D", "disc_kernel", "gaussian_kernel"]
