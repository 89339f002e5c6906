"""FFT convolution of image crops with blur kernels: real FFTs, linear (never circular), float32.

The convolution is computed with ``scipy.fft.rfft2``/``irfft2`` on a grid just large enough that
the requested outputs suffer no wrap-around (see :func:`padded_shape`), rounded up to a fast length
(``scipy.fft.next_fast_len``). Everything is float32 (complex64 spectra); ``workers`` is passed to
scipy.fft (None: scipy.fft's default, one thread unless inside ``scipy.fft.set_workers``; −1: all
cores). Kernel spectra are kept in a :class:`SpectrumCache` keyed by the kernel's content and the
FFT grid, so one kernel blurs several planes (colour channels, coverage) for one transform.

Kernels are "kernel centred" arrays: odd square, centre at ``(n//2, n//2)``; convolving a unit
impulse at pixel p returns the kernel with its centre on p (``scipy.signal.fftconvolve(...,
mode="same")`` semantics). :func:`crop_kernel` trims a kernel to the smallest centred odd square
that holds a given fraction of its energy and renormalises it.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np
import scipy.fft

from vrr.errors import VrrInputError

#: Border extensions :func:`fft_convolve` knows.
BORDERS = {
    "zero": "the image is zero outside its extent",
    "edge": "the image's edge pixels are replicated outward (np.pad mode='edge')",
}


def _check_kernel(kernel, what: str) -> np.ndarray:
    """The kernel as a float64 array, after checking it is a finite, odd, square 2-D array."""
    k = np.asarray(kernel)
    if k.ndim != 2 or k.shape[0] != k.shape[1] or k.shape[0] % 2 != 1:
        raise VrrInputError(f"{what} must be an odd square 2-D array centred at (n//2, n//2); "
                            f"got shape {k.shape}")
    if not (np.issubdtype(k.dtype, np.floating) or np.issubdtype(k.dtype, np.integer)):
        raise VrrInputError(f"{what} must hold real numbers; got dtype {k.dtype}")
    k = k.astype(np.float64)
    if not np.all(np.isfinite(k)):
        raise VrrInputError(f"{what} must be finite; it holds {int((~np.isfinite(k)).sum())} "
                            f"NaN/inf values")
    return k


def crop_kernel(kernel, *, energy: float = 0.999, what: str = "`kernel`") -> np.ndarray:
    """The smallest centred odd square of ``kernel`` holding ``energy`` of its sum, summing to 1.

    Parameters
    ----------
    kernel : array_like, shape (n, n), n odd
        A non-negative blur kernel centred at (n//2, n//2). Negative values no larger than 10⁻⁶
        of the peak (the round-off an FFT-computed PSF carries) are set to 0 first; larger ones are
        an error, since "energy" is then not defined.
    energy : float
        Fraction of the kernel's sum to keep, in (0, 1]; 1 keeps everything but exact-zero rims.
    what : str
        How error messages name the kernel.

    Returns
    -------
    ndarray of float32, shape (m, m), m ≤ n odd
        The cropped kernel, renormalised to sum 1 (so the energy cut from its tails is given back
        to the whole kernel in proportion, and a uniform image stays uniform). A kernel whose
        centre pixel already holds ``energy`` crops to 1×1 (no blur).
    """
    if not (isinstance(energy, int | float | np.floating) and 0 < energy <= 1):
        raise VrrInputError(f"`crop_energy` must be a fraction in (0, 1]; got {energy!r}")
    k = _check_kernel(kernel, what)
    peak = k.max()
    if peak <= 0 or k.min() < -1e-6 * peak:
        raise VrrInputError(f"{what} must be non-negative with a positive sum (a PSF); its values "
                            f"range from {k.min():.3g} to {peak:.3g}")
    k = np.clip(k, 0.0, None)
    n = k.shape[0]
    r = n // 2
    ring = np.maximum(*np.abs(np.mgrid[-r:r + 1, -r:r + 1]))  # Chebyshev distance from the centre
    cumulative = np.cumsum(np.bincount(ring.ravel(), weights=k.ravel(), minlength=r + 1))
    keep = int(np.searchsorted(cumulative, energy * cumulative[-1] * (1 - 1e-12)))
    keep = min(keep, r)
    cropped = k[r - keep:r + keep + 1, r - keep:r + keep + 1]
    return (cropped / cropped.sum()).astype(np.float32)


def padded_shape(image_shape, radius: int, *, out_start=(0, 0), out_shape=None) -> tuple[int, int]:
    """FFT grid for a linear convolution of an image with a kernel of half-width ``radius``.

    With the image at ``[0, n)`` on an axis and the kernel centred at index 0 of a periodic grid of
    length L, the outputs ``t ∈ [t0, t1)`` (image coordinates) are free of wrap-around when
    ``L ≥ max(n, t1 + radius, n + radius − t0, t1 − t0)``: every input they read then lies either
    in the image or in the zero padding, never on a copy of the image. "Same" output (t0 = 0,
    t1 = n) needs ``n + radius``, the full linear convolution ``n + 2·radius``. The grid also
    holds the kernel itself (``2·radius + 1``): a window cut short on both sides (a small crop
    with a wide kernel, its blur clipped by the frame) could otherwise ask for less. Each length
    is rounded up with ``scipy.fft.next_fast_len(real=True)``.

    Parameters
    ----------
    image_shape : tuple of int
        (..., h, w) of the input; only the last two are used.
    radius : int
        Kernel half-width, pixels (n//2 for an n×n kernel).
    out_start, out_shape : tuple of int
        First output pixel (row, column) in image coordinates, may be negative, and the output's
        (rows, columns); default the image's own extent.
    """
    h, w = (int(v) for v in image_shape[-2:])
    oh, ow = (h, w) if out_shape is None else (int(v) for v in out_shape)
    shape = []
    for n, t0, m in ((h, int(out_start[0]), oh), (w, int(out_start[1]), ow)):
        t1 = t0 + m
        length = max(n, t1 + radius, n + radius - t0, m, 2 * radius + 1)
        shape.append(scipy.fft.next_fast_len(length, real=True))
    return shape[0], shape[1]


def image_spectrum(image, shape, *, at=(0, 0), workers=None) -> np.ndarray:
    """``rfft2`` of a float32 image (or stack, (..., h, w)) zero-padded to ``shape``: complex64.

    The image's first pixel lies at grid index ``at`` (row, column), zeros around it, so that a
    window of the result that starts up to ``at`` pixels before the image (a blur spilling out
    of it) is read from :func:`spectrum_to_image` at ``out_start + at`` without wrapping round
    the grid, as a view of it rather than a copy.
    """
    image = np.asarray(image, dtype=np.float32)
    t0, u0 = (int(v) for v in at)
    if (t0, u0) == (0, 0):
        return scipy.fft.rfft2(image, s=tuple(shape), axes=(-2, -1), workers=workers)
    h, w = image.shape[-2:]
    if t0 < 0 or u0 < 0 or t0 + h > shape[0] or u0 + w > shape[1]:
        raise VrrInputError(f"`at` {tuple(at)} puts the {h}×{w} image outside the FFT grid "
                            f"{tuple(shape)}")
    grid = np.zeros(image.shape[:-2] + (int(shape[0]), int(shape[1])), np.float32)
    grid[..., t0:t0 + h, u0:u0 + w] = image
    return scipy.fft.rfft2(grid, axes=(-2, -1), workers=workers)


def kernel_spectrum(kernel, shape, *, workers=None) -> np.ndarray:
    """``rfft2`` of a kernel placed on a ``shape`` periodic grid with its centre at (0, 0).

    ``kernel`` may be a stack (..., n, n) of kernels of one size: one spectrum each. The kernel
    occupies n of the grid's rows, so only those are transformed along the rows; the columns
    are then transformed with the kernel at the grid's origin, and the centring (a shift of
    −n//2 on both axes) is a phase ramp. That costs about half a full 2-D transform of the grid.
    """
    k = np.asarray(kernel, dtype=np.float32)
    n = k.shape[-1]
    r = n // 2
    if k.ndim < 2 or k.shape[-2] != n:
        raise VrrInputError(f"`kernel` must be square (..., n, n); got shape {k.shape}")
    if n > shape[0] or n > shape[1]:
        raise VrrInputError(f"`kernel` ({n}×{n}) is larger than the FFT grid {shape}")
    rows, cols = int(shape[0]), int(shape[1])
    spec = scipy.fft.rfft(k, n=cols, axis=-1, workers=workers)
    spec *= _phase_ramp(cols, r, cols // 2 + 1)
    spec = scipy.fft.fft(spec, n=rows, axis=-2, workers=workers)
    spec *= _phase_ramp(rows, r, rows)[:, None]
    return spec


def _phase_ramp(length: int, shift: int, count: int) -> np.ndarray:
    """``exp(2πi·f·shift/length)`` for frequency indices f = 0..count−1, complex64: the spectrum
    of a shift by −``shift`` samples on a periodic grid of ``length``."""
    f = np.arange(count, dtype=np.float64)
    return np.exp(2j * np.pi * ((f * shift) % length) / length).astype(np.complex64)


def spectrum_to_image(spectrum, shape, *, out_start=(0, 0), out_shape, workers=None) -> np.ndarray:
    """``irfft2`` of ``spectrum`` on the ``shape`` grid, cut to the window ``out_start, out_shape``.

    Output coordinates are those of the image that was transformed; negative starts (outputs left
    of or above the image) read the grid periodically, which :func:`padded_shape` made safe.
    """
    full = scipy.fft.irfft2(spectrum, s=tuple(shape), axes=(-2, -1), workers=workers)
    for axis, (t0, m) in zip((-2, -1), zip(out_start, out_shape, strict=True), strict=True):
        full = _take_wrapped(full, axis, int(t0), int(m))
    return full.astype(np.float32, copy=False)  # a view of the grid where no wrap is needed


def _take_wrapped(a: np.ndarray, axis: int, start: int, length: int) -> np.ndarray:
    n = a.shape[axis]
    start %= n
    if start + length <= n:
        index = [slice(None)] * a.ndim
        index[axis] = slice(start, start + length)
        return a[tuple(index)]
    return np.take(a, np.arange(start, start + length) % n, axis=axis)


class SpectrumCache:
    """Kernel spectra by (kernel content, FFT grid), least recently used dropped beyond a budget.

    Parameters
    ----------
    max_bytes : int
        Memory the cached spectra may hold, bytes (default 256 MiB).
    """

    def __init__(self, max_bytes: int = 256 * 2**20):
        self.max_bytes = int(max_bytes)
        self.hits = 0
        self.misses = 0
        self._spectra: OrderedDict = OrderedDict()
        self._bytes = 0

    def __len__(self) -> int:
        return len(self._spectra)

    def spectrum(self, kernel, shape, *, workers=None) -> np.ndarray:
        """:func:`kernel_spectrum` of ``kernel`` on ``shape``, from the cache when it is there."""
        k = np.ascontiguousarray(kernel, dtype=np.float32)
        digest = hashlib.blake2b(k.tobytes(), digest_size=16).digest()
        key = (k.shape, digest, tuple(int(v) for v in shape))
        found = self._spectra.get(key)
        if found is not None:
            self.hits += 1
            self._spectra.move_to_end(key)
            return found
        self.misses += 1
        spec = kernel_spectrum(k, shape, workers=workers)
        self._spectra[key] = spec
        self._bytes += spec.nbytes
        while self._bytes > self.max_bytes and len(self._spectra) > 1:
            _, old = self._spectra.popitem(last=False)
            self._bytes -= old.nbytes
        return spec


def fft_convolve(image, kernel, *, border: str = "zero", out_start=(0, 0), out_shape=None,
                 workers=None, cache: SpectrumCache | None = None) -> np.ndarray:
    """Linear convolution of an image crop (or a stack of them) with a centred kernel, by FFT.

    Parameters
    ----------
    image : array_like, shape (..., h, w)
        Real, finite values (any unit: the result has the same); leading axes are a batch, each
        2-D plane convolved with the same kernel. Computed in float32.
    kernel : array_like, shape (n, n), n odd
        Centred at (n//2, n//2); used as given (no cropping or normalisation here).
    border : str
        How the image continues beyond its extent: a key of :data:`BORDERS`.
    out_start, out_shape : tuple of int
        The output window in the image's pixel coordinates, (row, column); the start may be
        negative and the window may reach past the image (with ``border="zero"`` that is the blur
        spilling out of the crop). Default: the image's own extent ("same" mode).
    workers : int or None
        Threads for scipy.fft.
    cache : SpectrumCache or None
        Where to find and keep the kernel's spectrum.

    Returns
    -------
    ndarray of float32, shape (..., *out_shape)
        No wrap-around: equal to ``scipy.signal.fftconvolve(padded, kernel, mode="same")`` of the
        image padded per ``border``, cropped to the window. A 1×1 kernel is a scaling, no FFT.
    """
    if border not in BORDERS:
        raise VrrInputError(f"`border` must be one of {', '.join(map(repr, BORDERS))}; "
                            f"got {border!r}")
    img = np.asarray(image)
    if img.ndim < 2 or np.iscomplexobj(img) or not (
            np.issubdtype(img.dtype, np.floating) or np.issubdtype(img.dtype, np.integer)):
        raise VrrInputError(f"`image` must be a real array of shape (..., h, w); got shape "
                            f"{img.shape} and dtype {img.dtype}")
    img = img.astype(np.float32, copy=False)
    if not np.all(np.isfinite(img)):
        raise VrrInputError(f"`image` must be finite; it holds {int((~np.isfinite(img)).sum())} "
                            f"NaN/inf values")
    k = _check_kernel(kernel, "`kernel`").astype(np.float32)
    r = k.shape[0] // 2
    h, w = img.shape[-2:]
    oh, ow = (h, w) if out_shape is None else (int(out_shape[0]), int(out_shape[1]))
    t0, u0 = int(out_start[0]), int(out_start[1])
    if oh < 0 or ow < 0:
        raise VrrInputError(f"`out_shape` must not be negative; got {out_shape}")

    if border == "edge":
        before = (r + max(0, -t0), r + max(0, -u0))
        after = (r + max(0, t0 + oh - h), r + max(0, u0 + ow - w))
        pad = [(0, 0)] * (img.ndim - 2) + list(zip(before, after, strict=True))
        img = np.pad(img, pad, mode="edge")
        t0, u0 = t0 + before[0], u0 + before[1]
    if r == 0:
        return window(img, (t0, u0), (oh, ow)) * k[0, 0]
    shape = padded_shape(img.shape, r, out_start=(t0, u0), out_shape=(oh, ow))
    spec = image_spectrum(img, shape, workers=workers)
    kspec = (cache.spectrum(k, shape, workers=workers) if cache is not None
             else kernel_spectrum(k, shape, workers=workers))
    spec *= kspec
    return spectrum_to_image(spec, shape, out_start=(t0, u0), out_shape=(oh, ow), workers=workers)


def window(image, start, shape) -> np.ndarray:
    """Rows and columns ``[start, start + shape)`` of an image (..., h, w), zero outside it.

    The window may reach past the image on any side; returns a float32 copy.
    """
    img = np.asarray(image)
    (t0, u0), (oh, ow) = (int(v) for v in start), (int(v) for v in shape)
    h, w = img.shape[-2:]
    out = np.zeros(img.shape[:-2] + (oh, ow), dtype=np.float32)
    r0, r1 = max(t0, 0), min(t0 + oh, h)
    c0, c1 = max(u0, 0), min(u0 + ow, w)
    if r1 > r0 and c1 > c0:
        out[..., r0 - t0:r1 - t0, c0 - u0:c1 - u0] = img[..., r0:r1, c0:c1]
    return out
