"""A light field: a regular grid of pinhole views on a camera plane, with its geometry.

Geometry and units follow docs/conventions.md, sections 16 and 19 (the HCI 4D light-field
benchmark's conventions): view (r, c) sits at x = (c − c0)·b, y = (r0 − r)·b mm on the camera plane
(x right, y up, looking down −z), the sensors are shifted so that the plane at the focus distance F
has zero disparity, and a point at depth z m, at (column, row) in the centre view, appears in view
(r, c) at (column − (c − c0)·d, row − (r − r0)·d) with d = b/1000·f_px·(1/z − 1/F) px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vrr.checks import MIN_DEPTH_M
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.scenes.scene import check_colour


@dataclass(eq=False)  # arrays inside: element-wise == would make a meaningless __eq__
class LightField:
    """A regular grid of views, linear RGB, with the geometry of the camera plane.

    The constructor validates and converts (float32, contiguous); invalid values raise
    :class:`~vrr.errors.VrrInputError` with one line naming the parameter.

    Attributes
    ----------
    views : ndarray, float32, shape (rows, cols, H, W, C), C = 3 or 1
        Linear light, finite and ≥ 0; ``views[r, c]`` is view (r, c), row 0 at the top of the
        camera plane (y up), column 0 at its left (x right). Odd counts per side, so a centre
        view exists (c0 = (cols − 1)/2, r0 = (rows − 1)/2).
    baseline_mm : float
        Spacing between neighbouring views, mm, > 0 (the same along x and y).
    pixel_pitch_rad : float
        Angular size of the centre pixel, radians (> 0): 1/f_px, f_px being the focal length in
        pixels (``focal_length_mm/sensor_size_mm·max(W, H)`` for the HCI layout).
    focus_distance_m : float
        The depth F whose plane has zero disparity, metres, > 0; ``inf`` for parallel cameras.
    depth_m : ndarray, float32, shape (H, W), or None
        Depth of the centre view, metres along the optical axis (> 0, inf allowed), if known.
    encoding : {'linear', 'srgb'}
        How the source files were encoded; outputs re-encode the same way (the arrays are linear).
    name : str
        A label.
    """

    views: np.ndarray
    baseline_mm: float
    pixel_pitch_rad: float
    focus_distance_m: float
    depth_m: np.ndarray | None = None
    encoding: str = "linear"
    name: str = ""

    def __post_init__(self):
        views = np.asarray(self.views)
        if views.ndim == 4:
            views = views[..., np.newaxis]
        if views.ndim != 5 or views.shape[4] not in (1, 3) or 0 in views.shape:
            raise VrrInputError(f"`views` must be a (rows, cols, H, W, 3) array of views; got "
                                f"shape {views.shape}")
        rows, cols = views.shape[:2]
        if rows % 2 == 0 or cols % 2 == 0:
            raise VrrInputError(f"`views`: {rows}×{cols} views; give an odd number of views per "
                                "side, so that a centre view exists")
        check_colour(views, "`views`")
        self.views = np.ascontiguousarray(views, dtype=np.float32)
        self.baseline_mm = check_number(self.baseline_mm, "baseline_mm", "mm")
        self.pixel_pitch_rad = check_number(self.pixel_pitch_rad, "pixel_pitch_rad", "radians")
        self.focus_distance_m = check_number(self.focus_distance_m, "focus_distance_m", "metres",
                                             allow_inf=True)
        if self.depth_m is not None:
            depth = np.asarray(self.depth_m)
            if depth.shape != views.shape[2:4]:
                raise VrrInputError(f"`depth_m` shape {depth.shape} does not match the views' "
                                    f"{views.shape[2:4]}; give the centre view's depth map")
            depth = np.ascontiguousarray(depth, dtype=np.float32)
            with np.errstate(invalid="ignore"):
                bad = ~(depth > 0)
            if bad.any():
                raise VrrInputError(f"`depth_m` has {int(bad.sum())} NaN or non-positive values; "
                                    "give metres > 0 (inf allowed)")
            self.depth_m = depth
        if self.encoding not in ("linear", "srgb"):
            raise VrrInputError(f"`encoding` must be one of linear, srgb; got {self.encoding!r}")

    # ---- shape ---------------------------------------------------------------------------------
    @property
    def rows(self) -> int:
        """Views per column of the grid (along y)."""
        return int(self.views.shape[0])

    @property
    def cols(self) -> int:
        """Views per row of the grid (along x)."""
        return int(self.views.shape[1])

    def __repr__(self) -> str:  # the geometry, not the views' numbers
        return (f"LightField({self.rows}×{self.cols} views of {self.width}×{self.height} px, "
                f"{self.channels} channels, baseline {self.baseline_mm:g} mm, pixel "
                f"{self.pixel_pitch_rad * 1e3:.4g} mrad, zero disparity at "
                f"{self.focus_distance_m:g} m, "
                f"depth {'given' if self.depth_m is not None else 'none'})")

    @property
    def height(self) -> int:
        """Pixels per view, vertically."""
        return int(self.views.shape[2])

    @property
    def width(self) -> int:
        """Pixels per view, horizontally."""
        return int(self.views.shape[3])

    @property
    def channels(self) -> int:
        return int(self.views.shape[4])

    @property
    def centre_index(self) -> tuple[int, int]:
        """(r0, c0): the centre view's row and column."""
        return self.rows // 2, self.cols // 2

    @property
    def centre_view(self) -> np.ndarray:
        """The centre view, (H, W, C) float32 linear."""
        r0, c0 = self.centre_index
        return self.views[r0, c0]

    @property
    def focal_px(self) -> float:
        """Focal length in pixels, f_px = 1/pixel_pitch_rad."""
        return 1.0 / self.pixel_pitch_rad

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, degrees: ``2·atan(W/(2·f_px))``."""
        return math.degrees(2.0 * math.atan(self.pixel_pitch_rad * self.width / 2.0))

    # ---- geometry ------------------------------------------------------------------------------
    def position_mm(self, row: int, col: int) -> tuple[float, float]:
        """(x, y) of view (row, col) on the camera plane, mm: ((c − c0)·b, (r0 − r)·b)."""
        r0, c0 = self.centre_index
        return (col - c0) * self.baseline_mm, (r0 - row) * self.baseline_mm

    def positions_mm(self) -> np.ndarray:
        """(rows, cols, 2) array of every view's (x, y), mm."""
        r0, c0 = self.centre_index
        x = (np.arange(self.cols) - c0) * self.baseline_mm
        y = (r0 - np.arange(self.rows)) * self.baseline_mm
        return np.stack(np.broadcast_arrays(x[None, :], y[:, None]), axis=-1)

    def disparity_px(self, depth_m):
        """Disparity per view step of a point at ``depth_m`` metres (a number or an array):
        d = b/1000·f_px·(1/z − 1/F) px; positive in front of the focus plane."""
        z = np.asarray(depth_m, dtype=np.float64)
        with np.errstate(divide="ignore"):
            vergence = np.where(np.isinf(z), 0.0, 1.0 / z)
        d = self.baseline_mm / 1000.0 * self.focal_px * (vergence - 1.0 / self.focus_distance_m)
        return float(d) if d.ndim == 0 else d

    def depth_of_disparity(self, disparity_px):
        """The inverse of :meth:`disparity_px`: metres (inf where 1/z reaches 0 or below)."""
        d = np.asarray(disparity_px, dtype=np.float64)
        vergence = d * 1000.0 / (self.baseline_mm * self.focal_px) + 1.0 / self.focus_distance_m
        with np.errstate(divide="ignore"):
            z = np.where(vergence > 0, 1.0 / np.maximum(vergence, 1e-300), np.inf)
        return float(z) if z.ndim == 0 else z

    def shift_px(self, x_mm, y_mm, depth_m) -> tuple:
        """Where a point moves, (Δcolumn, Δrow) px, in a view at (x, y) mm against the centre
        view: (−x, +y)/b·d, d the point's disparity (:meth:`disparity_px`)."""
        d = self.disparity_px(depth_m)
        return -np.asarray(x_mm) / self.baseline_mm * d, np.asarray(y_mm) / self.baseline_mm * d

    def with_views(self, views, *, depth_m=None, name: str | None = None) -> LightField:
        """A light field of the same geometry (baseline, pitch, focus distance, encoding) around
        other views of the same grid size or a centred odd crop of it: ``views`` (rows, cols,
        H, W, C), ``depth_m`` the centre view's depth or None."""
        return LightField(views, self.baseline_mm, self.pixel_pitch_rad, self.focus_distance_m,
                          depth_m=depth_m, encoding=self.encoding,
                          name=self.name if name is None else name)

    def describe(self) -> dict:
        """The geometry as plain numbers (what ``vrr lightfield info`` prints)."""
        zmin = None
        if self.depth_m is not None:
            finite = self.depth_m[np.isfinite(self.depth_m)]
            zmin = float(finite.min()) if finite.size else math.inf
        return {"name": self.name, "views": [self.rows, self.cols],
                "size_px": [self.width, self.height], "channels": self.channels,
                "baseline_mm": self.baseline_mm, "focal_px": self.focal_px,
                "pixel_pitch_rad": self.pixel_pitch_rad, "fov_deg": self.fov_deg,
                "focus_distance_m": self.focus_distance_m, "encoding": self.encoding,
                "depth": None if self.depth_m is None else {
                    "min_m": zmin, "max_m": float(self.depth_m.max())}}


def check_depth_map(depth_m, shape, where: str) -> np.ndarray:
    """A centre-view depth map as float32 (H, W), metres ≥ :data:`~vrr.checks.MIN_DEPTH_M`."""
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.shape != tuple(shape):
        got = f"{depth.shape[1]}×{depth.shape[0]}" if depth.ndim == 2 else f"{depth.shape}"
        raise VrrInputError(f"{where}: the depth map is {got} px, the views are "
                            f"{shape[1]}×{shape[0]}; give the centre view's depth map")
    with np.errstate(invalid="ignore"):
        bad = ~(depth >= MIN_DEPTH_M)
    if bad.any():
        raise VrrInputError(f"{where}: {int(bad.sum())} depths are NaN or below "
                            f"{MIN_DEPTH_M:g} m; give metres along the optical axis")
    return depth


__all__ = ["LightField", "check_depth_map"]
