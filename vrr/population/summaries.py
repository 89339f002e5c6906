"""A population's view of one scene summarised: the mean image, per-pixel percentiles and a
contact sheet, computed from the per-eye images (linear light) without holding them all at once.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vrr.checks import count, number
from vrr.errors import VrrInputError
from vrr.scenes.io import read_image

#: Percentiles written beside the mean (per pixel and channel, across the eyes).
PERCENTILES = (10, 90)
#: Most thumbnails on a contact sheet (the first eyes, in cohort order) and their width, px.
SHEET_EYES = 64
THUMB_WIDTH_PX = 160


def _image(path) -> np.ndarray:
    pixels, _, _ = read_image(path)
    return np.asarray(pixels, dtype=np.float32)


def population_images(paths, *, max_memory_bytes=2**30, scratch=None) -> dict:
    """Mean and per-pixel 10th/90th percentile images of the images at ``paths`` (linear light).

    Parameters
    ----------
    paths : sequence of path-like
        Images of the same shape (H, W, C), linear light (EXR), one per eye.
    max_memory_bytes : int
        Above this, the stack of images is held in a memory-mapped file in ``scratch``
        (removed afterwards) and the percentiles are taken a band of rows at a time.
    scratch : path-like, optional
        Folder for that file (default: the first image's folder).

    Returns
    -------
    dict of str to ndarray float32 (H, W, C)
        ``'mean'``, ``'p10'``, ``'p90'`` (linear percentiles: NumPy's default interpolation).
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise VrrInputError("no images to summarise (every eye failed?)")
    budget = int(number(max_memory_bytes, "max_memory_bytes", "bytes"))
    first = _image(paths[0])
    shape = first.shape
    need = len(paths) * first.nbytes
    folder = Path(scratch) if scratch is not None else paths[0].parent
    mapped = None
    if need <= budget:
        stack = np.empty((len(paths),) + shape, np.float32)
    else:
        mapped = folder / ".vrr-percentile-stack.npy"
        stack = np.lib.format.open_memmap(mapped, mode="w+", dtype=np.float32,
                                          shape=(len(paths),) + shape)
    try:
        total = np.zeros(shape, np.float64)
        for i, path in enumerate(paths):
            image = first if i == 0 else _image(path)
            if image.shape != shape:
                raise VrrInputError(f"{path}: shape {image.shape} differs from {paths[0]}'s "
                                    f"{shape}; the cohort's images must be of one scene")
            stack[i] = image
            total += image
        out = {"mean": (total / len(paths)).astype(np.float32)}
        # np.percentile sorts a float64 copy of each band: about 16 bytes per value held.
        rows = max(1, budget // (16 * len(paths) * shape[1] * shape[2]))
        pct = {p: np.empty(shape, np.float32) for p in PERCENTILES}
        for r0 in range(0, shape[0], rows):
            band = np.percentile(np.asarray(stack[:, r0:r0 + rows]), PERCENTILES, axis=0)
            for p, values in zip(PERCENTILES, band, strict=True):
                pct[p][r0:r0 + rows] = values
        out.update({f"p{p}": pct[p] for p in PERCENTILES})
        return out
    finally:
        del stack
        if mapped is not None:
            mapped.unlink(missing_ok=True)


def contact_sheet(paths, *, columns=None, thumb_width_px=THUMB_WIDTH_PX, gap_px=4) -> np.ndarray:
    """The first :data:`SHEET_EYES` images as thumbnails on a grid (linear light, row-major in
    the order given; gaps white), ``thumb_width_px`` pixels wide each."""
    from skimage.transform import resize

    paths = [Path(p) for p in paths][:SHEET_EYES]
    if not paths:
        raise VrrInputError("no images for the contact sheet (every eye failed?)")
    width = count(thumb_width_px, "thumb_width_px")
    cols = columns or math.ceil(math.sqrt(len(paths)))
    rows = math.ceil(len(paths) / cols)
    thumbs = []
    for path in paths:
        image = _image(path)
        height = max(1, round(image.shape[0] * width / image.shape[1]))
        thumbs.append(resize(image, (height, width, image.shape[2]), order=1,
                             anti_aliasing=True, preserve_range=True).astype(np.float32))
    th, channels = thumbs[0].shape[0], thumbs[0].shape[2]
    sheet = np.ones((rows * th + (rows + 1) * gap_px, cols * width + (cols + 1) * gap_px,
                     channels), np.float32)
    for k, thumb in enumerate(thumbs):
        r, c = divmod(k, cols)
        y, x = gap_px + r * (th + gap_px), gap_px + c * (width + gap_px)
        sheet[y:y + th, x:x + width] = thumb[:th]
    return sheet


__all__ = ["PERCENTILES", "SHEET_EYES", "THUMB_WIDTH_PX", "population_images", "contact_sheet"]
