"""Layered scenes: a near-to-far stack of full RGBA layers at known depths, and their flattening.

A :class:`LayeredScene` holds what an RGB-D image cannot: every layer in full, including the parts
hidden behind nearer ones, so a renderer that looks past an occluder's edge (a large pupil sees
around it) finds what is really there. It is the input of the ground-truth reference renderer
(:mod:`vrr.methods.reference`); :meth:`LayeredScene.flatten` turns it into the visible RGB-D
:class:`~vrr.scenes.scene.Scene` that every fast method takes, so both can render the same scene.

Conventions
-----------
- Colour is linear light, float32, *straight* (not premultiplied) alpha: ``rgb`` is the layer's
  colour where it is present, ``alpha`` ∈ [0, 1] how much of each pixel it covers.
- Depth is metres along the optical axis, > 0, ``+inf`` allowed (vergence 0 D): one number for a
  fronto-parallel layer, or an H×W map (a tilted plane). A tilted plane's vergence 1/z is affine
  in the image coordinates of a perspective image (:func:`tilted_plane` builds it so).
- Layers go near to far: wherever two layers are both present (alpha > 0) the earlier one is not
  farther (checked). Compositing is "over" in that order; whatever no layer covers is black (no
  light), so give a farthest layer that is opaque everywhere for a closed world.
- The pixel pitch is radians per pixel at the centre, as for :class:`~vrr.scenes.scene.Scene`.

Builders: :func:`texture` (scikit-image's pictures, resized and decoded to linear light),
:func:`plane`, :func:`tilted_plane`, :func:`occluder`, :func:`bar`, :func:`layered_scene`.

File format
-----------
:meth:`LayeredScene.save` writes a compressed ``.npz`` (read with ``numpy.load``, no pickles):
``format`` = ``"vrr-layers-1"``, ``pixel_pitch_rad`` (0-d float), ``encoding`` and ``name``
(0-d str), ``layer_names`` (str array, near to far), and for each layer ``i`` (0 = nearest)
``rgb_i`` (H×W×C float32), ``alpha_i`` (H×W float32) and ``depth_m_i`` (0-d or H×W float32,
metres). :meth:`LayeredScene.load` reads it back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vrr import color
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.optics.focus import vergence_d
from vrr.scenes.scene import Scene, check_colour, pitch_from_fov

#: Value of the ``format`` entry of a saved layered scene.
FILE_FORMAT = "vrr-layers-1"

#: scikit-image pictures :func:`texture` knows (all bundled with scikit-image, no download).
TEXTURES = ("astronaut", "camera", "checkerboard", "coffee", "chelsea", "brick", "grass",
            "gravel")

#: Alpha at or above which a layer gives a flattened pixel its depth.
DEPTH_ALPHA = 0.5

#: Relative depth tolerance of the near-to-far check (float32 depths of one surface).
_ORDER_RTOL = 1e-6


@dataclass(eq=False)  # arrays inside: element-wise == would make a meaningless __eq__
class Layer:
    """One full RGBA layer at a known depth.

    The constructor validates and converts (float32, contiguous); invalid values raise
    :class:`~vrr.errors.VrrInputError`.

    Attributes
    ----------
    rgb : ndarray, float32, shape (H, W, C), C = 1 or 3
        Straight (not premultiplied) linear colour, finite and ≥ 0 (HDR above 1 allowed). An
        H×W array is taken as one channel.
    alpha : ndarray, float32, shape (H, W)
        Coverage in [0, 1] (a scalar, a row or a column is broadcast).
    depth_m : float or ndarray, float32, shape (H, W)
        Metres along the optical axis, > 0, ``+inf`` allowed: a number for a fronto-parallel
        layer, a map for a tilted one (a map whose values are all equal becomes a number).
    name : str
        A label.
    """

    rgb: np.ndarray
    alpha: np.ndarray
    depth_m: float | np.ndarray
    name: str = ""

    def __post_init__(self):
        rgb = np.asarray(self.rgb)
        if rgb.ndim == 2:
            rgb = rgb[:, :, np.newaxis]
        if rgb.ndim != 3 or rgb.shape[2] not in (1, 3):
            raise VrrInputError(f"{self._label()}`rgb` must be H×W×3 or H×W×1; got shape "
                                f"{rgb.shape}")
        check_colour(rgb, f"{self._label()}`rgb`")
        self.rgb = np.ascontiguousarray(rgb, dtype=np.float32)
        shape = rgb.shape[:2]
        alpha = np.asarray(self.alpha)
        if not np.issubdtype(alpha.dtype, np.number) and alpha.dtype != bool:
            raise VrrInputError(f"{self._label()}`alpha` must be numbers in [0, 1]; got dtype "
                                f"{alpha.dtype}")
        try:
            alpha = np.broadcast_to(alpha, shape)
        except ValueError:
            raise VrrInputError(f"{self._label()}`alpha` shape {alpha.shape} does not match the "
                                f"layer's {shape}") from None
        alpha = np.ascontiguousarray(alpha, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            bad = ~((alpha >= 0) & (alpha <= 1))
        if bad.any():
            raise VrrInputError(f"{self._label()}`alpha` must lie in [0, 1]; "
                                f"{int(bad.sum())} values do not (NaN or out of range)")
        self.alpha = alpha
        depth = np.asarray(self.depth_m)
        if not np.issubdtype(depth.dtype, np.number) or np.iscomplexobj(depth):
            raise VrrInputError(f"{self._label()}`depth_m` must be metres (real numbers); got "
                                f"dtype {depth.dtype}")
        if depth.ndim != 0 and depth.shape != shape:
            raise VrrInputError(f"{self._label()}`depth_m` must be a number or an H×W map "
                                f"{shape}; got shape {depth.shape}")
        depth = depth.astype(np.float32)
        with np.errstate(invalid="ignore"):
            bad = ~(depth > 0)  # NaN compares False
        if bad.any():
            raise VrrInputError(f"{self._label()}`depth_m` must be > 0 m (or inf) everywhere; "
                                f"{int(bad.sum())} values are NaN, 0 or negative")
        if depth.ndim == 2 and np.all(depth == depth.flat[0]):
            depth = depth.flat[0]
        if depth.ndim == 0:
            self.depth_m = float(depth)
        else:
            self.depth_m = np.ascontiguousarray(depth)

    def _label(self):
        return f"layer {self.name!r}: " if self.name else ""

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W), pixels."""
        return self.alpha.shape

    @property
    def channels(self) -> int:
        return int(self.rgb.shape[2])

    @property
    def is_flat(self) -> bool:
        """True for one depth over the whole layer (fronto-parallel)."""
        return not isinstance(self.depth_m, np.ndarray)

    @property
    def vergence_d(self) -> float | np.ndarray:
        """1/z, diopters (0 at infinity): a number, or an H×W float32 map."""
        if self.is_flat:
            return float(vergence_d(self.depth_m))
        return vergence_d(self.depth_m).astype(np.float32)

    def depth_map(self) -> np.ndarray:
        """Depth as an H×W float32 map, metres."""
        return np.broadcast_to(np.float32(self.depth_m), self.shape) if self.is_flat \
            else self.depth_m


