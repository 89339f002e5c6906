"""Potmesil & Chakravarty's image-based blur: each pixel spread over its own circle of confusion.

Potmesil and Chakravarty (1981) blur a pinhole image with its depth buffer by spreading every pixel
q over its circle of confusion, weighted by the intensity distribution function (IDF) ``K_q``, and
dividing by the weights that reach each output pixel p::

    R(p) = Σ_q K_q(p − q)·c_q / Σ_q K_q(p − q)

(Barsky et al. 2003, §2). Nothing in it knows what lies behind what: a pixel's colour reaches p
whether or not something nearer covers the ray. Its defects therefore belong to the method and are
reproduced here on purpose: an in-focus black object in front of a blurred white background turns
translucent, brightening towards its border — at a bar pixel the background's spread weight B(p)
mixes with the bar's own, ``R = B/(1 + B)`` (the survey's Figure 4, left; ``tests/test_methods.py``
checks this formula) — and a blurred object in front of an in-focus one neither hides it nor
reveals anything behind it (only colours of the pinhole image appear).

Vectorised as grouped scatters. The defocus map is cut into bins at multiples of ``step_d``
(:func:`vrr.engine.slicing.plan_slices`), each pixel shared between the two bins around its defocus
by linear interpolation in diopters (weights 1 − f and f). Bin k holds the premultiplied planes
``w_k·c`` and ``w_k``; each is convolved (FFT, :mod:`vrr.engine.blur`) with the bin's kernel ``K_k``
and the results summed over bins, then the colour sum is divided by the weight sum.

Gather/scatter equivalence. The convolution ``(K * x)(p) = Σ_q K(p − q)·x_q`` of a bin's plane
*is* the scatter of each of its pixels q with the kernel centred on q (not the gather
``Σ_q K_p(q − p)·x_q`` with the output pixel's kernel): the identity holds for any kernel,
asymmetric ones (an eye's PSF in the patient view) included, because the kernel is applied as a
convolution, not a correlation. Summed over bins it is Potmesil's scatter with ``K_q`` the
interpolated kernel ``(1 − f)·K_k + f·K_{k+1}`` of pixel q; with a one-depth scene and ΔD on a
bin every pixel has the same kernel and the result is exactly the convolution of the image with
it (edge-replicated frame, as in :mod:`vrr.engine.composite`).

Bins. With a thin lens the default bin width makes the circle of confusion grow by at most
:data:`vrr.optics.camera.BIN_DIAMETER_PX` (½ px of diameter) from bin to bin (never wider than 1/8
D); with an eye, 1/8 D (each bin costs a PSF per channel). An eye's kernel for a bin is its PSF
with the bin's ΔD added to its coefficients, so it holds the eye's own refraction, as the slices'
kernels do (``tests/test_methods.py`` compares the blur of a −3 D myope). Cost: one FFT of the
bin's bounding box (grown by the kernel radius) per bin; memory, the frame's sums plus one box.

References
----------
- Potmesil, M., Chakravarty, I. (1981). A lens and aperture camera model for synthetic image
  generation. SIGGRAPH '81, 297–305; (1982) Synthetic image generation with a lens and aperture
  camera model. ACM Trans. Graphics 1(2), 85–108.
- Barsky, B. A., Horn, D. R., Klein, S. A., Pang, J. A., Yu, M. (2003). Camera models and optical
  systems used in computer graphics: part II, image-based techniques. ICCSA 2003, §2, Fig. 4.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vrr.checks import callables, fraction
from vrr.engine import blur
from vrr.engine.slicing import plan_slices
from vrr.methods.common import (
    check_optics,
    clip_to_input,
    step_option,
    to_image,
    visible_scene,
)


def potmesil(scene, optics, *, step_d=None, crop_energy: float = 0.999, workers: int | None = -1,
             explain: Callable | None = None, progress: Callable | None = None) -> np.ndarray:
    """Potmesil & Chakravarty's normalised per-pixel scatter (module notes).

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        The scene (a layered one is flattened to its visible RGB-D image first).
    optics : vrr.optics.camera.Optics
        Thin lens or eye: gives ΔD per pixel and the kernel of each bin.
    step_d : float, optional
        Defocus bin width, D (default: the optics'
        :meth:`~vrr.optics.camera.Optics.default_step_d`).
    crop_energy : float
        Energy kept when cropping each kernel, in (0, 1] (:func:`vrr.engine.blur.crop_kernel`).
    workers : int or None
        scipy.fft threads (−1: all cores).
    explain, progress : callable, optional
        ``explain(line)`` receives the bins; ``progress(done, total)`` after each bin.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light, within each channel's input range.
    """
    s = visible_scene(scene)
    check_optics(optics)
    callables(explain=explain, progress=progress)
    energy = fraction(crop_energy, "crop_energy")
    pitch = s.pixel_pitch_rad
    step = step_option(step_d, optics, pitch)
    height, width, channels = s.rgb.shape
    plan = plan_slices(optics.defocus_map(s.depth_m), step_d=step)
    shared = optics.shared_kernel(channels)
    kernel_for = optics.kernel_for(pitch, channels=channels)
    if explain is not None:
        explain(optics.describe())
        explain(f"potmesil: {len(plan.slices)} defocus bin(s) {step:.4g} D apart, each pixel "
                f"split between its two bins; normalised scatter (no occlusion)")
    colour = np.ascontiguousarray(np.moveaxis(s.rgb, -1, 0))
    total = np.zeros_like(colour)
    weight = np.zeros((1 if shared else channels, height, width), np.float32)
    cache = blur.SpectrumCache()
    for done, sl in enumerate(plan.slices, start=1):
        wanted = [None] if shared else list(range(channels))
        kernels = [blur.crop_kernel(kernel_for(sl.defocus_d, ch), energy=energy,
                                    what=f"kernel of ΔD {sl.defocus_d:+.4g} D") for ch in wanted]
        scatter_bin(colour, sl.weight_map(), sl.box, kernels, total, weight, workers=workers,
                    cache=cache)
        if explain is not None:
            explain(f"bin ΔD {sl.defocus_d:+.4f} D: {sl.pixel_count} px, kernel "
                    + ", ".join(f"{k.shape[0]}×{k.shape[0]}" for k in kernels))
        if progress is not None:
            progress(done, len(plan.slices))
    np.maximum(weight, np.float32(1e-12), out=weight)
    total /= weight
    return to_image(clip_to_input(total, colour))


def scatter_bin(colour, weight_box, box, kernels, total, weight, *, workers=None, cache=None):
    """Add one bin's scatter to ``total`` (C, H, W) and ``weight`` (1 or C, H, W), in place.

    ``weight_box`` holds the bin's weights over ``box`` (frame coordinates, half-open); the planes
    ``w·c`` and ``w`` are edge-replicated where the box touches the frame edge (the frame extended
    by its edge pixels), zero elsewhere outside the box, and convolved with ``kernels`` (one shared
    or one per channel) over the box grown by the kernel radius.
    """
    channels, height, width = colour.shape
    r0, r1, c0, c1 = box
    radius = max(k.shape[0] // 2 for k in kernels)
    planes = np.empty((channels + 1, r1 - r0, c1 - c0), np.float32)
    np.multiply(colour[:, r0:r1, c0:c1], weight_box, out=planes[:channels])
    planes[channels] = weight_box
    top, bottom = (radius if r0 == 0 else 0), (radius if r1 == height else 0)
    left, right = (radius if c0 == 0 else 0), (radius if c1 == width else 0)
    if top or bottom or left or right:
        planes = np.pad(planes, ((0, 0), (top, bottom), (left, right)), mode="edge")
    o0, o1 = max(0, r0 - radius), min(height, r1 + radius)
    p0, p1 = max(0, c0 - radius), min(width, c1 + radius)
    start = (o0 - (r0 - top), p0 - (c0 - left))
    out_shape = (o1 - o0, p1 - p0)
    if radius == 0:  # 1×1 kernels (sum 1): no blur
        total[:, o0:o1, p0:p1] += planes[:channels]
        weight[:, o0:o1, p0:p1] += planes[channels]
        return
    shape = blur.padded_shape(planes.shape, radius, out_start=start, out_shape=out_shape)
    spec = blur.image_spectrum(planes, shape, workers=workers)
    if len(kernels) == 1:
        spec *= _spectrum(kernels[0], shape, workers, cache)
        out = blur.spectrum_to_image(spec, shape, out_start=start, out_shape=out_shape,
                                     workers=workers)
        total[:, o0:o1, p0:p1] += out[:channels]
        weight[:, o0:o1, p0:p1] += out[channels]
        return
    for ch, k in enumerate(kernels):
        kspec = _spectrum(k, shape, workers, cache)
        out = blur.spectrum_to_image(spec[[ch, channels]] * kspec, shape, out_start=start,
                                     out_shape=out_shape, workers=workers)
        total[ch, o0:o1, p0:p1] += out[0]
        weight[ch, o0:o1, p0:p1] += out[1]


def _spectrum(kernel, shape, workers, cache):
    if cache is None:
        return blur.kernel_spectrum(kernel, shape, workers=workers)
    return cache.spectrum(kernel, shape, workers=workers)


__all__ = ["potmesil", "scatter_bin"]
