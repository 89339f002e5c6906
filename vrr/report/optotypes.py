"""Sloan-style letters and a logMAR letter chart, drawn by vrr as images of reflectance.

The ten Sloan letters (C D H K N O R S V Z) are drawn on a 5 × 5 grid whose cell is the
letter's minimum angle of resolution (MAR): the letter is 5·MAR high and wide, a stroke one MAR
wide (Sloan 1959; ISO 8596). These are simple block glyphs on that grid, not the licensed
outlines. Sizes follow logMAR: MAR = 10^logMAR arcmin. Each pixel holds the letter's coverage of
its area (8 × 8 sub-samples), so letters finer than a few pixels keep their size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vrr.checks import number

_GLYPHS = {
    "C": (".###.", "#...#", "#....", "#...#", ".###."),
    "D": ("####.", "#...#", "#...#", "#...#", "####."),
    "H": ("#...#", "#...#", "#####", "#...#", "#...#"),
    "K": ("#...#", "#..#.", "###..", "#..#.", "#...#"),
    "N": ("#...#", "##..#", "#.#.#", "#..##", "#...#"),
    "O": (".###.", "#...#", "#...#", "#...#", ".###."),
    "R": ("####.", "#...#", "####.", "#..#.", "#...#"),
    "S": (".####", "#....", ".###.", "....#", "####."),
    "V": ("#...#", "#...#", ".#.#.", ".#.#.", "..#.."),
    "Z": ("#####", "...#.", "..#..", ".#...", "#####"),
}
SLOAN_LETTERS = "CDHKNORSVZ"
#: The chart's lines, logMAR, top to bottom (MAR 10′ … 0.5′), five letters each.
CHART_LOGMAR = tuple(round(1.0 - 0.1 * k, 1) for k in range(14))
#: Reflectance of the paper and of the ink (a printed chart in linear light).
PAPER, INK = 0.9, 0.05
_SUB = 8


def glyph(letter: str) -> np.ndarray:
    """The 5 × 5 ink mask (bool, row 0 at the top) of a Sloan letter."""
    rows = _GLYPHS[letter.upper()]
    return np.array([[c == "#" for c in row] for row in rows])


@dataclass(frozen=True)
class ChartLine:
    """One line of the chart: its logMAR, letters and where they are (pixel rows, columns)."""

    logmar: float
    letters: str
    rows: tuple[int, int]
    columns: tuple[int, int]
    ink: np.ndarray  # coverage of this line's letters, 0..1, over its box (rows × columns)

    @property
    def mar_arcmin(self) -> float:
        return 10 ** self.logmar


@dataclass(frozen=True)
class LetterChart:
    """A logMAR chart as reflectance (H, W), at ``pixel_arcmin`` per pixel, and its lines."""

    reflectance: np.ndarray
    pixel_arcmin: float
    lines: tuple[ChartLine, ...]

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, degrees (the chart's width in angle)."""
        width_rad = self.reflectance.shape[1] * math.radians(self.pixel_arcmin / 60)
        return math.degrees(2 * math.atan(width_rad / 2))

    def line_contrast(self, image) -> list[float]:
        """Each line's letter contrast in ``image`` (H, W[, C], linear light; mean over channels).

        The image over the line's box is fitted (least squares) as ``a + b·coverage`` of the
        printed letters' ink; the contrast is ``−b/a``: 1 − ink/paper (0.94) for the printed chart
        at any letter size, whatever the pixels the strokes only partly cover, and 0 when the
        letters have blurred into the paper (or become something else)."""
        img = np.asarray(image, dtype=np.float64)
        if img.ndim == 3:
            img = img.mean(axis=2)
        out = []
        for line in self.lines:
            (r0, r1), (c0, c1) = line.rows, line.columns
            cover = line.ink.astype(np.float64).ravel()
            values = img[r0:r1, c0:c1].ravel()
            design = np.stack([np.ones_like(cover), cover], axis=1)
            (a, b), *_ = np.linalg.lstsq(design, values, rcond=None)
            out.append(float(-b / a))
        return out


