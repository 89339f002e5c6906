"""Occlusion-aware compositing of blurred depth slices (long: one algorithm over one state).

Barsky et al.'s blurring by discrete depth.

Each slice k is a premultiplied layer (colour α_k·c, weight α_k: the pixels' interpolation
weights, filled in where the slice is hidden), blurred by its kernel B_k; slices more than
``occlusion_gap_d`` apart occlude (visibility V_k = 1 − min(1, O_k), O_k their occluders' blurred
coverage), closer ones blend, and the image is the normalised sum
``R = Σ_k V_k·B_k(α_k·c) / Σ_k V_k·B_k(α_k)``: no halos at in-focus occluders, no seams between
slices, a uniform world stays uniform. The strips of each slice are blurred by
:mod:`vrr.engine.strips`. Why this formulation, its measured trade-offs (the occlusion gap, the
fill of hidden parts, borders, memory): docs/compositing.md.

References
----------
- Barsky, B. A., Horn, D. R., Klein, S. A., Pang, J. A., Yu, M. (2003). Camera models and optical
  systems used in computer graphics: part II, image-based techniques. ICCSA 2003, LNCS 2669, §4.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from scipy.ndimage import distance_transform_edt

from vrr.checks import callables, choice, fraction, number
from vrr.engine import blur
from vrr.engine.slicing import DEPTH_ORDERS, Slice, plan_slices
from vrr.engine.strips import StripScheduler, thread_count
from vrr.errors import VrrInputError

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


#: Working boxes of the slices: "tight" (each slice's box grown only as far as hidden content
#: can show: the default) or "frame" (every slice over the whole frame: slower, and the reference
#: the tight boxes are tested against).
BOXES = ("tight", "frame")


def render_slices(rgb, defocus_d, kernel_for: Callable, *, step_d: float = 0.125,
                  depth_order: str = "descending", occlusion_gap_d: float = 0.25,
                  shared_kernel: bool = False, crop_energy: float = 0.999,
                  workers: int | None = None, max_memory_bytes: int | None = None,
                  progress: Callable | None = None, explain: Callable | None = None,
                  boxes: str = "tight") -> np.ndarray:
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
        How ΔD maps to distance, a key of :data:`vrr.engine.slicing.DEPTH_ORDERS` ("descending":
        larger ΔD is farther).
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
    boxes : {'tight', 'frame'}
        Each slice's working box (:data:`BOXES`); the result is the same to float32 round-off.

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
    plan, layers, gap_steps, sign = _planned(
        image, defocus, kernel_for, step_d=step_d, depth_order=depth_order,
        occlusion_gap_d=occlusion_gap_d, shared_kernel=shared_kernel, crop_energy=crop_energy,
        workers=workers, max_memory_bytes=max_memory_bytes, boxes=boxes)
    callables(progress=progress, explain=explain)
    height, width, channels = image.shape
    if explain is not None:
        gap = max(float(occlusion_gap_d), plan.step_d)
        for line in _explain_lines(plan, layers, depth_order, float(crop_energy), gap):
            explain(line)

    # Each pixel's farthest slice (in farness steps): slice m is hidden at a pixel whose farthest
    # slice is more than the gap nearer than m.
    farthest = plan.grid.farthest(sign, np.empty((height, width), plan.grid.below.dtype))
    del plan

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

    threads = thread_count(workers, len(layers))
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

    # Nearest-pixel transforms one slice makes and a farther one reuses (frame-filling slices);
    # not with a memory budget, which they would exceed.
    transforms = _Transforms() if max_memory_bytes is None else None

    def planes_of(layer):
        return _layer_planes(layer, image, farthest, sign * layer.slice.index, gap_steps,
                             transforms)

    def strip_of(layer, planes, index):
        # The layer's planes were submitted before its strips, so a pool taking tasks in order
        # is already making them (or has made them) when a strip waits here.
        parts = _blur_strip(layer, planes.result(), index, channels, shared_kernel, kernels,
                            fft_workers)
        # An occluder's blurred coverage B_c(ω) = B_c(α) + B_c(ω − α), made on the strip's core.
        return [(c, colour, cover, excess if excess is None else np.add(excess, cover, out=excess))
                for c, colour, cover, excess in parts]

    # The strips are blurred ahead on all cores (vrr.engine.strips) and composited here, near
    # to far, in order.
    flight = 4 * height * width * channels  # bytes of strips in flight: about one RGB frame
    with StripScheduler(order, planes_of, strip_of, threads=threads,
                        flight_bytes=flight) as scheduler:
        occluded = None  # bounding box of the occluders' coverage laid so far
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
            for j, ((a, b), parts) in enumerate(scheduler.strips(i)):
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


def _planned(image, defocus, kernel_for, *, step_d, depth_order, occlusion_gap_d, shared_kernel,
             crop_energy, workers, max_memory_bytes, boxes):
    """Check the options, plan the slices and their layers (kernels, boxes, strips)."""
    if not callable(kernel_for):
        raise VrrInputError(f"`kernel_for` must be callable; got {kernel_for!r}")
    energy = fraction(crop_energy, "crop_energy")
    gap = number(occlusion_gap_d, "occlusion_gap_d", "diopters", positive=False)
    if max_memory_bytes is not None:
        number(max_memory_bytes, "max_memory_bytes", "bytes (or None)")
    choice(depth_order, "depth_order", DEPTH_ORDERS)
    choice(boxes, "boxes", BOXES)
    thread_count(workers, 1)  # checks `workers` before any kernel is asked for

    plan = plan_slices(defocus, step_d=step_d)
    height, width, channels = image.shape
    far_to_near = plan.far_to_near(depth_order)
    # Farness in steps: larger is farther. Slices more than `gap_steps` apart occlude.
    sign = 1 if depth_order == "descending" else -1
    gap_steps = max(gap / plan.step_d, 1.0) * (1 + 1e-9) + 1e-9
    layers = _plan_layers(far_to_near, kernel_for, shared_kernel, channels, energy,
                          (height, width), sign, gap_steps, boxes == "frame")
    for layer in layers:
        _size_fft(layer, channels, shared_kernel, max_memory_bytes)
        if max_memory_bytes is not None and layer.fft_bytes > max_memory_bytes:
            sl = layer.slice
            raise VrrInputError(
                f"slice ΔD {sl.defocus_d:+.3f} D needs about {layer.fft_bytes / 1e6:.3g} MB for "
                f"its planes and FFT buffers even in strips of {layer.strip_rows} rows, more "
                f"than the budget of {max_memory_bytes / 1e6:.3g} MB (`--max-memory-gb`); raise "
                f"`--max-memory-gb`, render in tiles (`--tile-px`) or lower the resolution")
    return plan, layers, gap_steps, sign


@dataclass(frozen=True)
class LayerTransforms:
    """What one slice's blur costs: its strips' FFT grid and how many planes go each way.

    ``forward``: planes transformed per strip (the blurred colours, the weight, and for an
    occluding slice its excess coverage); ``inverse``: planes transformed back per strip;
    ``kernel_spectra``: kernels transformed (once per slice, about half a transform each).
    """

    defocus_d: float
    fft_shape: tuple[int, int]
    strips: int
    forward: int
    inverse: int
    kernel_spectra: int


def transform_plan(rgb, defocus_d, kernel_for: Callable, *, step_d: float = 0.125,
                   depth_order: str = "descending", occlusion_gap_d: float = 0.25,
                   shared_kernel: bool = False, crop_energy: float = 0.999,
                   max_memory_bytes: int | None = None) -> list[LayerTransforms]:
    """The transforms :func:`render_slices` would do with these arguments, slice by slice
    (benchmarks/simulate.py times them alone: the lower bound of the method). Slices whose
    kernels are all 1×1 need none and are left out."""
    image, defocus = _check_inputs(rgb, defocus_d)
    _, layers, _, _ = _planned(
        image, defocus, kernel_for, step_d=step_d, depth_order=depth_order,
        occlusion_gap_d=occlusion_gap_d, shared_kernel=shared_kernel, crop_energy=crop_energy,
        workers=None, max_memory_bytes=max_memory_bytes, boxes="tight")
    channels = image.shape[2]
    out = []
    for layer in layers:
        if layer.fft_shape is None:
            continue
        soft = len(_blurred_channels(layer, channels, shared_kernel))
        occl = 1 if layer.occludes else 0
        out.append(LayerTransforms(layer.slice.defocus_d, layer.fft_shape, len(layer.strips),
                                   soft + 1 + occl, soft * (2 + occl), soft))
    return out


#: Occluder coverage is stored in steps of 1/COVERAGE_STEPS (uint16): at most 7.6·10⁻⁶ from
#: its float value, far below what a visible occluder edge needs, and 0 and 1 exact. (Rounding
#: each strip's share on its own instead would let a sum of 1 fall a few steps short where
#: strips overlap: a bright background would leak through an opaque occluder.)
COVERAGE_STEPS = 65535


def _coverage(out: np.ndarray, values: np.ndarray) -> None:
    """``out`` (uint16) = coverages ``values`` in [0, 1] (clipped: FFT round-off) as steps of
    1/COVERAGE_STEPS, rounded to the nearest; ``values`` is left as it is."""
    steps = np.multiply(values, np.float32(COVERAGE_STEPS))
    np.clip(steps, 0.0, COVERAGE_STEPS, out=steps)
    np.add(steps, 0.5, out=out, casting="unsafe")  # truncated: rounds to the nearest step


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
        """Plane w of the strip begun: B(α) and B(ω) over its rows (float32)."""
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
            _coverage(self.keep[w, a:p0], self.open[0, w])
            _coverage(self.whole[w, a:p0], self.open[1, w])
        _coverage(self.keep[w, p0:p1], cover[p0 - a:p1 - a])
        _coverage(self.whole[w, p0:p1], whole[p0 - a:p1 - a])

    def end(self) -> None:
        """The strip's planes are all added: round the rows no later strip reaches."""
        if self.own is not None:
            self.open, self.open_row = self.next, self.own[1]
            return
        done = self.after - self.open_row
        for w in range(self.planes):
            _coverage(self.keep[w, self.open_row:self.after], self.open[0, w, :done])
            _coverage(self.whole[w, self.open_row:self.after], self.open[1, w, :done])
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
                 gap_steps, whole_frame=False) -> list[_Layer]:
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
        work = (0, height, 0, width) if whole_frame else _grow(tuple(int(v) for v in b), margin,
                                                                 frame)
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
                  gap_steps: float, transforms: _Transforms | None = None) -> np.ndarray:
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
    # Pixels in front within the gap: nearer than this slice (a superset of the hidden ones).
    near = far_w < here if layer.occludes else None
    within = near != hidden if layer.occludes else None
    any_within = layer.occludes and bool(within.any())
    weight = planes[channels]
    # The search box, and the working box's place in it (the same box for a frame-filling slice:
    # then the masks and weights over the working box serve).
    search = _grow(layer.work, layer.margin, (height, width))
    if (any_hidden or any_within) and search != layer.work:
        far_e = farthest[search[0]:search[1], search[2]:search[3]]
        weight_e = layer.slice.weight_map(search)
        weight[...] = weight_e[r0 - search[0]:r1 - search[0], c0 - search[2]:c1 - search[2]]
        hidden_e = far_e < hide_below if any_hidden else None
        near_e = far_e < here if any_within else None
    else:  # the fills read source weights, which they never write: the weight plane serves
        weight_e = layer.slice.weight_map(layer.work, out=weight)
        hidden_e, near_e = hidden, near
    np.multiply(np.moveaxis(image[r0:r1, c0:c1], -1, 0), weight, out=planes[:channels])
    if any_hidden:  # hidden pixels take the premultiplied colour and weight of their nearest
        found = _nearest_sources(hidden_e, search, layer.work, layer.margin,
                                 threshold=hide_below, transforms=transforms)
        if found is not None:
            target, rows, cols = found
            w = weight_e[rows - search[0], cols - search[2]]
            weight[target] = w
            planes[:channels][(slice(None),) + target] = image[rows, cols].T * w
    if layer.occludes:
        # The occluding excess ω − α. The slice nearest a pixel's defocus claims all of it
        # (ω = 1 where α ≥ 0.5: nothing shows through the pixel); elsewhere ω = α.
        excess = planes[channels + 1]
        np.subtract(1.0, weight, out=excess)
        np.copyto(excess, 0.0, where=weight < 0.5)
        if any_within:  # continued: ω = 1 where the nearest pixel at this depth or farther
            # holds it, else 0
            # (the transform is kept for the fill of slice here + ⌊gap⌋, which seeks the same)
            found = _nearest_sources(near_e, search, layer.work, layer.margin, where=within,
                                     threshold=here, transforms=transforms,
                                     keep=hide_below + 1)
            if found is None:
                excess[within] = 0.0  # nothing at this depth or farther to continue from
            else:
                target, rows, cols = found
                held = (weight_e[rows - search[0], cols - search[2]] > 0).astype(np.float32)
                excess[target] = np.maximum(held - weight[target], 0.0)
    if top or bottom or left or right:  # replicate the frame's edge pixels outward, in place
        rows = padded.shape[1]
        padded[:, top:top + r1 - r0, :left] = planes[:, :, :1]
        padded[:, top:top + r1 - r0, padded.shape[2] - right:] = planes[:, :, -1:]
        padded[:, :top] = padded[:, top:top + 1]
        padded[:, rows - bottom:] = padded[:, rows - bottom - 1:rows - bottom]
    return padded


