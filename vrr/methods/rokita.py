"""Rokita's fast depth of field: a large circle of confusion as repeated 3×3 convolutions.

Rokita (1993) replaces the convolution with a large circle of confusion by many passes of a small
3×3 filter, which hardware (and a CPU's cache) runs fast; a human hardly tells the result from the
single large filter (Barsky et al. 2003, §2). The passes here are the binomial filter
``[1, 2, 1]/4 ⊗ [1, 2, 1]/4`` (per-axis variance :data:`PASS_VARIANCE` = ½ px²). n passes have
variance n/2 per axis; the number of passes is chosen from the blur size so that the result has
the circle of confusion's second moment: a uniform disc d pixels across has ``σ² = d²/16`` per
axis, so ``n = ⌊d²/8⌋`` passes and one last pass ``[a, 1 − 2a, a]`` (separable, variance 2a,
a ∈ [0, ¼)) makes up the remainder exactly (:func:`passes_for`). The diameter is the optics'
:meth:`~vrr.optics.camera.Optics.blur_diameter_rad` (for an eye: pupil·|ΔD − best focus|, the
scene's defocus plus the eye's own refraction, as its PSFs have it; its higher-order aberrations
and chromatic blur not counted — Rokita's blur is isotropic and shape-free by construction).

How far from a uniform disc
    By the central limit theorem the n-pass kernel tends to a Gaussian of σ = d/4, not to the
    disc: same centroid and second moment, but no sharp rim. The L1 distance ``Σ|K_n − K_disc|``
    to the pixel-integrated disc (:func:`vrr.optics.camera.disc_kernel`), from
    :func:`disc_distance`:

    ==============  =====  =====  =====  =====  =====  =====  =====
    diameter (px)   1      2      4      8      16     32     64
    passes n        0      0      2      8      32     128    512
    L1 to the disc  0.242  0.488  0.267  0.454  0.523  0.550  0.564
    ==============  =====  =====  =====  =====  =====  =====  =====

    It tends to 0.578, the L1 distance between a uniform disc and the Gaussian of the same second
    moment in the continuum, ``1 − ln 2 + 2/e²`` (the Gaussian exceeds the disc inside
    ``r/R = √(ln 2 / 2)`` and beyond the rim), the gap halving with each doubling of the circle
    (below 4 px the pixel grid shapes both kernels, and one fractional pass is a poor disc). By
    Young's inequality an image blurred this way differs from the disc blur by at most that
    fraction of its contrast; the RMS difference is far smaller (edges ramp in more gradually,
    and mid-frequency texture keeps more contrast than under the disc, whose transfer function
    has zeros and negative lobes).

Per-pixel blur, Rokita's layered way
    The defocus map is binned as in :mod:`vrr.methods.potmesil` (premultiplied planes ``w·c`` and
    ``w`` per bin, each pixel shared between two bins); bin k needs ``n_k`` passes. The sum
    ``Σ_k K^{n_k}·P_k`` is evaluated Horner-fashion: start with the bins of the most passes, pass
    the accumulator down to the next bin's count, add that bin, and so on, so the whole image costs
    ``max n_k`` passes, however many bins (each bin's own fractional pass is applied to it alone).
    The colour sum is then divided by the weight sum: a normalised scatter, with Potmesil and
    Chakravarty's occlusion defects (translucent in-focus foregrounds).

Borders: the frame is extended by its edge pixels, ``PAD_SIGMAS`` σ of the largest blur deep
(or the exact reach of the passes, n px, when smaller); beyond that the passes repeat their own
edge value, an error below 10⁻⁷ of the image range at 6 σ.

Speed (numpy/scipy, 2 shared cores; ``benchmarks/methods.py``'s 512² scene): each pass costs two
3-tap correlations of the C + 1 planes (``scipy.ndimage.correlate1d``), and the number of passes
grows as the square of the blur: 0.27 s for circles up to 17 px (37 passes), 1.8 s up to 44 px
(237 passes), where Potmesil's FFT per bin takes 0.07–0.09 s. Rokita's method is fast on 3×3
hardware, not on an FFT machine.

References
----------
- Rokita, P. (1993). Fast generation of depth of field effects in computer graphics. Computers &
  Graphics 17(5), 593–595.
- Rokita, P. (1996). Generating depth-of-field effects in virtual reality applications. IEEE
  Computer Graphics and Applications 16(2), 18–21.
- Barsky, B. A., Horn, D. R., Klein, S. A., Pang, J. A., Yu, M. (2003). Camera models and optical
  systems used in computer graphics: part II, image-based techniques. ICCSA 2003, §2.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.ndimage import correlate1d

from vrr.checks import callables, number
from vrr.engine.slicing import plan_slices
from vrr.methods.common import (
    check_optics,
    clip_to_input,
    step_option,
    to_image,
    visible_scene,
)
from vrr.optics.camera import disc_kernel

#: Per-axis variance of one binomial 3×3 pass, px².
PASS_VARIANCE = 0.5

#: The binomial pass, per axis.
PASS_TAPS = np.array([0.25, 0.5, 0.25], np.float32)

#: Depth of the edge-replicated border, in σ of the largest blur (module notes).
PAD_SIGMAS = 6.0


def passes_for(diameter_px) -> tuple[int, float]:
    """``(n, a)``: n binomial passes and the last pass ``[a, 1 − 2a, a]`` for a circle d px across.

    ``n·½ + 2a = d²/16``, the disc's per-axis second moment (px²); 0 ≤ a < ¼. Domain: d ≥ 0.
    """
    d = number(diameter_px, "diameter_px", "pixels", positive=False)
    variance = d * d / 16.0
    n = int(math.floor(variance / PASS_VARIANCE + 1e-12))
    a = max(0.0, (variance - n * PASS_VARIANCE) / 2.0)
    return n, a


def _pass(planes: np.ndarray, taps: np.ndarray, tmp: np.ndarray, mode: str) -> None:
    """One separable 3-tap pass over the last two axes of ``planes``, in place."""
    correlate1d(planes, taps, axis=-2, mode=mode, output=tmp)
    correlate1d(tmp, taps, axis=-1, mode=mode, output=planes)


def rokita_kernel(diameter_px) -> np.ndarray:
    """The kernel the passes for a circle ``diameter_px`` across amount to: float64, sum 1.

    (2n + 3) square for n passes (the last, fractional pass reaching one pixel more).
    """
    n, a = passes_for(diameter_px)
    half = n + 1
    k = np.zeros((2 * half + 1, 2 * half + 1))
    k[half, half] = 1.0
    tmp = np.empty_like(k)
    if a > 0:
        _pass(k, np.array([a, 1 - 2 * a, a]), tmp, "constant")
    for _ in range(n):
        _pass(k, PASS_TAPS.astype(np.float64), tmp, "constant")
    return k / k.sum()


def disc_distance(diameter_px) -> float:
    """L1 distance ``Σ|K_rokita − K_disc|`` (0 … 2) to the pixel-integrated uniform disc."""
    k = rokita_kernel(diameter_px)
    disc = disc_kernel(diameter_px)
    n = max(k.shape[0], disc.shape[0])
    return float(np.abs(_centre_pad(k, n) - _centre_pad(disc, n)).sum())


def _centre_pad(k, n):
    p = (n - k.shape[0]) // 2
    return np.pad(k, p)


def rokita(scene, optics, *, step_d=None, explain: Callable | None = None,
           progress: Callable | None = None) -> np.ndarray:
    """Per-pixel blur by repeated 3×3 passes, normalised (module notes).

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        The scene (a layered one is flattened first).
    optics : vrr.optics.camera.Optics
        Gives ΔD per pixel and the circle of confusion's diameter (only its size is used).
    step_d : float, optional
        Defocus bin width, D (default: the optics'
        :meth:`~vrr.optics.camera.Optics.default_step_d`).
    explain, progress : callable, optional
        ``explain(line)`` receives the bins and passes; ``progress(done, total)`` after each
        group of passes.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light, within each channel's input range.
    """
    s = visible_scene(scene)
    check_optics(optics)
    callables(explain=explain, progress=progress)
    pitch = s.pixel_pitch_rad
    step = step_option(step_d, optics, pitch)
    height, width, channels = s.rgb.shape
    plan = plan_slices(optics.defocus_map(s.depth_m), step_d=step)
    diameters = [float(optics.blur_diameter_px(sl.defocus_d, pixel_pitch_rad=pitch))
                 for sl in plan.slices]
    passes = [passes_for(d) for d in diameters]
    n_max = max(n for n, _ in passes)
    sigma_max = max(diameters) / 4.0
    pad = min(n_max, int(math.ceil(PAD_SIGMAS * sigma_max))) + 1
    if explain is not None:
        explain(optics.describe())
        explain(f"rokita: {len(plan.slices)} defocus bin(s) {step:.4g} D apart, up to {n_max} "
                f"binomial 3×3 pass(es) (circle up to {max(diameters):.2f} px across), frame "
                f"edge-replicated {pad} px deep; normalised scatter (no occlusion)")
    colour = np.ascontiguousarray(np.moveaxis(s.rgb, -1, 0))
    acc = np.zeros((channels + 1, height + 2 * pad, width + 2 * pad), np.float32)
    tmp = np.empty_like(acc)
    order = sorted(range(len(plan.slices)), key=lambda i: -passes[i][0])
    groups = sorted({n for n, _ in passes}, reverse=True)
    done_passes = 0
    for gi, n in enumerate(groups):
        for i in order:
            if passes[i][0] == n:
                _add_bin(acc, colour, plan.slices[i], passes[i][1], pad)
        following = groups[gi + 1] if gi + 1 < len(groups) else 0
        for _ in range(n - following):
            _pass(acc, PASS_TAPS, tmp, "nearest")
        done_passes += n - following
        if progress is not None:
            progress(gi + 1, len(groups))
    out = acc[:, pad:pad + height, pad:pad + width]
    total, weight = out[:channels], np.maximum(out[channels:], np.float32(1e-12))
    total = total / weight
    return to_image(clip_to_input(total, colour))


def _add_bin(acc, colour, sl, a, pad):
    """Add one bin's planes (w·c, w), edge-replicated at the frame edges and given its own
    fractional pass, to the accumulator (frame offset by ``pad``)."""
    channels, height, width = colour.shape
    r0, r1, c0, c1 = sl.box
    w = sl.weight_map()
    planes = np.empty((channels + 1, r1 - r0, c1 - c0), np.float32)
    np.multiply(colour[:, r0:r1, c0:c1], w, out=planes[:channels])
    planes[channels] = w
    # Edge replication to the accumulator's border where the box touches the frame edge, and one
    # pixel of zeros elsewhere for the fractional pass's spill.
    top, bottom = (pad if r0 == 0 else 1), (pad if r1 == height else 1)
    left, right = (pad if c0 == 0 else 1), (pad if c1 == width else 1)
    planes = np.pad(planes, ((0, 0), (top, bottom), (left, right)), mode="edge")
    if r0 != 0:
        planes[:, 0] = 0.0
    if r1 != height:
        planes[:, -1] = 0.0
    if c0 != 0:
        planes[:, :, 0] = 0.0
    if c1 != width:
        planes[:, :, -1] = 0.0
    if a > 0:
        _pass(planes, np.array([a, 1 - 2 * a, a], np.float32), np.empty_like(planes), "constant")
    # The planes' first row is frame row r0 − top, i.e. accumulator row pad + r0 − top (≥ 0, and
    # it ends within the accumulator: a 1-px zero rim only where the box leaves room for it).
    a0, b0 = pad + r0 - top, pad + c0 - left
    acc[:, a0:a0 + planes.shape[1], b0:b0 + planes.shape[2]] += planes


__all__ = ["rokita", "passes_for", "rokita_kernel", "disc_distance", "PASS_VARIANCE",
           "PASS_TAPS", "PAD_SIGMAS"]
