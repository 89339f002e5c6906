"""Image files through OpenImageIO: EXR, PNG, JPEG and TIFF in, atomic linear or sRGB files out.

Reading (:func:`read_image`) returns float32 pixels, the channel names and what the file says about
itself, including whether its values are display-encoded (sRGB) or linear light. Writing
(:func:`write_image`, :func:`write_exr_rgbz`) goes through :func:`vrr.files.atomic_write`, so a
file is never half written, never replaced without ``force`` and never one of the inputs.

Encodings
---------
- A file is ``'srgb'`` when its ``oiio:ColorSpace`` is equivalent to sRGB, ``'linear'`` when it is
  equivalent to linear Rec.709/sRGB; without a recognised colour space, integer files (8/16-bit
  PNG, JPEG, TIFF) are ``'srgb'`` and floating-point files (EXR, float TIFF, PFM, HDR) ``'linear'``.
- EXR is written as linear float32 (``half=True``: float16 colour, depth stays float32).
  PNG and JPEG are written 8-bit, TIFF 16-bit, sRGB-encoded with :func:`vrr.color.encode`
  (``encoding='linear'`` stores the linear values instead and tags the file so). The values are
  clipped to [0, 1] only at that last quantisation step; an alpha channel is never encoded.
- Alpha follows OpenImageIO's convention: associated (premultiplied) in memory.

Scene metadata
--------------
:data:`FOV_ATTRIBUTE` (``"vrr:fov_deg"``, a float header attribute) records a scene's
horizontal field of view in degrees; :func:`write_exr_rgbz` writes it and
:func:`vrr.scenes.scene.load_scene` reads it.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from vrr import color
from vrr.checks import path as check_path
from vrr.errors import VrrInputError
from vrr.files import atomic_write

#: Header attribute holding a scene's horizontal field of view, degrees (float, 0 < fov < 180).
FOV_ATTRIBUTE = "vrr:fov_deg"

#: Output file kinds by extension.
WRITE_FORMATS = {".exr": "exr", ".png": "png", ".tif": "tiff", ".tiff": "tiff",
                 ".jpg": "jpeg", ".jpeg": "jpeg"}

#: The encoding each output kind gets with ``encoding='auto'``.
DEFAULT_ENCODING = {"exr": "linear", "png": "srgb", "tiff": "srgb", "jpeg": "srgb"}

WRITE_ENCODINGS = ("auto", "linear", "srgb")

_INTEGER_BASETYPES = {oiio.UINT8: 255, oiio.UINT16: 65535, oiio.UINT32: 2**32 - 1,
                      oiio.INT8: 127, oiio.INT16: 32767, oiio.INT32: 2**31 - 1}

_COLORSPACE_TAG = {"srgb": "sRGB", "linear": "Linear"}


#: Colour-space names whose encoding is fixed, as OpenImageIO writes them: recognised without
#: asking OpenImageIO, whose first equivalence query loads its colour configuration (0.3 s).
_KNOWN_COLORSPACES = {"srgb": "srgb", "srgb_rec709_scene": "srgb", "linear": "linear",
                      "lin_srgb": "linear", "lin_rec709_scene": "linear"}


def _same_colorspace(a: str, b: str) -> bool:
    known = _KNOWN_COLORSPACES.get(a.lower()), _KNOWN_COLORSPACES.get(b.lower())
    if None not in known:
        return known[0] == known[1]
    try:
        return bool(oiio.equivalent_colorspace(a, b))
    except AttributeError:  # older bindings
        return a.lower() == b.lower()


def _encoding_of(colorspace: str, integer: bool) -> str:
    if colorspace:
        if _same_colorspace(colorspace, "sRGB"):
            return "srgb"
        if _same_colorspace(colorspace, "Linear") or _same_colorspace(colorspace, "lin_srgb"):
            return "linear"
    return "srgb" if integer else "linear"


def _one_line(text) -> str:
    """A library's message on one line (OpenImageIO and libpng embed newlines)."""
    return " ".join(str(text).split())


class _Printed:
    """What C libraries printed on the process's stderr while :func:`_caught_stderr` ran."""

    text = ""


