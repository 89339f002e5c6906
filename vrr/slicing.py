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

Storage is sparse: each active slice keeps the flat index and weight of its own pixels (at most
two entries per pixel over the whole plan, 8 bytes each, whatever the number of slices) and its
bounding box; the plan is built a block of rows at a time, so it never holds more than that;
:meth:`Slice.weight_map` makes a dense map of a box on demand. No H×W array per slice is ever held.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import VrrInputError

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
    pixels : ndarray of int32 (int64 beyond 2³¹ pixels)
        Flat (row-major) frame indices of those pixels, ascending.
    weight : ndarray of float32
        Their weights, in (0, 1].
    width : int
        Frame width, pixels (to turn flat indices into rows and columns).
    """

    index: int
    defocus_d: float
    pixel_count: int
    box: tuple[int, int, int, int]
    pixels: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)
    width: int = field(repr=False)

    @property
    def rows(self) -> np.ndarray:
        """Frame rows of the slice's pixels (computed on request)."""
        return self.pixels // self.width

    @property
    def cols(self) -> np.ndarray:
        """Frame columns of the slice's pixels (computed on request)."""
        return self.pixels % self.width

    @property
    def box_shape(self) -> tuple[int, int]:
        """(height, width) of :attr:`box`, pixels."""
        r0, r1, c0, c1 = self.box
        return r1 - r0, c1 - c0

    def weight_map(self, box: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Dense float32 weights over ``box`` (frame coordinates, half-open; default: own box).

        Pixels of the slice outside ``box`` are left out; pixels of ``box`` outside the slice are 0.
        """
        r0, r1, c0, c1 = self.box if box is None else (int(v) for v in box)
        if r1 < r0 or c1 < c0:
            raise VrrInputError(f"`box` must be (row0, row1, col0, col1) with row0 ≤ row1 and "
                                f"col0 ≤ col1; got {box}")
        out = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
        if r1 == r0 or c1 == c0:
            return out
        # The pixels of rows r0..r1 are a contiguous run of the ascending flat indices.
        lo, hi = np.searchsorted(self.pixels, [r0 * self.width, r1 * self.width])
        rows, cols = np.divmod(self.pixels[lo:hi], self.width)
        weight = self.weight[lo:hi]
        if not (c0 <= self.box[2] and self.box[3] <= c1):
            inside = (cols >= c0) & (cols < c1)
            rows, cols, weight = rows[inside], cols[inside], weight[inside]
        out[rows - r0, cols - c0] = weight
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
    """

    shape: tuple[int, int]
    step_d: float
    slices: tuple[Slice, ...]
    skipped: tuple[int, ...]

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
    # Slice indices as small unsigned offsets from `base` (snapping may move a value by one):
    # numpy's stable sort of 8- or 16-bit keys is a radix sort, linear in the pixel count.
    base = int(np.floor(t_lo)) - 1
    key_t = np.uint8 if span + 3 < 2**8 else np.uint16 if span + 3 < 2**16 else np.uint32
    int_t = np.int32 if d.size < 2**31 else np.int64

    # Rows are sliced a block at a time, so that the temporaries stay small whatever the frame;
    # each block's entries go to their slices in pixel order, so a slice's pixels ascend.
    pieces: dict[int, list] = {}
    block_rows = max(1, 2**16 // width)
    for r in range(0, height, block_rows):
        t = d[r:r + block_rows].astype(np.float64).ravel() / step
        nearest = np.rint(t)
        snap = np.abs(t - nearest) <= 4 * eps * np.maximum(1.0, np.abs(t))
        t[snap] = nearest[snap]
        below = np.floor(t)
        frac = t - below
        offset = (below - base).astype(key_t)
        upper = frac > 0
        pixel = np.arange(r * width, r * width + t.size, dtype=int_t)
        # Two entries per pixel at most: (k, pixel, 1 − f) and, where f > 0, (k + 1, pixel, f),
        # in pixel order, so that the stable sort leaves each slice's pixels ascending.
        keep = np.ones(2 * t.size, dtype=bool)
        keep[1::2] = upper
        keys = np.empty(2 * t.size, dtype=key_t)
        keys[0::2], keys[1::2] = offset, offset + key_t(1)
        wts = np.empty(2 * t.size, dtype=np.float32)
        wts[0::2], wts[1::2] = 1.0 - frac, frac
        keys, wts = keys[keep], wts[keep]
        pix = np.repeat(pixel, 1 + upper)
        order = np.argsort(keys, kind="stable")
        keys, pix, wts = keys[order], pix[order], wts[order]
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        ends = np.r_[starts[1:], keys.size]
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            pieces.setdefault(int(keys[s]) + base, []).append((pix[s:e], wts[s:e]))

    slices = []
    for k in sorted(pieces):
        parts = pieces.pop(k)
        pix = parts[0][0].copy() if len(parts) == 1 else np.concatenate([p for p, _ in parts])
        wts = parts[0][1].copy() if len(parts) == 1 else np.concatenate([w for _, w in parts])
        del parts
        cols = pix % width
        box = (int(pix[0] // width), int(pix[-1] // width) + 1, int(cols.min()),
               int(cols.max()) + 1)
        del cols
        slices.append(Slice(index=k, defocus_d=float(k * step), pixel_count=int(pix.size),
                            box=box, pixels=pix, weight=wts, width=width))
    slices = tuple(slices)
    active = {sl.index for sl in slices}
    skipped = tuple(k for k in range(slices[0].index, slices[-1].index + 1) if k not in active)
    return SlicePlan(shape=(height, width), step_d=step, slices=slices, skipped=skipped)
