"""Compiled reads of an image at arbitrary points (numba): the loops of
:func:`vrr.lightfield.resample.sample`, bilinear or Keys's cubic convolution, edges replicated.

One pass over the points, every tap read where it lies (NumPy's version made a gather and a
multiply-add pass per tap over whole arrays). The weights and the clamping are those of
``sample``, in float32; a coordinate that is not a number reads the frame's first pixel rather
than an arbitrary address. Imported only where a read runs (``import numba`` costs about 0.5 s).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# No fastmath: the clamps must see NaN as it is (fastmath may assume it away).
_JIT = dict(cache=True, nogil=True, boundscheck=False)


@numba.njit(**_JIT)
def clamp(x, lo, hi):
    """``x`` within [lo, hi]; NaN gives ``lo``."""
    if not x >= lo:
        return lo
    return hi if x > hi else x


@numba.njit(**_JIT)
def keys_taps(x, n):
    """Keys's cubic convolution (a = −1/2) at ``x`` px along an axis of ``n`` pixels, edge
    pixels replicated: the first tap's index (of four, to be clamped to the axis) and the four
    weights, as :func:`vrr.lightfield.resample.sample` takes them (``x`` clamped to [−1, n])."""
    x = clamp(x, np.float32(-1.0), np.float32(n))
    x0 = math.floor(x)
    t = x - np.float32(x0)
    t2 = t * t
    t3 = t2 * t
    half = np.float32(0.5)
    return (int(x0) - 1, -half * t3 + t2 - half * t,
            np.float32(1.5) * t3 - np.float32(2.5) * t2 + np.float32(1.0),
            np.float32(-1.5) * t3 + np.float32(2.0) * t2 + half * t, half * t3 - half * t2)


@numba.njit(**_JIT)
def bilinear_taps(x, n):
    """Linear interpolation at ``x`` px along an axis of ``n`` pixels, edge pixels replicated:
    the two taps' indices and the second one's weight (``x`` clamped to [0, n − 1])."""
    x = clamp(x, np.float32(0.0), np.float32(n - 1))
    i0 = min(int(math.floor(x)), max(n - 2, 0))
    return i0, min(i0 + 1, n - 1), x - np.float32(i0)


@numba.njit(**_JIT)
def _bilinear_points(image, u, v, out):
    h, w, channels = image.shape
    one = np.float32(1.0)
    for p in range(u.shape[0]):
        j0, j1, fu = bilinear_taps(u[p], w)
        i0, i1, fv = bilinear_taps(v[p], h)
        for ch in range(channels):
            top = image[i0, j0, ch] * (one - fu) + image[i0, j1, ch] * fu
            bottom = image[i1, j0, ch] * (one - fu) + image[i1, j1, ch] * fu
            out[p, ch] = top * (one - fv) + bottom * fv


@numba.njit(**_JIT)
def _cubic_points(image, u, v, out):
    h, w, channels = image.shape
    wu = np.empty(4, np.float32)
    wv = np.empty(4, np.float32)
    cols = np.empty(4, np.int64)
    rows = np.empty(4, np.int64)
    for p in range(u.shape[0]):
        c0, wu[0], wu[1], wu[2], wu[3] = keys_taps(u[p], w)
        r0, wv[0], wv[1], wv[2], wv[3] = keys_taps(v[p], h)
        for a in range(4):
            cols[a] = min(max(c0 + a, 0), w - 1)
            rows[a] = min(max(r0 + a, 0), h - 1)
        for ch in range(channels):
            acc = np.float32(0.0)
            for b in range(4):
                line = np.float32(0.0)
                for a in range(4):
                    line += wu[a] * image[rows[b], cols[a], ch]
                acc += wv[b] * line
            out[p, ch] = acc


def read_points(image, columns, rows, *, cubic: bool) -> np.ndarray:
    """``image`` (H, W, C) float32 at the points (``columns``, ``rows``: arrays of one shape S,
    px): an array S + (C,) float32 (the loops of :func:`vrr.lightfield.resample.sample`)."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    u = np.ascontiguousarray(columns, dtype=np.float32)
    v = np.ascontiguousarray(rows, dtype=np.float32)
    shape = u.shape
    out = np.empty((u.size, img.shape[2]), np.float32)
    (_cubic_points if cubic else _bilinear_points)(img, u.reshape(-1), v.reshape(-1), out)
    return out.reshape(shape + (img.shape[2],))


__all__ = ["read_points", "keys_taps", "bilinear_taps", "clamp"]