#: File descriptor 2 is the process's: one read at a time redirects it (threads take turns).
_STDERR_LOCK = threading.Lock()


@contextmanager
def _caught_stderr():
    """Catch what C libraries (libpng: "libpng error: …") print straight onto file descriptor 2
    while OpenImageIO reads, so that a failure is told in vrr's one line. Yields a
    :class:`_Printed` whose ``text`` holds it afterwards; the caller puts it in its message, or
    gives it back to stderr (:func:`_give_back`). Python's own stderr is flushed first; another
    thread's output during the read is caught too, and given back with the rest. Reads in
    several threads take turns here (the descriptor is the process's)."""
    printed = _Printed()
    with _STDERR_LOCK:
        try:
            if sys.stderr is not None:
                sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):  # no file descriptor 2 (an embedding host): no catching
            yield printed
            return
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield printed
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                sink.seek(0)
                printed.text = sink.read().decode("utf-8", "replace")


def _give_back(printed: _Printed) -> None:
    """Write what :func:`_caught_stderr` caught to stderr after all (a read that succeeded)."""
    if printed.text:
        try:
            os.write(2, printed.text.encode("utf-8", "replace"))
        except OSError:
            pass


def _reason(err: str, printed: _Printed) -> str:
    """OpenImageIO's error and what libpng printed, on one line, each said once."""
    extra = _one_line(printed.text)
    err = _one_line(err) or "unknown error"
    for prefix in ("libpng error: ",):
        extra = extra.replace(prefix, "")
    return err if not extra or extra in err else f"{err}; {extra}"


def _open_input(path: Path):
    config = oiio.ImageSpec()
    # PFM stores rows bottom to top; OpenImageIO 3.2 only turns them the right way up when asked.
    config.attribute("pnm:pfmflip", 1)
    with _caught_stderr() as printed:
        inp = oiio.ImageInput.open(str(path), config)
        err = oiio.geterror() if inp is None else ""
    if inp is None:
        raise VrrInputError(f"{path}: cannot read this image ({_reason(err, printed)}); use an "
                            "EXR, PNG, JPEG or TIFF file")
    _give_back(printed)
    return inp


def existing_file(path, what: str) -> Path:
    """``path`` as a Path to a file that exists; a folder or a missing file is one line."""
    path = check_path(path)
    if path.is_dir():
        raise VrrInputError(f"{path}: is a folder; give {what}")
    if not path.is_file():
        raise VrrInputError(f"{path}: no such file; check the path")
    return path

def image_shape(path) -> tuple[int, int, int]:
    """(height, width, channels) of an image file from its header, without reading its pixels
    (to weigh a scene against a memory budget before it is loaded)."""
    path = existing_file(path, "an image file")
    inp = _open_input(path)
    try:
        spec = inp.spec()
        return int(spec.height), int(spec.width), int(spec.nchannels)
    finally:
        inp.close()


