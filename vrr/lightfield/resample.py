"""Resampling views: bilinear samples at arbitrary points, and sub-pixel translations.

Images are (H, W, C) float32, linear light; coordinates are pixels, (column, row) with (0, 0) the
centre of the top-left pixel. Outside the frame the edge pixels are replicated (as everywhere in
vrr: docs/conventions.md, section 14), so a uniform image stays uniform under any warp.
"""

from __future__ import annotations

import numpy as np


def sample(image, columns, rows, *, cubic: bool = False) -> np.ndarray:
    """Samples of ``image`` (H, W, C) at ``columns``, ``rows`` (arrays of one shape S, or
    shapes that broadcast to it; pixels): bilinear, or Keys's cubic convolution (a = −1/2:
    exact for quadratics, sharper than linear) with ``cubic``; an array of shape S + (C,),
    float32; edge pixels replicated outside the frame. One compiled pass over the points
    (:mod:`vrr.lightfield.gather`)."""
    from vrr.lightfield.gather import read_points

    img = np.asarray(image, dtype=np.float32)
    u, v = np.broadcast_arrays(np.asarray(columns, np.float32), np.asarray(rows, np.float32))
    if img.ndim == 2:
        return read_points(img[..., None], u, v, cubic=cubic)[..., 0]
    return read_points(img, u, v, cubic=cubic)


def _axis_weights(n: int, shift: float):
    """Indices and weights of a 1-D linear-interpolation translation by ``shift`` px."""
    src = np.arange(n, dtype=np.float64) - shift
    i0 = np.floor(src)
    f = (src - i0).astype(np.float32)
    i0 = i0.astype(np.intp)
    return np.clip(i0, 0, n - 1), np.clip(i0 + 1, 0, n - 1), f


def translate(image, dx: float, dy: float) -> np.ndarray:
    """``image`` (H, W, …) moved by (dx, dy) px, (right, down): out(u, v) = image(u − dx, v − dy),
    linear interpolation along each axis, edge pixels replicated. Exact for whole pixels."""
    img = np.asarray(image, dtype=np.float32)
    out = img
    if dx != 0:
        a, b, f = _axis_weights(img.shape[1], float(dx))
        f = f.reshape((1, -1) + (1,) * (img.ndim - 2))
        out = out[:, a] * (1 - f) + out[:, b] * f if np.any(f) else out[:, a]
    if dy != 0:
        a, b, f = _axis_weights(img.shape[0], float(dy))
        f = f.reshape((-1,) + (1,) * (img.ndim - 1))
        out = out[a] * (1 - f) + out[b] * f if np.any(f) else out[a]
    return np.array(out, dtype=np.float32, copy=out is img)


def box_blur(image, width_px: float, axis: int) -> np.ndarray:
    """A box of ``width_px`` px (fractional widths: the box's ends weighted by their part) along
    ``axis`` of ``image``, centred, edge pixels replicated; width ≤ 1 returns a copy."""
    img = np.asarray(image, dtype=np.float32)
    if width_px <= 1.0:
        return img.copy()
    half = width_px / 2.0
    reach = int(np.ceil(half - 0.5))
    taps = np.ones(2 * reach + 1, np.float32)
    edge = half - (reach - 0.5)  # the outermost taps' share of a pixel, in (0, 1]
    taps[0] = taps[-1] = edge
    taps /= taps.sum()
    from scipy.ndimage import correlate1d  # one pass in C (a take per tap was 10x slower)

    return correlate1d(img, taps, axis=axis, mode="nearest", output=np.float32)


__all__ = ["sample", "translate", "box_blur"]
