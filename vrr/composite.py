"""Occlusion-aware compositing of blurred depth slices: blurring by discrete depth, without halos.

This is Barsky et al.'s *blurring by discrete depth* (Barsky, Horn, Klein, Pang & Yu 2003, §4):
cut the scene into slices 1/8 D apart (:mod:`vrr.slicing`), blur each slice with its own kernel by
FFT (:mod:`vrr.blur`) and combine the slices. Adding the blurred slices (what Potmesil and
Chakravarty's per-pixel filtering amounts to) lets blurred background bleed over in-focus occluders
(the bright halo of the survey's Figure 4) and leaves holes behind blurred occluders; compositing
every slice over the ones behind it ("over", front to back) fixes occlusion but makes a continuous
surface occlude itself. Both defects are avoided here as follows.

Depth order
    Far to near is descending ΔD: with ΔD = A − 1/z (accommodation A, distance z), ΔD grows with
    distance. ``depth_order="ascending"`` serves a map of the opposite sign (1/z − A). Within one
    render the mapping from ΔD to distance must be monotonic, which it is for one eye state.

Layers
    Slice k is a premultiplied layer: colour ``α_k·c`` and weight ``α_k``, with α_k the pixels'
    interpolation weights (Σ_k α_k = 1 per pixel), filled in where the slice is hidden (below).
    Each is blurred with the slice's kernel (``B_k``, per colour channel or one for all with
    ``shared_kernel``).

Occlusion only across a depth gap
    A slice occludes a farther one only when they are more than ``occlusion_gap_d`` apart (and
    never when they are neighbours, which share pixels: the gap used is at least ``step_d``). The
    visibility of slice k is ``V_k = 1 − min(1, O_k)``, where O_k, the blurred coverage of its
    occluders (slices nearer than k by more than the gap), is the larger of
    ``Σ_j B_j(α_j)`` (their weights, which partition each pixel) and ``max_j B_j(ω_j)`` (their
    occluding coverages ω_j, below); the image is the normalised sum

    ``R = Σ_k V_k·B_k(α_k·c) / Σ_k V_k·B_k(α_k)``.

    Within the gap this is a normalised scatter (each pixel spread by its own, interpolated,
    kernel), the right image of a continuous surface, which does not occlude itself; across the
    gap it is "over" (an in-focus occluder has V = 0 behind it, a blurred one lets ``1 − B(α)``
    of what is behind through). The normalisation makes a uniform scene stay uniform whatever
    its depths, and with non-negative kernels every output pixel is a convex combination of input
    colours: nothing brighter or darker than the scene appears (the result is clipped to each
    channel's input range, which removes only FFT round-off). A pixel split between two slices
    (0.3/0.7) is never a seam: both parts blend back to its colour.

    Why not the textbook "over" with conditional coverage (``a_k = α_k/Σ_{j at or farther} α_j``)?
    It also removes the 0.3/0.7 seam, but on a receding textured surface every slice boundary is
    treated as an occluding edge, and thin slices of a steep surface each cover their farther
    neighbours: the result drifts towards the near side's colours and does not converge as the
    step shrinks. Against a normalised-scatter reference (a sine texture of amplitude 0.4 on a
    ramp from −1.5 to +1.5 D over 160 px, Gaussian blur σ = 0.3 + 5·|ΔD| px) its largest error was
    0.14 at 1/8 D steps and 0.25 at 1/32 D; this formulation's is 0.016 and 0.022 with the 0.25 D
    gap, 0.002 with 0.5 D (tests/test_composite.py checks the 1/8 D, 0.25 D case).

    The gap is a trade: a real occluding edge whose depth jump is no more than the gap is
    blended, not occluded (a bright halo as wide as the blur difference across the jump, e.g.
    about 1.3 px of σ for 0.25 D at 5 px/D); a steep continuous surface whose slices lie more
    than the gap apart within one blur radius occludes itself slightly (the same test from −4 to
    +4 D over 160 px: 0.079 with 0.25 D, 0.039 with 0.5 D, 0.018 with 1 D). Against the
    reference renderer (docs/accuracy.md) a 0.5 D gap gains on the study's steep surfaces
    (mean 43.05 → 44.57 dB) but costs 1.7–1.9 dB at an occluding edge 0.375 D deep, which it
    blends: the default stays 0.25 D.

Hidden parts of a layer
    Where a pixel's farthest slice is nearer than slice k by more than the gap, slice k is hidden
    there and its colour and weight are unknown; yet a blurred occluder in front shows what is
    behind its edges, and the layer's own blur spreads it (an in-focus occluder hides nothing of
    a blurred background near its edge). They are reconstructed by nearest-valid fill
    (``distance_transform_edt(..., return_indices=True)``): each hidden pixel takes the
    premultiplied colour and weight of the nearest pixel where the slice is not hidden (a pixel
    where something farther shows passes on weight 0, so a layer continues behind occluders but
    not past a visible background). A filled part occludes in turn (``B_j`` of the filled
    weight), so a layer continued behind a blurred occluder also hides what lies farther behind.

    The occluding coverage ω_j is the filled weight, raised to 1 on the pixels whose defocus is
    nearest slice j (weight ≥ 0.5: what lies behind a pixel is not seen through it, and its own
    slice's kernel is the closer one) and continued (1 or 0, from the nearest pixel at slice j's
    depth or farther) behind the nearer slices within the gap of j.
    Without it a blurred bump on an in-focus surface, both within the gap, would open a seam
    along the bump's edge: the two blurred weights there sum to less than 1, and a far background
    would show through a surface that is opaque as a whole. It enters through a maximum, not the
    sum, so a continuous surface does not count the continuation on top of its own slices.

    The fill covers the layer's *working box*: its bounding box grown by its own blur radius plus
    the largest among the nearer slices that come that close, as far as hidden content can show;
    nearest pixels are sought in a box grown once more, so that the working box's edge does not
    decide them. The result equals that of frame-sized boxes (within 5·10⁻⁷ over 120 random
    scenes of rectangles drawn far to near), except where a slice shows only through a hole in a
    nearer surface: frame-sized boxes would continue it there from its pixels far away, these do
    not and let what is seen through the hole fill in. The farthest layer is no exception: it
    need not cover the frame as in plain "over" compositing, because the normalisation never
    needs a background where no blur reveals one (every pixel's own slices weigh in), and a
    frame-sized farthest layer would cost a full-frame FFT and fill for what may be a small patch
    of sky.

Borders
    The frame is extended by replicating its edge pixels (``np.pad(mode="edge")``), layer by layer:
    a layer whose working box touches the frame edge is edge-padded by the kernel's half-width
    there; elsewhere it is zero outside its working box. A single plane therefore equals the
    edge-padded convolution of the image with its kernel. Each blur is computed over the working
    box plus the kernel's half-width, where it spills, never over the whole frame unless the box
    is the frame.

Kernels
    ``kernel_for`` is asked once per active slice (``shared_kernel``) or once per slice and
    channel, never for an empty slice. Each kernel is cropped to the smallest centred odd square
    holding ``crop_energy`` of its energy and renormalised to sum 1 (:func:`vrr.blur.crop_kernel`),
    so the energy of the cut tails is spread over the kept kernel and brightness is preserved; a
    kernel that crops to 1×1 is no blur and costs no FFT. Each channel's kernel blurs its colour,
    the weight and (for a slice that occludes) the occluding excess ω − α, whose blur added to the
    weight's is the blurred occluding coverage: 1 + (2 or 3)·C transforms of a strip, of which the
    colour-only floor has 2·C. One shared kernel (the channels' mean) for ω was tried and
    rejected: near an in-focus occluder split between two slices it spread the excess as wide as
    the widest channel's blur and cost 0.6 dB on the accuracy study's sharp-occluder scene.

Strips and threads
    A slice's blur is computed in strips of rows of its (edge-padded) planes: each strip is
    blurred on its own, zero outside, and the strips' outputs, which overlap by the kernel's
    half-width, are added (overlap-add; linearity makes the sum the slice's blur, equal to one
    transform of the whole to float32 round-off). Strips hold about :data:`STRIP_GRID_PX` grid
    pixels, so a large slice splits into several and a thin one is one strip. They are the units
    of work: with ``workers`` = −1 (or n > 1) the strips, and the fills of the next slice's hidden
    parts, run on all cores, one thread per FFT, while the main thread composites them in depth
    order. Strips depend on the slice alone, so the result is bit-identical for any number of
    threads.

Memory
    The render holds H×W×C sums and weights (float32), occluder coverages and occluding coverages
    (uint16 steps of 1/65535: they only decide visibility, through min(1, ·), so they are summed
    with saturation and kept to within 7.6·10⁻⁶, with 0 and 1 exact: a slice's own are summed
    over its strips in float32 and each row rounded once, when no later strip reaches it), the
    farness map (int16) and the slice plan (6 bytes per pixel); per slice, its planes over the
    working box (C + 1 or C + 2 float32) and, per strip in flight, a few of the strip's FFT grids
    and its blurred planes (the strips in flight are bounded to about one RGB frame, or one strip
    per thread where strips are larger: fewer would leave cores idle); and the
    blurred coverages of the slices within the gap of the current one. ``max_memory_bytes``
    bounds one slice's planes plus one strip's FFT buffers: strips are made thinner to fit it,
    and a slice whose planes alone do not fit is refused with :class:`vrr.errors.VrrInputError`
    before any blurring starts (tile the frame instead: :func:`vrr.simulate.render_tiled`).
    benchmarks/simulate.py measures the peak: 4.7–5.8× the RGB-D scene's float32 size at 1 MP,
    5.2× at 24 MP.
"""