def _draw(canvas, mask, top_px, left_px, cell_px):
    """Add the coverage of ``mask`` (5 × 5) at (top, left), cells of ``cell_px`` pixels."""
    size = 5 * cell_px
    r0, c0 = int(math.floor(top_px)), int(math.floor(left_px))
    r1, c1 = int(math.ceil(top_px + size)), int(math.ceil(left_px + size))
    sub = (np.arange(_SUB) + 0.5) / _SUB
    ys = (np.arange(r0, r1)[:, None] + sub[None, :]).ravel()  # sub-sample centres, px
    xs = (np.arange(c0, c1)[:, None] + sub[None, :]).ravel()
    iy = np.floor((ys - top_px) / cell_px).astype(int)
    ix = np.floor((xs - left_px) / cell_px).astype(int)
    inside_y, inside_x = (iy >= 0) & (iy < 5), (ix >= 0) & (ix < 5)
    hit = np.zeros((ys.size, xs.size))
    hit[np.ix_(inside_y, inside_x)] = mask[np.ix_(iy[inside_y], ix[inside_x])]
    cover = hit.reshape(r1 - r0, _SUB, c1 - c0, _SUB).mean(axis=(1, 3))
    canvas[r0:r1, c0:c1] += cover


def letter_chart(*, pixel_arcmin=0.5, logmar=CHART_LOGMAR, margin_arcmin=30.0) -> LetterChart:
    """The chart: five letters a line (spaced one letter width apart, ETDRS style), a line's
    height apart, the lines centred; paper 0.9 and ink 0.05 reflectance.

    Parameters
    ----------
    pixel_arcmin : float
        Pixel pitch, arcmin (0.5′: the smallest letters, logMAR −0.3, are 2.5′ = 5 px high).
    logmar : sequence of float
        The lines' sizes, logMAR, top to bottom.
    margin_arcmin : float
        Paper around the letters, arcmin (room for the blur before the image's edge).
    """
    pitch = number(pixel_arcmin, "pixel_arcmin", "arcmin")
    margin = number(margin_arcmin, "margin_arcmin", "arcmin", positive=False) / pitch
    mars = [10 ** v / pitch for v in logmar]  # cell size, px
    width = int(math.ceil(9 * 5 * max(mars) + 2 * margin))
    height = int(math.ceil(sum(10 * m for m in mars) + 2 * margin))
    ink = np.zeros((height, width))
    lines = []
    top = margin
    for k, (value, cell) in enumerate(zip(logmar, mars, strict=True)):
        letters = "".join(SLOAN_LETTERS[(3 * k + 7 * i) % 10] for i in range(5))
        line_ink = np.zeros_like(ink)
        left = (width - 9 * 5 * cell) / 2
        for i, letter in enumerate(letters):
            _draw(line_ink, glyph(letter), top, left + 10 * cell * i, cell)
        rows = (int(math.floor(top - 2.5 * cell)), int(math.ceil(top + 7.5 * cell)))
        cols = (int(math.floor(left - 2.5 * cell)), int(math.ceil(left + 47.5 * cell)))
        rows = (max(0, rows[0]), min(height, rows[1]))
        cols = (max(0, cols[0]), min(width, cols[1]))
        line_ink = np.clip(line_ink, 0, 1)
        ink += line_ink
        crop = line_ink[rows[0]:rows[1], cols[0]:cols[1]].astype(np.float32)
        lines.append(ChartLine(float(value), letters, rows, cols, crop))
        top += 10 * cell
    reflectance = PAPER - (PAPER - INK) * np.clip(ink, 0, 1)
    return LetterChart(reflectance.astype(np.float32), pitch, tuple(lines))


__all__ = ["SLOAN_LETTERS", "CHART_LOGMAR", "PAPER", "INK", "glyph", "ChartLine",
           "LetterChart", "letter_chart"]
