"""Colour glue over colour-science: sRGB channel sensitivities over wavelength, display encodings.

All blurring in vrr happens in linear light. Display-encoded images (sRGB) are decoded on input and
re-encoded on output here, with colour-science's transfer functions.

References
----------
- CIE 1931 2° standard observer colour-matching functions (colour-science ``MSDS_CMFS``).
- IEC 61966-2-1:1999 (sRGB): primaries, D65 white, transfer function.
"""

from __future__ import annotations

import numpy as np

from ._colour import colour
from .errors import VrrInputError

#: Wavelengths (nm) over which per-channel PSFs are weighted: 400–700 nm in 10 nm steps.
CHANNEL_WAVELENGTHS_NM = np.arange(400.0, 701.0, 10.0)

ENCODINGS = ("linear", "srgb")


def _cie1931(wavelengths_nm):
    """(wavelengths, x̄ȳz̄ of shape (3, n)) from the CIE 1931 2° observer, checked for domain."""
    wl = np.asarray(wavelengths_nm, dtype=float).ravel()
    if wl.size == 0 or not np.all(np.isfinite(wl)) or wl.min() < 360 or wl.max() > 830:
        raise VrrInputError(f"`wavelengths_nm` must be finite values within 360–830 nm; got {wl}")
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    return wl, np.stack([np.interp(wl, cmfs.wavelengths, cmfs.values[:, i]) for i in range(3)])


def srgb_channel_weights(wavelengths_nm=CHANNEL_WAVELENGTHS_NM) -> np.ndarray:
    """Weights of each wavelength in each linear-sRGB channel.

    The CIE 1931 2° colour-matching functions are taken to linear sRGB with the XYZ→sRGB matrix,
    negative lobes are clipped to zero and each channel is normalised to sum 1, so a PSF bank
    weighted with them keeps unit energy per channel (a white world stays white).

    Parameters
    ----------
    wavelengths_nm : array_like, shape (n,)
        Wavelengths, nm, within 360–830 nm (the CMFs' domain).

    Returns
    -------
    ndarray, shape (3, n)
        Rows R, G, B; each row sums to 1. Dimensionless.
    """
    wl, xyz = _cie1931(wavelengths_nm)
    rgb = colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB @ xyz
    rgb = np.clip(rgb, 0.0, None)
    sums = rgb.sum(axis=1, keepdims=True)
    if np.any(sums <= 0):
        raise VrrInputError(
            f"`wavelengths_nm` {wl} leave an sRGB channel with no sensitivity; widen the range")
    return rgb / sums


def luminance_weights(wavelengths_nm=CHANNEL_WAVELENGTHS_NM) -> np.ndarray:
    """Weights of each wavelength in luminance: the CIE 1931 ȳ (= V(λ)) function, summing to 1.

    Used for monochrome scenes, whose one channel is taken as luminance.

    Parameters
    ----------
    wavelengths_nm : array_like, shape (n,)
        Wavelengths, nm, within 360–830 nm.

    Returns
    -------
    ndarray, shape (1, n)
    """
    _, xyz = _cie1931(wavelengths_nm)
    return (xyz[1] / xyz[1].sum())[None, :]


def decode(image, encoding: str) -> np.ndarray:
    """Display-encoded values → linear light (float32). ``encoding`` is 'linear' or 'srgb'."""
    image = np.asarray(image, dtype=np.float32)
    if encoding == "linear":
        return image
    if encoding == "srgb":
        return np.asarray(colour.cctf_decoding(image, function="sRGB"), dtype=np.float32)
    raise VrrInputError(f"`encoding` must be one of {', '.join(ENCODINGS)}; got {encoding!r}")


def encode(image, encoding: str) -> np.ndarray:
    """Linear light → display-encoded values (float32), the inverse of :func:`decode`."""
    image = np.asarray(image, dtype=np.float32)
    if encoding == "linear":
        return image
    if encoding == "srgb":
        return np.asarray(colour.cctf_encoding(image, function="sRGB"), dtype=np.float32)
    raise VrrInputError(f"`encoding` must be one of {', '.join(ENCODINGS)}; got {encoding!r}")