@dataclass(eq=False)
class LayeredScene:
    """A stack of full RGBA layers, near to far, with the angular pixel pitch.

    Attributes
    ----------
    layers : tuple of Layer
        Near to far (checked where layers overlap); same size and channel count.
    pixel_pitch_rad : float
        Angular size of the centre pixel, radians: ``2·tan(FOV/2)/width``.
    encoding : {'linear', 'srgb'}
        How outputs should be encoded (the arrays are linear either way).
    name : str
        A label.
    """

    layers: tuple
    pixel_pitch_rad: float
    encoding: str = "linear"
    name: str = ""

    def __post_init__(self):
        layers = tuple(self.layers)
        if not layers:
            raise VrrInputError("`layers` must hold at least one Layer; got none")
        for i, layer in enumerate(layers):
            if not isinstance(layer, Layer):
                raise VrrInputError(f"`layers[{i}]` must be a vrr.scenes.layers.Layer; got "
                                    f"{type(layer).__name__}")
        shape, channels = layers[0].shape, layers[0].channels
        for i, layer in enumerate(layers[1:], start=1):
            if layer.shape != shape or layer.channels != channels:
                raise VrrInputError(
                    f"`layers[{i}]` is {layer.shape[1]}×{layer.shape[0]}×{layer.channels}; "
                    f"every layer must match layer 0 ({shape[1]}×{shape[0]}×{channels})")
        _check_order(layers)
        self.layers = layers
        pitch = check_number(self.pixel_pitch_rad, "pixel_pitch_rad", "radians")
        self.pixel_pitch_rad = pitch
        if self.encoding not in color.ENCODINGS:
            raise VrrInputError(f"`encoding` must be one of {', '.join(color.ENCODINGS)}; "
                                f"got {self.encoding!r}")

    @property
    def height(self) -> int:
        return int(self.layers[0].shape[0])

    @property
    def width(self) -> int:
        return int(self.layers[0].shape[1])

    @property
    def channels(self) -> int:
        return self.layers[0].channels

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, degrees: ``2·atan(pitch·width/2)``."""
        return math.degrees(2.0 * math.atan(self.pixel_pitch_rad * self.width / 2.0))

    @classmethod
    def from_scene(cls, scene: Scene) -> LayeredScene:
        """The visible surface of an RGB-D :class:`~vrr.scenes.scene.Scene` as one opaque layer.

        Nothing lies behind it: where a blurred edge would reveal a hidden part, there is none.
        """
        if not isinstance(scene, Scene):
            raise VrrInputError(f"`scene` must be a vrr.Scene; got {type(scene).__name__}")
        layer = Layer(scene.rgb, 1.0, scene.depth_m, name="visible surface")
        return cls((layer,), scene.pixel_pitch_rad, encoding=scene.encoding, name=scene.name)

    def flatten(self) -> Scene:
        """The visible RGB-D scene: what a pinhole sees, as the fast methods take it.

        Returns
        -------
        Scene
            ``rgb``: the layers composited near over far with their alpha,
            ``Σ_i α_i·c_i·Π_{k<i}(1 − α_k)`` (over black: light nothing covers is absent);
            ``depth_m``: per pixel the depth of the nearest layer with alpha ≥
            :data:`DEPTH_ALPHA` (0.5); where none reaches it, of the layer with the largest
            alpha (the nearest among equals). Same pitch, encoding and name.
        """
        h, w = self.height, self.width
        rgb = np.zeros((h, w, self.channels), np.float32)
        through = np.ones((h, w), np.float32)
        depth = np.full((h, w), np.nan, np.float32)
        best = np.full((h, w), -1.0, np.float32)
        fallback = np.zeros((h, w), np.float32)
        for layer in self.layers:
            a = layer.alpha
            rgb += (through * a)[..., None] * layer.rgb
            through *= 1.0 - a
            z = layer.depth_map()
            claim = np.isnan(depth) & (a >= DEPTH_ALPHA)
            depth[claim] = z[claim]
            larger = a > best
            fallback[larger] = z[larger]
            best[larger] = a[larger]
        missing = np.isnan(depth)
        depth[missing] = fallback[missing]
        return Scene(rgb, depth, self.pixel_pitch_rad, encoding=self.encoding, name=self.name)

    # ---- files --------------------------------------------------------------------------------
    def save(self, path, *, force: bool = False) -> Path:
        """Write the scene to a compressed ``.npz`` (format in the module notes), atomically.

        Parameters
        ----------
        path : path-like
            Output file; must end in ``.npz``.
        force : bool
            Replace an existing file.
        """
        from vrr.files import atomic_write

        path = Path(path)
        if path.suffix.lower() != ".npz":
            raise VrrInputError(f"{path}: a layered scene is saved as .npz; give a name ending "
                                "in .npz")
        arrays = {"format": np.array(FILE_FORMAT), "pixel_pitch_rad": np.array(
            self.pixel_pitch_rad), "encoding": np.array(self.encoding),
            "name": np.array(self.name),
            "layer_names": np.array([layer.name for layer in self.layers], dtype=str)}
        for i, layer in enumerate(self.layers):
            arrays[f"rgb_{i}"] = layer.rgb
            arrays[f"alpha_{i}"] = layer.alpha
            arrays[f"depth_m_{i}"] = np.asarray(layer.depth_m, dtype=np.float32)
        return atomic_write(path, lambda tmp: np.savez_compressed(tmp, **arrays), force=force)

    @classmethod
    def load(cls, path) -> LayeredScene:
        """Read a scene written by :meth:`save`; a malformed file raises ``VrrInputError``."""
        path = Path(path)
        if not path.is_file():
            raise VrrInputError(f"{path}: no such file; check the path")
        try:
            with np.load(path, allow_pickle=False) as f:
                data = {k: f[k] for k in f.files}
        except Exception as exc:  # zip, header or pickle errors: all mean a bad file
            raise VrrInputError(f"{path}: not a readable .npz file ({exc})") from None
        if "format" not in data or str(data["format"]) != FILE_FORMAT:
            raise VrrInputError(f"{path}: not a vrr layered scene (no format {FILE_FORMAT!r}); "
                                "write it with LayeredScene.save")
        try:
            names = [str(n) for n in data["layer_names"]]
            layers = tuple(Layer(data[f"rgb_{i}"], data[f"alpha_{i}"], data[f"depth_m_{i}"],
                                 name=n) for i, n in enumerate(names))
            return cls(layers, float(data["pixel_pitch_rad"]), encoding=str(data["encoding"]),
                       name=str(data["name"]))
        except KeyError as exc:
            raise VrrInputError(f"{path}: entry {exc} is missing; the file is incomplete") \
                from None
        except VrrInputError as exc:
            raise VrrInputError(f"{path}: {exc}") from None


def _check_order(layers) -> None:
    """Near to far wherever two layers are both present (alpha > 0)."""
    for i in range(len(layers)):
        for j in range(i + 1, len(layers)):
            zi, zj = layers[i].depth_map(), layers[j].depth_map()
            both = (layers[i].alpha > 0) & (layers[j].alpha > 0)
            with np.errstate(invalid="ignore"):
                behind = both & (zi > zj * (1 + _ORDER_RTOL))
            if behind.any():
                raise VrrInputError(
                    f"`layers`: layer {i} ({layers[i].name or 'unnamed'}) lies behind layer {j} "
                    f"({layers[j].name or 'unnamed'}) at {int(behind.sum())} pixels where both "
                    f"are present; give the layers near to far")


# --------------------------------------------------------------------------------------------
# Builders


def _shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise VrrInputError(f"`shape` must be (height, width) in pixels; got {shape!r}") from None
    if h < 1 or w < 1:
        raise VrrInputError(f"`shape` must be at least 1×1 pixels; got {shape!r}")
    return h, w


def texture(name: str, *, shape, channels: int = 3) -> np.ndarray:
    """A scikit-image picture resized to ``shape``, in linear light.

    Parameters
    ----------
    name : str
        One of :data:`TEXTURES` (``skimage.data.<name>``; all bundled, no download).
    shape : (int, int)
        (height, width), pixels. The picture is stretched to it (anti-aliased resize,
        ``skimage.transform.resize``, order 1), whatever its own aspect ratio.
    channels : {3, 1}
        Colour (grey pictures are repeated into three channels) or one grey channel (colour
        pictures are taken to their luminance in linear light, Rec. 709 / sRGB weights).

    Returns
    -------
    ndarray, float32, shape (H, W, channels)
        Linear light in [0, 1], decoded from sRGB (colour-science).
    """
    from skimage import data
    from skimage.transform import resize

    if name not in TEXTURES:
        raise VrrInputError(f"`name` must be one of {', '.join(TEXTURES)}; got {name!r}")
    if channels not in (1, 3):
        raise VrrInputError(f"`channels` must be 1 or 3; got {channels!r}")
    h, w = _shape(shape)
    img = np.asarray(getattr(data, name)(), dtype=np.float64)
    img = img / (255.0 if img.max() > 1 else 1.0)
    img = resize(img, (h, w) + img.shape[2:], order=1, anti_aliasing=True, mode="edge")
    img = np.clip(img, 0.0, 1.0)
    if img.ndim == 2:
        img = img[..., None]
    img = color.decode(img, "srgb")
    if channels == 1 and img.shape[2] == 3:
        img = img @ np.float32([0.2126, 0.7152, 0.0722])[:, None]
    elif channels == 3 and img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img, dtype=np.float32)


def plane(rgb, *, depth_m, alpha=1.0, name: str = "") -> Layer:
    """A fronto-parallel layer: ``rgb`` (H×W×C linear) at ``depth_m`` metres (> 0, inf allowed),
    coverage ``alpha`` (scalar or H×W in [0, 1], default opaque)."""
    d = np.asarray(depth_m)
    if d.ndim != 0:
        raise VrrInputError(f"`depth_m` of a plane must be one number of metres; got shape "
                            f"{d.shape} (use tilted_plane or Layer for a depth map)")
    return Layer(rgb, alpha, float(d), name=name)


def tilted_plane(rgb, *, depth_first_m, depth_last_m, along: str = "columns", alpha=1.0,
                 name: str = "") -> Layer:
    """A plane tilted about the vertical (``along='columns'``) or horizontal (``'rows'``) axis.

    Parameters
    ----------
    rgb : array_like, shape (H, W, C) or (H, W)
        Linear colour.
    depth_first_m, depth_last_m : float
        Depth at the first and last column (or row), metres, > 0 (inf allowed). In a perspective
        image a plane's vergence 1/z is affine in the image coordinates, so 1/z is interpolated
        linearly between them.
    along : {'columns', 'rows'}
        Whether depth changes from column 0 to column W−1 or from row 0 (top) to row H−1.
    alpha : float or array_like
        Coverage in [0, 1].
    """
    rgb = np.asarray(rgb)
    if rgb.ndim not in (2, 3) or 0 in rgb.shape[:2]:
        raise VrrInputError(f"`rgb` must be a non-empty H×W×C or H×W array; got shape "
                            f"{rgb.shape}")
    if along not in ("columns", "rows"):
        raise VrrInputError(f"`along` must be one of 'columns', 'rows'; got {along!r}")
    v = []
    for label, value in (("depth_first_m", depth_first_m), ("depth_last_m", depth_last_m)):
        z = check_number(value, label, "metres", allow_inf=True)
        v.append(float(vergence_d(z)))
    h, w = rgb.shape[:2]
    n = w if along == "columns" else h
    t = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)
    vergence = v[0] + (v[1] - v[0]) * t
    with np.errstate(divide="ignore"):
        z = np.where(vergence > 0, 1.0 / np.maximum(vergence, 1e-300), np.inf)
    depth = np.broadcast_to(z[None, :] if along == "columns" else z[:, None], (h, w))
    return Layer(rgb, alpha, np.array(depth, dtype=np.float32), name=name)


def occluder(shape, *, depth_m, mask, colour=(1.0, 1.0, 1.0), rgb=None, name: str = "") -> Layer:
    """A layer present only where ``mask`` is: uniform ``colour`` (or the texture ``rgb``).

    Parameters
    ----------
    shape : (int, int)
        (height, width), pixels.
    depth_m : float
        Metres, > 0.
    mask : array_like, shape (H, W)
        Bool (present / absent) or coverage in [0, 1]: the layer's alpha.
    colour : sequence of 1 or 3 floats
        Linear colour, ≥ 0, used when ``rgb`` is None.
    rgb : array_like, shape (H, W, C), optional
        A texture instead of a uniform colour.
    """
    h, w = _shape(shape)
    if rgb is None:
        c = np.asarray(colour, dtype=np.float32).ravel()
        if c.size not in (1, 3):
            raise VrrInputError(f"`colour` must hold 1 or 3 linear values; got {colour!r}")
        rgb = np.broadcast_to(c, (h, w, c.size))
    m = np.asarray(mask)
    if m.shape != (h, w):
        raise VrrInputError(f"`mask` must be an H×W array {(h, w)}; got shape {m.shape}")
    return plane(rgb, depth_m=depth_m, alpha=m.astype(np.float32), name=name)


def bar(shape, *, depth_m, columns=None, rows=None, colour=(1.0, 1.0, 1.0), rgb=None,
        name: str = "") -> Layer:
    """An opaque vertical bar over ``columns=(start, stop)`` or horizontal one over ``rows``.

    ``start`` and ``stop`` are pixel indices, half-open like a slice; the rest of the layer is
    transparent. Other arguments as for :func:`occluder`.
    """
    h, w = _shape(shape)
    if (columns is None) == (rows is None):
        raise VrrInputError(f"give exactly one of `columns` and `rows` (start, stop); got "
                            f"columns={columns!r}, rows={rows!r}")
    span, size, label = (columns, w, "columns") if rows is None else (rows, h, "rows")
    try:
        start, stop = (int(v) for v in span)
    except (TypeError, ValueError):
        raise VrrInputError(f"`{label}` must be (start, stop) pixel indices; got "
                            f"{span!r}") from None
    if not 0 <= start < stop <= size:
        raise VrrInputError(f"`{label}` must satisfy 0 ≤ start < stop ≤ {size}; got {span!r}")
    mask = np.zeros((h, w), bool)
    if rows is None:
        mask[:, start:stop] = True
    else:
        mask[start:stop, :] = True
    return occluder((h, w), depth_m=depth_m, mask=mask, colour=colour, rgb=rgb, name=name)


def layered_scene(layers, *, fov_deg: float | None = None, pixel_pitch_rad: float | None = None,
                  encoding: str = "linear", name: str = "") -> LayeredScene:
    """A :class:`LayeredScene` from layers (near to far) and a field of view or a pixel pitch.

    Parameters
    ----------
    layers : sequence of Layer
        Near to far.
    fov_deg : float
        Horizontal field of view, degrees, 0 < fov < 180. Give this or ``pixel_pitch_rad``.
    pixel_pitch_rad : float
        Angular size of the centre pixel, radians, > 0.
    encoding, name
        As for :class:`LayeredScene`.
    """
    layers = tuple(layers)
    if (fov_deg is None) == (pixel_pitch_rad is None):
        raise VrrInputError("give exactly one of `fov_deg` and `pixel_pitch_rad`; "
                            f"got fov_deg={fov_deg}, pixel_pitch_rad={pixel_pitch_rad}")
    if pixel_pitch_rad is None:
        if not layers or not isinstance(layers[0], Layer):
            raise VrrInputError("`layers` must hold at least one Layer")
        pixel_pitch_rad = pitch_from_fov(fov_deg, layers[0].shape[1], "`fov_deg`")
    return LayeredScene(layers, pixel_pitch_rad, encoding=encoding, name=name)


__all__ = ["Layer", "LayeredScene", "texture", "plane", "tilted_plane", "occluder", "bar",
           "layered_scene", "TEXTURES", "FILE_FORMAT", "DEPTH_ALPHA"]
