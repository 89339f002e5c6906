"""Depth slices in diopters: which pixels each blur slice holds, and with what weight.

Barsky et al.'s *blurring by discrete depth* (Barsky, Horn, Klein, Pang & Yu 2003, §4) cuts a scene
into slices equally spaced in diopters, because blur is close to linear in diopters, and blurs each
slice with one kernel. Here the slice centres sit at integer multiples ``k·step_d`` of the defocus
ΔD (so ΔD = 0, the focus, is a slice, and a plane whose defocus is a multiple of the step is blurred
by exactly its own kernel), and every pixel is shared between the two slices on either side of its
defocus by linear interpolation in diopters: a pixel at ``(k + f)·step_d``, 0 ≤ f < 1, puts weight
``1 − f`` on slice k and ``f`` on slice k + 1. The weights of a pixel sum to 1 and their centroid is
the pixel's own defocus, so the blur changes smoothly with depth instead of in 1/8 D jumps.

A defocus within a few units of round-off of a slice centre (four machine epsilons of the map's
dtype, relative) counts as on it, so ``0.3`` with ``step_d=0.1`` lands on slice 3 alone instead
of leaving a 4·10⁻¹⁶ weight on slice 2.

Storage is one pair of frame-sized arrays, whatever the number of slices: each pixel's lower
slice k (int16, or int32 when the indices need it) and its fraction towards k + 1 (float32; a
fraction that rounds to 1 in float32 is the next slice's centre), 6 bytes per pixel in all. Each
active slice keeps its pixel count and bounding box; :meth:`Slice.weight_map` makes a dense map
of a box on demand, and a slice's pixels and weights are derived the same way. The plan is built
a block of rows at a time, so its float64 temporaries stay small, and nothing is sorted. No H×W
array per slice is ever held.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vrr.errors import VrrInputError

#: Ways to order slices by distance from their defocus. ΔD = A − 1/z grows with the distance z, so
#: vrr's own defocus maps are "descending": far to near is descending ΔD.
DEPTH_ORDERS = {
    "descending": "larger ΔD is farther (ΔD = A − 1/z, vrr's convention)",
    "ascending": "smaller ΔD is farther (a map holding 1/z − A)",
}

#: Most slices (from the first to the last, empty ones included) one plan may span; a wider range
#: almost always means depth in the wrong unit (mm for m) or a zero depth.
MAX_SLICE_SPAN = 100_000


@dataclass(frozen=True, eq=False)
class Slice:
    """One active slice: its centre, its pixels and their interpolation weights.

    Attributes
    ----------
    index : int
        k; the slice's centre is ``k·step_d``.
    defocus_d : float
        The slice's centre ΔD = ``k·step_d``, diopters.
    pixel_count : int
        Pixels with a non-zero weight on this slice.
    box : tuple of int
        ``(row0, row1, col0, col1)``, half-open: the bounding box of those pixels.
    grid : _Grid
        The plan's per-pixel slice index and fraction, shared by its slices.

    ``weight`` (the slice's pixels' weights, row-major, in (0, 1]) and :meth:`weight_map` are
    computed on request from the plan's grid.
    """

    index: int
    defocus_d: float
    pixel_count: int
    box: tuple[int, int, int, int]
    grid: _Grid = field(repr=False)

    @property
    def box_shape(self) -> tuple[int, int]:
        """(height, width) of :attr:`box`, pixels."""
        r0, r1, c0, c1 = self.box
        return r1 - r0, c1 - c0

    def weight_map(self, box: tuple[int, int, int, int] | None = None, *,
                   out: np.ndarray | None = None) -> np.ndarray:
        """Dense float32 weights over ``box`` (frame coordinates, half-open; default: own box).

        Pixels of the slice outside ``box`` are left out; pixels of ``box`` outside the slice
        (or the frame) are 0. ``out``: a float32 array of the box's shape to write them into
        (its values are replaced), instead of a new one.
        """
        r0, r1, c0, c1 = self.box if box is None else (int(v) for v in box)
        if r1 < r0 or c1 < c0:
            raise VrrInputError(f"`box` must be (row0, row1, col0, col1) with row0 ≤ row1 and "
                                f"col0 ≤ col1; got {box}")
        if out is None:
            out = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
        else:
            if out.shape != (r1 - r0, c1 - c0) or out.dtype != np.float32:
                raise VrrInputError(f"`out` must be float32 of shape {(r1 - r0, c1 - c0)}; got "
                                    f"{out.dtype} {out.shape}")
            out[...] = 0.0
        height, width = self.grid.below.shape
        g0, g1, h0, h1 = max(r0, 0), min(r1, height), max(c0, 0), min(c1, width)
        if g1 > g0 and h1 > h0:
            self.grid.weights(self.index, (g0, g1, h0, h1),
                              out=out[g0 - r0:g1 - r0, h0 - c0:h1 - c0])
        return out

    @property
    def weight(self) -> np.ndarray:
        """The weights of the slice's pixels, row-major, float32 in (0, 1]."""
        w = self.weight_map()
        return w[w > 0]


