"""Refocusing a light field after capture: Isaksen, McMillan & Gortler's dynamically
reparameterized light fields (2000), plain shift-and-add, and a fast prepared path.

Refocus at F′ m with an aperture of diameter A mm (docs/conventions.md, section 16) is the thin-lens
image seen from the centre view's position through that aperture, focused at F′, framed as the
centre view: every view inside the aperture is sheared so that F′ has zero parallax (view (x, y)
moved by (x/b·d′, −y/b·d′) px, d′ the disparity of F′) and the views are averaged with the
aperture's weights. Where out-of-focus content moves by more than a pixel between neighbouring
views, that average shows one copy per view; :func:`refocus` fills the aperture between the
views by depth-guided view interpolation (each view's cell of the camera plane sampled densely
enough that neighbouring samples are at most a pixel apart), so the result approaches the
continuous-aperture thin lens. The measured gains are in docs/lightfield.md.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from vrr.checks import MAX_APERTURE_MM, MIN_DEPTH_M
from vrr.checks import choice as check_choice
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.lightfield.aperture import APERTURES, aperture_weight
from vrr.lightfield.depth import centre_disparity, forward_warp_disparity
from vrr.lightfield.field import LightField
from vrr.lightfield.resample import sample, translate
from vrr.lightfield.views import OCCLUSION_TOLERANCE_PX

#: Refocus methods: ``isaksen`` fills the aperture between views (depth-guided), ``levoy`` is
#: the synthetic aperture of Levoy & Hanrahan's light field: the sheared views averaged as they
#: are (plain shift-and-add).
METHODS = ("isaksen", "levoy")

#: Most sub-samples per view step (per axis) when filling the aperture.
MAX_FILL = 8

def _check(lightfield, focus_m, aperture_mm, aperture, *, surface_ok=False):
    if not isinstance(lightfield, LightField):
        raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                            f"{type(lightfield).__name__}")
    check_choice(aperture, "aperture", APERTURES)
    a = check_number(aperture_mm, "aperture_mm", "mm", maximum=MAX_APERTURE_MM,
                     why="no camera lens is a metre across")
    # each view stands for the cell of the camera plane around it: past the outer cells the
    # light field holds no rays, and a wider aperture would be the grid's, not the one asked for
    reach = (min(lightfield.rows, lightfield.cols) - 1) / 2 * lightfield.baseline_mm
    widest = 2 * reach + lightfield.baseline_mm
    if a > widest * (1 + 1e-9):
        raise VrrInputError(f"`aperture_mm` {a:g}: the camera grid's views span only ±{reach:g} mm"
                            f" (their cells ±{widest / 2:g} mm); give an aperture of at most "
                            f"{widest:g} mm, or a light field with a wider grid")
    focus = np.asarray(focus_m, dtype=np.float64) if surface_ok else None
    if focus is not None and focus.ndim == 2:
        from vrr.lightfield.field import check_depth_map

        focus = check_depth_map(focus, (lightfield.height, lightfield.width), "`focus_m`")
        return focus.astype(np.float64), a
    f = check_number(focus_m, "focus_m", "metres", allow_inf=True, minimum=MIN_DEPTH_M)
    return f, a


def aperture_views(lightfield: LightField, *, aperture_mm: float, aperture: str = "disc"):
    """(rows, cols) weights of the views inside the aperture, summing to 1. An aperture smaller
    than the view spacing holds the centre view alone (a pinhole)."""
    pos = lightfield.positions_mm()
    w = aperture_weight(pos[..., 0], pos[..., 1], aperture_mm=aperture_mm, aperture=aperture)
    return w / w.sum()


def shift_and_add(lightfield: LightField, *, focus_m: float, aperture_mm: float,
                  aperture: str = "disc") -> np.ndarray:
    """Plain shift-and-add: the views inside the aperture, each sheared so that ``focus_m`` has
    zero parallax (linear interpolation, edges replicated), averaged with the aperture's weights.
    (H, W, C) float32."""
    lf = lightfield
    focus, a = _check(lf, focus_m, aperture_mm, aperture)
    weights = aperture_views(lf, aperture_mm=a, aperture=aperture)
    d = lf.disparity_px(focus)
    r0, c0 = lf.centre_index
    out = np.zeros(lf.views.shape[2:], np.float32)
    for r in range(lf.rows):
        for c in range(lf.cols):
            if weights[r, c] > 0:
                out += np.float32(weights[r, c]) * translate(lf.views[r, c], (c - c0) * d,
                                                             (r - r0) * d)
    return out


def refocus(lightfield: LightField, *, focus_m, aperture_mm: float, aperture: str = "disc",
            method: str = "isaksen", depth_m=None, explain=None) -> np.ndarray:
    """The light field refocused: a thin lens of diameter ``aperture_mm`` at the centre view.

    Parameters
    ----------
    lightfield : LightField
    focus_m : float or array_like (H, W)
        The focal surface: a plane at this depth, metres (≥ 1 cm, inf allowed), or, Isaksen's
        focal surface, a depth for every centre-view pixel (tilt-shift focus: e.g. a tilted
        plane's depth map).
    aperture_mm : float
        Diameter of the aperture, mm (the side of a square one; a Gaussian's 4σ).
    aperture : {'disc', 'square', 'gaussian'}
    method : {'isaksen', 'levoy'}
        ``isaksen``: the aperture filled between views by depth-guided view interpolation;
        ``levoy``: the sheared views averaged as they are (plain shift-and-add).
    depth_m : array_like (H, W), optional
        The centre view's depth for the filling, metres; default the light field's own, else
        estimated from the light field.
    explain : callable, optional
        Called with lines describing what is done (views used, sub-samples, the depth's source).

    Returns
    -------
    ndarray, float32, (H, W, C), linear light
    """
    lf = lightfield
    check_choice(method, "method", METHODS)
    focus, a = _check(lf, focus_m, aperture_mm, aperture, surface_ok=True)
    weights = aperture_views(lf, aperture_mm=a, aperture=aperture)
    inside = int((weights > 0).sum())
    say = explain or (lambda line: None)
    surface = np.ndim(focus) == 2
    what = "a focal surface (depth map)" if surface else f"{focus:g} m"
    say(f"refocus at {what} through a {aperture} aperture of {a:g} mm: {inside} of "
        f"{lf.rows}×{lf.cols} views (baseline {lf.baseline_mm:g} mm)")
    d_focus = np.asarray(lf.disparity_px(focus), np.float32)
    if method == "levoy" or inside == 1:
        if not surface:  # the compiled shift-and-add (shift_and_add's result, 2·10⁻⁶)
            return Refocuser(lf).refocus(focus_m=focus, aperture_mm=a, aperture=aperture)
        return _surface_shift_and_add(lf, d_focus, weights)
    disparity, source = centre_disparity(lf, depth_m)
    relative = disparity - d_focus  # disparity against the focal surface, per centre pixel
    spread = float(np.max(np.abs(relative)))  # px between neighbouring views
    fill = int(min(MAX_FILL, max(1, math.ceil(spread - 1e-6))))
    say(f"aperture filled between views: {fill}×{fill} depth-guided sub-views per view (content "
        f"moves up to {spread:.2f} px between views); depth: {source}; cubic resampling")
    r0, c0 = lf.centre_index
    offsets = (np.arange(fill) + 0.5) / fill - 0.5  # sub-view offsets in view steps
    b = lf.baseline_mm
    h, w = lf.height, lf.width
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    out = np.zeros(lf.views.shape[2:], np.float32)
    total = 0.0
    seen = {}  # per view: d − d′ of the surface it sees, in its refocused frame

    def seen_by(rj, cj):
        if (rj, cj) not in seen:
            seen[rj, cj] = forward_warp_disparity(relative, steps_x=cj - c0, steps_y=r0 - rj)
        return seen[rj, cj]

    def lookup(rj, cj, gx, gy, rel, where=None):
        """View (rj, cj) sampled where the sub-view's points lie, (gx, gy) grid steps from it
        to the sub-view (x right, rows down); and whether it sees them (not occluded)."""
        jx, jy = cj - c0, r0 - rj
        uc, vc = (cols, rows) if where is None else (cols[where], rows[where])
        dc = d_focus if np.ndim(d_focus) == 0 or where is None else d_focus[where]
        u_ref, v_ref = uc + gx * rel, vc + gy * rel  # in the view's refocused frame
        own = sample(seen_by(rj, cj)[..., None], u_ref, v_ref)[..., 0]
        img = sample(lf.views[rj, cj], u_ref - jx * dc, v_ref + jy * dc, cubic=True)
        return img, own <= rel + OCCLUSION_TOLERANCE_PX

    for r in range(lf.rows):
        for c in range(lf.cols):
            kx, ky = c - c0, r0 - r  # the view's position, steps (x right, y up)
            for oy in offsets:
                for ox in offsets:
                    sx, sy = kx + ox, ky - oy  # the sub-view's position, steps
                    wk = _cell_weight(sx * b, sy * b, b / fill, a, aperture)
                    if wk <= 0:
                        continue
                    # A point at q with disparity d lands at p = q − (sx, −sy)·(d − d′) in the
                    # refocused sub-view and at p + (ox, oy)·(d − d′) in view (r, c)'s
                    # refocused frame: carry d − d′ to p (nearest surface first), then sample
                    # view (r, c) there once (one resampling, so the focal surface stays as
                    # sharp as the views). Where view (r, c) sees something nearer there (the
                    # sub-view looks past an occluder's edge that hides the point from the
                    # view), a neighbour on the sub-view's side that sees it is taken instead.
                    if ox == 0 and oy == 0:
                        img = sample(lf.views[r, c], cols - kx * d_focus, rows + ky * d_focus,
                                     cubic=True)
                    else:
                        rel = forward_warp_disparity(relative, steps_x=sx, steps_y=sy)
                        img, ok = lookup(r, c, ox, oy, rel)
                        hidden = ~ok
                        for dr, dc in ((np.sign(oy), np.sign(ox)), (0, np.sign(ox)),
                                       (np.sign(oy), 0)):
                            rj, cj = r + int(dr), c + int(dc)
                            if not hidden.any() or (dr, dc) == (0, 0) or not (
                                    0 <= rj < lf.rows and 0 <= cj < lf.cols):
                                continue
                            alt, ok2 = lookup(rj, cj, ox - dc, oy - dr, rel[hidden], hidden)
                            fixed = np.zeros_like(hidden)
                            fixed[hidden] = ok2
                            img[fixed] = alt[ok2]
                            hidden &= ~fixed
                    out += np.float32(wk) * img
                    total += wk
    return np.maximum(out / np.float32(total), 0.0)


def _cell_weight(x_mm, y_mm, cell_mm, aperture_mm, aperture) -> float:
    """The aperture's mean weight over a square cell centred at (x, y) mm (4×4 samples), so a
    sub-view on the rim counts for the part of its cell inside."""
    t = ((np.arange(4) + 0.5) / 4 - 0.5) * cell_mm
    return float(aperture_weight(x_mm + t[None, :], y_mm + t[:, None], aperture_mm=aperture_mm,
                                 aperture=aperture).mean())


def _surface_shift_and_add(lf, d_focus, weights):
    r0, c0 = lf.centre_index
    h, w = lf.height, lf.width
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    out = np.zeros(lf.views.shape[2:], np.float32)
    for r in range(lf.rows):
        for c in range(lf.cols):
            if weights[r, c] > 0:
                sx, sy = c - c0, r0 - r
                out += np.float32(weights[r, c]) * sample(lf.views[r, c], cols - sx * d_focus,
                                                          rows + sy * d_focus)
    return out


class Refocuser:
    """The fast refocus path: a light field prepared once, then a new focus or aperture by
    separable shift-and-add, the same result as :func:`shift_and_add` (to float32 rounding:
    2·10⁻⁶ tested).

    A refocus splits each view's shift into whole pixels and a fraction and works through the
    frame in strips of rows small enough to stay in the CPU's cache: per grid row, the views are
    summed with their x fractions and weights folded in (one fused multiply-add per tap, edges
    replicated in place, compiled: :mod:`vrr.lightfield.shift_add`), and the row's sum is
    blended along y once. Strips run on ``threads`` threads. Preparing loads the compiled loop
    (numba); nothing is copied. The measured times are in docs/lightfield.md.

    Parameters
    ----------
    lightfield : LightField
    threads : int, optional
        Default: the CPUs this process may use.
    strip_px : int
        Rows per strip (32: about 0.4 MB of accumulators per thread for 512 px RGB).
    """

    def __init__(self, lightfield: LightField, *, threads: int | None = None,
                 strip_px: int = 32):
        if not isinstance(lightfield, LightField):
            raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                                f"{type(lightfield).__name__}")
        from vrr.lightfield.shift_add import shift_add_rows

        self.lightfield = lightfield
        self.threads = _usable_cpus() if threads is None else max(1, int(threads))
        self.strip = max(1, int(strip_px))
        lf = lightfield
        self._rows = np.ascontiguousarray(lf.views, np.float32).reshape(
            lf.rows, lf.cols, lf.height, lf.width * lf.channels)
        self._kernel = shift_add_rows
        one = np.ones((1, 1), np.float32)  # load (or compile) the loop now, not in a refocus
        self._kernel(np.zeros((1, 1, 1, 1), np.float32), one, np.zeros(1, np.int64),
                     np.zeros(1, np.float32), np.zeros(1, np.int64), np.zeros(1, np.float32),
                     1, 0, 1, np.empty((1, 1), np.float32))

    def refocus(self, *, focus_m: float, aperture_mm: float, aperture: str = "disc"
                ) -> np.ndarray:
        """As :func:`shift_and_add`: (H, W, C) float32."""
        lf = self.lightfield
        focus, a = _check(lf, focus_m, aperture_mm, aperture)
        weights = aperture_views(lf, aperture_mm=a, aperture=aperture).astype(np.float32)
        d = float(lf.disparity_px(focus))
        r0, c0 = lf.centre_index
        # out(u) = view(u − dx) with dx = (c − c0)·d: the view at u − dx, split into whole
        # pixels and a fraction (rows alike).
        x = -(np.arange(lf.cols) - c0) * d
        y = -(np.arange(lf.rows) - r0) * d
        x_start, y_start = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        x_frac = (x - x_start).astype(np.float32)
        y_frac = (y - y_start).astype(np.float32)
        h, w, ch = lf.height, lf.width, lf.channels
        out = np.empty((h, w * ch), np.float32)

        def strip(k):
            y0 = k * self.strip
            self._kernel(self._rows, weights, x_start, x_frac, y_start, y_frac, ch, y0,
                         min(h, y0 + self.strip), out)

        strips = range((h + self.strip - 1) // self.strip)
        if self.threads == 1 or len(strips) == 1:
            for k in strips:
                strip(k)
        else:
            with ThreadPoolExecutor(min(self.threads, len(strips))) as pool:
                list(pool.map(strip, strips))
        return out.reshape(h, w, ch)


def _usable_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


__all__ = ["refocus", "shift_and_add", "Refocuser", "aperture_views", "METHODS", "MAX_FILL"]
