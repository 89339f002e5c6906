"""Colour glue over colour-science: sRGB channel sensitivities over wavelength, display encodings.

All blurring in vrr happens in linear light. Display-encoded images (sRGB) are decoded on input and
re-encoded on output here, with the IEC 61966-2-1 transfer functions (colour-science's formulas,
written out: importing colour-science takes about a second and imports matplotlib).

References
----------
- CIE 1931 2° standard observer colour-matching functions: ``vrr/data/cie1931_2deg_cmfs.tsv``,
  colour-science's ``MSDS_CMFS`` table (CVRL) with its digits (tests/test_color.py compares).
- IEC 61966-2-1:1999 (sRGB): primaries, D65 white, XYZ → RGB matrix, transfer function.
"""

from __future__ import annotations

import warnings
from functools import cache
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError


@cache
def colour_science():
    """The ``colour`` package, imported on first use (it takes about a second) and without the
    warning it gives when matplotlib is absent: vrr does not plot through it."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Matplotlib.*")
        import colour
    return colour


#: Wavelengths (nm) over which per-channel PSFs are weighted: 400–700 nm in 10 nm steps.
CHANNEL_WAVELENGTHS_NM = np.arange(400.0, 701.0, 10.0)

ENCODINGS = ("linear", "srgb")


#: The CIE 1931 2° colour-matching functions, 360–830 nm in 1 nm steps (provenance in the file).
CMFS_TABLE = Path(__file__).parent / "data" / "cie1931_2deg_cmfs.tsv"

#: XYZ → linear sRGB, IEC 61966-2-1:1999's matrix (the one colour-science uses for "sRGB").
XYZ_TO_SRGB = np.array([[3.2406, -1.5372, -0.4986],
                        [-0.9689, 1.8758, 0.0415],
                        [0.0557, -0.2040, 1.0570]])


@cache
def cie1931_cmfs():
    """(wavelengths (n,) nm, x̄ȳz̄ (n, 3)) of the CIE 1931 2° observer, read once, read-only."""
    table = np.loadtxt(CMFS_TABLE, comments="#", skiprows=6)
    table.setflags(write=False)
    return table[:, 0], table[:, 1:]


def _cie1931(wavelengths_nm):
    """(wavelengths, x̄ȳz̄ of shape (3, n)) from the CIE 1931 2° observer, checked for domain."""
    wl = np.asarray(wavelengths_nm, dtype=float).ravel()
    if wl.size == 0 or not np.all(np.isfinite(wl)) or wl.min() < 360 or wl.max() > 830:
        raise VrrInputError(f"`wavelengths_nm` must be finite values within 360–830 nm; got {wl}")
    grid, values = cie1931_cmfs()
    return wl, np.stack([np.interp(wl, grid, values[:, i]) for i in range(3)])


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
    rgb = XYZ_TO_SRGB @ xyz
    rgb = np.clip(rgb, 0.0, None)
    sums = rgb.sum(axis=1, keepdims=True)
    if np.any(sums <= 0):
        raise VrrInputError(
            f"`wavelengths_nm` {wl} leave an sRGB channel with no sensitivity; widen the range")
    return rgb / sums


def channel_wavelengths(per_channel="spectral", wavelengths_nm=CHANNEL_WAVELENGTHS_NM):
    """Wavelengths and weights that stand for each sRGB channel: the full grid, or m per channel.

    ``'spectral'``: ``wavelengths_nm`` with :func:`srgb_channel_weights`. An integer m ≥ 1: each
    channel's weight over that grid, read as a distribution, is cut into m strata of equal weight
    (a bin is split where a stratum boundary falls inside it) and each stratum is traced at its
    weighted-mean wavelength with weight 1/m (m = 1: the channel's centroid wavelength, e.g.
    602 nm for R). The accuracy study (docs/accuracy.md) measures what this costs.

    Parameters
    ----------
    per_channel : 'spectral' or int
    wavelengths_nm : array_like
        The spectral grid, nm.

    Returns
    -------
    (wavelengths_nm, weights)
        ndarray (n,) in nm and (3, n), each row summing to 1.
    """
    w = srgb_channel_weights(wavelengths_nm)
    wl = np.asarray(wavelengths_nm, dtype=float).ravel()
    if per_channel == "spectral":
        return wl, w
    if not isinstance(per_channel, (int, np.integer)) or isinstance(per_channel, bool) \
            or per_channel < 1:
        raise VrrInputError(f"`wavelengths_per_channel` must be 'spectral' or a whole number "
                            f"≥ 1; got {per_channel!r}")
    m = int(per_channel)
    nodes = []
    for ch in range(w.shape[0]):
        hi = np.cumsum(w[ch])
        lo = hi - w[ch]
        for j in range(m):
            share = np.clip(np.minimum(hi, (j + 1) / m) - np.maximum(lo, j / m), 0.0, None)
            nodes.append(float(np.sum(share * wl) / np.sum(share)))
    weights = np.zeros((w.shape[0], len(nodes)))
    for ch in range(w.shape[0]):
        weights[ch, ch * m:(ch + 1) * m] = 1.0 / m
    return np.array(nodes), weights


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


#: Elements per pass of the transfer functions: their temporaries stay a few MiB at any image size.
TRANSFER_CHUNK = 2**20


def _transfer(image, encoding, curve, in_place):
    """A float32 copy of ``image`` (or, ``in_place``, the float32 C-ordered array itself) with
    ``curve`` applied in place, chunk by chunk."""
    if encoding not in ENCODINGS:
        raise VrrInputError(f"`encoding` must be one of {', '.join(ENCODINGS)}; got {encoding!r}")
    if encoding == "linear":
        return np.asarray(image, dtype=np.float32)
    reuse = (in_place and isinstance(image, np.ndarray) and image.dtype == np.float32
             and image.flags.c_contiguous and image.flags.writeable)
    out = image if reuse else np.array(image, dtype=np.float32, order="C")
    flat = out.reshape(-1)  # a view (C order)
    for s in range(0, flat.size, TRANSFER_CHUNK):
        curve(flat[s:s + TRANSFER_CHUNK])
    return out


def _srgb_decode(v):
    """IEC 61966-2-1 EOTF in place: V/12.92 up to 0.04045, ((V + 0.055)/1.055)^2.4 above."""
    low = v <= np.float32(12.92 * 0.0031308)
    lin = v / np.float32(12.92)
    np.add(v, np.float32(0.055), out=v)
    np.multiply(v, np.float32(1.0 / 1.055), out=v)
    with np.errstate(invalid="ignore"):
        np.power(v, np.float32(2.4), out=v)
    np.copyto(v, lin, where=low)


def _srgb_encode(v):
    """The inverse: 12.92·L up to 0.0031308, 1.055·L^(1/2.4) − 0.055 above."""
    low = v <= np.float32(0.0031308)
    lin = v * np.float32(12.92)
    with np.errstate(invalid="ignore"):
        np.power(v, np.float32(1.0 / 2.4), out=v)
    np.multiply(v, np.float32(1.055), out=v)
    np.subtract(v, np.float32(0.055), out=v)
    np.copyto(v, lin, where=low)


def decode(image, encoding: str, *, in_place: bool = False) -> np.ndarray:
    """Display-encoded values → linear light (float32). ``encoding`` is 'linear' or 'srgb'.

    ``in_place``: a writeable, C-ordered float32 ``image`` is decoded in its own memory (a
    24-megapixel frame then needs no second copy); anything else is copied as without it.
    """
    return _transfer(image, encoding, _srgb_decode, in_place)


def encode(image, encoding: str, *, in_place: bool = False) -> np.ndarray:
    """Linear light → display-encoded values (float32), the inverse of :func:`decode`
    (``in_place`` as there)."""
    return _transfer(image, encoding, _srgb_encode, in_place)
