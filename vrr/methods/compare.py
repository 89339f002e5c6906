"""Side-by-side comparison of rendering methods on one scene and one optics, with error metrics.

Each method of :data:`vrr.methods.METHODS` renders the scene; the ground truth is the reference
renderer (accumulation over the lens, :mod:`vrr.methods.reference`; geometric optics). Errors are
measured over the whole image and in a band around depth edges, where the methods differ most
(halos, translucency, seams). :func:`figure` draws the images and a metrics table with matplotlib.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.methods import METHODS, render
from vrr.optics.focus import vergence_d
from vrr.scenes.layers import LayeredScene
from vrr.scenes.scene import Scene

#: Vergence jump between neighbouring pixels, D, that counts as a depth edge for the edge band
#: (a smooth surface changes far less per pixel: a plane from 0.5 to 2 m over 128 px, 0.012 D).
EDGE_JUMP_D = 0.05


def vergence_edge_band(vergence_d, *, width_px=3, jump_d=EDGE_JUMP_D) -> np.ndarray:
    """Pixels within ``width_px`` (Euclidean) of a depth edge of a vergence or defocus map.

    The rule: an *edge* is a pair of 4-neighbours whose values differ by more than ``jump_d``
    (strictly), and both pixels of the pair are edge pixels; the *band* is every pixel whose
    Euclidean distance to the nearest edge pixel (:func:`scipy.ndimage.distance_transform_edt`,
    centre to centre) is ≤ ``width_px``. A defocus map ``ΔD = A − 1/z`` differs from the
    vergence ``1/z`` by a constant and a sign, so it gives the same band: pass whichever map.

    Parameters
    ----------
    vergence_d : array_like, shape (H, W)
        Vergence 1/z or defocus ΔD per pixel, diopters, finite.
    width_px : float
        Half-width of the band, pixels, ≥ 0 (0: the edge pixels alone; fractions allowed).
    jump_d : float
        Difference between 4-neighbours, D, ≥ 0, beyond which they make an edge.

    Returns
    -------
    ndarray of bool, shape (H, W)
        All False where no pair of neighbours differs by more than ``jump_d``.
    """
    v = np.asarray(vergence_d, dtype=np.float64)
    if v.ndim != 2:
        raise VrrInputError(f"`vergence_d` must be a 2-D map (H, W); got shape {v.shape}")
    if not np.isfinite(v).all():
        raise VrrInputError(f"`vergence_d` must be finite everywhere (diopters); "
                            f"{int((~np.isfinite(v)).sum())} values are NaN or infinite")
    width = check_number(width_px, "width_px", "pixels", positive=False)
    jump = check_number(jump_d, "jump_d", "diopters", positive=False)
    edges = np.zeros(v.shape, bool)
    dy = np.abs(np.diff(v, axis=0)) > jump
    dx = np.abs(np.diff(v, axis=1)) > jump
    edges[1:] |= dy
    edges[:-1] |= dy
    edges[:, 1:] |= dx
    edges[:, :-1] |= dx
    if not edges.any():  # the transform of a map without edge pixels is no distance at all
        return edges
    return ndimage.distance_transform_edt(~edges) <= width


def edge_band(depth_m, *, width_px=3, jump_d=EDGE_JUMP_D) -> np.ndarray:
    """Pixels within ``width_px`` of a depth edge of a depth map in metres.

    :func:`vergence_edge_band` of the vergence ``1/z``: an edge is a pair of 4-neighbours more
    than ``jump_d`` apart in vergence, the band every pixel within Euclidean distance
    ``width_px`` of an edge pixel. (Before, neighbours ``≥ jump_d`` apart made an edge and the
    band was grown by ``width_px`` binary dilations, a diamond; now the band is a disc, wider
    on the diagonals, and a jump of exactly ``jump_d`` is no edge.)

    Parameters
    ----------
    depth_m : array_like, shape (H, W)
        Depth, metres, > 0 (+inf allowed: vergence 0).
    width_px : float
        Half-width of the band, pixels, ≥ 0.
    jump_d : float
        Vergence difference (D) between 4-neighbours, ≥ 0, beyond which they make an edge.

    Returns
    -------
    ndarray of bool, shape (H, W)
    """
    z = np.asarray(depth_m, dtype=np.float64)
    if z.ndim != 2:
        raise VrrInputError(f"`depth_m` must be a 2-D map (H, W); got shape {z.shape}")
    return vergence_edge_band(vergence_d(z), width_px=width_px, jump_d=jump_d)


def errors(image, reference, *, band=None, peak=1.0) -> dict:
    """RMS, maximum and PSNR (dB, against ``peak``) of ``image − reference``, and in ``band``.

    ``band_rms`` is the RMS over the pixels of ``band`` (an H×W mask), or None when there is no
    band or it is empty (a scene without depth edges, such as a tilted plane): no pixels, no
    error, rather than a NaN that prints as ``nan``.
    """
    d = np.asarray(image, np.float64) - np.asarray(reference, np.float64)
    rms = float(np.sqrt(np.mean(d * d)))
    out = {"rms": rms, "max": float(np.abs(d).max()),
           "psnr_db": float("inf") if rms == 0 else 20 * math.log10(peak / rms),
           "band_rms": None}
    if band is not None and np.any(band):
        db = d[np.asarray(band, bool)]
        out["band_rms"] = float(np.sqrt(np.mean(db * db)))
    return out


def _band_text(value) -> str:
    """An edge-band error as the table prints it: ``—`` where the scene has no depth edges."""
    return "— (no edges)" if value is None else f"{value:.4f}"


@dataclass
class Comparison:
    """Images (linear, H×W×C), seconds and errors per method; the reference and the edge band."""

    images: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)
    reference: np.ndarray | None = None
    band: np.ndarray | None = None

    def table(self) -> str:
        """A plain-text table of the metrics (one row per method); the edge-band column reads
        ``— (no edges)`` for a scene without depth edges."""
        rows = ["method       time (s)   RMS      max      PSNR (dB)  edge-band RMS"]
        for name in self.images:
            e = self.errors.get(name)
            if e is None:
                rows.append(f"{name:<12} {self.seconds[name]:8.2f}   (no reference)")
            else:
                rows.append(f"{name:<12} {self.seconds[name]:8.2f}   {e['rms']:.4f}   "
                            f"{e['max']:.4f}   {e['psnr_db']:8.1f}   {_band_text(e['band_rms'])}")
        return "\n".join(rows)


def compare(scene, optics, *, methods=("slices", "potmesil", "rokita", "shinya"),
            reference=True, n_pupil=256, options=None, explain=None) -> Comparison:
    """Render ``scene`` through ``optics`` with each of ``methods``, timed, against the reference.

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        A layered scene gives the reference its hidden layers (a true ground truth); a plain
        RGB-D scene is rendered by the reference as one layer (approximate at occlusion edges).
    optics : vrr.optics.camera.Optics
        Thin lens or eye (:class:`vrr.optics.camera.ThinLens`,
        :class:`vrr.optics.camera.EyeOptics`).
    methods : sequence of str
        Keys of :data:`vrr.methods.METHODS`.
    reference : bool
        Also render the reference with ``n_pupil`` lens samples and measure errors against it.
    options : dict, optional
        Per-method keyword options, ``{method: {option: value}}``.

    Returns
    -------
    Comparison
    """
    names = list(methods)
    for name in names:
        if name not in METHODS:
            raise VrrInputError(f"method must be one of {', '.join(map(repr, METHODS))}; "
                                f"got {name!r}")
    options = options or {}
    out = Comparison()
    flat = scene.flatten() if isinstance(scene, LayeredScene) else scene
    if not isinstance(flat, Scene):
        raise VrrInputError("`scene` must be a vrr.Scene or a vrr.LayeredScene")
    for name in names:
        t0 = time.perf_counter()
        out.images[name] = render(scene, optics, method=name, **options.get(name, {}))
        out.seconds[name] = time.perf_counter() - t0
        if explain is not None:
            explain(f"{name}: {out.seconds[name]:.2f} s")
    if reference:
        import warnings

        from vrr.methods.reference import SingleLayerWarning

        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SingleLayerWarning)
            out.reference = render(scene, optics, method="reference", n_pupil=n_pupil)
        out.seconds["reference"] = time.perf_counter() - t0
        out.band = edge_band(flat.depth_m)
        peak = float(max(out.reference.max(), 1e-12))
        for name, img in out.images.items():
            out.errors[name] = errors(img, out.reference, band=out.band, peak=peak)
    return out


#: What a figure without matplotlib raises (one line: the parameter is the install).
NO_MATPLOTLIB = 'figures need matplotlib: pip install "vrr[figures]"'


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend, or :class:`VrrInputError` when there is no real
    matplotlib.

    An ``ImportError`` guard is not enough: when matplotlib is absent, colour-science (imported
    by :mod:`vrr.color`) puts ``unittest.mock.MagicMock`` stand-ins into ``sys.modules`` for
    ``matplotlib`` and ``matplotlib.pyplot``, which import without error and then fail inside the
    figure (``plt.subplots`` unpacks a mock). A real matplotlib is a module object with a string
    ``__version__`` whose ``pyplot`` is a module with ``subplots``; anything else is refused.
    """
    import types

    try:
        import matplotlib
    except ImportError:
        raise VrrInputError(NO_MATPLOTLIB) from None
    if not (isinstance(matplotlib, types.ModuleType)
            and isinstance(getattr(matplotlib, "__version__", None), str)
            and callable(getattr(matplotlib, "use", None))):
        raise VrrInputError(NO_MATPLOTLIB)
    try:
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise VrrInputError(NO_MATPLOTLIB) from None
    if not (isinstance(plt, types.ModuleType) and callable(getattr(plt, "subplots", None))):
        raise VrrInputError(NO_MATPLOTLIB)
    return plt