@dataclass(frozen=True, eq=False)
class _Grid:
    """Each pixel's lower slice ``below`` (k) and its fraction ``frac`` towards k + 1, in [0, 1):
    the pixel weighs 1 − frac on slice k and frac on k + 1. 6 bytes per pixel (int16 and float32;
    int32 when the slice indices need it)."""

    below: np.ndarray
    frac: np.ndarray

    def weights(self, k: int, box, *, out: np.ndarray) -> np.ndarray:
        """Slice k's weights over ``box`` (inside the frame), written into ``out``."""
        r0, r1, c0, c1 = box
        below, frac = self.below[r0:r1, c0:c1], self.frac[r0:r1, c0:c1]
        np.subtract(1.0, frac, out=out, where=below == k)
        np.copyto(out, frac, where=below == k - 1)
        return out

    def farthest(self, sign: int, out: np.ndarray) -> np.ndarray:
        """Each pixel's farthest slice in farness ``sign·k`` (larger is farther) into ``out``."""
        if sign > 0:  # the upper neighbour, where the pixel has weight on it
            np.add(self.below, self.frac > 0, out=out, casting="unsafe")
        else:
            np.negative(self.below, out=out, casting="unsafe")
        return out


@dataclass(frozen=True, eq=False)
class SlicePlan:
    """The slices a defocus map needs.

    Attributes
    ----------
    shape : tuple of int
        (H, W) of the defocus map.
    step_d : float
        Slice spacing, diopters.
    slices : tuple of Slice
        The active (non-empty) slices, in ascending ΔD.
    skipped : tuple of int
        Indices k of the empty slices between the first and the last active one; they need no
        kernel and no blur.
    grid : _Grid
        Each pixel's lower slice and fraction, which the slices' weights are read from (6 bytes
        per pixel; ``grid.farthest`` gives each pixel's farthest slice).
    """

    shape: tuple[int, int]
    step_d: float
    slices: tuple[Slice, ...]
    skipped: tuple[int, ...]
    grid: _Grid = field(repr=False)

    def far_to_near(self, depth_order: str = "descending") -> tuple[Slice, ...]:
        """The active slices, farthest first; ``depth_order`` is a key of :data:`DEPTH_ORDERS`.

        The defocus of a slice is a monotonic function of its distance (ΔD = A − 1/z for every
        pixel of one eye state), so distance order is ΔD order, one way or the other.
        """
        if depth_order not in DEPTH_ORDERS:
            raise VrrInputError(
                f"`depth_order` must be one of {', '.join(repr(k) for k in DEPTH_ORDERS)}; "
                f"got {depth_order!r}")
        return self.slices[::-1] if depth_order == "descending" else self.slices


