"""Depth from a light field (plane sweep), and disparity maps carried from view to view.

Disparities are px per view step (docs/conventions.md, section 16): d = b/1000·f_px·(1/z − 1/F).
:func:`estimate_depth` sweeps fronto-parallel planes: at each candidate disparity every view is
sheared onto the centre view, and the cost of a pixel is the mean absolute colour difference to
the centre view, box-averaged over a small window, taken over the better of four half-apertures
(left, right, upper, lower views): an occluder near a pixel hides it from the views on one side
only, so one half still agrees. The best candidate is refined by a parabola through its
neighbours' costs. Its accuracy on the test scenes is in docs/lightfield.md.
"""

from __future__ import annotations

import numpy as np

from vrr.checks import MIN_DEPTH_M
from vrr.checks import count as check_count
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.lightfield.field import LightField
from vrr.lightfield.resample import box_blur

#: Default range of candidate disparities, px per view step: the HCI benchmark's scenes lie
#: within about ±4 px.
DISPARITY_RANGE_PX = (-4.0, 4.0)

#: Gaussian blur of the views before the sweep, px (σ).
_PREFILTER_SIGMA_PX = 1.0


def forward_warp_disparity(disparity_px, *, steps_x: float, steps_y: float) -> np.ndarray:
    """The centre view's disparity map as seen from the camera-plane point (x, y) = (steps_x,
    steps_y)·b: each pixel moves to (column − steps_x·d, row + steps_y·d) and the nearest
    surface (largest d) wins where several land (each lands on the up to four pixels around its
    point, so a stretched surface leaves no cracks); pixels no surface reaches (disocclusions)
    take the farthest neighbouring value (what is uncovered lies behind), ring by ring inwards.
    (H, W) float32."""
    d = np.asarray(disparity_px, dtype=np.float32)
    if steps_x == 0 and steps_y == 0:
        return d.copy()
    from vrr.lightfield.warp import forward_warp  # compiled loops (numba): loaded when used

    return forward_warp(d, steps_x, steps_y)