from __future__ import annotations

import math
import os
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from scipy.ndimage import distance_transform_edt

from . import blur
from .errors import VrrInputError
from .slicing import DEPTH_ORDERS, Slice, plan_slices

#: The most a callback's kernel sum may differ from 1 (a PSF renormalised in float32 is well
#: within it; anything more is a kernel that was not normalised).
KERNEL_SUM_TOLERANCE = 1e-3


@dataclass
class _Layer:
    """One slice's share of the work: its kernels and boxes (frame coordinates, half-open)."""

    slice: Slice
    kernels: list[np.ndarray]        # cropped, float32, sum 1; one (shared) or one per channel
    sizes_in: list[int]              # the callback's kernel sizes, before cropping
    radius: int                      # largest half-width among the kernels
    work: tuple[int, int, int, int]  # working box: content, hidden parts filled
    margin: int                      # how far the working box reaches beyond the slice's box
    out: tuple[int, int, int, int]   # working box grown by the radius: where the blur lands
    pads: tuple[int, int, int, int]  # edge replication on frame sides: top, bottom, left, right
    occludes: bool = False           # some slice lies farther than it by more than the gap
    fft_shape: tuple[int, int] | None = None   # one strip's FFT grid
    fft_bytes: int = 0               # planes plus one strip's FFT buffers
    strip_bytes: int = 0             # one strip in flight: its FFT buffers and blurred planes
    strip_rows: int = 0              # input rows of the edge-padded planes per strip
    strips: list = field(default_factory=list)  # (first, last) output rows of each, out box

    @property
    def cover_planes(self) -> int:
        """Coverage-like planes blurred with it: weight, plus occluding coverage if it occludes."""
        return 2 if self.occludes else 1