def plan_slices(defocus_d, *, step_d: float = 0.125) -> SlicePlan:
    """Slice a defocus map into slices at multiples of ``step_d``, with interpolation weights.

    Parameters
    ----------
    defocus_d : array_like, shape (H, W)
        Per-pixel defocus ΔD, diopters (typically A − 1/z); finite real values.
    step_d : float
        Slice spacing, diopters, > 0. 1/8 D is about the smallest step a human notices.

    Returns
    -------
    SlicePlan
        Active slices only over the range the scene spans; each pixel's weight split between its
        two neighbouring slices (weight 1 on a slice whose centre it sits on).
    """
    d = np.asarray(defocus_d)
    if d.ndim != 2 or d.size == 0:
        raise VrrInputError(f"`defocus_d` must be a non-empty H×W map; got shape {d.shape}")
    if not (np.issubdtype(d.dtype, np.floating) or np.issubdtype(d.dtype, np.integer)):
        raise VrrInputError(f"`defocus_d` must hold real numbers (diopters); got dtype {d.dtype}")
    try:
        step = float(step_d)
    except (TypeError, ValueError):
        raise VrrInputError(f"`step_d` must be a positive number of diopters; got {step_d!r}"
                            ) from None
    if not np.isfinite(step) or step <= 0:
        raise VrrInputError(f"`step_d` must be a positive, finite number of diopters; got {step_d}")
    finite = np.isfinite(d)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        raise VrrInputError(
            f"`defocus_d` must be finite; got {int((~finite).sum())} NaN/inf values (the first, "
            f"{d[r, c]}, at row {r}, column {c}); fill missing depth first")
    del finite
    height, width = d.shape
    eps = np.finfo(d.dtype).eps if np.issubdtype(d.dtype, np.floating) else np.finfo(float).eps
    t_lo, t_hi = float(d.min()) / step, float(d.max()) / step
    span = np.ceil(t_hi) - np.floor(t_lo) + 1
    if not np.isfinite(span) or span > MAX_SLICE_SPAN:
        raise VrrInputError(
            f"`defocus_d` spans {d.min():.6g} to {d.max():.6g} D, {span:.3g} slices of "
            f"`step_d` = {step:g} D, more than {MAX_SLICE_SPAN}; check the depth unit (metres) "
            f"and zero depths, or raise `step_d`")
    # Per pixel: its lower slice k and the fraction towards k + 1, a block of rows at a time so
    # that the float64 temporaries stay small whatever the frame.
    lowest = int(np.floor(t_lo)) - 1  # snapping may move a value down by one
    small = max(abs(lowest), abs(int(np.ceil(t_hi)) + 1)) < 2**15 - 1
    below = np.empty((height, width), dtype=np.int16 if small else np.int32)
    frac = np.empty((height, width), dtype=np.float32)
    count = int(span) + 3
    # Per slice (offset from `lowest`): pixel count, and the rows and columns it is present in
    # as bits (one uint64 word per 64 slices): OR-reductions over a block, which numpy runs
    # without the GIL, where per-slice presence tables of np.bincount would not. A block whose
    # slices span more than a few words (a noisy map over a huge range) updates the boxes
    # pixel by pixel instead, which costs the same whatever the span.
    words = -(-count // 64)
    pixel_count = np.zeros(count, dtype=np.int64)
    box = np.array([[height, 0, width, 0]] * count, dtype=np.int64)
    row_bits = np.zeros((words, height), dtype=np.uint64)
    col_bits = np.zeros((words, width), dtype=np.uint64)
    block_rows = max(1, 2**16 // width)
    for r in range(0, height, block_rows):
        t = d[r:r + block_rows].astype(np.float64) / step
        nearest = np.rint(t)
        snap = np.abs(t - nearest) <= 4 * eps * np.maximum(1.0, np.abs(t))
        t[snap] = nearest[snap]
        k = np.floor(t)
        f = (t - k).astype(np.float32)  # stored in float32: a fraction that rounds to 1 is
        k[f == 1] += 1                  # the next slice's centre
        f[f == 1] = 0
        below[r:r + block_rows] = k
        frac[r:r + block_rows] = f
        offset = (k - lowest).astype(np.int64)
        upper = f > 0
        # A pixel is on slice k and, where f > 0, on k + 1.
        # one count of (slice, upper) pairs: [k, 0] on k alone, [k, 1] on k and k + 1
        pairs = np.bincount((2 * offset + upper).ravel(), minlength=2 * count).reshape(count, 2)
        pixel_count += pairs.sum(axis=1)
        pixel_count[1:] += pairs[:-1, 1]
        if (int(offset.max()) + 1) // 64 - int(offset.min()) // 64 < PRESENCE_WORDS:
            _lay_presence(offset, upper, row_bits[:, r:r + block_rows], col_bits)
        else:
            _widen_boxes(offset, upper, r, box)
    for i in np.flatnonzero(pixel_count):
        bit = np.uint64(1) << np.uint64(i % 64)
        rows = np.flatnonzero(row_bits[i // 64] & bit)
        cols = np.flatnonzero(col_bits[i // 64] & bit)
        if rows.size:
            box[i] = (min(box[i, 0], rows[0]), max(box[i, 1], rows[-1] + 1),
                      min(box[i, 2], cols[0]), max(box[i, 3], cols[-1] + 1))
    grid = _Grid(below=below, frac=frac)
    slices = []
    for i in np.flatnonzero(pixel_count):
        k = int(i) + lowest
        slices.append(Slice(index=k, defocus_d=float(k * step), pixel_count=int(pixel_count[i]),
                            box=tuple(int(v) for v in box[i]), grid=grid))
    slices = tuple(slices)
    active = {sl.index for sl in slices}
    skipped = tuple(k for k in range(slices[0].index, slices[-1].index + 1) if k not in active)
    return SlicePlan(shape=(height, width), step_d=step, slices=slices, skipped=skipped,
                     grid=grid)


#: Words of presence bits (64 slices each) a block of the plan may span and still be laid as
#: bits; one spanning more has its boxes widened pixel by pixel (:func:`_widen_boxes`).
PRESENCE_WORDS = 4


def _widen_boxes(offset: np.ndarray, upper: np.ndarray, row0: int, box: np.ndarray) -> None:
    """Widen each slice's box ``[r0, r1, c0, c1]`` to hold the block's pixels on it (rows from
    ``row0``): slice ``offset`` everywhere and ``offset + 1`` where ``upper``."""
    rows, cols = np.indices(offset.shape)
    rows += row0
    for keys, where in ((offset, None), (offset + 1, upper)):
        k, r, c = ((keys.ravel(), rows.ravel(), cols.ravel()) if where is None
                   else (keys[where], rows[where], cols[where]))
        np.minimum.at(box[:, 0], k, r)
        np.maximum.at(box[:, 1], k, r + 1)
        np.minimum.at(box[:, 2], k, c)
        np.maximum.at(box[:, 3], k, c + 1)


def _lay_presence(offset: np.ndarray, upper: np.ndarray, row_bits: np.ndarray,
                  col_bits: np.ndarray) -> None:
    """OR into ``row_bits`` (words, block rows) and ``col_bits`` (words, W) the slices a block
    of pixels is on: slice ``offset`` everywhere and ``offset + 1`` where ``upper``, slice i as
    bit i % 64 of word i // 64."""
    lo, hi = int(offset.min()), int(offset.max()) + 1  # slices lo … hi (hi from `upper`)
    for word in range(lo // 64, hi // 64 + 1):
        rel = offset - 64 * word  # the lower slice's bit in this word, if it is in [0, 64)
        # Shifts of 64 or more (or negative) are undefined: out-of-word slices shift by 0 and
        # are masked off.
        lower = (rel >= 0) & (rel < 64)
        bits = np.left_shift(lower.astype(np.uint64), np.where(lower, rel, 0).astype(np.uint64))
        rel += 1
        higher = upper & (rel >= 0) & (rel < 64)
        bits |= np.left_shift(higher.astype(np.uint64), np.where(higher, rel, 0).astype(np.uint64))
        row_bits[word] |= np.bitwise_or.reduce(bits, axis=1)
        col_bits[word] |= np.bitwise_or.reduce(bits, axis=0)
