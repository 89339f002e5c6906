"""New views from a light field: bilinear between the four nearest views, Levoy & Hanrahan's
quadrilinear interpolation with the aperture prefilter (1996), and Gortler et al.'s lumigraph,
depth-corrected and occlusion-aware (1996).

A new view at (x, y) mm follows the data's sensor-shift rule (docs/conventions.md, section 16): a
point at centre-view pixel (u, v) with disparity d shows at (u − x/b·d, v + y/b·d), so the focus
plane has zero disparity. Views are (H, W, C) float32, linear light; the design and the measured
errors are in docs/lightfield.md.
"""

from __future__ import annotations

import numpy as np

from vrr.checks import count as check_count
from vrr.checks import finite as check_finite
from vrr.errors import VrrInputError
from vrr.lightfield.depth import centre_disparity, forward_warp_disparity
from vrr.lightfield.field import LightField
from vrr.lightfield.resample import sample

#: Disparity margin, px per view step, by which a view's own surface must be nearer than the
#: desired point to count as occluding it (estimated depth is good to about 0.1 px: docs).
OCCLUSION_TOLERANCE_PX = 0.35


def _check(lightfield, x_mm, y_mm):
    if not isinstance(lightfield, LightField):
        raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                            f"{type(lightfield).__name__}")
    x = check_finite(x_mm, "x_mm", "mm")
    y = check_finite(y_mm, "y_mm", "mm")
    r0, c0 = lightfield.centre_index
    sx, sy = x / lightfield.baseline_mm, y / lightfield.baseline_mm  # in view steps
    if abs(sx) > c0 + 1e-9 or abs(sy) > r0 + 1e-9:
        half = (c0 * lightfield.baseline_mm, r0 * lightfield.baseline_mm)
        raise VrrInputError(f"position ({x:g}, {y:g}) mm lies outside the camera plane's views "
                            f"(|x| ≤ {half[0]:g} mm, |y| ≤ {half[1]:g} mm); choose a position "
                            "inside the grid")
    return x, y, sx, sy


def _tent(t):
    return np.maximum(0.0, 1.0 - np.abs(t))


def _bspline2(t):
    """The tent convolved with a box one view step wide: the quadratic B-spline."""
    a = np.abs(t)
    return np.where(a <= 0.5, 0.75 - a * a, np.where(a <= 1.5, 0.5 * (1.5 - a) ** 2, 0.0))


def bilinear_view(lightfield: LightField, *, x_mm: float, y_mm: float) -> np.ndarray:
    """The four nearest views blended with bilinear weights on the camera plane, pixel for
    pixel (no depth, no resampling): the simple method the others are measured against."""
    lf = lightfield
    _, _, sx, sy = _check(lf, x_mm, y_mm)
    r0, c0 = lf.centre_index
    gx, gy = c0 + sx, r0 - sy  # grid coordinates (column, row) of the position
    out = np.zeros(lf.views.shape[2:], np.float32)
    for r in range(lf.rows):
        for c in range(lf.cols):
            w = float(_tent(c - gx) * _tent(r - gy))
            if w > 0:
                out += np.float32(w) * lf.views[r, c]
    return out