def render_slices(rgb, defocus_d, kernel_for: Callable, *, step_d: float = 0.125,
                  depth_order: str = "descending", occlusion_gap_d: float = 0.25,
                  shared_kernel: bool = False, crop_energy: float = 0.999,
                  workers: int | None = None, max_memory_bytes: int | None = None,
                  progress: Callable | None = None, explain: Callable | None = None) -> np.ndarray:
    """The image as seen: each depth slice blurred by its kernel, composited by depth.

    Parameters
    ----------
    rgb : array_like, shape (H, W, C), C = 1 or 3
        Linear-light image (any scale; HDR values are kept, nothing is clipped); finite floats.
    defocus_d : array_like, shape (H, W)
        Per-pixel defocus ΔD, diopters (A − 1/z); finite.
    kernel_for : callable ``(slice_defocus_d: float, channel: int | None) -> ndarray``
        The patient-view blur kernel for a slice centred at ``slice_defocus_d`` diopters: odd
        square, centred at (n//2, n//2), non-negative, sum 1. ``channel`` is 0..C−1, or None when
        ``shared_kernel`` (one kernel for every channel).
    step_d : float
        Slice spacing, diopters.
    depth_order : str
        How ΔD maps to distance, a key of :data:`vrr.slicing.DEPTH_ORDERS` ("descending": larger
        ΔD is farther).
    occlusion_gap_d : float
        Depth difference, diopters (≥ 0), beyond which a nearer slice occludes a farther one;
        slices closer in depth blend as one continuous surface. At least ``step_d`` is used
        (neighbouring slices share pixels). The module docstring gives the measured trade.
    shared_kernel : bool
        Ask for one kernel per slice for all channels (monochrome scene or light).
    crop_energy : float
        Fraction of each kernel's energy kept when cropping it, in (0, 1].
    workers : int or None
        Cores: None, one (scipy.fft's default); −1, all; n, n. With more than one, strips of
        slices are blurred side by side, one scipy.fft thread each (same result).
    max_memory_bytes : int or None
        Budget for one slice's planes plus one strip's FFT buffers, bytes (the CLI's
        ``--max-memory-gb``); None: no limit. Strips are made thinner to fit it.
    progress : callable ``(done, total)`` or None
        Called after each slice is composited.
    explain : callable ``(line: str)`` or None
        Given the plan line by line: slices used and skipped, pixel counts, kernel and box sizes.

    Returns
    -------
    ndarray of float32, shape (H, W, C)
        Linear light, in the unit of ``rgb``, within each channel's input range.

    Raises
    ------
    VrrInputError
        A bad image, map, option or kernel (naming it), or a slice whose planes and thinnest
        strips exceed ``max_memory_bytes``; raised before any blurring starts.
    """
    image, defocus = _check_inputs(rgb, defocus_d)
    if not callable(kernel_for):
        raise VrrInputError(f"`kernel_for` must be callable; got {kernel_for!r}")
    for name, fn in (("progress", progress), ("explain", explain)):
        if fn is not None and not callable(fn):
            raise VrrInputError(f"`{name}` must be callable or None; got {fn!r}")
    energy = _number(crop_energy)
    if not 0 < energy <= 1:
        raise VrrInputError(f"`crop_energy` must be a fraction in (0, 1]; got {crop_energy!r}")
    gap = _number(occlusion_gap_d)
    if not (np.isfinite(gap) and gap >= 0):
        raise VrrInputError(f"`occlusion_gap_d` must be a finite number of diopters ≥ 0; got "
                            f"{occlusion_gap_d!r}")
    if max_memory_bytes is not None and not _number(max_memory_bytes) > 0:
        raise VrrInputError(f"`max_memory_bytes` must be a positive number of bytes or None; "
                            f"got {max_memory_bytes!r}")
    if depth_order not in DEPTH_ORDERS:
        raise VrrInputError(f"`depth_order` must be one of "
                            f"{', '.join(repr(k) for k in DEPTH_ORDERS)}; got {depth_order!r}")
    _threads(workers, 1)  # checks `workers` before any kernel is asked for

    plan = plan_slices(defocus, step_d=step_d)
    height, width, channels = image.shape
    far_to_near = plan.far_to_near(depth_order)
    # Farness in steps: larger is farther. Slices more than `gap_steps` apart occlude.
    sign = 1 if depth_order == "descending" else -1
    gap_steps = max(gap / plan.step_d, 1.0) * (1 + 1e-9) + 1e-9
    layers = _plan_layers(far_to_near, kernel_for, shared_kernel, channels, energy,
                          (height, width), sign, gap_steps)
    for layer in layers:
        _size_fft(layer, channels, shared_kernel, max_memory_bytes)
        if max_memory_bytes is not None and layer.fft_bytes > max_memory_bytes:
            sl = layer.slice
            raise VrrInputError(
                f"slice ΔD {sl.defocus_d:+.3f} D needs about {layer.fft_bytes / 1e6:.3g} MB for "
                f"its planes and FFT buffers even in strips of {layer.strip_rows} rows, more "
                f"than the budget of {max_memory_bytes / 1e6:.3g} MB (`--max-memory-gb`); raise "
                f"`--max-memory-gb`, render in tiles (`--tile-px`) or lower the resolution")
    if explain is not None:
        for line in _explain_lines(plan, layers, depth_order, energy, max(gap, plan.step_d)):
            explain(line)

    # Each pixel's farthest slice (in farness steps): slice m is hidden at a pixel whose farthest
    # slice is more than the gap nearer than m.
    farthest = plan.grid.farthest(sign, np.empty((height, width), plan.grid.below.dtype))
    del plan, far_to_near

    # Accumulators, channel planes first. Weights and occluder coverages are per channel (each
    # channel's kernel spreads them differently) unless one kernel serves every channel. The
    # occluding coverage ω = α + (ω − α) is blurred as B_c(α), which the weights already have,
    # plus the excess ω − α (zero wherever ω = α).
    cover_planes = 1 if shared_kernel else channels
    total = np.zeros((channels, height, width), np.float32)        # Σ V·B(a·c)
    weight = np.zeros((cover_planes, height, width), np.float32)   # Σ V·B(a)
    # Occluder coverages only decide visibility, through min(1, ·): they are kept as 16-bit
    # fractions of 1 (COVERAGE_STEPS), summed with saturation: half the memory of float32.
    summed = np.zeros((cover_planes, height, width), np.uint16)   # min(1, Σ B(weight) of occluders)
    surface = np.zeros((cover_planes, height, width), np.uint16)  # max B(occluding coverage)
    pending: deque = deque()  # nearer slices within the gap: (farness, out box, blurred planes)

    threads = _threads(workers, len(layers))
    fft_workers = 1 if threads > 1 else workers
    order = layers[::-1]  # near to far
    # Kernel spectra on each strip grid, made once and shared by the threads (a lock around the
    # cache; about a quarter of an RGB frame of them kept).
    spectra_cache = blur.SpectrumCache(max_bytes=height * width * channels)
    spectra_lock = threading.Lock()

    def kernels(layer, channel, shape):
        with spectra_lock:
            return spectra_cache.spectrum(layer.kernels[0 if shared_kernel else channel], shape,
                                          workers=fft_workers)

    def planes_of(layer):
        return _layer_planes(layer, image, farthest, sign * layer.slice.index, gap_steps)

    def strip_of(layer, planes, index):
        # The layer's planes were submitted before its strips, so a pool taking tasks in order
        # is already making them (or has made them) when a strip waits here.
        parts = _blur_strip(layer, planes.result(), index, channels, shared_kernel, kernels,
                            fft_workers)
        # An occluder's blurred coverage B_c(ω) = B_c(α) + B_c(ω − α), made on the strip's core.
        return [(c, colour, cover, excess if excess is None else np.add(excess, cover, out=excess))
                for c, colour, cover, excess in parts]

    # Work goes out in units: a layer's planes (the fill of its hidden parts), then its strips
    # of rows, each blurred on one core by FFT (overlap-add: the strips' blurs sum to the
    # layer's). Strips run `threads` at a time, those of the next layers too, and are composited
    # in order here; what is in flight is bounded (two layers' planes, threads + 1 strips).
    with ThreadPoolExecutor(threads) if threads > 1 else _Inline() as pool:
        planes_f: dict = {}  # layer index → its planes (a future)
        queue: deque = deque()  # strips submitted: (layer index, strip, future)
        next_layer, next_strip = 0, 0
        ahead = threads + 1 if threads > 1 else 1  # strips submitted, not yet composited
        flight = 4 * height * width * channels  # bytes those may hold, about one RGB frame
        occluded = None  # bounding box of the occluders' coverage laid so far

        def fill():
            nonlocal next_layer, next_strip
            while next_layer < len(order) and len(queue) < ahead:
                layer = order[next_layer]
                held = sum(order[q[0]].strip_bytes for q in queue)
                # but one strip per thread at least: with fewer, a core waits on the compositing
                if queue and held + layer.strip_bytes > max(flight, threads * layer.strip_bytes):
                    break
                if next_layer not in planes_f:
                    planes_f[next_layer] = pool.submit(planes_of, layer)
                if threads > 1 and next_layer + 1 < len(order) and next_layer + 1 not in planes_f:
                    # the next layer's fill runs while this one's strips are blurred
                    planes_f[next_layer + 1] = pool.submit(planes_of, order[next_layer + 1])
                strip = layer.strips[next_strip]
                queue.append((next_layer, strip,
                              pool.submit(strip_of, layer, planes_f[next_layer], next_strip)))
                next_strip += 1
                if next_strip == len(layer.strips):
                    next_layer, next_strip = next_layer + 1, 0

        for i, layer in enumerate(order):
            here = sign * layer.slice.index
            while pending and here - pending[0][0] > gap_steps:
                _, (r0, r1, c0, c1), cover, whole = pending.popleft()
                for w in range(cover_planes):
                    _saturating_add(summed[w, r0:r1, c0:c1], cover[w])
                    np.maximum(surface[w, r0:r1, c0:c1], whole[w], out=surface[w, r0:r1, c0:c1])
                del cover, whole
                occluded = (r0, r1, c0, c1) if occluded is None else (
                    min(occluded[0], r0), max(occluded[1], r1), min(occluded[2], c0),
                    max(occluded[3], c1))
            r0, r1, c0, c1 = layer.out
            # An occluder's blurred weight B_c(α) and coverage B_c(ω), summed over its strips.
            sums = _StripSums(cover_planes, layer.strips, c1 - c0) if layer.occludes else None
            for j, _ in enumerate(layer.strips):
                fill()
                _, (a, b), future = queue.popleft()
                parts = future.result()
                del future  # it holds the strip's results until dropped
                if sums is not None:
                    sums.begin(j)
                box = (slice(r0 + a, r0 + b), slice(c0, c1))
                # Visibility only where an occluder's blurred coverage has been laid (1 elsewhere).
                part = _overlap((r0 + a, r0 + b, c0, c1), occluded)
                visible = None
                for c, colour_c, cover, whole in parts:
                    w = 0 if shared_kernel else c
                    if part is not None and (visible is None or not shared_kernel):
                        there, local = part
                        hidden = np.maximum(summed[(w,) + there], surface[(w,) + there])
                        np.subtract(COVERAGE_STEPS, hidden, out=hidden)  # exact: 0 stays 0
                        visible = np.divide(hidden, np.float32(COVERAGE_STEPS),
                                            dtype=np.float32)
                    if part is not None:
                        colour_c[local] *= visible
                    total[(c,) + box] += colour_c
                    if cover is not None:
                        if sums is not None:
                            sums.add(w, cover, whole)
                        if part is not None:
                            cover[local] *= visible
                        weight[(w,) + box] += cover
                    del colour_c, cover, whole
                del parts
                if sums is not None:
                    sums.end()
            planes_f.pop(i, None)
            if sums is not None:
                pending.append((here, layer.out, sums.keep, sums.whole))
                sums = None
            if progress is not None:
                progress(i + 1, len(layers))
    del summed, surface, pending
    np.maximum(weight, np.float32(1e-12), out=weight)
    total /= weight
    del weight
    # A convex combination of each channel's input values; clipping to their range removes only
    # FFT round-off (and an overshoot where a tiny weight divides it).
    for c in range(channels):  # channel by channel: a reduction over axes (0, 1) is 8× slower
        np.clip(total[c], image[..., c].min(), image[..., c].max(), out=total[c])
    return np.ascontiguousarray(np.moveaxis(total, 0, -1))


