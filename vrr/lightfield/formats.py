"""Light-field files: the HCI 4D light-field benchmark's folders, and a 5-D ``.npy`` with a JSON
side-car; depth maps of the centre view (EXR metres, the benchmark's PFM, ``.npy``).

The formats are stated in docs/conventions.md, section 19. A malformed file raises
:class:`~vrr.errors.VrrInputError` with one line naming the file, the field and the fix.
"""

from __future__ import annotations

import configparser
import json
import math
from pathlib import Path

import numpy as np

from vrr import color
from vrr.checks import path as check_path
from vrr.errors import VrrInputError
from vrr.lightfield.field import LightField, check_depth_map

#: The ``format`` value of a vrr light-field side-car.
SIDECAR_FORMAT = "vrr-lightfield-1"

#: Keys of an HCI ``parameters.cfg`` that vrr needs: section → keys.
HCI_KEYS = {"intrinsics": ("focal_length_mm", "sensor_size_mm", "image_resolution_x_px",
                           "image_resolution_y_px"),
            "extrinsics": ("num_cams_x", "num_cams_y", "baseline_mm", "focus_distance_m")}


def _cfg_value(cfg, cfg_path, section, key, *, integer=False):
    if not cfg.has_option(section, key):
        raise VrrInputError(f"{cfg_path}: [{section}] {key} is missing; the HCI layout needs "
                            f"it (keys: docs/conventions.md, section 19)")
    text = cfg.get(section, key).strip()
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "a whole number" if integer else "a number"
        raise VrrInputError(f"{cfg_path}: [{section}] {key} must be {kind}; got "
                            f"{text!r}") from None
    if integer and value < 1 or not integer and not (math.isfinite(value) and value > 0):
        unit = key.rsplit("_", 1)[-1]
        raise VrrInputError(f"{cfg_path}: [{section}] {key} must be > 0 {unit}; got {text!r}")
    return value