def read_image(path, *, integer_counts: bool = False) -> tuple[np.ndarray, list[str], dict]:
    """Read an image file (EXR, PNG, JPEG, TIFF, or anything else OpenImageIO reads).

    Parameters
    ----------
    path : path-like
        The file. Only its first subimage (EXR part) and its full-resolution level are read.
    integer_counts : bool
        For integer files, return the stored counts (0…65535 for 16 bits) as float32 instead of
        values scaled to [0, 1]. Floating-point files are unaffected.

    Returns
    -------
    pixels : ndarray, float32, shape (H, W, C)
        Integer formats scaled to [0, 1] (or counts, see above); floating-point values as stored.
    channel_names : list of str
        One name per channel, as in the file (``'R'``, ``'G'``, ``'B'``, ``'A'``, ``'Z'``,
        ``'Y'`` for grey, layered EXR names such as ``'depth.Z'``).
    metadata : dict
        ``format`` (OpenImageIO's format name, e.g. ``'openexr'``, ``'png'``), ``pixel_type``
        (``'uint8'``, ``'uint16'``, ``'half'``, ``'float'``, …; the widest channel's),
        ``integer`` (bool), ``encoding`` (``'srgb'`` or ``'linear'``, see the module notes),
        ``colorspace`` (``oiio:ColorSpace`` or ``''``), ``subimages`` (int) and ``attributes``
        (every header attribute, name → value).

    Raises
    ------
    VrrInputError
        The file is missing, unreadable, deep, volumetric or empty.
    """
    path = existing_file(path, "an image file")
    inp = _open_input(path)
    try:
        spec = inp.spec()
        if spec.deep:
            raise VrrInputError(f"{path}: deep images are not supported; flatten it first "
                                "(oiiotool --flatten)")
        if spec.depth > 1:
            raise VrrInputError(f"{path}: volume images are not supported; give a 2-D image")
        if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
            raise VrrInputError(f"{path}: the image is empty ({spec.width}×{spec.height}, "
                                f"{spec.nchannels} channels); give a non-empty image")
        formats = list(spec.channelformats) or [spec.format] * spec.nchannels
        integer = all(t.basetype in _INTEGER_BASETYPES for t in formats)
        with _caught_stderr() as printed:
            if integer and integer_counts:
                pixels = inp.read_image(format=spec.format)  # the stored integers
            else:
                pixels = inp.read_image(format="float")
            err = inp.geterror() if pixels is None else ""
        if pixels is None:
            raise VrrInputError(f"{path}: cannot read the pixels ({_reason(err, printed)}); the "
                                "file may be truncated or corrupt")
        _give_back(printed)
        attributes = {p.name: p.value for p in spec.extra_attribs}
        colorspace = spec.get_string_attribute("oiio:ColorSpace", "")
        subimages = int(spec.get_int_attribute("oiio:subimages", 1))
        metadata = {
            "format": inp.format_name(),
            "pixel_type": str(spec.format),
            "integer": integer,
            "encoding": _encoding_of(colorspace, integer),
            "colorspace": colorspace,
            "subimages": subimages,
            "attributes": attributes,
        }
        names = list(spec.channelnames)
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    pixels = pixels.reshape(spec.height, spec.width, spec.nchannels)
    return np.ascontiguousarray(pixels), names, metadata


