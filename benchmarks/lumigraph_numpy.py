"""The prepared lumigraph view in NumPy, as vrr had it before its loops were compiled
(vrr.lightfield.warp): the baseline that benchmarks/lightfield.py times the compiled one against
in the same run. Not part of vrr; the same definition (docs/lightfield.md), whole-array passes.
"""

from __future__ import annotations

import numpy as np

from vrr.lightfield.depth import centre_disparity
from vrr.lightfield.views import OCCLUSION_TOLERANCE_PX


def numpy_forward_warp(d, sx, sy):
    """vrr.lightfield.depth.forward_warp_disparity as NumPy passes (np.maximum.at splats and a
    3×3 minimum per hole-filling ring)."""
    d = np.asarray(d, np.float32)
    h, w = d.shape
    if sx == 0 and sy == 0:
        return d.copy()
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    u, v = cols - sx * d, rows + sy * d
    out = np.full(h * w, -np.inf, np.float32)
    for du in (np.floor(u), np.ceil(u)):
        for dv in (np.floor(v), np.ceil(v)):
            ok = (du >= 0) & (du < w) & (dv >= 0) & (dv < h)
            np.maximum.at(out, dv[ok].astype(np.intp) * w + du[ok].astype(np.intp), d[ok])
    out = out.reshape(h, w)
    holes = ~np.isfinite(out)
    while holes.any():
        padded = np.pad(np.where(holes, np.inf, out), 1, mode="edge")
        around = np.min([padded[1 + a:h + 1 + a, 1 + b:w + 1 + b] for a in (-1, 0, 1)
                         for b in (-1, 0, 1)], axis=0)
        fill = holes & np.isfinite(around)
        if not fill.any():
            break
        out[fill] = around[fill]
        holes &= ~fill
    out[holes] = d[holes]
    return out


class Taps:
    """Bilinear taps at (u, v), found once for several (C, H·W) or (H·W,) images."""

    def __init__(self, u, v, h, w):
        u = np.clip(np.asarray(u, dtype=np.float32), 0, w - 1)
        v = np.clip(np.asarray(v, dtype=np.float32), 0, h - 1)
        u0 = np.minimum(np.floor(u), max(w - 2, 0))
        v0 = np.minimum(np.floor(v), max(h - 2, 0))
        self.fu, self.fv = u - u0, v - v0
        self.i00 = v0.astype(np.intp) * w + u0.astype(np.intp)
        self.du, self.dv = (1 if w > 1 else 0), (w if h > 1 else 0)

    def __call__(self, flat):
        take, i = np.take, self.i00
        top = take(flat, i, axis=-1)
        top += self.fu * (take(flat, i + self.du, axis=-1) - top)
        i = i + self.dv
        bottom = take(flat, i, axis=-1)
        bottom += self.fu * (take(flat, i + self.du, axis=-1) - bottom)
        bottom -= top
        bottom *= self.fv
        top += bottom
        return top


class NumpyLumigraph:
    """The former LumigraphViewer: per-view maps kept, a new view's pixels sampled view by view
    (nearest first) only while they still need visible views."""

    def __init__(self, lf, *, depth_m=None, neighbours=4):
        self.lf, self.k = lf, neighbours
        self.disparity, _ = centre_disparity(lf, depth_m)
        self.own = {}
        cols, rows = np.meshgrid(np.arange(lf.width, dtype=np.float32),
                                 np.arange(lf.height, dtype=np.float32))
        self.cols, self.rows = cols.ravel(), rows.ravel()

    def own_map(self, r, c):
        if (r, c) not in self.own:
            pos = self.lf.positions_mm()[r, c] / self.lf.baseline_mm
            self.own[r, c] = numpy_forward_warp(self.disparity, pos[0], pos[1]).ravel()
        return self.own[r, c]

    def view(self, *, x_mm, y_mm):
        lf, k = self.lf, self.k
        sx, sy = x_mm / lf.baseline_mm, y_mm / lf.baseline_mm
        h, w = lf.height, lf.width
        target = numpy_forward_warp(self.disparity, sx, sy).ravel()
        pos = lf.positions_mm() / lf.baseline_mm
        order = sorted((float(np.hypot(pos[r, c, 0] - sx, pos[r, c, 1] - sy)), r, c)
                       for r in range(lf.rows) for c in range(lf.cols))
        order = order[:max(k + 1, min(len(order), 4 * k + 4))]
        count = np.zeros(h * w, np.int32)
        beyond = np.full(h * w, np.inf, np.float32)
        steps = []
        for d, r, c in order:
            full = count.max() <= k
            active = slice(None) if full else np.flatnonzero(count <= k)
            t = target[active]
            u = self.cols[active] + (sx - pos[r, c, 0]) * t
            v = self.rows[active] - (sy - pos[r, c, 1]) * t
            taps = Taps(u, v, h, w)
            seen = taps(self.own_map(r, c))
            inside = (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
            visible = (seen <= t + OCCLUSION_TOLERANCE_PX) & inside
            count[active] += visible
            now = visible & (count[active] == k + 1)
            beyond[np.flatnonzero(now) if full else active[now]] = d
            steps.append((d, r, c, active, visible, taps))
            if count.min() > k:
                break
        beyond = np.where(np.isfinite(beyond), beyond, np.float32(steps[-1][0]) + np.float32(1))
        out = np.zeros((lf.channels, h * w), np.float32)
        total = np.zeros(h * w, np.float32)
        for d, r, c, active, visible, taps in steps:
            far = beyond[active]
            wk = np.where(visible & (d < far), np.maximum(0, 1 - d / far) / (d + 1e-3), 0)
            wk = wk.astype(np.float32)
            if wk.any():
                out[:, active] += wk * taps(self.channels_first(r, c))
                total[active] += wk
        none = np.flatnonzero(total <= 0)
        if none.size:
            _, r, c, _, _, taps = steps[0]
            out[:, none] = taps(self.channels_first(r, c))[:, none]
            total[none] = 1.0
        out /= total
        return np.ascontiguousarray(out.T).reshape(h, w, lf.channels)

    def channels_first(self, r, c):
        view = self.lf.views[r, c]
        return np.ascontiguousarray(np.moveaxis(view, -1, 0)).reshape(view.shape[-1], -1)
