"""Compiled shift-and-add of light-field views (numba): the inner loop of ``Refocuser``.

Each view is shifted by a whole number of pixels and a fraction (linear interpolation, edges
replicated), weighted and summed; x first within a grid row, then y once per grid row, so a view
costs two fused multiply-adds per value, read once from a strip of rows that stays in cache. The
edges are clamped in place (no padded copy of the views). Imported only where a refocus runs
(``import numba`` costs about half a second).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, fastmath=True, boundscheck=False, inline="always")
def _blend(acc, a, b, w0, w1):
    # Contiguous 1-D operands indexed by the loop variable: no wraparound test, so it vectorises.
    for j in range(acc.shape[0]):
        acc[j] += w0 * a[j] + w1 * b[j]


@numba.njit(cache=True, nogil=True, fastmath=True, boundscheck=False, inline="always")
def _add_shifted_row(acc, row, i, channels, w0, w1):
    """acc(u) += w0·row(u + i) + w1·row(u + i + 1), u in pixels, the row's ends replicated."""
    n = acc.shape[0]
    width = n // channels
    lo = min(width, max(0, -i))  # first u whose two taps both lie inside the row
    hi = max(lo, min(width, width - 1 - i))
    _blend(acc[lo * channels:hi * channels], row[(lo + i) * channels:(hi + i) * channels],
           row[(lo + i + 1) * channels:(hi + i + 1) * channels], w0, w1)
    for u in range(lo):
        _add_clamped(acc, row, u, i, width, channels, w0, w1)
    for u in range(hi, width):
        _add_clamped(acc, row, u, i, width, channels, w0, w1)


@numba.njit(cache=True, nogil=True, fastmath=True, boundscheck=False, inline="always")
def _add_clamped(acc, row, u, i, width, channels, w0, w1):
    a = min(width - 1, max(0, u + i)) * channels
    b = min(width - 1, max(0, u + i + 1)) * channels
    for q in range(channels):
        acc[u * channels + q] += w0 * row[a + q] + w1 * row[b + q]


@numba.njit(cache=True, nogil=True, fastmath=True, boundscheck=False)
def shift_add_rows(views, weights, x_start, x_frac, y_start, y_frac, channels, y0, y1, out):
    """Rows ``y0:y1`` of the shifted, weighted sum of the views.

    Parameters
    ----------
    views : float32 array (rows, cols, H, W·channels)
        The views, each row of pixels flattened with its channels.
    weights : float32 array (rows, cols)
        Each view's weight; views of weight 0 are skipped.
    x_start, x_frac : int64, float32 arrays (cols,)
        Per grid column: output pixel u reads the view at u + x_start (weight 1 − x_frac) and
        u + x_start + 1 (weight x_frac), clamped to the row.
    y_start, y_frac : int64, float32 arrays (rows,)
        The same for grid rows along y, clamped to the view.
    channels : int
    y0, y1 : int
        The output rows to compute.
    out : float32 array (H, W·channels)
        Written in rows ``y0:y1``.
    """
    n_rows, n_cols = weights.shape
    height = views.shape[2]
    n = out.shape[1]
    m = y1 - y0
    acc = np.empty((m + 1, n), np.float32)  # a grid row's x-shifted sum, one row more for y
    for k in range(m):
        out[y0 + k, :] = 0
    for r in range(n_rows):
        used = False
        for c in range(n_cols):
            w = weights[r, c]
            if w == 0:
                continue
            if not used:
                acc[:, :] = 0
                used = True
            w1 = w * x_frac[c]
            w0 = w - w1
            for k in range(m + 1):
                src = min(height - 1, max(0, y0 + k + y_start[r]))
                _add_shifted_row(acc[k], views[r, c, src], x_start[c], channels, w0, w1)
        if used:
            g = y_frac[r]
            for k in range(m):
                _blend(out[y0 + k], acc[k], acc[k + 1], np.float32(1) - g, g)