def _default_channel_names(n: int) -> tuple[str, ...]:
    return {1: ("Y",), 2: ("Y", "A"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}.get(
        n, tuple(f"channel{i}" for i in range(n)))


def _as_hwc(pixels, what: str) -> np.ndarray:
    arr = np.asarray(pixels)
    if arr.ndim == 2:
        arr = arr[:, :, np.newaxis]
    if arr.ndim != 3 or arr.size == 0:
        raise VrrInputError(f"{what}: expected a non-empty H×W or H×W×C array; got shape "
                            f"{arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise VrrInputError(f"{what}: expected real numbers; got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.integer):  # 200 would be 200× white, written as white
        raise VrrInputError(f"{what}: linear light is floating point; got {arr.dtype} counts. "
                            "Scale them to [0, 1] (e.g. / 255) and decode them "
                            "(vrr.color.decode(x, 'srgb')) if they are display values")
    return arr.astype(np.float32, copy=False)


def _check_finite(arr: np.ndarray, path, what: str, depth=()) -> None:
    """NaN and ±inf refused, band by band; +inf allowed in the ``depth`` channels (far away)."""
    depth = list(depth)
    rows = max(1, BAND_VALUES // max(1, arr[0].size))
    for r in range(0, arr.shape[0], rows):
        band = arr[r:r + rows]
        bad = ~np.isfinite(band)
        if depth:
            z = band[..., depth]
            bad[..., depth] = np.isnan(z) | np.isneginf(z)
        if not bad.any():
            continue
        if depth and bad[..., depth].any():
            raise RuntimeError(f"{path}: refusing to write depth with NaN or −inf (a bug upstream)")
        colour = arr[..., [i for i in range(arr.shape[2]) if i not in depth]]
        n_nan = int(np.count_nonzero(np.isnan(colour)))
        n_inf = int(np.count_nonzero(np.isinf(colour)))
        raise RuntimeError(f"{path}: refusing to write {what} with {n_nan} NaN and {n_inf} "
                           "infinite values (a bug upstream of the writer)")


def _beyond_half(arr: np.ndarray) -> bool:
    """True when some value would overflow float16 (OpenEXR half)."""
    return arr.size > 0 and float(np.max(np.abs(arr))) > float(np.finfo(np.float16).max)


def _write_oiio(path: Path, data: np.ndarray, names, channel_types, attributes: dict) -> None:
    """Write ``data`` (H×W×C, already in the stored value range) to ``path`` in one go."""
    height, width, nchannels = data.shape
    widest = oiio.TypeFloat if oiio.TypeFloat in channel_types else channel_types[0]
    spec = oiio.ImageSpec(width, height, nchannels, widest)
    spec.channelnames = tuple(names)
    if len(set(map(str, channel_types))) > 1:
        spec.channelformats = tuple(channel_types)
    if "A" in names:
        spec.alpha_channel = list(names).index("A")
    if "Z" in names:
        spec.z_channel = list(names).index("Z")
    for key, value in attributes.items():
        spec.attribute(key, value)
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise VrrInputError(f"{path}: cannot write this kind of file "
                            f"({_one_line(oiio.geterror())}); use one of "
                            f"{', '.join(WRITE_FORMATS)}")
    if not out.open(str(path), spec):
        raise VrrInputError(f"{path}: cannot open for writing ({_one_line(out.geterror())}); "
                            "check the folder is writable")
    # aligned too: an array deserialised from a message (a Dask worker's image) can sit at an
    # odd address in its byte buffer, which OpenImageIO refuses as "buffer is wrong size"
    ok = out.write_image(np.require(data, requirements=("C_CONTIGUOUS", "ALIGNED")))
    err = out.geterror() if not ok else ""
    if not out.close() and ok:
        ok, err = False, out.geterror()
    if not ok:
        raise VrrInputError(f"{path}: writing failed ({_one_line(err) or 'unknown error'}); "
                            "check the disk has room")


#: zlib level of PNG outputs (0–9; libpng's default is 6): a render's output is written once,
#: and at level 6 writing a 2-megapixel PNG took a third of a 1400 × 1400 ``vrr simulate``.
PNG_COMPRESSION_LEVEL = 1

#: Pixels × channels per band of the encoding for output: the temporaries of a 24-megapixel
#: frame stay a few MiB instead of several copies of it (``--max-memory-gb`` holds).
BAND_VALUES = 2**20


def _stored(data: np.ndarray, colour_idx, enc: str, dtype, maxval) -> np.ndarray:
    """The values as stored, band of rows by band: colour channels encoded, then (``maxval``)
    clipped to [0, 1] and rounded to integer counts of ``dtype``."""
    height, width, nchannels = data.shape
    out = np.empty(data.shape, dtype)
    rows = max(1, BAND_VALUES // (width * nchannels))
    for r in range(0, height, rows):
        part = np.array(data[r:r + rows], dtype=np.float32)
        part[..., colour_idx] = color.encode(part[..., colour_idx], enc, in_place=True)
        if maxval is not None:
            np.clip(part, 0.0, 1.0, out=part)
            part *= maxval
            np.rint(part, out=part)
        out[r:r + rows] = part
    return out


def _kind_of(path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in WRITE_FORMATS:
        raise VrrInputError(f"{path}: cannot write {suffix or 'extension-less'!r} files; "
                            f"name the output with one of {', '.join(WRITE_FORMATS)}")
    return WRITE_FORMATS[suffix]


def write_image(path, pixels, *, encoding: str = "auto", channel_names=None, half: bool = False,
                attributes: dict | None = None, force: bool = False, inputs=()) -> Path:
    """Write linear-light pixels to an image file, atomically.

    Parameters
    ----------
    path : path-like
        Output file; its extension picks the format: ``.exr``, ``.png``, ``.tif``/``.tiff``,
        ``.jpg``/``.jpeg``.
    pixels : array_like, shape (H, W) or (H, W, C)
        Linear light, floats (finite; HDR above 1 is kept in EXR; integer counts refused). NaN
        or inf is a bug upstream (``RuntimeError``), but for +inf in an EXR's ``Z`` (far away).
    encoding : {'auto', 'linear', 'srgb'}
        How colour values are stored. ``'auto'``: linear for EXR, sRGB for PNG/TIFF/JPEG.
        sRGB values go through :func:`vrr.color.encode`; alpha channels are stored unencoded.
    channel_names : sequence of str, optional
        Default: Y, YA, RGB or RGBA by channel count.
    half : bool
        EXR only: store float16 instead of float32.
    attributes : dict, optional
        Extra header attributes (name → float, int or str), e.g. ``{"vrr:fov_deg": 40.0}``.
    force : bool
        Replace an existing file (never one of ``inputs``).
    inputs : iterable of path-like
        Files the caller read; the output must not be any of them.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    VrrInputError
        Unsupported extension, existing file without ``force``, output is an input, bad
        ``encoding``, more channels than the format holds.
    RuntimeError
        ``pixels`` holds NaN or inf.
    """
    kind = _kind_of(check_path(path))
    if encoding not in WRITE_ENCODINGS:
        raise VrrInputError(f"`encoding` must be one of {', '.join(WRITE_ENCODINGS)}; "
                            f"got {encoding!r}")
    if half and kind != "exr":
        raise VrrInputError(f"{path}: `half` only applies to EXR output; drop it or write .exr")
    data = _as_hwc(pixels, f"{path}: `pixels`")
    nchannels = data.shape[2]
    names = tuple(channel_names) if channel_names is not None else \
        _default_channel_names(nchannels)
    if len(names) != nchannels:
        raise VrrInputError(f"{path}: {len(names)} channel names for {nchannels} channels")
    depth = tuple(i for i, n in enumerate(names) if n.rsplit(".", 1)[-1] == "Z")
    _check_finite(data, path, "pixels", depth=depth if kind == "exr" else ())
    if kind == "jpeg" and nchannels not in (1, 3):
        raise VrrInputError(f"{path}: JPEG holds 1 or 3 channels, not {nchannels}; "
                            "write PNG, TIFF or EXR instead")
    enc = DEFAULT_ENCODING[kind] if encoding == "auto" else encoding
    colour_idx = [i for i, n in enumerate(names) if n.rsplit(".", 1)[-1] not in ("A", "Z")]
    attrs = {"oiio:ColorSpace": _COLORSPACE_TAG[enc]}
    if kind == "exr":
        attrs["compression"] = "zip"
        ctype = oiio.TypeHalf if half else oiio.TypeFloat
        stored = data if enc == "linear" else _stored(data, colour_idx, enc, np.float32, None)
        if half:
            if _beyond_half(stored):
                raise VrrInputError(f"{path}: values beyond float16's range (±65504) for "
                                    "`half`; write float32 EXR instead")
        channel_types = [ctype] * nchannels
    else:
        maxval, ctype, dtype = ((65535, oiio.TypeUInt16, np.uint16) if kind == "tiff"
                                else (255, oiio.TypeUInt8, np.uint8))
        if kind == "jpeg":
            attrs["Compression"] = "jpeg:95"
        if kind == "png":  # zlib level 1: a third of level 6's time (2 MP: 1.7 against 5.2 s)
            attrs["png:compressionLevel"] = PNG_COMPRESSION_LEVEL  # for a fifth more bytes
        stored = _stored(data, colour_idx, enc, dtype, maxval)
        channel_types = [ctype] * nchannels
    attrs.update(attributes or {})

    def write(tmp: Path) -> None:
        _write_oiio(tmp, stored, names, channel_types, attrs)

    return atomic_write(path, write, force=force, inputs=inputs)



def write_depth(path, depth_m, *, force: bool = False, inputs=()) -> Path:
    """Write a depth map as an EXR with one ``Z`` channel, metres along the optical axis, as
    :func:`write_exr_rgbz` writes a scene's depth: > 0, ``+inf`` (infinitely far) allowed, NaN
    refused (a bug upstream: ``RuntimeError``). Atomic; ``force`` and ``inputs`` as for
    :func:`write_image`."""
    if _kind_of(check_path(path)) != "exr":
        raise VrrInputError(f"{path}: a depth map is written as EXR; name it .exr")
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or depth.size == 0:
        raise VrrInputError(f"{path}: `depth_m` must be a non-empty H×W array; got "
                            f"{depth.shape}")
    if np.any(np.isnan(depth)) or np.any(depth <= 0):
        raise RuntimeError(f"{path}: refusing to write depth that is NaN or ≤ 0 "
                           f"({int(np.count_nonzero(~(depth > 0)))} values; a bug upstream)")
    return write_image(path, depth[..., None], channel_names=["Z"], force=force, inputs=inputs)

def write_exr_rgbz(path, rgb, depth_m, *, alpha=None, fov_deg: float | None = None,
                   half: bool = False, force: bool = False, inputs=()) -> Path:
    """Write a scene as one EXR: linear colour (R, G, B or Y), optional A, and depth Z in metres.

    Parameters
    ----------
    path : path-like
        Output ``.exr`` file.
    rgb : array_like, shape (H, W, 3), (H, W, 1) or (H, W)
        Linear light, finite. One channel is written as ``Y`` (a monochrome scene).
    depth_m : array_like, shape (H, W)
        Metres along the optical axis, > 0; ``+inf`` (infinitely far) is allowed, NaN is not.
    alpha : array_like, shape (H, W), optional
        Coverage, written as ``A``.
    fov_deg : float, optional
        Horizontal field of view, degrees, 0 < fov < 180; stored as :data:`FOV_ATTRIBUTE`.
    half : bool
        Store colour and alpha as float16; depth always stays float32.
    force, inputs
        As for :func:`write_image`.

    Raises
    ------
    RuntimeError
        Non-finite colour or alpha, or depth that is NaN or ≤ 0 (a bug upstream).
    VrrInputError
        Not an ``.exr`` name, ``fov_deg`` out of range, or as for :func:`vrr.files.check_output`.
    """
    if _kind_of(path) != "exr":
        raise VrrInputError(f"{path}: scenes with depth are written as EXR; name it .exr")
    colour_px = _as_hwc(rgb, f"{path}: `rgb`")
    if colour_px.shape[2] not in (1, 3):
        raise ValueError(f"{path}: `rgb` must have 1 or 3 channels; got {colour_px.shape[2]}")
    height, width = colour_px.shape[:2]
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.shape != (height, width):
        raise ValueError(f"{path}: `depth_m` shape {depth.shape} does not match the colour "
                         f"image's {(height, width)}")
    _check_finite(colour_px, path, "colour")
    if np.any(np.isnan(depth)) or np.any(depth <= 0):
        raise RuntimeError(f"{path}: refusing to write depth that is NaN or ≤ 0 "
                           "(a bug upstream of the writer)")
    planes = [colour_px]
    names = ["R", "G", "B"] if colour_px.shape[2] == 3 else ["Y"]
    if alpha is not None:
        a = np.asarray(alpha, dtype=np.float32)
        if a.shape != (height, width):
            raise ValueError(f"{path}: `alpha` shape {a.shape} does not match {(height, width)}")
        _check_finite(a, path, "alpha")
        planes.append(a[:, :, np.newaxis])
        names.append("A")
    planes.append(depth[:, :, np.newaxis])
    names.append("Z")
    data = np.concatenate(planes, axis=2)
    ctype = oiio.TypeHalf if half else oiio.TypeFloat
    channel_types = [ctype] * (len(names) - 1) + [oiio.TypeFloat]
    if half and _beyond_half(data[..., :-1]):
        raise VrrInputError(f"{path}: colour beyond float16's range (±65504) for `half`; "
                            "write float32 instead")
    attrs = {"oiio:ColorSpace": "Linear", "compression": "zip"}
    if fov_deg is not None:
        fov = float(fov_deg)
        if not (np.isfinite(fov) and 0.0 < fov < 180.0):
            raise VrrInputError(f"`fov_deg` must lie strictly between 0 and 180 degrees; "
                                f"got {fov_deg}")
        attrs[FOV_ATTRIBUTE] = fov

    def write(tmp: Path) -> None:
        _write_oiio(tmp, data, names, channel_types, attrs)

    return atomic_write(path, write, force=force, inputs=inputs)


__all__ = ["FOV_ATTRIBUTE", "existing_file", "read_image", "write_image", "write_depth",
           "write_exr_rgbz", "image_shape"]