def levoy_view(lightfield: LightField, *, x_mm: float, y_mm: float, z_mm: float = 0.0,
               prefilter: bool = True) -> np.ndarray:
    """Levoy & Hanrahan's light-field rendering: each ray of the new view is looked up by
    quadrilinear interpolation in (s, t, u, v).

    The two planes are the camera plane (s, t: view positions) and the focus plane (u, v: the
    centre view's pixel coordinates of the point where the ray crosses it, zero disparity there).

    Parameters
    ----------
    lightfield : LightField
    x_mm, y_mm : float
        The camera's position, mm (x right, y up), within the grid's extent.
    z_mm : float
        How far the camera stands in front of the camera plane, mm, towards the scene (negative:
        behind it); must stay nearer than the focus plane. Off the plane its rays cross the
        camera plane at different points, and the focus plane is magnified by F/(F − z) about the
        frame's centre (the new view keeps the centre view's f_px).
    prefilter : bool
        The 4-D aperture prefilter: each ray averaged over a camera aperture one view step wide
        (the interpolation tent in (s, t) convolved with a box of one step, a quadratic B-spline
        over up to 3×3 views) and over the new pixel's footprint on the (u, v) plane (a box of
        F/(F − z) px when it exceeds one pixel). Out-of-focus content then blurs instead of
        showing one shifted copy per view.

    Returns
    -------
    ndarray, float32, (H, W, C)
    """
    lf = lightfield
    x, y, _, _ = _check(lf, x_mm, y_mm)
    z = check_finite(z_mm, "z_mm", "mm")
    focus_mm = lf.focus_distance_m * 1000.0
    if not z < focus_mm:
        raise VrrInputError(f"`z_mm` must be nearer than the focus plane ({focus_mm:g} mm); "
                            f"got {z_mm!r}")
    h, w = lf.height, lf.width
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    rho = 1.0 - z / focus_mm  # (F − z)/F, 1 on the camera plane
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    theta_x = (cols - cx) / lf.focal_px  # ray slopes, mm per mm, x right, y up
    theta_y = -(rows - cy) / lf.focal_px
    lateral = 0.0 if np.isinf(focus_mm) else z / (focus_mm - z)
    s = x - theta_x * z + x * lateral  # where each ray crosses the camera plane, mm
    t = y - theta_y * z + y * lateral
    u = cx + (cols - cx) * rho  # and the focus plane, centre-view pixels
    v = cy + (rows - cy) * rho
    weight = _bspline2 if prefilter else _tent
    r0, c0 = lf.centre_index
    gx = np.clip(c0 + s / lf.baseline_mm, 0, lf.cols - 1)
    gy = np.clip(r0 - t / lf.baseline_mm, 0, lf.rows - 1)
    source = lf.views
    footprint = 1.0 / rho
    if prefilter and footprint > 1.0:
        from vrr.lightfield.resample import box_blur

        source = box_blur(box_blur(source, footprint, 2), footprint, 3)
    out = np.zeros((h, w, lf.channels), np.float32)
    if z == 0:  # on the camera plane every ray crosses it at (x, y): one weight per view
        gxs, gys = float(gx.flat[0]), float(gy.flat[0])
        total = np.float32(0)
        for r in range(lf.rows):
            wr = weight(r - gys)
            if not wr:
                continue
            for c in range(lf.cols):
                wk = np.float32(weight(c - gxs) * wr)
                if wk:
                    out += wk * source[r, c]
                    total += wk
        return out / np.maximum(total, 1e-12)
    total = np.zeros((h, w, 1), np.float32)
    for r in range(lf.rows):
        wr = weight(r - gy)
        if not np.any(wr):
            continue
        for c in range(lf.cols):
            wk = (weight(c - gx) * wr).astype(np.float32)
            if not np.any(wk):
                continue
            img = sample(source[r, c], u, v)
            out += wk[..., None] * img
            total += wk[..., None]
    return out / np.maximum(total, 1e-12)


def lumigraph_view(lightfield: LightField, *, x_mm: float, y_mm: float, depth_m=None,
                   neighbours: int = 4, explain=None) -> np.ndarray:
    """Gortler et al.'s lumigraph: depth-corrected interpolation from the nearest views.

    Each desired ray is intersected with the depth proxy (the centre view's depth, carried to the
    new position by forward warping, nearest surface first); every nearby view is sampled where
    that point projects in it. A view whose own (warped) depth there is nearer by more than
    :data:`OCCLUSION_TOLERANCE_PX` sees an occluder and gets weight 0; the others are weighted
    as in the unstructured lumigraph (Buehler et al. 2001): the ``neighbours`` nearest visible
    views, w = (1 − dist/dist_{k+1})/dist (normalised), so a view at the desired position
    reproduces itself. For several views of one light field, :class:`LumigraphViewer` keeps
    what does not change between them (the same images).

    Parameters
    ----------
    lightfield : LightField
    x_mm, y_mm : float
        Position on the camera plane, mm, within the grid's extent.
    depth_m : array_like (H, W), optional
        The centre view's depth, metres; default the light field's own, else estimated
        (:func:`vrr.lightfield.depth.estimate_disparity`).
    neighbours : int
        How many visible views blend into each pixel.
    explain : callable, optional
        Called with one line saying where the depth came from.

    Returns
    -------
    ndarray, float32, (H, W, C)
    """
    viewer = LumigraphViewer(lightfield, depth_m=depth_m, neighbours=neighbours)
    return viewer.view(x_mm=x_mm, y_mm=y_mm, explain=explain)