def figure(result: Comparison, path, *, encoding="srgb", title="", force=False, inputs=()):
    """Write the images side by side (reference last) with the metrics table, as a PNG.

    Needs matplotlib (``pip install "vrr[figures]"``; :func:`pyplot` checks it); written
    atomically, replaced only with ``force``.
    """
    plt = pyplot()
    from vrr.color import encode
    from vrr.files import atomic_write

    panels = list(result.images.items())
    if result.reference is not None:
        panels.append(("reference", result.reference))
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.9), squeeze=False)
    for ax, (name, img) in zip(axes[0], panels, strict=True):
        shown = np.clip(encode(img, encoding), 0, 1)
        ax.imshow(shown[..., 0] if shown.shape[2] == 1 else shown,
                  cmap="gray" if shown.shape[2] == 1 else None, vmin=0, vmax=1)
        ax.set_axis_off()
        e = result.errors.get(name)
        sub = f"{result.seconds.get(name, float('nan')):.2f} s"
        if e is not None:
            sub += f"\nRMS {e['rms']:.4f}, edge {_band_text(e['band_rms'])}"
        ax.set_title(f"{name}\n{sub}", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.9) if title else None)

    def write(tmp):
        fig.savefig(tmp, dpi=110, format="png")

    try:
        return atomic_write(path, write, force=force, inputs=inputs)
    finally:
        plt.close(fig)
