"""The ground-truth reference: accumulation over the pupil (long: flat and mapped layers).

Haeberli and Akeley's accumulation buffer, Cook et al.'s distributed ray tracing: the image the
eye forms is the average, over rays through many pupil points, of what each ray sees. A ray
through the pupil point (x, y) (mm, pupil axes of docs/conventions.md) lands displaced by the
wavefront slope ``∇W(x, y)`` (µm/mm = mrad), where W is the eye's own aberration plus the
defocus of the object the ray comes from, ``ΔD = A − 1/z`` (D), plus, per wavelength, the
chromatic defocus ``−R(λ)`` (:func:`vrr.optics.chromatic.lca_defocus_d`)::

    ∇W(x, y) = ∇W_eye(x, y) + (A − 1/z + ΔD_lca(λ))·(x, y)        [mrad]

so for pure defocus the displacement is ``ΔD·(x, y)``: the parallax of a thin lens. For each ray
every layer of a :class:`~vrr.scenes.layers.LayeredScene` is displaced by its own slope — in pixels,
``slope·1e-3 / pixel_pitch_rad``, in the patient's view (+x slope towards column 0, +y towards
row 0) — the displaced layers are composited near over far with their alpha, and the rays'
images are averaged (Stiles–Crawford weights when enabled). Layers whose depth is a map (a tilted
plane) are displaced pixel by pixel: the output pixel p shows the layer point q whose ray lands
on p, ``q = p + offset(q)``, solved by fixed-point iteration (the offset changes slowly across a
smooth surface, so it converges in a few steps).

Sampling
--------
- Pupil: a Fibonacci (sunflower, Vogel) spiral over the disc, ``r = R·√((i + ½)/n)``,
  ``θ = i·golden angle``: n points of equal area, deterministic. ``seed`` > 0 rotates the spiral
  and shifts its radial strata by a random offset (randomised quasi–Monte Carlo: independent
  replicas for error estimates); ``seed=0`` is the plain spiral.
- Wavelength: each pupil point carries a third low-discrepancy coordinate ξ (a Kronecker
  sequence, ξᵢ = frac(i·(√2 − 1) + ½)), and with ``n_wavelengths = k`` it is traced at the k
  stratified values ``u = (j + ξ)/k``, each mapped through every channel's cumulative spectral
  weight (``vrr.color.srgb_channel_weights`` on ``CHANNEL_WAVELENGTHS_NM``, the spectral grid
  of the fast engine) to a wavelength. With k = 1 (default) each ray samples pupil and
  wavelength jointly (distributed ray tracing). Rays per channel: ``n_pupil·n_wavelengths``; the
  time is proportional to it. Without chromatic aberration and Stiles–Crawford, wavelength does
  not matter: k is taken as 1 and the channels share their rays.
- Stiles–Crawford (``sce``): each ray is weighted by the intensity efficiency
  ``η = 10^(−ρ(λ)·r²)`` divided by its mean over the pupil at that wavelength (each wavelength's
  PSF then has unit energy, as :mod:`vrr.optics.psf`'s do); the weighted mean is normalised by the
  sum of weights, so a white world stays white.

Sub-pixel displacements: nearest pixel (default) or bilinear
-----------------------------------------------------------
A pixel of the scene is a little square of uniform radiance. Gathering each ray's image from the
*nearest* pixel samples that piecewise-constant scene exactly at the output pixel's centre, so
the average over the pupil converges to the convolution with the geometric PSF integrated over
the pixel (PSF ⊛ pixel box at integer offsets) — the pixel-integrated kernel convention of
docs/conventions.md that the fast engine's PSFs follow. ``interpolation='bilinear'`` integrates the
displaced scene over the output pixel instead: smoother at few samples and faster to converge,
but it blurs by one more pixel box (PSF ⊛ box ⊛ box, an extra 1/12 px² of variance per axis),
which biases comparisons with the fast engine near focus. Fourier shifts were not chosen: they
ring at alpha edges (coverage outside [0, 1]). Frame borders are extended by replicating the edge
pixels (as the fast engine does).

Convergence (``tests/test_reference.py``): against the exact single-layer limit, the RMS error of
a textured plane (64², camera) blurred by a 12-pixel disc falls as n^(−0.78) with the nearest-pixel
gather and n^(−1.05) with bilinear (16 → 1024 pupil points; independent random rays would give
n^(−1/2)); at 1024 points it is 0.11 (nearest) and 0.03 (bilinear) of the σ/√n of independent rays
(σ: the spread of the scene under the disc), 4e-4 and 1e-4 of the image range. Against the
slicing engine (diffraction PSFs) on a plane seen by a measured eye at 6 mm and 1 D, with LCA:
RMS difference 0.003 at 1024 points (a left/right mirrored eye: 0.015).

Speed: a 512² scene of three layers, 256 pupil points, one core-pair shared with other work:
1.0 s with fronto-parallel layers (each ray reads a layer by slicing an edge-padded copy), 2.3 s
(no LCA) to 3.8 s (LCA: one ray per channel) when one of them is a tilted plane.

Plain RGB-D scenes
------------------
A :class:`~vrr.scenes.scene.Scene` is rendered as one layer with a depth map. Across a depth
discontinuity the fixed point has no solution (a hole: what lies behind is unknown) or two (a
fold); the iteration stops after :data:`MAP_ITERATIONS` and the last iterate is shown, so near
occlusion edges such a render is no ground truth — that is what layered scenes are for.

What is not modelled: diffraction
---------------------------------
This is geometric optics: no diffraction, so it is a ground truth only where the geometric blur
dominates. The diffraction blur of a pupil D (the Airy disc, 2.44·λ/D across) is comparable to the
geometric one (D·|ΔD| across) when ``|ΔD| ≲ 2.44·λ/D²`` (:func:`diffraction_defocus_d`): a 2 mm
pupil at 550 nm has a 0.67 mrad (2.3′) Airy disc, as wide as the defocus blur of 0.34 D; a 6 mm
pupil 0.22 mrad, 0.037 D. In focus (and for small pupils) the reference is sharper than any real
eye, and the fast engine (which uses diffraction PSFs) differs from it by the Airy pattern.

References
----------
- Haeberli, P., Akeley, K. (1990). The accumulation buffer: hardware support for high-quality
  rendering. SIGGRAPH '90, 309–318.
- Cook, R. L., Porter, T., Carpenter, L. (1984). Distributed ray tracing. SIGGRAPH '84, 137–145.
- Vogel, H. (1979). A better way to construct the sunflower head. Math. Biosci. 44, 179–189.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from vrr.checks import callables, choice, count, number
from vrr.checks import seed as check_seed
from vrr.errors import VrrInputError
from vrr.methods.common import check_optics
from vrr.optics.camera import ThinLens
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.optics.pupil import Rays, lens_rays
from vrr.scenes.layers import Layer, LayeredScene
from vrr.scenes.scene import Scene

#: How each ray's displaced image is read off the scene's pixels (module notes).
INTERPOLATIONS = {
    "nearest": "nearest pixel: converges to the pixel-integrated geometric PSF (PSF ⊛ box)",
    "bilinear": "bilinear: the displaced scene integrated over the output pixel (PSF ⊛ box ⊛ box)",
}

#: Fixed-point iterations at most, and the step (pixels) below which they stop, for layers with a
#: depth map. A smooth plane converges in 2–3; at a depth discontinuity of a plain RGB-D scene
#: there is no solution (a hole) or two (a fold) and the last iterate is used.
MAP_ITERATIONS = 6
MAP_TOLERANCE_PX = 1e-3

_GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0
_SILVER = math.sqrt(2.0) - 1.0


class SingleLayerWarning(UserWarning):
    """A plain RGB-D scene was rendered as one layer: nothing lies behind its occlusion edges."""


def diffraction_blur_mrad(pupil_mm, wavelength_nm=550.0) -> float:
    """Diameter of the Airy disc (first dark ring), ``2.44·λ/D``, mrad; pupil mm, wavelength nm."""
    return 2.44 * float(wavelength_nm) * 1e-3 / float(pupil_mm)


def diffraction_defocus_d(pupil_mm, wavelength_nm=550.0) -> float:
    """Defocus |ΔD| (D) whose geometric blur D·|ΔD| equals the Airy disc: ``2.44·λ/D²``.

    Below it the reference (geometric optics, no diffraction) is not a ground truth: 0.34 D for a
    2 mm pupil at 550 nm, 0.037 D for 6 mm. Pupil in mm, wavelength in nm.
    """
    return diffraction_blur_mrad(pupil_mm, wavelength_nm) / float(pupil_mm)


def _as_layered(layers, explain) -> LayeredScene:
    if isinstance(layers, LayeredScene):
        return layers
    if isinstance(layers, Scene):
        line = ("scene: a plain RGB-D image, rendered as one layer (its visible surface): nothing "
                "lies behind its occlusion edges, so they are no better than the input there; "
                "build a vrr.scenes.layers.LayeredScene for a true reference")
        warnings.warn(line, SingleLayerWarning, stacklevel=3)
        if explain is not None:
            explain(line)
        return LayeredScene.from_scene(layers)
    if isinstance(layers, Layer):
        raise VrrInputError("`layers` must be a LayeredScene (vrr.layered_scene) or a "
                            "Scene; got a single Layer without a pixel pitch")
    raise VrrInputError(f"`layers` must be a vrr.LayeredScene or a vrr.Scene; got "
                        f"{type(layers).__name__}")


def _check_common(interpolation, progress, explain, seed):
    choice(interpolation, "interpolation", INTERPOLATIONS)
    callables(progress=progress, explain=explain)
    check_seed(seed)


def render_reference(layers, eye: Eye | None = None, *, pupil_mm, focus_m=None,
                     accommodation_d=None, age_years=None, accommodation_max_d=None,
                     n_pupil=256, n_wavelengths=1, monochromatic_nm=None, lca=True,
                     keep_tilt=False, correct=False, sce=False, interpolation="nearest", seed=0,
                     explain: Callable | None = None, progress: Callable | None = None):
    """The layered scene as ``eye`` sees it, by accumulation over the pupil (geometric optics).

    Parameters
    ----------
    layers : vrr.scenes.layers.LayeredScene or vrr.scenes.scene.Scene
        The scene. A plain RGB-D ``Scene`` is rendered as its one visible layer (a
        :class:`SingleLayerWarning` and an ``explain`` line say so).
    eye : vrr.optics.eye.Eye, optional
        The measured eye; default an aberration-free eye (data at 555 nm).
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    focus_m, accommodation_d, age_years, accommodation_max_d
        The eye's accommodation A (D), exactly as :func:`vrr.methods.slices.simulate` sets it
        (:func:`vrr.methods.slices.eye_state`): fixating ``focus_m`` metres (``inf`` allowed), or A
        given in diopters; the amplitude from an age (years) or given (D).
    n_pupil : int
        Pupil points (module notes), ≥ 1. The error falls about as ``n_pupil^(−0.8)``
        (nearest) or ``n_pupil^(−1)`` (bilinear).
    n_wavelengths : int
        Wavelengths per channel traced through each pupil point, ≥ 1 (default 1: one, jointly
        sampled). Rays per channel: ``n_pupil·n_wavelengths``; the time is proportional to it.
    monochromatic_nm : float, optional
        Every channel's rays at this one wavelength, nm (380–780), as in ``simulate``.
    lca : bool
        Longitudinal chromatic aberration re the eye data's wavelength (default on).
    keep_tilt : bool
        Keep the eye's tilt (it shifts the image).
    correct : bool
        The eye wears its ideal sphero-cylindrical correction (j = 3, 4, 5 removed).
    sce : bool
        Stiles–Crawford weights (intensity ``10^(−ρ(λ)r²)``, Berendschot et al.'s ρ).
    interpolation : {'nearest', 'bilinear'}
        How displaced layers are read at sub-pixel offsets (module notes; nearest converges to
        the pixel-integrated geometric PSF).
    seed : int
        0: the plain spiral; > 0: a randomised replica (module notes).
    explain, progress : callable, optional
        ``explain(line)`` receives the set-up; ``progress(done, total)`` after each ray bundle.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light, in the unit of the layers' colour.

    Raises
    ------
    VrrInputError
        A bad scene, eye or option, naming it.
    """
    _check_common(interpolation, progress, explain, seed)
    stack = _as_layered(layers, explain)
    n_pupil = count(n_pupil, "n_pupil")
    k = count(n_wavelengths, "n_wavelengths")
    channels = stack.channels
    optics = EyeOptics(eye, pupil_mm=pupil_mm, focus_m=focus_m, accommodation_d=accommodation_d,
                       age_years=age_years, accommodation_max_d=accommodation_max_d,
                       monochromatic_nm=monochromatic_nm, lca=lca, keep_tilt=keep_tilt,
                       correct=correct, sce=sce)
    state, light = optics.light(channels)
    eye, p, a, wl = optics.eye, state.pupil_mm, state.accommodation_d, light.wavelengths_nm
    notes = state.notes = list(state.notes)
    if sce:
        notes.append("Stiles–Crawford as ray weights 10^(−ρr²)")
    if k > 1 and (wl.size == 1 or not (lca or sce)):
        k = 1  # every wavelength would trace the same rays
        notes.append("wavelengths: one per pupil point (without LCA and Stiles–Crawford the "
                     "wavelength changes nothing)")
    rays = optics.rays(n_pupil, channels=channels, seed=seed, n_wavelengths=k)
    rays = replace(rays, defocus_d=a + rays.defocus_d)  # the focus, then each ray's chromatic

    optics.explain(explain, channels=channels)
    if explain is not None:
        _explain_sampling(explain, stack, n_pupil, k, seed, interpolation, p,
                          eye.wavelength_nm)
    return _accumulate(stack, rays, interpolation=interpolation, progress=progress)


def thin_lens(layers, *, aperture_mm, focus_m, n_pupil=256, interpolation="nearest", seed=0,
              explain: Callable | None = None, progress: Callable | None = None) -> np.ndarray:
    """A thin-lens camera of aperture ``aperture_mm`` focused at ``focus_m``: the perfect eye.

    A ray from the lens point u (mm) to the in-focus point seen at direction θ meets depth z at
    direction ``θ + u·(1/z − 1/z_f)`` (mrad, u in mm): so each ray sees every layer displaced by
    the parallax ``u·(1/z_f − 1/z)`` (the circle of confusion's diameter is
    ``aperture·|1/z_f − 1/z|``, the companion paper's eq. 5). The lens axes are the pupil axes of
    the patient view (x towards column 0, y towards row 0). Monochromatic (no chromatic
    aberration), same sampling and compositing as :func:`render_reference`.

    Parameters
    ----------
    layers : vrr.scenes.layers.LayeredScene or vrr.scenes.scene.Scene
        The scene (a plain Scene as one layer, with a warning).
    aperture_mm : float
        Aperture diameter, mm, > 0.
    focus_m : float
        Focused distance, m, > 0 (``inf`` allowed).
    n_pupil, interpolation, seed, explain, progress
        As for :func:`render_reference`.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light.
    """
    _check_common(interpolation, progress, explain, seed)
    stack = _as_layered(layers, explain)
    ap = number(aperture_mm, "aperture_mm", "mm")
    f = number(focus_m, "focus_m", "metres", allow_inf=True)
    n = count(n_pupil, "n_pupil")
    focus_d = 0.0 if math.isinf(f) else 1.0 / f
    rays = lens_rays(n, aperture_mm=ap, channels=stack.channels, seed=seed)
    rays = replace(rays, defocus_d=rays.defocus_d + focus_d)
    if explain is not None:
        explain(f"thin lens: aperture {ap:g} mm, focused at {f:g} m ({focus_d:.4g} D)")
        _explain_sampling(explain, stack, n, 1, seed, interpolation, ap, 550.0)
    return _accumulate(stack, rays, interpolation=interpolation, progress=progress)


def reference(scene, optics, *, n_pupil: int = 256, interpolation: str = "nearest",
              seed: int = 0, explain: Callable | None = None,
              progress: Callable | None = None) -> np.ndarray:
    """The ground truth: accumulation over the lens (geometric optics, :func:`render_reference`).

    A :class:`~vrr.optics.camera.ThinLens` goes to :func:`thin_lens`, an
    :class:`~vrr.optics.eye_optics.EyeOptics` to :func:`render_reference` with the same eye,
    pupil, accommodation and options. Rays carry no diffraction: a thin lens's 'disc' IDF is
    what they trace, and for 'airy' they are its geometric limit (as for an eye, see
    :func:`render_reference`); a 'gaussian' IDF has no ray model and is refused.

    Parameters
    ----------
    scene : vrr.scenes.layers.LayeredScene or vrr.scenes.scene.Scene
        Layers for a true reference; a plain Scene is rendered as its one visible layer (with
        :class:`SingleLayerWarning`).
    optics : vrr.optics.camera.Optics
    n_pupil, interpolation, seed, explain, progress
        As for :func:`render_reference`.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
    """
    check_optics(optics)
    if not isinstance(scene, Scene | LayeredScene):
        raise VrrInputError(f"`scene` must be a vrr.Scene or a vrr.LayeredScene; "
                            f"got {type(scene).__name__}")
    if isinstance(optics, ThinLens):
        if optics.idf == "gaussian":
            raise VrrInputError("`idf` 'gaussian' has no ray model: the reference traces the "
                                "geometric lens (IDF 'disc'); use ThinLens(idf='disc') or "
                                "'airy' for the reference")
        if explain is not None:
            explain(optics.describe())
        return thin_lens(scene, aperture_mm=optics.aperture_mm, focus_m=optics.focus_m,
                         n_pupil=n_pupil, interpolation=interpolation, seed=seed,
                         explain=explain, progress=progress)
    if isinstance(optics, EyeOptics):
        o = optics
        return render_reference(scene, o.source_eye, pupil_mm=o.state.pupil_mm,
                                accommodation_d=o.accommodation_d,
                                monochromatic_nm=o.monochromatic_nm, lca=o.lca,
                                keep_tilt=o.keep_tilt, correct=o.correct, sce=o.sce,
                                n_pupil=n_pupil, interpolation=interpolation, seed=seed,
                                explain=explain, progress=progress)
    raise VrrInputError(f"`optics` {type(optics).__name__} has no reference renderer; use a "
                        f"ThinLens or an EyeOptics")


def _explain_sampling(explain, stack, n, k, seed, interpolation, pupil_mm, wavelength_nm):
    explain(f"scene: {stack.width}×{stack.height} px, {stack.channels} channel(s), pixel "
            f"{stack.pixel_pitch_rad * 1e3:.4g} mrad, {len(stack.layers)} layer(s) near to far: "
            + "; ".join(f"{layer.name or i}: " + (
                f"{layer.depth_m:g} m" if layer.is_flat else
                f"{float(layer.depth_map().min()):g}–{float(layer.depth_map().max()):g} m")
                for i, layer in enumerate(stack.layers)))
    explain(f"rays: {n} sunflower pupil points × {k} wavelength(s) per channel"
            f"{' (jointly sampled)' if k == 1 else ' (stratified)'}, seed {seed}; "
            f"{INTERPOLATIONS[interpolation]}")
    explain(f"diffraction: none (geometric optics); the Airy disc "
            f"({diffraction_blur_mrad(pupil_mm, wavelength_nm):.3g} mrad at "
            f"{wavelength_nm:g} nm) matters for |ΔD| ≲ "
            f"{diffraction_defocus_d(pupil_mm, wavelength_nm):.3g} D")


# --------------------------------------------------------------------------------------------
# The accumulation


class _FlatLayer:
    """A fronto-parallel layer: premultiplied planes padded by edge replication, read by slicing."""

    def __init__(self, layer: Layer, rays: Rays, k: float, bilinear: bool):
        h, w = layer.shape
        self.vergence = float(layer.vergence_d)
        off = rays.defocus_d - self.vergence
        reach_r = np.abs(k * (rays.gy[:, None] + off * rays.uy[:, None])).max()
        reach_c = np.abs(k * (rays.gx[:, None] + off * rays.ux[:, None])).max()
        # |offset| beyond the frame reads only edge pixels, as an offset of the frame size does.
        self.pad_r = int(min(math.ceil(reach_r) + 2, h + 1))
        self.pad_c = int(min(math.ceil(reach_c) + 2, w + 1))
        pads = ((self.pad_r, self.pad_r), (self.pad_c, self.pad_c))
        a = layer.alpha
        self.planes = [np.pad(a * layer.rgb[:, :, ch], pads, mode="edge")
                       for ch in range(layer.channels)]
        self.alpha = np.pad(a, pads, mode="edge")
        self.shape = (h, w)
        self.bilinear = bilinear

    def read(self, plane, o_r, o_c):
        h, w = self.shape
        o_r = min(max(o_r, 1.0 - self.pad_r), self.pad_r - 1.0)
        o_c = min(max(o_c, 1.0 - self.pad_c), self.pad_c - 1.0)
        if not self.bilinear:
            r = self.pad_r + math.floor(o_r + 0.5)
            c = self.pad_c + math.floor(o_c + 0.5)
            return plane[r:r + h, c:c + w]
        r0, c0 = math.floor(o_r), math.floor(o_c)
        fr, fc = o_r - r0, o_c - c0
        r, c = self.pad_r + r0, self.pad_c + c0
        out = None
        for dr, wr in ((0, 1.0 - fr), (1, fr)):
            for dc, wc in ((0, 1.0 - fc), (1, fc)):
                wgt = wr * wc
                if wgt == 0.0:
                    continue
                term = plane[r + dr:r + dr + h, c + dc:c + dc + w]
                out = term * np.float32(wgt) if out is None else out + term * np.float32(wgt)
        return out

    def gather(self, s, rays, defocus, chans, k):
        d = defocus - self.vergence
        o_r = k * (rays.gy[s] + d * rays.uy[s])
        o_c = k * (rays.gx[s] + d * rays.ux[s])
        return (self.read(self.alpha, o_r, o_c),
                [self.read(self.planes[ch], o_r, o_c) for ch in chans])


class _MapLayer:
    """A layer with a depth map: each output pixel reads the layer point whose ray lands on it."""

    def __init__(self, layer: Layer, bilinear: bool):
        h, w = layer.shape
        a = layer.alpha
        self.planes = [np.ascontiguousarray(a * layer.rgb[:, :, ch]).ravel()
                       for ch in range(layer.channels)]
        self.alpha = a.ravel()
        v = np.asarray(layer.vergence_d, dtype=np.float64)
        # A plane tilted about one image axis (tilted_plane) has a vergence that changes along
        # the other only: the fixed point is then solved on that one line of pixels.
        if np.all(v == v[:1, :]):
            self.axis, self.profile = 1, v[0].copy()
        elif np.all(v == v[:, :1]):
            self.axis, self.profile = 0, v[:, 0].copy()
        else:
            self.axis, self.profile = None, v
        self.rows = np.arange(h, dtype=np.float64)[:, None]
        self.cols = np.arange(w, dtype=np.float64)[None, :]
        self.shape = (h, w)
        self.bilinear = bilinear

    def _sample(self, qr, qc):
        """The vergence (D) at float positions, bilinear, clipped to the frame."""
        if self.axis is not None:
            q = qc if self.axis == 1 else qr
            grid = np.arange(self.profile.size, dtype=np.float64)
            return np.interp(q, grid, self.profile)
        h, w = self.shape
        qr = np.clip(qr, 0.0, h - 1.0)
        qc = np.clip(qc, 0.0, w - 1.0)
        r0 = np.minimum(qr.astype(np.intp), max(h - 2, 0))
        c0 = np.minimum(qc.astype(np.intp), max(w - 2, 0))
        fr, fc = qr - r0, qc - c0
        flat = r0 * w + c0
        dr = w if h > 1 else 0
        dc = 1 if w > 1 else 0
        v = self.profile.ravel()
        top = v[flat] + fc * (v[flat + dc] - v[flat])
        bottom = v[flat + dr] + fc * (v[flat + dr + dc] - v[flat + dr])
        return top + fr * (bottom - top)

    def positions(self, s, rays, defocus, k):
        """Solve q = p + offset(q) by fixed-point iteration: float (rows, cols).

        ``offset(q) = k·(g + (D − V(q))·u)`` pixels; the iteration contracts by
        ``k·|u|·|∇V|`` per step (small for any smooth surface).
        """
        a_r = k * (rays.gy[s] + defocus * rays.uy[s])
        a_c = k * (rays.gx[s] + defocus * rays.ux[s])
        b_r, b_c = k * rays.uy[s], k * rays.ux[s]
        if self.axis == 1:  # V(q) = profile(q_c): solve along the columns only
            line, a_l, b_l = self.cols[0], a_c, b_c
        elif self.axis == 0:
            line, a_l, b_l = self.rows[:, 0], a_r, b_r
        else:
            line = None
        if line is not None:
            v = self.profile
            q = line + a_l - b_l * v
            for _ in range(MAP_ITERATIONS):  # once at least: V at the landing line, not at p
                v = self._sample(q, q)
                new = line + a_l - b_l * v
                step = float(np.abs(new - q).max())
                q = new
                if step < MAP_TOLERANCE_PX:
                    break
            v = v[None, :] if self.axis == 1 else v[:, None]
            return self.rows + a_r - b_r * v, self.cols + a_c - b_c * v
        v = self.profile
        qr = self.rows + a_r - b_r * v
        qc = self.cols + a_c - b_c * v
        if b_r == 0.0 and b_c == 0.0:
            return qr, qc
        for _ in range(MAP_ITERATIONS):
            v = self._sample(qr, qc)
            nr = self.rows + a_r - b_r * v
            nc = self.cols + a_c - b_c * v
            step = max(float(np.abs(nr - qr).max()), float(np.abs(nc - qc).max()))
            qr, qc = nr, nc
            if step < MAP_TOLERANCE_PX:
                break
        return qr, qc

    def gather(self, s, rays, defocus, chans, k):
        h, w = self.shape
        qr, qc = self.positions(s, rays, defocus, k)
        qr, qc = np.broadcast_arrays(qr, qc)
        if not self.bilinear:
            r = np.clip(np.floor(qr + 0.5), 0, h - 1).astype(np.intp)
            c = np.clip(np.floor(qc + 0.5), 0, w - 1).astype(np.intp)
            flat = r * w + c
            return (self.alpha[flat], [self.planes[ch][flat] for ch in chans])
        qr = np.clip(qr, -1.0, float(h))
        qc = np.clip(qc, -1.0, float(w))
        r0, c0 = np.floor(qr), np.floor(qc)
        fr = (qr - r0).astype(np.float32)
        fc = (qc - c0).astype(np.float32)
        corners = []
        for dr, wr in ((0, 1 - fr), (1, fr)):
            for dc, wc in ((0, 1 - fc), (1, fc)):
                rr = np.clip(r0 + dr, 0, h - 1).astype(np.intp)
                cc = np.clip(c0 + dc, 0, w - 1).astype(np.intp)
                corners.append((rr * w + cc, wr * wc))

        def read(plane):
            return sum(wgt * plane[flat] for flat, wgt in corners)

        return read(self.alpha), [read(self.planes[ch]) for ch in chans]


def _accumulate(stack: LayeredScene, rays: Rays, *, interpolation: str,
                progress: Callable | None) -> np.ndarray:
    """Average over rays of the layers displaced by each ray and composited near over far."""
    h, w, channels = stack.height, stack.width, stack.channels
    k = 1e-3 / stack.pixel_pitch_rad  # pixels per mrad
    bilinear = interpolation == "bilinear"
    prepared = [_FlatLayer(layer, rays, k, bilinear) if layer.is_flat
                else _MapLayer(layer, bilinear) for layer in stack.layers]
    acc = np.zeros((channels, h, w), np.float64)
    total = np.zeros(channels, np.float64)
    n = rays.ux.size
    last = len(prepared) - 1
    tmp = np.empty((h, w), np.float32)
    for s in range(n):
        groups: dict[float, list[int]] = {}
        for ch in range(channels):
            groups.setdefault(float(rays.defocus_d[s, ch]), []).append(ch)
        for defocus, chans in groups.items():
            colour = through = None
            for li, layer in enumerate(prepared):
                alpha, planes = layer.gather(s, rays, defocus, chans, k)
                alpha = alpha.reshape(h, w)
                if colour is None:
                    colour = [np.array(pl, dtype=np.float32).reshape(h, w) for pl in planes]
                    if li < last:
                        through = 1.0 - alpha
                    continue
                for col, pl in zip(colour, planes, strict=True):
                    np.multiply(through, pl.reshape(h, w), out=tmp)
                    col += tmp
                if li < last:
                    through *= 1.0 - alpha
            for col, ch in zip(colour, chans, strict=True):
                acc[ch] += rays.weight[s, ch] * col
        total += rays.weight[s]
        if progress is not None:
            progress(s + 1, n)
    acc /= total[:, None, None]
    return np.ascontiguousarray(np.moveaxis(acc, 0, -1), dtype=np.float32)


__all__ = ["reference", "render_reference", "thin_lens", "diffraction_blur_mrad",
           "diffraction_defocus_d", "SingleLayerWarning", "INTERPOLATIONS"]