class _Transforms:
    """Nearest-pixel transforms kept for a farther slice (thread-safe). The continuation of
    slice m behind nearer slices within the gap seeks the nearest pixel of farness ≥ m, and so
    does the fill of the hidden parts of slice m + ⌊gap⌋: over the same box (frame-filling
    slices) it is the same transform. Keyed by (farness threshold, box); each is taken once, and
    those below the least threshold still to come are dropped."""

    def __init__(self):
        self._kept: dict = {}
        self._lock = threading.Lock()

    def take(self, key):
        with self._lock:
            return self._kept.pop(key, None)

    def keep(self, key, value, *, below: int) -> None:
        with self._lock:
            self._kept = {k: v for k, v in self._kept.items() if k[0] >= below}
            self._kept[key] = value


def _nearest_sources(hidden_e: np.ndarray, search, work, margin: int, *,
                     where: np.ndarray | None = None, threshold: int | None = None,
                     transforms: _Transforms | None = None, keep: int | None = None):
    """For each hidden pixel of the working box, the nearest pixel that is not hidden.

    ``hidden_e`` is the hidden mask over the search box ``search`` (frame coordinates, containing
    ``work``); with ``where`` (a mask over ``work``, within the hidden pixels) only those pixels
    are wanted. The nearest pixels are found by a Euclidean distance transform over the hidden
    pixels wanted, grown by ``margin`` within the search box: what lies farther than the margin
    inside an occluder is never seen (the occluder's blurred coverage is 1 there, for this slice
    and all behind it), so the transform need not reach further, and over a small occluder in a
    large layer it costs a small part of the box. ``hidden_e`` holds the pixels of farness below
    ``threshold``: a transform of the same threshold and box kept in ``transforms`` is used
    instead of a new one, and with ``keep`` (the least threshold a farther slice may ask for)
    the one used here is kept for it.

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
    key = (threshold, a0, a1, b0, b1)
    found = transforms.take(key) if transforms is not None else None
    if found is None:
        found = distance_transform_edt(hidden, return_distances=False, return_indices=True)
    ir, ic = found
    if transforms is not None and keep is not None:
        transforms.keep(key, found, below=keep)
    # The wanted pixels inside the working box.
    g0, g1, h0, h1 = max(a0, r0), min(a1, r1), max(b0, c0), min(b1, c1)
    inner = (slice(g0 - a0, g1 - a0), slice(h0 - b0, h1 - b0))
    mask = hidden[inner]
    if where is not None:
        mask = mask & where[g0 - r0:g1 - r0, h0 - c0:h1 - c0]
    ti, tj = np.nonzero(mask)
    return ((ti + (g0 - r0), tj + (h0 - c0)), ir[inner][ti, tj] + a0, ic[inner][ti, tj] + b0)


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
