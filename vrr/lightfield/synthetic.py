"""Synthetic light fields from layered scenes: every view is the layers re-projected exactly.

A :class:`~vrr.scenes.layers.LayeredScene` is taken as seen from the centre view (its pixel pitch
gives f_px = 1/pitch). Each layer is a continuous surface whose colour and coverage are the
bilinear interpolants of its pixels (edge pixels replicated beyond the frame); a view at (x, y) mm
on the camera plane sees the layer point at centre-view pixel (u, v) at
(u − x/1000·f_px·g, v + y/1000·f_px·g), g = 1/z − 1/F (docs/conventions.md, section 16), and
composites the re-projected layers near over far with their coverage: occlusion is exact, and
what a nearer layer hides in the centre view shows where a view looks past it.
"""

from __future__ import annotations

import math
import os

import numpy as np

from vrr.checks import count as check_count
from vrr.checks import finite as check_finite
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.lightfield.aperture import APERTURES, aperture_weight
from vrr.lightfield.field import LightField
from vrr.lightfield.resample import sample
from vrr.scenes.layers import LayeredScene

#: Fixed-point iterations that invert a tilted layer's re-projection (exact for a plane after a
#: few: each halves the error at least while the shift's slope is below 1/2 px per px).
_ITERATIONS = 12


def _vergence_map(layer, focus_m: float) -> np.ndarray | float:
    g = layer.vergence_d
    return (g if np.isscalar(g) else np.asarray(g, np.float32)) - 1.0 / focus_m


def layered_view(scene: LayeredScene, *, x_mm: float, y_mm: float, focus_distance_m: float
                 ) -> np.ndarray:
    """The view of ``scene`` from (x, y) mm on the camera plane, zero disparity at
    ``focus_distance_m`` m: (H, W, C) float32, linear."""
    if not isinstance(scene, LayeredScene):
        raise VrrInputError(f"`scene` must be a vrr.LayeredScene; got {type(scene).__name__}")
    x = check_finite(x_mm, "x_mm", "mm")
    y = check_finite(y_mm, "y_mm", "mm")
    focus = check_number(focus_distance_m, "focus_distance_m", "metres", allow_inf=True)
    k = 1.0 / (1000.0 * scene.pixel_pitch_rad)  # px of shift per mm of offset per diopter
    h, w = scene.height, scene.width
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    out = np.zeros((h, w, scene.channels), np.float32)
    through = np.ones((h, w, 1), np.float32)
    for layer in scene.layers:
        g = _vergence_map(layer, focus)
        if np.isscalar(g):
            u, v = cols + x * k * g, rows - y * k * g
        else:
            u, v = cols.copy(), rows.copy()
            for _ in range(_ITERATIONS):
                gi = sample(g[..., None], u, v)[..., 0]
                u, v = cols + x * k * gi, rows - y * k * gi
        premultiplied = np.concatenate([layer.rgb * layer.alpha[..., None],
                                        layer.alpha[..., None]], axis=2)
        s = sample(premultiplied, u, v)
        out += through * s[..., :-1]
        through *= 1.0 - s[..., -1:]
    return out


def lightfield_from_layers(scene: LayeredScene, *, views=5, baseline_mm: float,
                           focus_distance_m: float, name: str | None = None) -> LightField:
    """A light field of ``scene``: a grid of views, each the layers re-projected exactly.

    Parameters
    ----------
    scene : LayeredScene
        As seen from the centre view; its pitch is the light field's.
    views : int or (int, int)
        Views per side (rows, cols), odd.
    baseline_mm : float
        View spacing, mm, > 0.
    focus_distance_m : float
        Depth of zero disparity, metres (> 0, inf allowed).

    Returns
    -------
    LightField
        With ``depth_m`` the centre view's depth (:meth:`LayeredScene.flatten`).
    """
    if isinstance(views, int | np.integer):
        views = (views, views)
    try:
        rows, cols = (check_count(v, "views") for v in views)
    except TypeError:
        raise VrrInputError(f"`views` must be an odd count or (rows, cols); got {views!r}") \
            from None
    if rows % 2 == 0 or cols % 2 == 0:
        raise VrrInputError(f"`views` must be odd per side (a centre view); got {views!r}")
    b = check_number(baseline_mm, "baseline_mm", "mm")
    focus = check_number(focus_distance_m, "focus_distance_m", "metres", allow_inf=True)
    shape = (rows, cols, scene.height, scene.width, scene.channels)
    need = 4 * math.prod(shape)
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # not on this system: let NumPy try
        have = math.inf
    if need > have:
        raise VrrInputError(f"`views` {rows}×{cols}: the light field would take "
                            f"{need / 2**30:.1f} GiB, more than this machine's "
                            f"{have / 2**30:.1f} GiB; give fewer views or a smaller scene")
    data = np.empty(shape, np.float32)
    for r in range(rows):
        for c in range(cols):
            data[r, c] = layered_view(scene, x_mm=(c - cols // 2) * b, y_mm=(rows // 2 - r) * b,
                                      focus_distance_m=focus)
    return LightField(data, b, scene.pixel_pitch_rad, focus, depth_m=scene.flatten().depth_m,
                      encoding=scene.encoding, name=scene.name if name is None else name)


def layered_lens_image(scene: LayeredScene, *, focus_m: float, aperture_mm: float,
                       aperture: str = "disc", samples: int = 33) -> np.ndarray:
    """The exact thin-lens image of ``scene``: a lens of ``aperture_mm`` at the centre view,
    focused at ``focus_m`` m, framed as the centre view (docs/conventions.md, section 16).

    The aperture is sampled on a ``samples`` × ``samples`` grid over its bounding square (cell
    centres), each sample the exact view from there with zero parallax at ``focus_m``, weighted
    by the aperture's shape; a ray-exact reference for refocusing, whose own error falls as
    the samples grow (neighbouring samples ≤ 1 px apart makes it continuous to the eye).
    (H, W, C) float32.
    """
    if aperture not in APERTURES:
        raise VrrInputError(f"`aperture` must be one of {', '.join(APERTURES)}; got "
                            f"{aperture!r}")
    a = check_number(aperture_mm, "aperture_mm", "mm")
    n = check_count(samples, "samples")
    reach = a / 2.0 if aperture != "gaussian" else 3.0 * a / 4.0
    offsets = ((np.arange(n) + 0.5) / n - 0.5) * 2.0 * reach
    out = np.zeros((scene.height, scene.width, scene.channels), np.float32)
    total = 0.0
    for y in offsets:
        for x in offsets:
            wk = float(aperture_weight(x, y, aperture_mm=a, aperture=aperture))
            if wk > 0:
                out += np.float32(wk) * layered_view(scene, x_mm=x, y_mm=y,
                                                     focus_distance_m=focus_m)
                total += wk
    return out / np.float32(total)


__all__ = ["layered_view", "lightfield_from_layers", "layered_lens_image"]
