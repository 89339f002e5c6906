"""Tiles: a render over tiles whose overlap covers how far a pixel depends on the scene.

Memory then scales with the tile, not the frame; the result equals the untiled render
(tests/test_tiles.py).
"""

from __future__ import annotations

import numpy as np

from vrr.checks import count
from vrr.engine.blur import crop_kernel
from vrr.engine.composite import render_slices
from vrr.engine.slicing import plan_slices
from vrr.errors import VrrInputError

#: How far, in kernel radii, a rendered pixel can depend on the scene: its own blur, the blur of
#: the layers that show through a blurred occluder, and the reconstruction behind it.
TILE_REACH_RADII = 3

#: The most times over that tiles with their margins may render the frame (tiles much smaller
#: than their margins are refused: they would take hours).
MAX_TILE_OVERHEAD = 50


def render_tiled(rgb, defocus_d, kernel_for, *, tile_px, step_d=0.125, shared_kernel=False,
                 crop_energy=0.999, progress=None, explain=None, **kwargs):
    """:func:`vrr.engine.composite.render_slices` over tiles with an overlap that covers its reach.

    Each tile of ``tile_px``² pixels is rendered with a margin of ``TILE_REACH_RADII`` times the
    largest cropped kernel radius of the whole scene's slices (the same kernels everywhere), and
    its centre kept; only the frame's own borders are edge-replicated. The result equals the
    untiled render wherever no hidden part is reconstructed from further away than the margin
    (tests/test_tiles.py forces small tiles on a small image). Memory then scales with the tile.

    Parameters
    ----------
    rgb, defocus_d, kernel_for, step_d, shared_kernel, crop_energy, kwargs
        As for :func:`vrr.engine.composite.render_slices`.
    tile_px : int
        Tile side, pixels (≥ 1).
    """
    tile_px = count(tile_px, "tile_px")
    rgb = np.asarray(rgb, dtype=np.float32)
    h, w = defocus_d.shape
    plan = plan_slices(defocus_d, step_d=step_d)
    radius = 0
    for sl in plan.slices:
        for c in ([None] if shared_kernel else range(rgb.shape[2])):
            k = crop_kernel(kernel_for(sl.defocus_d, c), energy=crop_energy)
            radius = max(radius, k.shape[0] // 2)
    margin = TILE_REACH_RADII * radius + 1
    tiles = [(r0, c0) for r0 in range(0, h, tile_px) for c0 in range(0, w, tile_px)]
    work = sum((min(h, r0 + tile_px + margin) - max(0, r0 - margin))
               * (min(w, c0 + tile_px + margin) - max(0, c0 - margin)) for r0, c0 in tiles)
    if work > MAX_TILE_OVERHEAD * h * w:  # tiles far smaller than their margins: hours
        raise VrrInputError(f"`tile_px` {tile_px}: each tile is rendered with a margin of "
                            f"{margin} px (this scene's blur), so tiles of {tile_px} px would "
                            f"render the frame {work / (h * w):.0f} times over; give a tile "
                            f"of at least {2 * margin} px, or no tiles")
    if explain is not None:
        explain(f"tiles: {len(tiles)} of {tile_px}² px with a margin of {margin} px "
                f"({TILE_REACH_RADII} × the largest kernel radius, {radius} px)")
    out = np.empty_like(rgb)
    for i, (r0, c0) in enumerate(tiles):
        r1, c1 = min(r0 + tile_px, h), min(c0 + tile_px, w)
        R0, R1 = max(0, r0 - margin), min(h, r1 + margin)
        C0, C1 = max(0, c0 - margin), min(w, c1 + margin)
        part = render_slices(rgb[R0:R1, C0:C1], defocus_d[R0:R1, C0:C1], kernel_for,
                             step_d=step_d, shared_kernel=shared_kernel,
                             crop_energy=crop_energy, **kwargs)
        out[r0:r1, c0:c1] = part[r0 - R0:r1 - R0, c0 - C0:c1 - C0]
        if progress is not None:
            progress(i + 1, len(tiles))
    return out


__all__ = ["render_tiled", "TILE_REACH_RADII"]