class LumigraphViewer:
    """The lumigraph of :func:`lumigraph_view`, prepared for many new views of one light field.

    What does not change between views is kept: the centre view's disparity (given, the light
    field's own, or estimated once), and each data view's own disparity map (forward-warped the
    first time a view is a candidate; the occlusion test's). A new view then warps the disparity
    once to its position and makes one compiled pass over its pixels
    (:func:`vrr.lightfield.warp.lumigraph_blend`): per pixel, the candidate views nearest first
    until k + 1 see the point (bilinear taps of their own maps), then the weights and the colour
    taps of those before the cut-off. Samples are bilinear in float32 arithmetic. Memory: one
    (H, W) float32 map per data view used.

    Parameters
    ----------
    lightfield : LightField
    depth_m : array_like (H, W), optional
        The centre view's depth, metres (default as in :func:`lumigraph_view`).
    neighbours : int
        How many visible views blend into each pixel.
    threads : int
        Threads for a view's pass over its pixels (strips of rows).
    """

    def __init__(self, lightfield: LightField, *, depth_m=None, neighbours: int = 4,
                 threads: int = 1):
        if not isinstance(lightfield, LightField):
            raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                                f"{type(lightfield).__name__}")
        self.lightfield = lightfield
        self.neighbours = check_count(neighbours, "neighbours")
        self.threads = check_count(threads, "threads")
        self.disparity, self.source = centre_disparity(lightfield, depth_m)
        self.own_maps = {}  # (r, c) -> the view's own disparity, (H·W,) float32
        lf = lightfield
        # every view's slot; the memory of one is taken when it is first written
        self._own = np.empty((lf.rows, lf.cols, lf.height, lf.width), np.float32)

    def own_disparity(self, r: int, c: int) -> np.ndarray:
        """View (r, c)'s own disparity map, (H, W) float32 (the centre map forward-warped)."""
        if (r, c) not in self.own_maps:
            pos = self.lightfield.positions_mm()[r, c] / self.lightfield.baseline_mm
            self._own[r, c] = forward_warp_disparity(self.disparity, steps_x=pos[0],
                                                     steps_y=pos[1])
            self.own_maps[r, c] = self._own[r, c].ravel()
        return self._own[r, c]

    def view(self, *, x_mm: float, y_mm: float, explain=None) -> np.ndarray:
        """The new view at (x, y) mm on the camera plane: (H, W, C) float32."""
        from vrr.lightfield.warp import lumigraph_blend  # compiled loops (numba)

        lf = self.lightfield
        x, y, sx, sy = _check(lf, x_mm, y_mm)
        k = self.neighbours
        if explain is not None:
            explain(f"lumigraph at ({x:g}, {y:g}) mm from the {k} nearest visible views; depth: "
                    f"{self.source}")
        target = forward_warp_disparity(self.disparity, steps_x=sx, steps_y=sy)
        pos = lf.positions_mm() / lf.baseline_mm  # view positions in steps
        order = sorted((float(np.hypot(pos[r, c, 0] - sx, pos[r, c, 1] - sy)), r, c)
                       for r in range(lf.rows) for c in range(lf.cols))
        order = order[:max(k + 1, min(len(order), 4 * k + 4))]  # farther views never needed
        for _, r, c in order:
            self.own_disparity(r, c)
        order = [(d, r, c, sx - pos[r, c, 0], sy - pos[r, c, 1]) for d, r, c in order]
        return lumigraph_blend(target, lf.views, self._own, order, neighbours=k,
                               tolerance_px=OCCLUSION_TOLERANCE_PX, threads=self.threads)


__all__ = ["bilinear_view", "levoy_view", "lumigraph_view", "LumigraphViewer",
           "OCCLUSION_TOLERANCE_PX"]
