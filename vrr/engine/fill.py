"""Compiled nearest-pixel fill of a layer's hidden parts (numba): an exact Euclidean feature
transform and the gather of each hidden pixel's source values, in one module.

:mod:`vrr.engine.composite` imports this module only inside the function that fills hidden
parts (``import numba`` costs about half a second), so a render without hidden parts never
loads it. The transform is Felzenszwalb and Huttenlocher's separable one (nearest source along
each column, then the lower envelope of parabolas along each row): it gives every pixel a
source at the least Euclidean distance, as ``scipy.ndimage.distance_transform_edt(...,
return_indices=True)`` does (where several sources are equally near, either may be taken;
tests/test_composite.py checks the distances against scipy's). Positions are pixels.

References
----------
- Felzenszwalb, P. F., Huttenlocher, D. P. (2012). Distance transforms of sampled functions.
  Theory of Computing 8, 415–428.
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=True, boundscheck=False)


@numba.njit(**_JIT)
def _column_sources(blocked, near):
    """``near[i, j]``: the row of the source (``blocked`` False) nearest to (i, j) in column j,
    −1 where column j has none. Row-major sweeps down and up, a row at a time."""
    h, w = blocked.shape
    last = np.full(w, -1, np.int32)
    for i in range(h):
        row = blocked[i]
        out = near[i]
        for j in range(w):
            if not row[j]:
                last[j] = i
            out[j] = last[j]
    last[:] = -1
    for i in range(h - 1, -1, -1):
        row = blocked[i]
        out = near[i]
        for j in range(w):
            if not row[j]:
                last[j] = i
            below = last[j]
            if below >= 0 and (out[j] < 0 or below - i < i - out[j]):
                out[j] = below


@numba.njit(**_JIT)
def feature_transform(blocked):
    """Nearest source of every pixel, exact in Euclidean distance.

    Parameters
    ----------
    blocked : ndarray of bool, shape (h, w)
        True where a pixel may not be a source.

    Returns
    -------
    (rows, cols) : ndarrays of int32, shape (h, w)
        The nearest source's row and column (pixels), −1 in both where there is no source.
    """
    h, w = blocked.shape
    near = np.empty((h, w), np.int32)
    _column_sources(blocked, near)
    rows = np.empty((h, w), np.int32)
    cols = np.empty((h, w), np.int32)
    sites = np.empty(w, np.int64)      # columns on the lower envelope
    bounds = np.empty(w + 1, np.float64)  # where each site's parabola starts
    cost = np.empty(w, np.float64)     # squared vertical distance of each column's source
    for i in range(h):
        line = near[i]
        for u in range(w):
            d = i - line[u]
            cost[u] = d * d if line[u] >= 0 else -1.0
        k = -1
        s = 0.0
        for q in range(w):
            if cost[q] < 0:
                continue
            fq = cost[q] + q * q
            while k >= 0:
                v = sites[k]
                s = (fq - (cost[v] + v * v)) / (2.0 * (q - v))
                if s > bounds[k]:
                    break
                k -= 1
            k += 1
            sites[k] = q
            bounds[k] = -np.inf if k == 0 else s
        out_r = rows[i]
        out_c = cols[i]
        if k < 0:
            out_r[:] = -1
            out_c[:] = -1
            continue
        bounds[k + 1] = np.inf
        m = 0
        for x in range(w):
            while bounds[m + 1] < x:
                m += 1
            v = sites[m]
            out_c[x] = v
            out_r[x] = line[v]
    return rows, cols


@numba.njit(**_JIT)
def gather_premultiplied(planes, wanted, rows, cols, image, image_at, weight, weight_at):
    """Wanted pixels take their source's premultiplied colour and weight, in place.

    ``planes`` (C + 1 or more, h, w): colour planes then the weight; ``wanted`` (bool, h, w):
    the pixels to fill; ``rows``, ``cols`` (h, w): their sources (from
    :func:`feature_transform`), which are pixel (row + ``image_at[0]``, col + ``image_at[1]``)
    of ``image`` (H, W, C: the frame's colours) and (row + ``weight_at[0]``, col +
    ``weight_at[1]``) of ``weight`` (the slice's weight map). A pixel without a source (−1) is
    left as it is.
    """
    channels = image.shape[2]
    h, w = wanted.shape
    i0, j0 = image_at
    u0, v0 = weight_at
    for i in range(h):
        want = wanted[i]
        src_r = rows[i]
        src_c = cols[i]
        for j in range(w):
            if not want[j] or src_r[j] < 0:
                continue
            a, b = src_r[j], src_c[j]
            wt = weight[a + u0, b + v0]
            planes[channels, i, j] = wt
            for c in range(channels):
                planes[c, i, j] = image[a + i0, b + j0, c] * wt


@numba.njit(**_JIT)
def gather_excess(plane, wanted, rows, cols, weight, weight_at, own):
    """The occluding excess ω − α of the wanted pixels t, in place: ``plane[t] = max(ω − own[t],
    0)`` with ω = 1 where ``weight`` at t's source (as for :func:`gather_premultiplied`) is
    positive, 0 where it is not or t has no source; ``own``: the pixels' own weights α."""
    h, w = wanted.shape
    u0, v0 = weight_at
    for i in range(h):
        want = wanted[i]
        src_r = rows[i]
        src_c = cols[i]
        out = plane[i]
        alpha = own[i]
        for j in range(w):
            if not want[j]:
                continue
            a = src_r[j]
            held = 1.0 if a >= 0 and weight[a + u0, src_c[j] + v0] > 0 else 0.0
            out[j] = max(held - alpha[j], 0.0)


__all__ = ["feature_transform", "gather_premultiplied", "gather_excess"]