class _FourierShifter:
    """Sub-pixel translations of views by the Fourier shift theorem (exact for band-limited
    content), on views padded by edge replication so the period's seam stays outside."""

    def __init__(self, views, max_shift: float):
        from scipy import fft

        self.fft = fft
        self.pad = int(np.ceil(max_shift)) + 2
        p = self.pad
        rows, cols, self.h, self.w = views.shape[:4]
        hp, wp = self.h + 2 * p, self.w + 2 * p
        # single precision throughout: 9×9 views of 512² RGB take 0.3 GB of spectra
        self.spectra = np.empty((rows, cols, hp, wp // 2 + 1, views.shape[4]), np.complex64)
        for r in range(rows):
            for c in range(cols):
                padded = np.pad(views[r, c], ((p, p), (p, p), (0, 0)), mode="edge")
                self.spectra[r, c] = fft.rfft2(padded.astype(np.float32), axes=(0, 1))
        self.fy = np.fft.fftfreq(hp).astype(np.float32)[:, None, None]
        self.fx = np.fft.rfftfreq(wp).astype(np.float32)[None, :, None]
        self.shape = (hp, wp)

    def shifted(self, r, c, dx, dy) -> np.ndarray:
        phase = np.exp(np.complex64(-2j * np.pi) * (self.fx * np.float32(dx)
                                                     + self.fy * np.float32(dy)))
        out = self.fft.irfft2(self.spectra[r, c] * phase, s=self.shape, axes=(0, 1))
        p = self.pad
        return np.ascontiguousarray(out[p:p + self.h, p:p + self.w], dtype=np.float32)


def estimate_disparity(lightfield: LightField, *, disparity_range_px=DISPARITY_RANGE_PX,
                       step_px: float = 0.25, window_px: int = 5) -> np.ndarray:
    """The centre view's disparity, px per view step, by the plane sweep of the module notes.

    Parameters
    ----------
    lightfield : LightField
    disparity_range_px : (float, float)
        Candidates from the first to the second, px per view step.
    step_px : float
        Candidate spacing, px per view step (refined below it by a parabola fit).
    window_px : int
        Side of the box the costs are averaged over, pixels (odd).

    Returns
    -------
    ndarray, float32, (H, W)
    """
    if not isinstance(lightfield, LightField):
        raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                            f"{type(lightfield).__name__}")
    try:
        lo, hi = (float(v) for v in disparity_range_px)
    except (TypeError, ValueError):
        raise VrrInputError(f"`disparity_range_px` must be (low, high) px; got "
                            f"{disparity_range_px!r}") from None
    if not lo < hi:
        raise VrrInputError(f"`disparity_range_px` must be (low, high) with low < high; got "
                            f"{disparity_range_px!r}")
    step = check_number(step_px, "step_px", "px")
    window = check_count(window_px, "window_px")
    candidates = np.arange(lo, hi + step / 2, step)
    lf = lightfield
    r0, c0 = lf.centre_index
    centre = lf.centre_view
    halves = [(lambda r, c: c <= c0), (lambda r, c: c >= c0), (lambda r, c: r <= r0),
              (lambda r, c: r >= r0)]
    others = [(r, c) for r in range(lf.rows) for c in range(lf.cols) if (r, c) != (r0, c0)]
    if not others:
        raise VrrInputError("`lightfield` has one view; depth needs two or more")
    # a light blur first: the sweep then compares smooth images, whose shifted copies are alike
    # however the views were sampled (pixel-integrated, or point samples of an interpolant)
    from scipy.ndimage import gaussian_filter

    smooth = gaussian_filter(lf.views, (0, 0, _PREFILTER_SIGMA_PX, _PREFILTER_SIGMA_PX, 0),
                             mode="nearest")
    centre = smooth[r0, c0]
    shifter = _FourierShifter(smooth, max_shift=max(abs(lo), abs(hi)) * max(r0, c0) + 2)
    cost = np.empty((len(candidates),) + centre.shape[:2], np.float32)
    for j, d in enumerate(candidates):
        sums = np.zeros((4,) + centre.shape[:2], np.float32)
        counts = np.zeros(4, np.float32)
        for r, c in others:
            # bring view (r, c) onto the centre view for a point of disparity d (a band-limited
            # shift: linear interpolation would smooth every candidate but d = 0, and bias the
            # sweep towards whole-pixel shifts)
            moved = shifter.shifted(r, c, (c - c0) * d, (r - r0) * d)
            diff = np.abs(moved - centre).mean(axis=2)
            for i, inside in enumerate(halves):
                if inside(r, c):
                    sums[i] += diff
                    counts[i] += 1
        with np.errstate(invalid="ignore"):
            per_half = sums / np.maximum(counts, 1)[:, None, None]
        per_half[counts == 0] = np.inf
        best = per_half.min(axis=0)
        best = box_blur(box_blur(best[..., None], window, 0), window, 1)[..., 0]
        cost[j] = best
    k = np.argmin(cost, axis=0)
    disparity = candidates[k].astype(np.float32)
    inner = (k > 0) & (k < len(candidates) - 1)
    kk = np.clip(k, 1, len(candidates) - 2)
    take = np.take_along_axis
    c_m = take(cost, (kk - 1)[None], 0)[0]
    c_0 = take(cost, kk[None], 0)[0]
    c_p = take(cost, (kk + 1)[None], 0)[0]
    curvature = c_m - 2 * c_0 + c_p
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.where(curvature > 0, 0.5 * (c_m - c_p) / curvature, 0.0)
    disparity = np.where(inner, disparity + np.clip(offset, -0.5, 0.5) * step, disparity)
    return disparity.astype(np.float32)


def estimate_depth(lightfield: LightField, **options) -> np.ndarray:
    """The centre view's depth, metres (H, W) float32, from :func:`estimate_disparity` (same
    options): z = 1/(d·1000/(b·f_px) + 1/F), at least 1 cm, inf where 1/z ≤ 0."""
    d = estimate_disparity(lightfield, **options)
    z = np.asarray(lightfield.depth_of_disparity(d), dtype=np.float64)
    return np.maximum(z, MIN_DEPTH_M).astype(np.float32)


def centre_disparity(lightfield: LightField, depth_m=None) -> tuple[np.ndarray, str]:
    """The centre view's disparity map and where it came from: ``depth_m`` if given, else the
    light field's own depth, else the plane sweep (:func:`estimate_disparity`)."""
    if depth_m is not None:
        from vrr.lightfield.field import check_depth_map

        depth = check_depth_map(depth_m, (lightfield.height, lightfield.width), "`depth_m`")
        return np.asarray(lightfield.disparity_px(depth), np.float32), "given depth"
    if lightfield.depth_m is not None:
        return np.asarray(lightfield.disparity_px(lightfield.depth_m), np.float32), \
            "the light field's depth"
    return estimate_disparity(lightfield), "depth estimated by plane sweep"


__all__ = ["forward_warp_disparity", "estimate_disparity", "estimate_depth", "centre_disparity",
           "DISPARITY_RANGE_PX"]