#: Occluder coverage is stored in steps of 1/COVERAGE_STEPS (uint16): at most 7.6·10⁻⁶ from
#: its float value, far below what a visible occluder edge needs, and 0 and 1 exact. (Rounding
#: each strip's share on its own instead would let a sum of 1 fall a few steps short where
#: strips overlap: a bright background would leak through an opaque occluder.)
COVERAGE_STEPS = 65535


def _coverage(values: np.ndarray) -> np.ndarray:
    """Coverages in [0, 1] (clipped: FFT round-off) as uint16 steps of 1/COVERAGE_STEPS."""
    np.clip(values, 0.0, 1.0, out=values)
    values *= COVERAGE_STEPS
    values += 0.5
    return values.astype(np.uint16)  # rounds to the nearest step


def _saturating_add(into: np.ndarray, steps: np.ndarray) -> None:
    """``into = min(COVERAGE_STEPS, into + steps)`` in place, uint16: coverage summed up to 1."""
    room = COVERAGE_STEPS - into
    np.minimum(room, steps, out=room)
    into += room


class _StripSums:
    """An occluding slice's blurred weight B_c(α) and coverage B_c(ω) over its out box, as 16-bit
    fractions (``keep``, ``whole``: planes × rows × columns), from its strips in order.

    Strips overlap by the kernel's reach, so a row may get shares from several. Each row is summed
    in float32 over the strips that reach it and rounded once, when no later strip reaches it:
    rounding each strip's share on its own would let a sum of 1 fall a few steps short, and a
    bright background would leak through an opaque occluder. The rows only one strip reaches
    are rounded at once; only the shared ones wait, in a buffer a few kernel radii tall.
    """

    def __init__(self, planes: int, strips, columns: int):
        rows = strips[-1][1]
        self.keep = np.empty((planes, rows, columns), np.uint16)
        self.whole = np.empty((planes, rows, columns), np.uint16)
        self.strips, self.planes, self.columns = strips, planes, columns
        self.open = np.zeros((2, planes, 0, columns), np.float32)  # rows [open_row, …) waiting
        self.open_row = 0

    def begin(self, j: int) -> None:
        """Strip j comes next: its rows ``[a, b)`` of the out box."""
        a, b = self.a, self.b = self.strips[j]
        before = self.strips[j - 1][1] if j else a          # rows below it earlier strips reached
        self.after = self.strips[j + 1][0] if j + 1 < len(self.strips) else b  # later ones start
        own = (max(a, before), min(b, self.after))  # rows no other strip reaches
        self.own = own if own[1] > own[0] else None
        if self.own is None:  # thin strips: every row shared, the waiting rows grow to b
            grown = np.zeros((2, self.planes, b - self.open_row, self.columns), np.float32)
            grown[:, :, :self.open.shape[2]] = self.open
            self.open = grown
        else:  # the waiting rows are [a, before); those from `after` on will wait next
            self.next = np.empty((2, self.planes, b - own[1], self.columns), np.float32)

    def add(self, w: int, cover: np.ndarray, whole: np.ndarray) -> None:
        """Plane w of the strip begun: B(α) and B(ω) over its rows (float32; ``whole`` is
        consumed)."""
        a = self.a
        if self.own is None:
            self.open[0, w, a - self.open_row:] += cover
            self.open[1, w, a - self.open_row:] += whole
            return
        p0, p1 = self.own
        self.next[0, w] = cover[p1 - a:]
        self.next[1, w] = whole[p1 - a:]
        if p0 > a:  # the rows shared with earlier strips are complete with this one's share
            self.open[0, w] += cover[:p0 - a]
            self.open[1, w] += whole[:p0 - a]
            self.keep[w, a:p0] = _coverage(self.open[0, w])
            self.whole[w, a:p0] = _coverage(self.open[1, w])
        self.keep[w, p0:p1] = _coverage(cover[p0 - a:p1 - a].copy())  # cover is used after
        self.whole[w, p0:p1] = _coverage(whole[p0 - a:p1 - a])

    def end(self) -> None:
        """The strip's planes are all added: round the rows no later strip reaches."""
        if self.own is not None:
            self.open, self.open_row = self.next, self.own[1]
            return
        done = self.after - self.open_row
        for w in range(self.planes):
            self.keep[w, self.open_row:self.after] = _coverage(self.open[0, w, :done])
            self.whole[w, self.open_row:self.after] = _coverage(self.open[1, w, :done])
        self.open, self.open_row = self.open[:, :, done:], self.after


