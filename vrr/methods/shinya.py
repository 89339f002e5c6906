"""Shinya's ray distribution buffer: per pixel, lens-direction slots filled with a depth test.

Shinya (1994) post-filters a pinhole image with a depth buffer so that occlusion survives the blur
(Barsky et al. 2003, §3): every output pixel p holds a *ray distribution buffer* (RDB) of M slots,
one per direction through the lens, the directions spread uniformly over the aperture. Each pixel
q whose circle of confusion covers p sends its colour to the slot of the lens direction joining
them, and a slot keeps the nearest (smallest depth) of what reaches it; the output is the average
over the slots. An in-focus occluder then stays opaque: its own rays land on its own pixels, are
nearer than any blurred background ray that reaches them, and win every slot (the survey's
Figure 4, right).

Here the slots are the optics' lens samples (:meth:`vrr.optics.camera.Optics.rays`: M points of the
sunflower spiral over the aperture, :func:`vrr.methods.reference.pupil_samples`), and each slot m is
filled in one vectorised step: every pixel q, of defocus ΔD_q, lands at
``round(q − o_m(q))`` with the parallax ``o_m(q) = (g_m + ΔD_q·u_m)·1e-3 / pitch`` pixels (lens
point u_m in mm, for a thin lens g = 0; an eye adds its wavefront slope g_m and, per channel, its
chromatic defocus) — exactly the rays :func:`vrr.methods.reference.render_reference` traces, in the
patient view. The depth test is a z-buffer per slot: pixels are ranked near to far once (depth,
then position, so ties are deterministic) and ``numpy.minimum.at`` keeps the lowest rank landing
on each pixel. So on a plane at one depth every slot is a shift of the image and the result is
the reference's accumulation with M rays: the convolution with the M-point sampled circle
(slot-sampling error, ``tests/test_methods.py``); with M → ∞ the pixel-integrated disc.

Empty slots. A slot no pixel reaches (behind a blurred occluder's edge, where the RGB-D image
holds no background) keeps Shinya's initial value, the pixel's own colour (his stage two fills
the RDB with copies of the pixel). The copies serve only as that fallback and do not take part
in the depth test: a copy tested at the pixel's own depth would hide the farther rays that the
lens point really sees past a blurred near object.

Differences from the survey's wording: the survey examines, for each p, the pixels inside *p's*
circle of confusion; here each q is spread over *its own* circle (a scatter), so a blurred
foreground also spreads over an in-focus background, whose own circle would not reach it. A ray
is assigned to the slot of its lens point rather than to the nearest stored direction (the same
thing for the sample set used). The image is extended beyond the frame by replicating its edge
pixels (colour and depth), as in the other methods.

Cost: M passes over the (edge-padded) frame, each a few array operations and one
``numpy.minimum.at``, per channel group when an eye's chromatic defocus separates the channels.
Plain numpy is fast enough, no JIT needed: on ``benchmarks/methods.py``'s 512² scene (2 shared
cores) 48 slots take 0.43 s with a thin lens, whatever the blur size (0.43 s with circles up to
44 px as with 17 px), and 0.85 s for an eye with chromatic aberration (three channel groups).

References
----------
- Shinya, M. (1994). Post-filtering for depth of field simulation with ray distribution buffer.
  Proc. Graphics Interface '94, 59–66.
- Barsky, B. A., Horn, D. R., Klein, S. A., Pang, J. A., Yu, M. (2003). Camera models and optical
  systems used in computer graphics: part II, image-based techniques. ICCSA 2003, §3, Fig. 4.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from vrr.checks import callables, count
from vrr.errors import VrrInputError
from vrr.methods.common import check_optics, to_image, visible_scene

#: Default number of lens-direction slots per pixel (the survey's RDBs hold tens of rays).
DEFAULT_SLOTS = 48


def shinya(scene, optics, *, n_slots: int = DEFAULT_SLOTS, seed: int = 0,
           explain: Callable | None = None, progress: Callable | None = None) -> np.ndarray:
    """Shinya's ray distribution buffer (module notes).

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        The scene (a layered one is flattened to its visible RGB-D image first).
    optics : vrr.optics.camera.Optics
        Gives ΔD per pixel and the lens samples (their displacement per diopter).
    n_slots : int
        Lens-direction slots per pixel, M ≥ 1.
    seed : int
        0: the plain sunflower spiral; > 0: a randomised replica of it
        (:func:`vrr.methods.reference.pupil_samples`).
    explain, progress : callable, optional
        ``explain(line)`` receives the set-up; ``progress(done, total)`` after each slot.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light: per pixel the weighted mean of its slots' colours.
    """
    s = visible_scene(scene)
    check_optics(optics)
    callables(explain=explain, progress=progress)
    n = count(n_slots, "n_slots")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise VrrInputError(f"`seed` must be a whole number ≥ 0; got {seed!r}")
    height, width, channels = s.rgb.shape
    rays = optics.rays(n, channels=channels, seed=int(seed))
    dmap = optics.defocus_map(s.depth_m)
    k = 1e-3 / s.pixel_pitch_rad  # pixels per mrad

    # How far a pixel can land from where it is: the offset is affine in ΔD, so its extremes lie
    # at the map's extremes; sources that far beyond the frame are edge replicas.
    ends = np.array([dmap.min(), dmap.max()])[None, :, None] + rays.defocus_d[:, None, :]
    reach_r = np.abs(k * (rays.gy[:, None, None] + ends * rays.uy[:, None, None])).max()
    reach_c = np.abs(k * (rays.gx[:, None, None] + ends * rays.ux[:, None, None])).max()
    pad_r, pad_c = int(math.ceil(reach_r)) + 1, int(math.ceil(reach_c)) + 1
    pads = ((pad_r, pad_r), (pad_c, pad_c))
    depth_p = np.pad(np.asarray(s.depth_m, np.float64), pads, mode="edge")
    dmap_p = np.pad(dmap, pads, mode="edge")
    colour = np.ascontiguousarray(np.moveaxis(s.rgb, -1, 0)).reshape(channels, -1)
    colour_p = np.stack([np.pad(s.rgb[..., c], pads, mode="edge").ravel()
                         for c in range(channels)])
    # Near-to-far rank of every (padded) source pixel: the depth test compares ranks.
    by_rank = np.argsort(depth_p.ravel(), kind="stable")
    size = by_rank.size
    rank = np.empty(size, np.int64)
    rank[by_rank] = np.arange(size)
    rank = rank.reshape(depth_p.shape)
    rows = (np.arange(depth_p.shape[0]) - pad_r).astype(np.float64)[:, None]
    cols = (np.arange(depth_p.shape[1]) - pad_c).astype(np.float64)[None, :]
    if explain is not None:
        explain(optics.describe())
        explain(f"shinya: {n} lens-direction slots per pixel (sunflower spiral, seed {seed}), "
                f"nearest ray per slot by depth, empty slots keep the pixel's own colour; frame "
                f"edge-replicated {pad_r}×{pad_c} px")

    acc = np.zeros((channels, height * width), np.float64)
    total = np.zeros(channels, np.float64)
    best = np.empty(height * width, np.int64)
    for m in range(n):
        groups: dict[float, list[int]] = {}
        for ch in range(channels):
            groups.setdefault(float(rays.defocus_d[m, ch]), []).append(ch)
        for extra, chans in groups.items():
            d = dmap_p + extra if extra else dmap_p
            tr = np.floor(rows - k * (rays.gy[m] + d * rays.uy[m]) + 0.5)
            tc = np.floor(cols - k * (rays.gx[m] + d * rays.ux[m]) + 0.5)
            valid = (tr >= 0) & (tr < height) & (tc >= 0) & (tc < width)
            target = (tr[valid] * width + tc[valid]).astype(np.intp)
            best.fill(size)
            np.minimum.at(best, target, rank[valid])
            filled = best < size
            source = by_rank[best[filled]]
            for ch in chans:
                slot = colour[ch].astype(np.float64)
                slot[filled] = colour_p[ch, source]
                acc[ch] += rays.weight[m, ch] * slot
        total += rays.weight[m]
        if progress is not None:
            progress(m + 1, n)
    acc /= total[:, None]
    return to_image(acc.reshape(channels, height, width))


__all__ = ["shinya", "DEFAULT_SLOTS"]