def read_hci(folder, *, depth=None) -> LightField:
    """Read an HCI 4D light-field benchmark folder as it comes.

    Parameters
    ----------
    folder : path-like
        Holds ``parameters.cfg`` and the views ``input_Cam000.png`` … (or ``.exr``), row-major,
        ``Cam000`` top left: view (r, c) is ``input_Cam{r·num_cams_x + c:03d}``. PNG views are
        sRGB-decoded to linear light; EXR views are linear.
    depth : path-like, optional
        The centre view's depth, metres (:func:`read_depth_map`).

    Returns
    -------
    LightField
        ``pixel_pitch_rad`` = 1/f_px with f_px = focal_length_mm/sensor_size_mm·max(W, H).
    """
    folder = Path(folder)
    cfg_path = folder / "parameters.cfg"
    if not folder.is_dir():
        raise VrrInputError(f"{folder}: no such folder; give an HCI light-field folder or a "
                            ".npy light field")
    if not cfg_path.is_file():
        raise VrrInputError(f"{folder}: no parameters.cfg; an HCI light-field folder holds "
                            "parameters.cfg and input_Cam000.png …")
    cfg = configparser.ConfigParser()
    try:
        cfg.read_string(cfg_path.read_text(encoding="utf-8", errors="replace"))
    except configparser.Error as exc:
        raise VrrInputError(f"{cfg_path}: not a readable .cfg file "
                            f"({str(exc).splitlines()[0]})") from None
    focal = _cfg_value(cfg, cfg_path, "intrinsics", "focal_length_mm")
    sensor = _cfg_value(cfg, cfg_path, "intrinsics", "sensor_size_mm")
    width = _cfg_value(cfg, cfg_path, "intrinsics", "image_resolution_x_px", integer=True)
    height = _cfg_value(cfg, cfg_path, "intrinsics", "image_resolution_y_px", integer=True)
    nx = _cfg_value(cfg, cfg_path, "extrinsics", "num_cams_x", integer=True)
    ny = _cfg_value(cfg, cfg_path, "extrinsics", "num_cams_y", integer=True)
    baseline = _cfg_value(cfg, cfg_path, "extrinsics", "baseline_mm")
    focus = _cfg_value(cfg, cfg_path, "extrinsics", "focus_distance_m")
    ext = ".exr" if (folder / "input_Cam000.exr").is_file() else ".png"
    names = [f"input_Cam{k:03d}{ext}" for k in range(nx * ny)]
    missing = [n for n in names if not (folder / n).is_file()]
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3
                                          else "")
        raise VrrInputError(f"{folder}: views missing: {shown}; num_cams_x × num_cams_y = "
                            f"{nx}×{ny} views input_Cam000{ext} … are expected")
    from vrr.scenes.io import read_image

    views = None
    for k, name in enumerate(names):
        pixels, channel_names, meta = read_image(folder / name)
        if pixels.shape[:2] != (height, width):
            raise VrrInputError(f"{folder / name}: {pixels.shape[1]}×{pixels.shape[0]} px, but "
                                f"parameters.cfg gives image_resolution_x_px × _y_px = "
                                f"{width}×{height}; every view must have that size")
        pixels = pixels[..., :3] if pixels.shape[2] >= 3 else pixels[..., :1]
        if ext == ".png":
            pixels = color.decode(pixels, "srgb")
        if views is None:
            views = np.empty((ny, nx, height, width, pixels.shape[2]), np.float32)
        elif pixels.shape[2] != views.shape[4]:
            raise VrrInputError(f"{folder / name}: {pixels.shape[2]} colour channels, "
                                f"input_Cam000{ext} has {views.shape[4]}; give views alike")
        views[k // nx, k % nx] = pixels
    depth_m = None if depth is None else read_depth_map(depth, (height, width))
    try:
        return LightField(views, baseline, 1.0 / (focal / sensor * max(width, height)), focus,
                          depth_m=depth_m, encoding="srgb" if ext == ".png" else "linear",
                          name=folder.name)
    except VrrInputError as exc:
        raise VrrInputError(f"{folder}: {exc}") from None


def read_pfm(path) -> np.ndarray:
    """A one-channel PFM (``Pf``) as an H×W float32 array, top row first (PFM stores the bottom
    row first); a colour PFM (``PF``) gives its first channel."""
    path = check_path(path)
    if not path.is_file():
        raise VrrInputError(f"{path}: no such file; check the path")
    data = path.read_bytes()
    try:
        parts, pos = [], 0
        while len(parts) < 4:  # magic, width, height, scale: whitespace-separated
            while data[pos:pos + 1].isspace():
                pos += 1
            start = pos
            while not data[pos:pos + 1].isspace():
                pos += 1
            parts.append(data[start:pos].decode("ascii"))
        pos += 1  # the single whitespace byte after the scale
        magic, w, h, scale = parts[0], int(parts[1]), int(parts[2]), float(parts[3])
        if magic not in ("Pf", "PF"):
            raise ValueError(f"magic {magic!r}")
        channels = 1 if magic == "Pf" else 3
        dtype = "<f4" if scale < 0 else ">f4"
        values = np.frombuffer(data, dtype=dtype, count=w * h * channels, offset=pos)
    except (ValueError, IndexError, UnicodeDecodeError) as exc:
        raise VrrInputError(f"{path}: not a readable PFM file ({exc}); give a PFM with header "
                            "'Pf', width height, scale") from None
    img = values.reshape(h, w, channels)[::-1, :, 0]
    return np.ascontiguousarray(img, dtype=np.float32)


def read_depth_map(path, shape) -> np.ndarray:
    """The centre view's depth, metres, as an (H, W) float32 array of ``shape``.

    ``.pfm`` (the benchmark's depth), ``.npy`` (H×W), or an image OpenImageIO reads: one
    channel, or the ``Z`` channel of an EXR. Values are metres along the optical axis."""
    path = check_path(path)
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        depth = read_pfm(path)
    elif suffix == ".npy":
        if not path.is_file():
            raise VrrInputError(f"{path}: no such file; check the path")
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise VrrInputError(f"{path}: cannot read this .npy file ({exc})") from None
        if not np.issubdtype(depth.dtype, np.number):
            raise VrrInputError(f"{path}: a depth map holds numbers; got dtype {depth.dtype}")
    else:
        from vrr.scenes.io import read_image

        pixels, names, _ = read_image(path)
        upper = [n.split(".")[-1].upper() for n in names]
        if len(names) == 1:
            depth = pixels[..., 0]
        elif "Z" in upper:
            depth = pixels[..., upper.index("Z")]
        else:
            raise VrrInputError(f"{path}: the depth map has channels {', '.join(names)}; give "
                                "one channel, or an EXR with a Z channel (metres)")
    return check_depth_map(depth, shape, str(path))


def _sidecar_path(path: Path) -> Path:
    return path.with_suffix(".json")


def read_npy_lightfield(path, *, depth=None) -> LightField:
    """Read a 5-D ``.npy`` light field (rows, cols, H, W, 3) and its JSON side-car.

    The side-car ``NAME.json`` beside ``NAME.npy`` holds ``baseline_mm``, ``focus_distance_m``
    (a number or ``"inf"``), one of ``pixel_pitch_rad``, ``focal_px`` or ``fov_deg``
    (horizontal), and optionally ``encoding`` (``"linear"``, the default for floats, or
    ``"srgb"``), ``name`` and ``depth_file`` (a depth map beside it, :func:`read_depth_map`).
    Integer arrays are scaled by their type's maximum and decoded as sRGB unless ``encoding``
    says ``"linear"``. ``depth`` overrides ``depth_file``.
    """
    path = check_path(path)
    if not path.is_file():
        raise VrrInputError(f"{path}: no such file; check the path")
    side = _sidecar_path(path)
    if not side.is_file():
        raise VrrInputError(f"{path}: no side-car {side.name} beside it; it must give "
                            "baseline_mm, focus_distance_m and pixel_pitch_rad (or focal_px or "
                            "fov_deg)")
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise VrrInputError(f"{side}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise VrrInputError(f"{side}: must hold one JSON object")
    for key in ("baseline_mm", "focus_distance_m"):
        if key not in meta:
            raise VrrInputError(f"{side}: {key} is missing; the side-car needs it")
    try:
        views = np.load(path, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError) as exc:
        raise VrrInputError(f"{path}: cannot read this .npy file ({exc}); save it with "
                            "numpy.save") from None
    if views.ndim not in (4, 5):
        raise VrrInputError(f"{path}: a light field is a (rows, cols, H, W, 3) array; got shape "
                            f"{views.shape}")
    integer = np.issubdtype(views.dtype, np.integer)
    encoding = meta.get("encoding", "srgb" if integer else "linear")
    if encoding not in color.ENCODINGS:
        raise VrrInputError(f"{side}: encoding must be one of {', '.join(color.ENCODINGS)}; got "
                            f"{encoding!r}")
    if integer:
        views = np.asarray(views, np.float32) / np.float32(np.iinfo(views.dtype).max)
    elif not np.issubdtype(views.dtype, np.floating):
        raise VrrInputError(f"{path}: views must be numbers; got dtype {views.dtype}")
    views = color.decode(np.asarray(views, np.float32), encoding)
    width = views.shape[3]
    given = [k for k in ("pixel_pitch_rad", "focal_px", "fov_deg") if k in meta]
    if len(given) != 1:
        raise VrrInputError(f"{side}: give exactly one of pixel_pitch_rad, focal_px, fov_deg; "
                            f"got {', '.join(given) or 'none'}")
    key = given[0]
    value = _json_number(meta[key], side, key)
    if key == "focal_px":
        pitch = 1.0 / value
    elif key == "fov_deg":
        if not value < 180:
            raise VrrInputError(f"{side}: fov_deg must lie between 0 and 180 degrees; got "
                                f"{meta[key]!r}")
        pitch = 2.0 * math.tan(math.radians(value) / 2.0) / width
    else:
        pitch = value
    baseline = _json_number(meta["baseline_mm"], side, "baseline_mm")
    focus = _json_number(meta["focus_distance_m"], side, "focus_distance_m", allow_inf=True)
    grid = list(views.shape[:2]) if views.ndim == 5 else None
    if "views" in meta and grid is not None and meta["views"] != grid:  # written for information
        raise VrrInputError(f"{side}: views {meta['views']!r}, but {path.name} holds "
                            f"{grid[0]}×{grid[1]} views; write the side-car for this array")
    if depth is None and meta.get("depth_file"):
        depth = path.parent / str(meta["depth_file"])
    depth_m = None if depth is None else read_depth_map(depth, views.shape[2:4])
    try:
        return LightField(views, baseline, pitch, focus, depth_m=depth_m, encoding=encoding,
                          name=str(meta.get("name", path.stem)))
    except VrrInputError as exc:
        raise VrrInputError(f"{path}: {exc}") from None


def _json_number(value, side, key, *, allow_inf=False) -> float:
    if allow_inf and value in ("inf", "Infinity"):
        return math.inf
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not (math.isfinite(value) and value > 0):
        inf = ' (or "inf")' if allow_inf else ""
        raise VrrInputError(f"{side}: {key} must be a positive number{inf}; got {value!r}")
    return float(value)


def write_npy_lightfield(path, lightfield: LightField, *, force: bool = False, inputs=()) -> Path:
    """Write ``lightfield`` as ``NAME.npy`` (float32, linear) with its side-car ``NAME.json``
    (and ``NAME.depth.npy`` when it has a depth map), atomically; :func:`read_npy_lightfield`
    reads it."""
    from vrr.files import atomic_write, check_output

    path = check_path(path)
    if path.suffix.lower() != ".npy":
        raise VrrInputError(f"{path}: a light field is written as .npy; give a name ending "
                            "in .npy")
    if not isinstance(lightfield, LightField):
        raise VrrInputError(f"`lightfield` must be a vrr.LightField; got "
                            f"{type(lightfield).__name__}")
    side = _sidecar_path(path)
    depth_path = path.with_name(path.stem + ".depth.npy")
    outputs = [path, side] + ([depth_path] if lightfield.depth_m is not None else [])
    for out in outputs:
        check_output(out, force=force, inputs=inputs)
    focus = lightfield.focus_distance_m
    meta = {"format": SIDECAR_FORMAT, "name": lightfield.name,
            "baseline_mm": lightfield.baseline_mm,
            "focus_distance_m": "inf" if math.isinf(focus) else focus,
            "pixel_pitch_rad": lightfield.pixel_pitch_rad, "encoding": "linear",
            "views": [lightfield.rows, lightfield.cols],
            "size_px": [lightfield.width, lightfield.height]}
    if lightfield.depth_m is not None:
        meta["depth_file"] = depth_path.name
        atomic_write(depth_path, lambda tmp: np.save(tmp, lightfield.depth_m), force=force,
                     inputs=inputs)
    atomic_write(path, lambda tmp: np.save(tmp, lightfield.views), force=force, inputs=inputs)
    text = json.dumps(meta, indent=2) + "\n"
    atomic_write(side, lambda tmp: tmp.write_text(text, encoding="utf-8"), force=force,
                 inputs=inputs)
    return path


def lightfield_files(spec) -> list[Path]:
    """The files a light field is read from, so that no output is written over one: every file
    of an HCI folder (its views, ``parameters.cfg``, depth maps), or a ``.npy`` with its side-car
    and the depth map the side-car names (``depth_file``) or the writer's ``NAME.depth.npy``."""
    path = Path(spec)
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.is_file())
    found = [path]
    if path.suffix.lower() == ".npy":
        side = _sidecar_path(path)
        found += [side, path.with_name(path.stem + ".depth.npy")]
        try:
            named = json.loads(side.read_text(encoding="utf-8")).get("depth_file")
        except (OSError, ValueError, UnicodeDecodeError, AttributeError):
            named = None  # the reader reports a bad side-car itself
        if isinstance(named, str):
            found.append(path.parent / named)
    return found


def load_lightfield(spec, *, depth=None) -> LightField:
    """A light field from an HCI-layout folder (:func:`read_hci`) or a ``.npy`` with its
    side-car (:func:`read_npy_lightfield`); ``depth``: the centre view's depth map (metres),
    optional."""
    path = Path(spec)
    if path.is_dir():
        return read_hci(path, depth=depth)
    if path.suffix.lower() == ".npy":
        return read_npy_lightfield(path, depth=depth)
    if not path.exists():
        raise VrrInputError(f"{path}: no such file or folder; give an HCI light-field folder or "
                            "a .npy light field")
    raise VrrInputError(f"{path}: not a light field; give an HCI folder (parameters.cfg, "
                        "input_Cam000.png …) or a .npy with a JSON side-car")


__all__ = ["read_hci", "read_npy_lightfield", "write_npy_lightfield", "read_pfm",
           "read_depth_map", "load_lightfield", "lightfield_files", "SIDECAR_FORMAT", "HCI_KEYS"]
