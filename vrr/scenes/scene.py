"""Scenes: linear colour, depth in metres, angular pixel pitch (long: a loader per format).

Loaders
-------
:func:`load_scene` reads

- one EXR holding colour and depth (``R, G, B`` or ``Y``, and ``Z``; optional ``A``, not used);
- an image (EXR, PNG, JPEG, TIFF) plus a depth map (``depth=``: float EXR/TIFF/PFM in metres, an
  integer PNG/TIFF with ``depth_scale_m`` metres per count, or a ``.npy`` array in metres);
- an image plus a disparity map (``disparity=``: ``.npy``, PFM, EXR or float TIFF, pixels) and
  the stereo calibration (``baseline_mm``, ``focal_px``, ``doffs_px``):
  ``Z[mm] = baseline·f/(d + doffs)``;
- ``"demo:motorcycle"``: the Middlebury 2014 Motorcycle pair bundled with scikit-image.

Missing-depth policy
--------------------
- Depth values that are NaN, ``-inf``, 0 or negative are *missing*. ``+inf`` in a depth map is not
  missing: it is an object infinitely far away (a sky in a rendered EXR), whose defocus is well
  defined (vergence 1/z = 0), so it is kept.
- Disparities that are NaN, ±inf, or ≤ −doffs (zero or negative ``d + doffs``) are missing.
  (scikit-image's motorcycle disparity marks missing pixels with ``inf``, although its docstring
  says NaN; both are handled.)
- Missing pixels take the depth of the nearest valid pixel (Euclidean distance,
  ``scipy.ndimage.distance_transform_edt``); ``Scene.filled`` marks them. A map with no valid
  pixel at all is an error.
- Depths nearer than :data:`vrr.checks.MIN_DEPTH_M` (1 cm) are refused by the loader with the
  count of such pixels: nothing an eye sees lies that close, so they are a unit slip
  (``depth_scale_m``) or a broken map, and their blur would cost minutes and gigabytes.

Field of view
-------------
Taken from ``fov_deg``, else ``focal_px`` (the centre pixel spans ``1/focal_px`` rad), else the
file's :data:`vrr.scenes.io.FOV_ATTRIBUTE` header attribute (``vrr:fov_deg``), else it is an error.
The pixel pitch is ``2·tan(FOV/2)/width`` radians (docs/conventions.md).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from vrr import color
from vrr.checks import MAX_COLOUR, MIN_DEPTH_M, count
from vrr.errors import VrrInputError
from vrr.scenes.io import FOV_ATTRIBUTE, existing_file, read_image

#: Calibration of scikit-image's down-sampled (500×741) Middlebury 2014 Motorcycle pair, from
#: ``skimage.data.stereo_motorcycle``'s docstring.
MOTORCYCLE_CALIBRATION = {"focal_px": 994.978, "doffs_px": 31.086, "baseline_mm": 193.001}

DEMO_SCENES = ("motorcycle",)

#: Relative disagreement allowed between ``fov_deg`` and ``focal_px`` when both are given.
_FOV_FOCAL_RTOL = 1e-3


@dataclass(eq=False)  # arrays inside: element-wise == would make a meaningless __eq__
class Scene:
    """A scene ready to render.

    The constructor validates and converts (float32, contiguous); invalid values raise
    :class:`~vrr.errors.VrrInputError`.

    Attributes
    ----------
    rgb : ndarray, float32, shape (H, W, 3) or (H, W, 1)
        Linear light, finite and ≥ 0 (HDR values above 1 allowed). One channel: a grey scene.
    depth_m : ndarray, float32, shape (H, W)
        Metres along the optical axis. Never NaN, always > 0; may be ``+inf`` (infinitely far:
        vergence 0 D).
    pixel_pitch_rad : float
        Angular size of the centre pixel, radians: ``2·tan(FOV/2)/width``.
    encoding : {'linear', 'srgb'}
        How the source file was encoded; outputs re-encode the same way.
    name : str
        A label (the file's stem, or the demo's name).
    filled : ndarray of bool, shape (H, W), or None
        True where the depth was missing in the source and filled by the policy (see the module
        notes); None when the scene did not come through a loader.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    pixel_pitch_rad: float
    encoding: str = "linear"
    name: str = ""
    filled: np.ndarray | None = None

    def __post_init__(self):
        rgb = np.asarray(self.rgb)
        if rgb.ndim == 2:
            rgb = rgb[:, :, np.newaxis]
        if rgb.ndim != 3 or rgb.shape[2] not in (1, 3):
            raise VrrInputError(f"`rgb` must be H×W×3 or H×W×1 (grey); got shape {rgb.shape}")
        check_colour(rgb, "`rgb`")
        self.rgb = np.ascontiguousarray(rgb, dtype=np.float32)
        depth = np.asarray(self.depth_m)
        if depth.shape != rgb.shape[:2]:
            raise VrrInputError(f"`depth_m` shape {depth.shape} does not match the image's "
                                f"{rgb.shape[:2]}; give a depth map of the same size")
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        bad = ~_valid_depth(depth)
        if bad.any():
            raise VrrInputError(f"`depth_m` has {int(bad.sum())} NaN or non-positive values; "
                                "fill them first (vrr.scenes.scene.fill_missing_depth)")
        self.depth_m = depth
        pitch = float(self.pixel_pitch_rad)
        if not (math.isfinite(pitch) and pitch > 0):
            raise VrrInputError(f"`pixel_pitch_rad` must be a positive number of radians; "
                                f"got {self.pixel_pitch_rad}")
        self.pixel_pitch_rad = pitch
        if self.encoding not in color.ENCODINGS:
            raise VrrInputError(f"`encoding` must be one of {', '.join(color.ENCODINGS)}; "
                                f"got {self.encoding!r}")
        if self.filled is not None:
            filled = np.asarray(self.filled)
            if filled.shape != depth.shape or filled.dtype != bool:
                raise VrrInputError(f"`filled` must be a bool array of shape {depth.shape}; "
                                    f"got {filled.dtype} {filled.shape}")
            self.filled = filled

    @property
    def height(self) -> int:
        """Image height, pixels."""
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        """Image width, pixels."""
        return int(self.rgb.shape[1])

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, degrees: ``2·atan(pitch·width/2)``."""
        return math.degrees(2.0 * math.atan(self.pixel_pitch_rad * self.width / 2.0))

    def resized(self, *, width: int) -> Scene:
        """The same scene and field of view, ``width`` pixels across (height in proportion).

        Colour is resampled in linear light with anti-aliasing (each new pixel about the mean
        over its area when shrinking); depth is taken from the nearest source pixel, since
        averaging depths across an occlusion edge would invent surfaces in between. The pitch
        (rad) scales by the old width over the new, which keeps ``2·tan(FOV/2)``.
        """
        from skimage.transform import resize

        new_w = count(width, "width")
        new_h = max(1, round(self.height * new_w / self.width))
        rgb = resize(self.rgb, (new_h, new_w, self.rgb.shape[2]), order=1,
                     anti_aliasing=new_w < self.width, preserve_range=True)
        depth = resize(self.depth_m, (new_h, new_w), order=0, anti_aliasing=False,
                       preserve_range=True)
        filled = None if self.filled is None else resize(
            self.filled, (new_h, new_w), order=0, anti_aliasing=False).astype(bool)
        return Scene(np.clip(rgb, 0.0, None), depth,
                     self.pixel_pitch_rad * self.width / new_w, self.encoding, self.name, filled)


# --------------------------------------------------------------------------------------------
# Array-level helpers


def _valid_depth(depth: np.ndarray) -> np.ndarray:
    """True where a depth is usable: > 0 (``+inf`` included), not NaN."""
    with np.errstate(invalid="ignore"):
        return depth > 0  # NaN compares False


def check_colour(rgb: np.ndarray, where: str) -> None:
    if rgb.size == 0:
        raise VrrInputError(f"{where}: the image is empty (shape {rgb.shape}); "
                            "give a non-empty image")
    if not np.issubdtype(rgb.dtype, np.number) or np.iscomplexobj(rgb):
        raise VrrInputError(f"{where}: colour must be real numbers; got dtype {rgb.dtype}")
    finite = np.isfinite(rgb)
    if not finite.all():
        raise VrrInputError(f"{where}: {int((~finite).sum())} colour values are NaN or infinite; "
                            "repair them (oiiotool --fixnan black for an image file, "
                            "numpy.nan_to_num for an array)")
    if np.any(rgb < 0):
        raise VrrInputError(f"{where}: {int((rgb < 0).sum())} colour values are negative "
                            f"(min {float(rgb.min()):g}); light cannot be negative — clamp "
                            "them to 0 (e.g. oiiotool --clamp:min=0)")
    bright = rgb > MAX_COLOUR
    if bright.any():
        raise VrrInputError(f"{where}: {int(bright.sum())} colour values exceed {MAX_COLOUR:g} "
                            f"(max {float(rgb.max()):.3g}), brighter than any scene in any unit "
                            "(a blur of them would overflow); scale the image down")


def disparity_to_depth_m(disparity_px, *, baseline_mm: float, focal_px: float,
                         doffs_px: float) -> np.ndarray:
    """Stereo disparity → depth along the optical axis: ``Z[mm] = baseline·f/(d + doffs)``.

    Parameters
    ----------
    disparity_px : array_like, any shape
        Disparity d, pixels.
    baseline_mm : float
        Camera baseline, mm, > 0.
    focal_px : float
        Focal length, pixels, > 0.
    doffs_px : float
        x-difference of the two principal points, pixels (Middlebury's ``doffs``), finite.

    Returns
    -------
    ndarray, float32, same shape
        Depth, metres, > 0 and finite where the disparity is valid; NaN where it is missing
        (NaN, ±inf, or ``d + doffs ≤ 0``).
    """
    for name, value, positive in (("baseline_mm", baseline_mm, True),
                                  ("focal_px", focal_px, True), ("doffs_px", doffs_px, False)):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise VrrInputError(f"`{name}` must be a number; got {value!r}") from None
        if not math.isfinite(v) or (positive and v <= 0):
            need = "a positive number" if positive else "a finite number"
            raise VrrInputError(f"`{name}` must be {need}; got {value}")
    d = np.asarray(disparity_px, dtype=np.float64)
    denom = d + float(doffs_px)
    valid = np.isfinite(d) & (denom > 0)
    z_mm = np.full(d.shape, np.nan)
    np.divide(float(baseline_mm) * float(focal_px), denom, out=z_mm, where=valid)
    return (z_mm / 1000.0).astype(np.float32)


def check_near_depth(depth_m, where: str, fix: str = "check the depth unit (metres)") -> None:
    """Refuse depths nearer than :data:`vrr.checks.MIN_DEPTH_M` (1 cm), naming how many.

    ``where`` names the source (a file, or ``"`depth_m`"``), ``fix`` what to change.
    """
    depth = np.asarray(depth_m)
    with np.errstate(invalid="ignore"):
        near = depth < MIN_DEPTH_M
    n = int(np.count_nonzero(near))
    if n:
        nearest = float(np.min(depth[near]))
        raise VrrInputError(f"{where}: {n} pixel(s) nearer than {MIN_DEPTH_M * 100:g} cm "
                            f"(nearest {nearest:.3g} m), nearer than anything an eye sees; "
                            f"depths are metres — {fix}")


def fill_missing_depth(depth_m, *, source: str = "`depth_m`") -> tuple[np.ndarray, np.ndarray]:
    """Fill missing depths from the nearest valid pixel.

    Parameters
    ----------
    depth_m : array_like, any shape (usually H×W)
        Depth, metres. Missing: NaN, ``-inf``, 0, negative. ``+inf`` (infinitely far) is valid
        and kept.
    source : str
        What to name in the error message (a file name).

    Returns
    -------
    filled : ndarray, float32, same shape
        ``depth_m`` with each missing pixel replaced by the value of its nearest valid pixel
        (Euclidean distance, ``scipy.ndimage.distance_transform_edt``; ties broken by scipy's
        scan order). > 0 everywhere, no NaN.
    mask : ndarray of bool, same shape
        True where a value was filled.

    Raises
    ------
    VrrInputError
        No pixel holds a valid depth.
    """
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.size == 0:
        raise VrrInputError(f"{source}: the depth map is empty; give a non-empty depth map")
    mask = ~_valid_depth(depth)
    if mask.all():
        raise VrrInputError(f"{source}: no pixel has a valid depth (all NaN, 0 or negative); "
                            "check the file and its units")
    if not mask.any():
        return depth.copy(), mask
    indices = ndimage.distance_transform_edt(mask, return_distances=False, return_indices=True)
    return depth[tuple(indices)], mask


def scene_from_arrays(rgb, depth_m, *, fov_deg: float | None = None,
                      pixel_pitch_rad: float | None = None, encoding: str = "linear",
                      name: str = "") -> Scene:
    """A :class:`Scene` from arrays already in linear light and metres.

    Parameters
    ----------
    rgb : array_like, shape (H, W, 3), (H, W, 1) or (H, W)
        Linear light, finite, ≥ 0.
    depth_m : array_like, shape (H, W)
        Metres along the optical axis, > 0 (``+inf`` allowed), no NaN — run
        :func:`fill_missing_depth` first if some are missing.
    fov_deg : float
        Horizontal field of view, degrees, 0 < fov < 180. Give this or ``pixel_pitch_rad``.
    pixel_pitch_rad : float
        Angular size of the centre pixel, radians, > 0.
    encoding : {'linear', 'srgb'}
        Encoding outputs should use (the arrays are linear either way).
    name : str
        A label.
    """
    if (fov_deg is None) == (pixel_pitch_rad is None):
        raise VrrInputError("give exactly one of `fov_deg` and `pixel_pitch_rad`; "
                            f"got fov_deg={fov_deg}, pixel_pitch_rad={pixel_pitch_rad}")
    rgb = np.asarray(rgb)
    if rgb.ndim not in (2, 3) or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise VrrInputError(f"`rgb` must be a non-empty H×W×3, H×W×1 or H×W array; "
                            f"got shape {rgb.shape}")
    if pixel_pitch_rad is None:
        pixel_pitch_rad = pitch_from_fov(fov_deg, rgb.shape[1], "`fov_deg`")
    return Scene(rgb, depth_m, pixel_pitch_rad, encoding=encoding, name=name)


def pitch_from_fov(fov_deg, width: int, where: str) -> float:
    try:
        fov = float(fov_deg)
    except (TypeError, ValueError):
        raise VrrInputError(f"{where}: field of view must be a number of degrees; "
                            f"got {fov_deg!r}") from None
    if not (math.isfinite(fov) and 0.0 < fov < 180.0):
        raise VrrInputError(f"{where}: field of view must lie strictly between 0 and 180 "
                            f"degrees; got {fov_deg}")
    return 2.0 * math.tan(math.radians(fov) / 2.0) / width


# --------------------------------------------------------------------------------------------
# Files


def _split(name: str) -> tuple[str, str]:
    layer, _, base = name.rpartition(".")
    return layer, base


_PREFERRED_LAYERS = ("", "rgba", "rgb")


def _pick_colour(names: list[str], path) -> tuple[list[int], str]:
    """Indices of the colour channels (R, G, B or Y) and their layer."""
    by_layer: dict[str, dict[str, int]] = {}
    for i, n in enumerate(names):
        layer, base = _split(n)
        by_layer.setdefault(layer, {}).setdefault(base, i)
    for wanted in (("R", "G", "B"), ("r", "g", "b"), ("Y",), ("y",)):
        layers = [layer for layer, bases in by_layer.items() if all(b in bases for b in wanted)]
        if not layers:
            continue
        preferred = [la for la in layers if la.lower() in _PREFERRED_LAYERS]
        if preferred:
            layer = min(preferred, key=lambda la: _PREFERRED_LAYERS.index(la.lower()))
        elif len(layers) == 1:
            layer = layers[0]
        else:
            raise VrrInputError(f"{path}: several colour layers ({', '.join(layers)}); extract "
                                "one first (oiiotool --ch)")
        return [by_layer[layer][b] for b in wanted], layer
    others = [i for i, n in enumerate(names) if _split(n)[1] not in ("A", "a", "Z")
              and _depth_rank(n, None) is None]
    if len(others) == 1:
        return others, _split(names[others[0]])[0]
    raise VrrInputError(f"{path}: no R, G, B (or Y) channels among {', '.join(names)}; "
                        "give an RGB or grey image")


def _depth_rank(name: str, colour_layer: str | None) -> int | None:
    """How surely a channel name means depth (smaller is surer); None if it does not."""
    layer, base = _split(name)
    if base == "Z" and colour_layer is not None and layer == colour_layer:
        return 0
    if name in ("Z", "z"):
        return 1
    if base in ("Z", "z", "V") and _split(layer)[1].lower() in ("depth", "z"):
        return 2  # depth.Z, Depth.Z, ViewLayer.Depth.Z, depth.V
    if base.lower() == "depth":
        return 3
    if base == "Z" and layer.lower() in _PREFERRED_LAYERS:
        return 4  # rgba.Z
    return None


def _pick_depth(names: list[str], colour_layer: str | None) -> int | None:
    ranked = [(r, i) for i, n in enumerate(names)
              if (r := _depth_rank(n, colour_layer)) is not None]
    return min(ranked)[1] if ranked else None


def _read_scalar_map(path, what: str) -> tuple[np.ndarray, bool, dict]:
    """A one-channel map from ``.npy`` or an image file: (values H×W float32, integer?, attrs)."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        path = existing_file(path, "a .npy depth or disparity map")
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise VrrInputError(f"{path}: cannot read this .npy file ({exc}); save it with "
                                "numpy.save") from None
        if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
            raise VrrInputError(f"{path}: the {what} map must hold real numbers; "
                                f"got dtype {arr.dtype}")
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        if arr.ndim != 2 or arr.size == 0:
            raise VrrInputError(f"{path}: the {what} map must be a non-empty H×W array; "
                                f"got shape {arr.shape}")
        return arr.astype(np.float32), bool(np.issubdtype(arr.dtype, np.integer)), {}
    pixels, names, meta = read_image(path, integer_counts=True)
    if len(names) == 1:
        idx = 0
    else:
        idx = _pick_depth(names, None) if what == "depth" else None
        if idx is None:
            if all(np.array_equal(pixels[..., 0], pixels[..., c]) for c in range(len(names))):
                idx = 0  # a grey map saved as RGB
            else:
                raise VrrInputError(f"{path}: the {what} map has {len(names)} channels "
                                    f"({', '.join(names)}); give a one-channel map")
    return pixels[..., idx], bool(meta["integer"]), meta["attributes"]


def _file_fov(attrs: dict, path) -> float | None:
    if FOV_ATTRIBUTE not in attrs:
        return None
    value = attrs[FOV_ATTRIBUTE]
    try:
        fov = float(value)
    except (TypeError, ValueError):
        fov = math.nan
    if not (math.isfinite(fov) and 0.0 < fov < 180.0):
        raise VrrInputError(f"{path}: header attribute {FOV_ATTRIBUTE} = {value!r} is not a "
                            "field of view in (0, 180) degrees; pass --fov-deg to override")
    return fov


def _choose_pitch(width: int, *, fov_deg, focal_px, file_fovs, where) -> float:
    pitch_fov = None if fov_deg is None else pitch_from_fov(fov_deg, width, "`fov_deg`")
    pitch_focal = None
    if focal_px is not None:
        try:
            f = float(focal_px)
        except (TypeError, ValueError):
            f = math.nan
        if not (math.isfinite(f) and f > 0):
            raise VrrInputError(f"`focal_px` must be a positive number of pixels; got {focal_px}")
        pitch_focal = 1.0 / f
    if pitch_fov is not None and pitch_focal is not None:
        if abs(pitch_fov - pitch_focal) > _FOV_FOCAL_RTOL * pitch_focal:
            implied = math.degrees(2.0 * math.atan(width / (2.0 * float(focal_px))))
            raise VrrInputError(f"`fov_deg` ({fov_deg}) disagrees with `focal_px` ({focal_px}, "
                                f"a {implied:.4g}° field for {width} pixels); pass only one")
        return pitch_fov
    if pitch_fov is not None:
        return pitch_fov
    if pitch_focal is not None:
        return pitch_focal
    for fov, src in file_fovs:
        if fov is not None:
            return pitch_from_fov(fov, width, f"{src}: {FOV_ATTRIBUTE}")
    raise VrrInputError(f"{where}: field of view unknown; pass --fov-deg (the horizontal "
                        "field of view in degrees) or --focal-px")


def _check_scale(depth_scale_m) -> float:
    try:
        scale = float(depth_scale_m)
    except (TypeError, ValueError):
        scale = math.nan
    if not (math.isfinite(scale) and scale > 0):
        raise VrrInputError(f"`depth_scale_m` must be a positive number of metres per stored "
                            f"unit; got {depth_scale_m}")
    return scale


def _scaled_depth(values: np.ndarray, integer: bool, depth_scale_m, path) -> np.ndarray:
    if depth_scale_m is None:
        if integer:
            raise VrrInputError(f"{path}: integer depth map; pass --depth-scale-m (metres per "
                                "count, e.g. 0.001 for millimetres)")
        return values
    return (values.astype(np.float64) * _check_scale(depth_scale_m)).astype(np.float32)


def load_scene(spec, *, depth=None, depth_scale_m: float | None = None, disparity=None,
               baseline_mm: float | None = None, focal_px: float | None = None,
               doffs_px: float = 0.0, fov_deg: float | None = None) -> Scene:
    """Load a scene from files (see the module notes for formats and policies).

    Parameters
    ----------
    spec : path-like or str
        The colour image (EXR, PNG, JPEG, TIFF; with a ``Z`` channel when neither ``depth`` nor
        ``disparity`` is given), or ``"demo:motorcycle"``.
    depth : path-like, optional
        Depth map, same size as the image: float EXR/TIFF/PFM in metres, integer PNG/TIFF
        (needs ``depth_scale_m``), or ``.npy``. Replaces the image's own ``Z`` channel.
    depth_scale_m : float, optional
        Metres per stored depth unit (of ``depth``, or of the image's ``Z`` channel), > 0.
        Required for integer depth files; optional for float ones (default: they hold metres).
    disparity : path-like, optional
        Disparity map, pixels: ``.npy``, PFM, EXR or float TIFF. Needs ``baseline_mm`` and
        ``focal_px``.
    baseline_mm : float, optional
        Stereo baseline, mm, > 0.
    focal_px : float, optional
        Focal length, pixels, > 0. Also sets the field of view (centre pixel = 1/focal_px rad).
    doffs_px : float
        Principal-point x-offset between the two cameras, pixels (Middlebury ``doffs``).
    fov_deg : float, optional
        Horizontal field of view, degrees, 0 < fov < 180.

    Returns
    -------
    Scene
        Linear colour (sRGB files decoded, ``encoding`` recorded), depth in metres with missing
        values filled (``filled`` marks them), pixel pitch in radians.

    Raises
    ------
    VrrInputError
        Unreadable files, size mismatches, invalid colour (NaN, inf, negative), no valid depth,
        unknown field of view, bad calibration, or options that do not apply.
    """
    spec_str = os.fspath(spec) if not isinstance(spec, str) else spec
    if isinstance(spec_str, str) and spec_str.startswith("demo:"):
        given = {k: v for k, v in (("depth", depth), ("depth_scale_m", depth_scale_m),
                                   ("disparity", disparity), ("baseline_mm", baseline_mm),
                                   ("focal_px", focal_px), ("fov_deg", fov_deg))
                 if v is not None}
        if doffs_px != 0.0:
            given["doffs_px"] = doffs_px
        if given:
            raise VrrInputError(f"{spec_str}: a demo scene carries its own depth and "
                                f"calibration; drop {', '.join(given)}")
        return demo_scene(spec_str[len("demo:"):])
    path = Path(spec_str)
    if depth is not None and disparity is not None:
        raise VrrInputError("give either --depth or --disparity, not both")
    if disparity is None:
        for name, value in (("baseline_mm", baseline_mm), ("doffs_px", doffs_px or None)):
            if value is not None:
                raise VrrInputError(f"`{name}` only applies with a disparity map; pass "
                                    "--disparity FILE or drop it")
    elif depth_scale_m is not None:
        raise VrrInputError("`depth_scale_m` does not apply to a disparity map; drop it")

    pixels, names, meta = read_image(path)
    colour_idx, colour_layer = _pick_colour(names, path)
    # the file's own array when it holds only the colour channels: no copy of a large frame
    raw = pixels if colour_idx == list(range(pixels.shape[2])) else pixels[..., colour_idx]
    check_colour(raw, str(path))
    # decoded in its own memory: `raw` is not used again (a depth channel is read from
    # `pixels`, which then has more channels than `raw` and is not `raw`)
    rgb = color.decode(raw, meta["encoding"], in_place=True)
    height, width = raw.shape[:2]
    file_fovs = [(_file_fov(meta["attributes"], path), path)]

    if disparity is not None:
        if baseline_mm is None or focal_px is None:
            raise VrrInputError(f"{disparity}: a disparity map needs the calibration; pass "
                                "--baseline-mm and --focal-px (and --doffs-px)")
        disp, integer, attrs = _read_scalar_map(disparity, "disparity")
        if integer:
            raise VrrInputError(f"{disparity}: integer disparity map; convert it to float "
                                "disparities in pixels (PFM, EXR, float TIFF or .npy)")
        depth_src = Path(disparity)
        depth_raw = disparity_to_depth_m(disp, baseline_mm=baseline_mm, focal_px=focal_px,
                                         doffs_px=doffs_px)
    elif depth is not None:
        values, integer, attrs = _read_scalar_map(depth, "depth")
        depth_src = Path(depth)
        depth_raw = _scaled_depth(values, integer, depth_scale_m, depth_src)
    else:
        z = _pick_depth(names, colour_layer)
        if z is None:
            raise VrrInputError(f"{path}: no depth channel (Z) among {', '.join(names)}; "
                                "pass --depth FILE or --disparity FILE")
        attrs, depth_src = {}, path
        if meta["integer"]:
            counts, _, _ = read_image(path, integer_counts=True)
            depth_raw = _scaled_depth(counts[..., z], True, depth_scale_m, path)
        else:
            depth_raw = _scaled_depth(pixels[..., z], False, depth_scale_m, path)
    if depth_src != path:
        file_fovs.append((_file_fov(attrs, depth_src), depth_src))
    if depth_raw.shape != (height, width):
        raise VrrInputError(f"{depth_src}: {depth_raw.shape[1]}×{depth_raw.shape[0]} pixels, but "
                            f"{path} is {width}×{height}; give maps of the same size")
    filled, mask = fill_missing_depth(depth_raw, source=str(depth_src))
    if disparity is not None:
        fix = "check --baseline-mm, --focal-px and --doffs-px (Z = baseline·focal/(d + doffs))"
    elif depth_scale_m is None:
        fix = "if they are not, pass --depth-scale-m (metres per unit: 0.001 for millimetres)"
    else:
        fix = f"check --depth-scale-m ({depth_scale_m:g} metres per unit)"
    check_near_depth(filled, str(depth_src), fix)
    pitch = _choose_pitch(width, fov_deg=fov_deg, focal_px=focal_px, file_fovs=file_fovs,
                          where=str(path))
    return Scene(rgb, filled, pitch, encoding=meta["encoding"], name=path.stem, filled=mask)


def demo_scene(name: str) -> Scene:
    """A bundled scene. ``'motorcycle'``: Middlebury 2014 Motorcycle (scikit-image, 500×741).

    The left view, decoded from sRGB; depth from the ground-truth disparity and
    :data:`MOTORCYCLE_CALIBRATION` (about 2.1–5.0 m); pixel pitch 1/994.978 rad (a 40.8° field);
    ``encoding='srgb'``; the pixels without ground truth (``inf`` disparity) filled by the policy.
    """
    if name not in DEMO_SCENES:
        raise VrrInputError(f"demo:{name}: unknown demo scene; choose one of "
                            f"{', '.join('demo:' + n for n in DEMO_SCENES)}")
    from skimage import data

    image, disparity = (Path(data.data_dir) / f for f in ("motorcycle_left.png",
                                                             "motorcycle_disp.npz"))
    try:
        if image.is_file() and disparity.is_file():
            # read directly: skimage.io scans its plugins on import (0.5 s) for the same pixels
            left, _, _ = read_image(image)
            with np.load(disparity) as z:
                disp = z["arr_0"]
        else:
            left, _right, disp = data.stereo_motorcycle()
            left = np.asarray(left, dtype=np.float32) / 255.0
    except Exception as exc:  # the data may need fetching (pooch)
        raise VrrInputError(f"demo:{name}: scikit-image could not provide the Motorcycle data "
                            f"({exc}); install scikit-image's data or load a scene file") from exc
    rgb = color.decode(left, "srgb")
    cal = MOTORCYCLE_CALIBRATION
    depth_raw = disparity_to_depth_m(disp, baseline_mm=cal["baseline_mm"],
                                     focal_px=cal["focal_px"], doffs_px=cal["doffs_px"])
    filled, mask = fill_missing_depth(depth_raw, source=f"demo:{name}")
    return Scene(rgb, filled, 1.0 / cal["focal_px"], encoding="srgb", name=name, filled=mask)


__all__ = ["Scene", "load_scene", "scene_from_arrays", "disparity_to_depth_m",
           "fill_missing_depth", "check_near_depth", "demo_scene", "MOTORCYCLE_CALIBRATION",
           "DEMO_SCENES"]