def _overlap(box, other):
    """``(frame slices, slices within box)`` of the intersection of two boxes, or None."""
    if other is None:
        return None
    r0, r1 = max(box[0], other[0]), min(box[1], other[1])
    c0, c1 = max(box[2], other[2]), min(box[3], other[3])
    if r1 <= r0 or c1 <= c0:
        return None
    return ((slice(r0, r1), slice(c0, c1)),
            (slice(r0 - box[0], r1 - box[0]), slice(c0 - box[2], c1 - box[2])))


def _threads(workers, layers: int) -> int:
    """Threads blurring strips side by side, each with one scipy.fft worker.

    ``workers`` is scipy.fft's: None, one core (scipy's default); −1, all cores; n, n cores.
    With several cores the strips are shared out, one core each: on the small grids most
    strips have, one transform gains little from a second thread while two strips gain twice.
    """
    if workers is None:
        return 1
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers == 0:
        raise VrrInputError(f"`workers` must be None, −1 (all cores) or a number of cores ≥ 1; "
                            f"got {workers!r}")
    cores = os.cpu_count() or 1
    n = cores if workers < 0 else int(workers)
    return max(1, min(n, cores, layers))


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _check_inputs(rgb, defocus_d) -> tuple[np.ndarray, np.ndarray]:
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] not in (1, 3) or image.shape[0] * image.shape[1] == 0:
        raise VrrInputError(f"`rgb` must be an H×W×C image with C = 1 or 3; got shape "
                            f"{image.shape}")
    if not np.issubdtype(image.dtype, np.floating):
        raise VrrInputError(f"`rgb` must be linear-light floats; got dtype {image.dtype} (decode "
                            f"display-encoded images with vrr.color.decode first)")
    image = image.astype(np.float32, copy=False)
    bad = ~np.isfinite(image)
    if bad.any():
        raise VrrInputError(f"`rgb` must be finite (within float32 range); it holds "
                            f"{int(bad.sum())} NaN/inf values")
    defocus = np.asarray(defocus_d)
    if defocus.shape != image.shape[:2]:
        raise VrrInputError(f"`defocus_d` must be H×W like `rgb` {image.shape[:2]}; got shape "
                            f"{defocus.shape}")
    return image, defocus


