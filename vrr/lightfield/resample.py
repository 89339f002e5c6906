"""Resampling views: bilinear samples at arbitrary points, and sub-pixel translations.

Images are (H, W, C) float32, linear light; coordinates are pixels, (column, row) with (0, 0) the
centre of the top-left pixel. Outside the frame the edge pixels are replicated (as everywhere in
vrr: docs/conventions.md, section 14), so a uniform image stays uniform under any warp.
"""

from __future__ import annotations

import numpy as np


def _keys(t):
    """Keys's cubic convolution weights (a = −1/2) of the taps at offsets −1, 0, 1, 2 for a
    fraction ``t`` ∈ [0, 1): exact for quadratics, sharper than linear interpolation."""
    t2, t3 = t * t, t * t * t
    return (-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t,
            0.5 * t3 - 0.5 * t2)


def sample(image, columns, rows, *, cubic: bool = False) -> np.ndarray:
    """Samples of ``image`` (H, W, C) at ``columns``, ``rows`` (arrays of one shape S, pixels):
    bilinear, or Keys's cubic convolution with ``cubic``; an array of shape S + (C,), float32;
    edge pixels replicated outside the frame."""
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    if cubic:
        u = np.clip(np.asarray(columns, dtype=np.float32), -1, w)
        v = np.clip(np.asarray(rows, dtype=np.float32), -1, h)
        u0, v0 = np.floor(u), np.floor(v)
        wu = _keys((u - u0)[..., None])
        wv = _keys((v - v0)[..., None])
        u0, v0 = u0.astype(np.intp), v0.astype(np.intp)
        out = np.zeros(u.shape + img.shape[2:], np.float32)
        for j in range(4):
            vj = np.clip(v0 + j - 1, 0, h - 1)
            line = np.zeros_like(out)
            for i in range(4):
                line += wu[i] * img[vj, np.clip(u0 + i - 1, 0, w - 1)]
            out += wv[j] * line
        return out
    u = np.clip(np.asarray(columns, dtype=np.float32), 0, w - 1)
    v = np.clip(np.asarray(rows, dtype=np.float32), 0, h - 1)
    u0 = np.minimum(np.floor(u).astype(np.intp), max(w - 2, 0))
    v0 = np.minimum(np.floor(v).astype(np.intp), max(h - 2, 0))
    fu = (u - u0)[..., None]
    fv = (v - v0)[..., None]
    u1 = np.minimum(u0 + 1, w - 1)
    v1 = np.minimum(v0 + 1, h - 1)
    top = img[v0, u0] * (1 - fu) + img[v0, u1] * fu
    bottom = img[v1, u0] * (1 - fu) + img[v1, u1] * fu
    return top * (1 - fv) + bottom * fv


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
    n = img.shape[axis]
    out = np.zeros_like(img)
    for k, t in zip(range(-reach, reach + 1), taps, strict=True):
        idx = np.clip(np.arange(n) + k, 0, n - 1)
        out += t * np.take(img, idx, axis=axis)
    return out


__all__ = ["sample", "translate", "box_blur"]
