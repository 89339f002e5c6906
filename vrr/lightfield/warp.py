"""Compiled loops of the new views: the z-buffered forward warp of a disparity map, the
lumigraph's occlusion test, weights and colour taps fused into one pass per output pixel, and the
eye's reads of views (a warped view read once; a view shifted by cubic convolution).

Disparities are px per view step, coordinates px ((column, row), (0, 0) the centre of the top-left
pixel), images float32, linear light. The definitions are those of
:func:`vrr.lightfield.depth.forward_warp_disparity` and :class:`vrr.lightfield.views.
LumigraphViewer` (docs/lightfield.md); this module holds only their loops (numba, imported only
by the functions that run them: ``import numba`` costs about 0.5 s).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from vrr.lightfield.gather import bilinear_taps, keys_taps

_JIT = dict(cache=True, nogil=True, fastmath=True, boundscheck=False)


@numba.njit(**_JIT)
def _splat(d, steps_x, steps_y, out, hit):
    """Each pixel of ``d`` to the (up to) four pixels around where it lands, the largest wins.
    Positions in float64 (a landing point an ulp from a pixel boundary is then as rare as can
    be); ``hit`` marks the pixels something reached (no infinities: fastmath assumes none)."""
    h, w = d.shape
    for i in range(h):
        row = d[i]
        for j in range(w):
            dj = row[j]
            u = j - steps_x * dj
            v = i + steps_y * dj
            u0, u1 = math.floor(u), math.ceil(u)
            v0, v1 = math.floor(v), math.ceil(v)
            for a in (u0, u1):
                if a < 0 or a >= w:
                    continue
                ia = int(a)
                for b in (v0, v1):
                    if b < 0 or b >= h:
                        continue
                    ib = int(b)
                    if not hit[ib, ia] or dj > out[ib, ia]:
                        out[ib, ia] = dj
                        hit[ib, ia] = True


@numba.njit(**_JIT)
def _fill(d, out, hit):
    """Disocclusions: each pass, every pixel still empty takes the smallest value among its
    3×3 neighbours that were filled before the pass (edge pixels replicated); those nothing
    reaches keep ``d``'s value."""
    h, w = d.shape
    holes = np.empty(h * w, np.int64)
    n = 0
    for i in range(h):
        for j in range(w):
            if not hit[i, j]:
                holes[n] = i * w + j
                n += 1
    value = np.empty(n, np.float32)
    found = np.zeros(n, np.bool_)
    while n:
        for k in range(n):
            i, j = holes[k] // w, holes[k] % w
            found[k] = False
            for a in range(-1, 2):
                ii = min(max(i + a, 0), h - 1)
                for b in range(-1, 2):
                    jj = min(max(j + b, 0), w - 1)
                    if hit[ii, jj] and (not found[k] or out[ii, jj] < value[k]):
                        value[k] = out[ii, jj]
                        found[k] = True
        left = 0  # written after the pass (Jacobi): a pixel filled now is read by the next pass
        for k in range(n):
            if found[k]:
                out[holes[k] // w, holes[k] % w] = value[k]
                hit[holes[k] // w, holes[k] % w] = True
            else:
                holes[left] = holes[k]
                left += 1
        if left == n:
            break
        n = left
    for k in range(n):
        i, j = holes[k] // w, holes[k] % w
        out[i, j] = d[i, j]


def forward_warp(disparity_px: np.ndarray, steps_x: float, steps_y: float) -> np.ndarray:
    """The loops of :func:`vrr.lightfield.depth.forward_warp_disparity`: (H, W) float32."""
    d = np.ascontiguousarray(disparity_px, dtype=np.float32)
    out = np.zeros_like(d)
    hit = np.zeros(d.shape, np.bool_)
    _splat(d, float(steps_x), float(steps_y), out, hit)
    _fill(d, out, hit)
    return out


@numba.njit(**_JIT)
def _blend_rows(target, views, own, view_at, own_at, ox, oy, dist, k, tolerance, eps, out,
                first, last):
    """Rows ``first`` … ``last − 1`` of :func:`lumigraph_blend`; ``views`` and ``own`` flat, the
    candidates' images starting at ``view_at`` and ``own_at`` (flat indices, one 1-D array
    each: the cheapest addressing). Bilinear taps in float32 as vrr.lightfield.resample.sample
    takes them: clamped to the frame, the last column and row reached from the one before."""
    h, w = target.shape
    channels = out.shape[2]
    n = view_at.size
    chosen = np.empty(k + 1, np.int64)
    cu = np.empty(k + 1, np.float32)
    cv = np.empty(k + 1, np.float32)
    acc = np.zeros(channels, np.float32)
    zero, one = np.float32(0.0), np.float32(1.0)
    lo_u, hi_u = np.float32(-0.5), np.float32(w - 0.5)
    lo_v, hi_v = np.float32(-0.5), np.float32(h - 0.5)
    wm, hm = np.float32(w - 1), np.float32(h - 1)
    jmax, imax = max(w - 2, 0), max(h - 2, 0)
    du = 1 if w > 1 else 0
    dv = w if h > 1 else 0
    pu, pv = du * channels, dv * channels
    fallback = dist[n - 1] + one  # no k + 1 visible views: every candidate weighs
    for i in range(first, last):
        fi = np.float32(i)
        row = target[i]
        for j in range(w):
            t = row[j]
            fj = np.float32(j)
            count = 0
            far = fallback
            for m in range(n):  # nearest first, until k + 1 views see the point
                u = fj + ox[m] * t
                v = fi - oy[m] * t
                if u < lo_u or u > hi_u or v < lo_v or v > hi_v:
                    continue
                u = min(max(u, zero), wm)
                v = min(max(v, zero), hm)
                j0, i0 = min(int(u), jmax), min(int(v), imax)  # u, v ≥ 0: int() is floor
                fu, fv = u - np.float32(j0), v - np.float32(i0)
                p = own_at[m] + i0 * w + j0
                a = own[p]
                top = a + fu * (own[p + du] - a)
                b = own[p + dv]
                if top + fv * (b + fu * (own[p + dv + du] - b) - top) <= t + tolerance:
                    chosen[count] = m
                    cu[count] = u
                    cv[count] = v
                    count += 1
                    if count == k + 1:
                        far = dist[m]
                        break
            total = zero
            acc[:] = zero
            for q in range(count):  # the weights (Buehler et al.) and the colour taps
                m = chosen[q]
                d = dist[m]
                if not d < far:
                    continue
                wk = max(zero, one - d / far) / (d + eps)
                if wk <= 0:
                    continue
                total += wk
                j0, i0 = min(int(cu[q]), jmax), min(int(cv[q]), imax)
                fu, fv = cu[q] - np.float32(j0), cv[q] - np.float32(i0)
                p = view_at[m] + (i0 * w + j0) * channels
                for ch in range(channels):
                    a = views[p + ch]
                    top = a + fu * (views[p + pu + ch] - a)
                    b = views[p + pv + ch]
                    acc[ch] += wk * (top + fv * (b + fu * (views[p + pv + pu + ch] - b) - top))
            if total > 0:
                for ch in range(channels):
                    out[i, j, ch] = acc[ch] / total
                continue
            # no view sees the point: the nearest one, occluded or not
            u = min(max(fj + ox[0] * t, zero), wm)
            v = min(max(fi - oy[0] * t, zero), hm)
            j0, i0 = min(int(u), jmax), min(int(v), imax)
            fu, fv = u - np.float32(j0), v - np.float32(i0)
            p = view_at[0] + (i0 * w + j0) * channels
            for ch in range(channels):
                a = views[p + ch]
                top = a + fu * (views[p + pu + ch] - a)
                b = views[p + pv + ch]
                out[i, j, ch] = top + fv * (b + fu * (views[p + pv + pu + ch] - b) - top)


def lumigraph_blend(target_px, views, own_px, order, *, neighbours: int, tolerance_px: float,
                    threads: int = 1, strip_px: int | None = None) -> np.ndarray:
    """The lumigraph's pass over every output pixel: (H, W, C) float32.

    Parameters
    ----------
    target_px : ndarray (H, W) float32
        The disparity seen from the new position, px per view step.
    views : ndarray (rows, cols, H, W, C) float32
        The data views.
    own_px : ndarray (rows, cols, H, W) float32
        Each data view's own disparity (filled at least for the views in ``order``).
    order : sequence of (distance, r, c, ox, oy)
        The candidate views, nearest first: distance to the new position and the new position
        minus the view's, in view steps (x right, y up).
    neighbours : int
        k: the k + 1-th visible view sets the weights' cut-off (Buehler et al. 2001).
    tolerance_px : float
        By how much a view's own disparity may exceed the point's and still see it.
    threads : int
        Threads (the loops release the GIL).
    strip_px : int, optional
        Rows per task; default eight tasks per thread.
    """
    target = np.ascontiguousarray(target_px, dtype=np.float32)
    h, w = target.shape
    cols, channels = views.shape[1], views.shape[4]
    out = np.empty((h, w, channels), np.float32)
    index = np.array([o[1] * cols + o[2] for o in order], np.int64)  # the view's, row-major
    ox = np.array([o[3] for o in order], np.float32)
    oy = np.array([o[4] for o in order], np.float32)
    dist = np.array([o[0] for o in order], np.float32)
    views = np.ascontiguousarray(views, dtype=np.float32).reshape(-1)
    own = np.ascontiguousarray(own_px, dtype=np.float32).reshape(-1)
    args = (target, views, own, index * (h * w * channels), index * (h * w), ox, oy, dist,
            int(neighbours), np.float32(tolerance_px), np.float32(1e-3), out)
    step = strip_px or max(1, -(-h // (8 * threads)))
    strips = [(a, min(a + step, h)) for a in range(0, h, step)]
    if threads <= 1 or len(strips) == 1:
        _blend_rows(*args, 0, h)
        return out
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda s: _blend_rows(*args, *s), strips))
    return out


@numba.njit(**_JIT)
def _bilinear_at(image, u, v):
    """``image`` (H, W) at (u, v) px, edge pixels replicated (resample.sample's bilinear)."""
    h, w = image.shape
    j0, j1, fu = bilinear_taps(u, w)
    i0, i1, fv = bilinear_taps(v, h)
    one = np.float32(1.0)
    top = image[i0, j0] * (one - fu) + image[i0, j1] * fu
    bottom = image[i1, j0] * (one - fu) + image[i1, j1] * fu
    return top * (one - fv) + bottom * fv


@numba.njit(**_JIT)
def _warped_rows(point, view_a, own_a, oxa, oya, view_b, own_b, oxb, oyb, two, dcol, drow,
                 tolerance, out):
    h, w = point.shape
    channels = out.shape[2]
    wu = np.empty(4, np.float32)
    wv = np.empty(4, np.float32)
    cols = np.empty(4, np.int64)
    for i in range(h):
        v = np.float32(i) + drow
        for j in range(w):
            u = np.float32(j) + dcol
            d = _bilinear_at(point, u, v)  # the disparity of the point seen there
            uk, vk = u + oxa * d, v - oya * d
            view = view_a
            if two and _bilinear_at(own_a, uk, vk) > d + tolerance:  # view a sees an occluder
                ub, vb = u + oxb * d, v - oyb * d
                if not _bilinear_at(own_b, ub, vb) > d + tolerance:
                    view, uk, vk = view_b, ub, vb
            c0, wu[0], wu[1], wu[2], wu[3] = keys_taps(uk, w)
            r0, wv[0], wv[1], wv[2], wv[3] = keys_taps(vk, h)
            for a in range(4):
                cols[a] = min(max(c0 + a, 0), w - 1)
            for ch in range(channels):
                acc = np.float32(0.0)
                for b in range(4):
                    r = min(max(r0 + b, 0), h - 1)
                    line = np.float32(0.0)
                    for a in range(4):
                        line += wu[a] * view[r, cols[a], ch]
                    acc += wv[b] * line
                out[i, j, ch] = acc


@numba.njit(**_JIT)
def _cubic_rows(image, dcol, drow, out):
    h, w, channels = image.shape
    wu = np.empty(4, np.float32)
    wv = np.empty(4, np.float32)
    cols = np.empty(4, np.int64)
    for i in range(h):
        r0, wv[0], wv[1], wv[2], wv[3] = keys_taps(np.float32(i) + drow, h)
        for j in range(w):
            c0, wu[0], wu[1], wu[2], wu[3] = keys_taps(np.float32(j) + dcol, w)
            for a in range(4):
                cols[a] = min(max(c0 + a, 0), w - 1)
            for ch in range(channels):
                acc = np.float32(0.0)
                for b in range(4):
                    r = min(max(r0 + b, 0), h - 1)
                    line = np.float32(0.0)
                    for a in range(4):
                        line += wu[a] * image[r, cols[a], ch]
                    acc += wv[b] * line
                out[i, j, ch] = acc


def cubic_shift(image, dcol: float, drow: float) -> np.ndarray:
    """``image`` (H, W, C) read at every pixel + (dcol, drow) px by Keys's cubic convolution,
    edge pixels replicated: vrr.lightfield.resample.sample(cubic=True) at a constant offset.
    (H, W, C) float32."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    out = np.empty(img.shape, np.float32)
    _cubic_rows(img, np.float32(dcol), np.float32(drow), out)
    return out


def warped_read(point_px, dcol: float, drow: float, nearest, second=None, *,
                tolerance_px: float) -> np.ndarray:
    """The loops of :func:`vrr.lightfield.eye.warped_view_at`: (H, W, C) float32.

    Parameters
    ----------
    point_px : ndarray (H, W) float32
        The disparity seen from the pupil point (px per view step), read bilinearly at every
        pixel + (dcol, drow) px.
    nearest, second : (view (H, W, C), own disparity (H, W), ox, oy)
        The nearest data view and (optional) the second one: the image, its own disparity map,
        and the pupil point minus the view's position in view steps (x right, y up). The point
        of disparity d lies in the view at (column + dcol + ox·d, row + drow − oy·d), read there
        by Keys's cubic convolution; from the second view where the nearest one's own surface
        is nearer by more than ``tolerance_px`` and the second's is not.
    """
    point = np.ascontiguousarray(point_px, dtype=np.float32)
    view_a, own_a, oxa, oya = nearest
    two = second is not None
    view_b, own_b, oxb, oyb = second if two else nearest
    out = np.empty(view_a.shape, np.float32)
    f32 = np.float32
    _warped_rows(point, np.ascontiguousarray(view_a, f32), np.ascontiguousarray(own_a, f32),
                 f32(oxa), f32(oya), np.ascontiguousarray(view_b, f32),
                 np.ascontiguousarray(own_b, f32), f32(oxb), f32(oyb), two, f32(dcol), f32(drow),
                 f32(tolerance_px), out)
    return out


__all__ = ["forward_warp", "lumigraph_blend", "warped_read", "cubic_shift"]