def _plan_layers(far_to_near, kernel_for, shared, channels, energy, frame, sign,
                 gap_steps) -> list[_Layer]:
    """Ask for and crop each active slice's kernels; choose its working and output boxes."""
    height, width = frame
    layers = []
    for sl in far_to_near:
        wanted = [None] if shared else list(range(channels))
        kernels, sizes = [], []
        for channel in wanted:
            raw = kernel_for(sl.defocus_d, channel)
            what = f"`kernel_for({sl.defocus_d:+.4g}, {channel})`"
            kernels.append(blur.crop_kernel(raw, energy=energy, what=what))
            total = float(np.sum(raw))
            if abs(total - 1) > KERNEL_SUM_TOLERANCE:
                raise VrrInputError(f"{what} must sum to 1 (a normalised PSF); got {total:.6g}")
            sizes.append(np.shape(raw)[0])
        radius = max(k.shape[0] // 2 for k in kernels)
        layers.append(_Layer(slice=sl, kernels=kernels, sizes_in=sizes,
                             radius=radius, work=(0, 0, 0, 0), margin=0, out=(0, 0, 0, 0),
                             pads=(0, 0, 0, 0)))

    boxes = np.array([layer.slice.box for layer in layers], dtype=np.int64).reshape(-1, 4)
    radii = np.array([layer.radius for layer in layers], dtype=np.int64)
    farness = np.array([sign * layer.slice.index for layer in layers], dtype=np.int64)
    for i, layer in enumerate(layers):
        # What lies behind a nearer slice's edge shows in the image as far as that slice's blur
        # reveals it plus this slice's own blur spreads it: the margin, for the nearer slices
        # that come that close to this slice's box.
        b = boxes[i]
        layer.occludes = bool(np.any(farness - farness[i] > gap_steps))
        nearer = farness[i] - farness > 0
        reach = radii[nearer] + radii[i]
        bq = boxes[nearer]
        near = ((bq[:, 0] - reach < b[1]) & (bq[:, 1] + reach > b[0])
                & (bq[:, 2] - reach < b[3]) & (bq[:, 3] + reach > b[2]))
        margin = int(reach[near].max()) if near.any() else 0
        work = _grow(tuple(int(v) for v in b), margin, frame)
        r = layer.radius
        layer.work, layer.margin = work, margin
        layer.out = _grow(work, r, frame)
        layer.pads = (r if work[0] == 0 else 0, r if work[1] == height else 0,
                      r if work[2] == 0 else 0, r if work[3] == width else 0)
    return layers


def _grow(box, margin, frame):
    r0, r1, c0, c1 = box
    return (max(0, r0 - margin), min(frame[0], r1 + margin),
            max(0, c0 - margin), min(frame[1], c1 + margin))


def _blurred_channels(layer: _Layer, channels: int, shared: bool) -> list[int]:
    """Channels whose kernel is wider than one pixel (all of them, or none, when shared)."""
    if shared:
        return list(range(channels)) if layer.radius > 0 else []
    return [c for c in range(channels) if layer.kernels[c].shape[0] > 1]


#: Pixels of one strip's FFT grid, about: large enough that the overlap of strips (two kernel
#: radii) costs little, small enough that a strip's buffers fit in a core's share of the cache
#: hierarchy and that large slices split into units for every core. A strip has at least eight
#: kernel radii of rows (at 24 MP, with 100 px kernels, four radii made the overlap half the work).
STRIP_GRID_PX = 2**18


def _size_fft(layer: _Layer, channels: int, shared: bool, budget: int | None = None) -> None:
    """Cut a layer into strips of rows and size their FFT grid and the bytes a layer holds.

    The strips depend only on the layer (never on the threads), so the result does not either.
    With a ``budget`` (bytes) the strips are made thin enough to fit it where they can.
    """
    wr0, wr1, wc0, wc1 = layer.work
    top, bottom, left, right = layer.pads
    rows, cols = wr1 - wr0 + top + bottom, wc1 - wc0 + left + right
    start, out_shape = _out_window(layer)
    plane_bytes = 4 * rows * cols * (channels + layer.cover_planes)
    results = 4 * out_shape[1] * (channels + layer.cover_planes + 1)  # per output row
    if layer.radius == 0:  # no FFT: one strip, the planes are the blurred planes
        layer.strip_rows, layer.strips = rows, [(0, out_shape[0])]
        layer.fft_bytes = plane_bytes
        layer.strip_bytes = results * out_shape[0]
        return
    r = layer.radius
    width_grid = scipy.fft.next_fast_len(cols + 2 * r, real=True)
    per_row = 4 * width_grid + 8 * (width_grid // 2 + 1)  # real + half-spectrum bytes per row
    want = max(8 * r, STRIP_GRID_PX // width_grid - 2 * r, 1)  # overlap ≤ a quarter
    if budget is not None:  # buffers: weight spectrum, kernel spectrum, 2 products, 2 grids
        want = max(1, min(want, int((budget - plane_bytes) // (4 * per_row)) - 2 * r))
    while True:  # fast FFT lengths round the grid up: thinner strips until the budget holds
        _cut_strips(layer, rows, cols, min(want, rows), start, out_shape)
        layer.fft_bytes = plane_bytes + 4 * per_row * layer.fft_shape[0]
        layer.strip_bytes = (4 * per_row * layer.fft_shape[0]
                             + results * max(b - a for a, b in layer.strips))
        if budget is None or layer.fft_bytes <= budget or want == 1:
            return
        want = max(1, want * 3 // 4)


def _cut_strips(layer: _Layer, rows: int, cols: int, want: int, start, out_shape) -> None:
    """Strips of at most ``want`` input rows, as even as they can be, and their common grid."""
    r = layer.radius
    count = -(-rows // want)
    layer.strip_rows = -(-rows // count)
    layer.strips, grid_rows = [], 0
    end = start[0] + out_shape[0]
    for s0 in range(0, rows, layer.strip_rows):
        s1 = min(s0 + layer.strip_rows, rows)
        a, b = max(s0 - r, start[0]), min(s1 + r, end)  # the rows its input reaches
        layer.strips.append((a - start[0], b - start[0]))
        grid = blur.padded_shape((s1 - s0, cols), r, out_start=(a - s0, start[1]),
                                 out_shape=(b - a, out_shape[1]))
        grid_rows = max(grid_rows, grid[0])
    layer.fft_shape = (grid_rows, grid[1])


def _out_window(layer: _Layer):
    """Output window (start, shape) in the coordinates of the edge-padded working box."""
    wr0, _, wc0, _ = layer.work
    or0, or1, oc0, oc1 = layer.out
    top, _, left, _ = layer.pads
    return (or0 - wr0 + top, oc0 - wc0 + left), (or1 - or0, oc1 - oc0)


def _layer_planes(layer: _Layer, image: np.ndarray, farthest: np.ndarray, here: int,
                  gap_steps: float) -> np.ndarray:
    """Premultiplied colour, weight and (for an occluder) occluding coverage over the working box.

    Returns (C + 1, h, w) or (C + 2, h, w), edge-padded by ``layer.pads``. Where the slice is
    hidden behind an occluder (a pixel whose farthest slice is nearer than this one by more than
    the gap) colour and weight are filled from the nearest pixel where it is not. The occluding
    coverage is the weight, but 1 where this is the slice nearest the pixel's defocus, and
    continued (1 or 0, from the nearest pixel at this slice's depth or farther) behind nearer
    slices within the gap: a surface occludes what is far behind it as a whole, even where its
    nearer, more blurred parts let light through on their own. The nearest pixels are sought
    over the working box grown once more by its margin, so that the box's edge does not decide
    them.
    """
    r0, r1, c0, c1 = layer.work
    channels = image.shape[2]
    height, width = farthest.shape
    top, bottom, left, right = layer.pads
    padded = np.empty((channels + layer.cover_planes, r1 - r0 + top + bottom,
                       c1 - c0 + left + right), dtype=np.float32)
    planes = padded[:, top:top + r1 - r0, left:left + c1 - c0]  # the working box in it
    # A pixel whose farthest slice is nearer than this one lies wholly in front of it; by more
    # than the gap (in whole steps: farness is an integer), it hides this slice there.
    hide_below = here - math.floor(gap_steps)
    far_w = farthest[r0:r1, c0:c1]
    hidden = far_w < hide_below
    any_hidden = bool(hidden.any())
    within = (far_w < here) & ~hidden if layer.occludes else None
    any_within = layer.occludes and bool(within.any())
    if any_hidden or any_within:
        # The search box, and the working box's place in it.
        search = _grow(layer.work, layer.margin, (height, width))
        far_e = farthest[search[0]:search[1], search[2]:search[3]]
        weight_e = layer.slice.weight_map(search)
        planes[channels] = weight_e[r0 - search[0]:r1 - search[0], c0 - search[2]:c1 - search[2]]
    else:
        planes[channels] = layer.slice.weight_map(layer.work)
    np.multiply(np.moveaxis(image[r0:r1, c0:c1], -1, 0), planes[channels], out=planes[:channels])
    if any_hidden:  # hidden pixels take the premultiplied colour and weight of their nearest
        found = _nearest_sources(far_e < hide_below, search, layer.work, layer.margin)
        if found is not None:
            target, rows, cols = found
            w = weight_e[rows - search[0], cols - search[2]]
            planes[channels][target] = w
            planes[:channels][(slice(None),) + target] = image[rows, cols].T * w
    if layer.occludes:
        occluding = planes[channels + 1]  # ω, then the excess ω − α
        np.copyto(occluding, planes[channels])
        # The slice nearest a pixel's defocus claims all of it: nothing shows through the pixel.
        np.copyto(occluding, 1.0, where=planes[channels] >= 0.5)
        if any_within:  # continued: 1 where the nearest pixel at this depth or farther holds it
            found = _nearest_sources(far_e < here, search, layer.work, layer.margin, where=within)
            if found is None:
                occluding[within] = 0.0  # nothing at this depth or farther to continue from
            else:
                target, rows, cols = found
                occluding[target] = weight_e[rows - search[0], cols - search[2]] > 0
        np.subtract(occluding, planes[channels], out=occluding)
        np.maximum(occluding, 0.0, out=occluding)  # ω ≥ α: a guard against round-off only
    if top or bottom or left or right:  # replicate the frame's edge pixels outward, in place
        rows = padded.shape[1]
        padded[:, top:top + r1 - r0, :left] = planes[:, :, :1]
        padded[:, top:top + r1 - r0, padded.shape[2] - right:] = planes[:, :, -1:]
        padded[:, :top] = padded[:, top:top + 1]
        padded[:, rows - bottom:] = padded[:, rows - bottom - 1:rows - bottom]
    return padded


def _nearest_sources(hidden_e: np.ndarray, search, work, margin: int, *,
                     where: np.ndarray | None = None):
    """For each hidden pixel of the working box, the nearest pixel that is not hidden.

    ``hidden_e`` is the hidden mask over the search box ``search`` (frame coordinates, containing
    ``work``); with ``where`` (a mask over ``work``, within the hidden pixels) only those pixels
    are wanted. The nearest pixels are found by a Euclidean distance transform over the hidden
    pixels wanted, grown by ``margin`` within the search box: what lies farther than the margin
    inside an occluder is never seen (the occluder's blurred coverage is 1 there, for this slice
    and all behind it), so the transform need not reach further, and over a small occluder in a
    large layer it costs a small part of the box.

    Returns ``(target, rows, cols)``: the wanted pixels as an index into the working box, and
    their nearest pixels' frame rows and columns; or None when none is wanted or none can be
    taken from (every pixel in reach is hidden).
    """
    r0, r1, c0, c1 = work
    s0, _, t0, _ = search
    hidden_w = hidden_e[r0 - s0:r1 - s0, c0 - t0:c1 - t0] if where is None else where
    rows = np.flatnonzero(hidden_w.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(hidden_w.any(axis=0))
    # Hidden pixels' bounding box in the working box, grown by the margin within the search box.
    a0 = max(r0 + int(rows[0]) - margin, search[0])
    a1 = min(r0 + int(rows[-1]) + 1 + margin, search[1])
    b0 = max(c0 + int(cols[0]) - margin, search[2])
    b1 = min(c0 + int(cols[-1]) + 1 + margin, search[3])
    hidden = hidden_e[a0 - s0:a1 - s0, b0 - t0:b1 - t0]
    if hidden.all():
        return None
    ir, ic = distance_transform_edt(hidden, return_distances=False, return_indices=True)
    # The wanted pixels inside the working box.
    g0, g1, h0, h1 = max(a0, r0), min(a1, r1), max(b0, c0), min(b1, c1)
    inner = (slice(g0 - a0, g1 - a0), slice(h0 - b0, h1 - b0))
    mask = hidden[inner]
    if where is not None:
        mask = mask & where[g0 - r0:g1 - r0, h0 - c0:h1 - c0]
    ti, tj = np.nonzero(mask)
    return ((ti + (g0 - r0), tj + (h0 - c0)), ir[inner][ti, tj] + a0, ic[inner][ti, tj] + b0)


class _Inline:
    """An executor that runs each task at once, in the calling thread (one core)."""

    def submit(self, fn, *args):
        future = Future()
        future.set_result(fn(*args))
        return future

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _blur_strip(layer: _Layer, planes: np.ndarray, index: int, channels: int, shared: bool,
                spectra: Callable, workers):
    """Strip ``index`` of a layer blurred, over its rows of the output box.

    Returns a list of ``(channel, colour, weight, excess)``: the channel's blurred colour, its
    blurred weight and (for a layer that occludes) its blurred occluding excess ω − α, each with
    the channel's kernel; when ``shared``, weight and excess come once, with channel 0, and are
    None after. The strip's input rows of ``planes`` (:func:`_layer_planes`', edge-padded) are
    blurred on their own, zero outside; the blurs of a layer's strips sum to the blur of its
    planes (linearity), so their outputs overlap by the kernel's reach and are added. Values are
    not clipped here (strips' sums are). ``spectra(layer, channel, grid)`` gives a channel's
    kernel spectrum on the grid.
    """
    (start_r, start_c), (oh, ow) = _out_window(layer)
    a, b = layer.strips[index]
    s0 = index * layer.strip_rows
    s1 = min(s0 + layer.strip_rows, planes.shape[1])
    extra = [channels + 1] if layer.occludes else []  # the occluding excess ω − α
    if layer.radius == 0:  # 1×1 kernels: no blur, out == work, one strip
        parts = []
        for c in range(channels):
            first = c == 0 or not shared
            weight = planes[channels].copy() if first else None
            excess = planes[channels + 1].copy() if first and extra else None
            parts.append((c, planes[c].copy(), weight, excess))
        return parts
    image = planes[:, s0:s1]
    # The strip's input sits in its grid where its blurred window, which starts above and left
    # of it, does not wrap round: each result is a view of its transform's grid, not a copy.
    at = (max(0, s0 - a - start_r), max(0, -start_c))
    out_start, out_shape = (start_r + a - s0 + at[0], start_c + at[1]), (b - a, ow)
    shape = layer.fft_shape
    soft = _blurred_channels(layer, channels, shared)

    def forward(plane):
        return blur.image_spectrum(image[plane], shape, at=at, workers=workers)

    coverage = [forward(p) for p in [channels] + extra]

    def inverse(spec):
        return blur.spectrum_to_image(spec, shape, out_start=out_start, out_shape=out_shape,
                                      workers=workers)

    parts = []
    for i, c in enumerate(soft):
        kspec = spectra(layer, c, shape)
        spec = forward(c)
        spec *= kspec
        blurred = [inverse(spec)]
        for cover_spec in coverage if not shared or i == 0 else ():
            np.multiply(cover_spec, kspec, out=spec)
            blurred.append(inverse(spec))
        del spec
        blurred += [None] * (3 - len(blurred))
        parts.append((c, *blurred))
    del coverage
    sharp = [c for c in range(channels) if c not in soft]
    if sharp:  # 1×1 kernels in some channels: their own rows of the strip pass through
        own = _own_rows(planes, sharp + [channels] + extra, s0, s1, start_r + a, b - a,
                        start_c, ow)
        n = len(sharp)
        parts.extend((c, own[i], own[n].copy(), own[n + 1].copy() if extra else None)
                     for i, c in enumerate(sharp))
    return parts


def _own_rows(planes, which, s0, s1, t0, rows, c0, cols) -> np.ndarray:
    """Planes ``which``, rows ``[t0, t0 + rows)`` and columns ``[c0, c0 + cols)`` (padded
    coordinates), zero outside the strip's own input rows ``[s0, s1)`` and outside the planes."""
    out = np.zeros((len(which), rows, cols), np.float32)
    lo, hi = max(t0, s0), min(t0 + rows, s1)
    if hi > lo:
        out[:, lo - t0:hi - t0] = blur.window(planes[:, lo:hi][which], (0, c0), (hi - lo, cols))
    return out


def _explain_lines(plan, layers, depth_order, energy, gap):
    height, width = plan.shape
    lo, hi = plan.slices[0].defocus_d, plan.slices[-1].defocus_d
    yield (f"slice plan: {len(plan.slices)} active slice(s) {plan.step_d:g} D apart, ΔD {lo:+.3f} "
           f"to {hi:+.3f} D, over {height}×{width} px")
    if plan.skipped:
        shown = ", ".join(f"{k * plan.step_d:+.3f}" for k in plan.skipped[:12])
        more = f" and {len(plan.skipped) - 12} more" if len(plan.skipped) > 12 else ""
        yield f"skipped {len(plan.skipped)} empty slice(s): ΔD {shown}{more} D"
    else:
        yield "skipped no slice: every slice in the range holds pixels"
    yield (f"depth order: {DEPTH_ORDERS[depth_order]}; slices more than {gap:g} D apart occlude, "
           f"closer ones blend")
    for layer in layers:
        sl = layer.slice
        bh, bw = sl.box_shape
        wh, ww = layer.work[1] - layer.work[0], layer.work[3] - layer.work[2]
        sizes = ", ".join(f"{k.shape[0]}×{k.shape[0]}" for k in layer.kernels)
        raw = ", ".join(f"{n}×{n}" for n in layer.sizes_in)
        blur_text = (f"FFT grid {layer.fft_shape[0]}×{layer.fft_shape[1]}"
                     if layer.fft_shape else "1×1, no FFT")
        if len(layer.strips) > 1:
            blur_text += f" in {len(layer.strips)} strips of {layer.strip_rows} rows"
        yield (f"slice ΔD {sl.defocus_d:+.3f} D (k={sl.index:+d}): {sl.pixel_count} px, box "
               f"{bh}×{bw} at row {sl.box[0]}, column {sl.box[2]}; kernel {sizes} (from {raw}, "
               f"{energy:.4g} of the energy); working box {wh}×{ww}; {blur_text}")
