"""A measured eye looking through a light field: occlusion-correct by construction (issue 12 §3).

The definition is docs/conventions.md, section 16 ("A measured eye through a light field") and
section 21 (sampling): the pupil is centred on the centre view; pupil point p = (x, y) mm (pupil
axes: x the patient's left, y up) uses the camera-plane point (−x, y). For each ray of the eye
(:meth:`vrr.optics.eye_optics.EyeOptics.rays`: the sunflower pupil sampler, each ray's
wavelength per channel, its chromatic defocus and Stiles–Crawford weight — the rays of
``vrr.reference``) the view from that point (interpolated with depth, the lumigraph's way:
:func:`vrr.lightfield.views.lumigraph_view`) is sheared so that the accommodation distance 1/A
(plus the ray's chromatic defocus) has zero parallax and translated by the eye's transverse
aberration +∇W(p) (mrad, tilt dropped unless kept): the view is read at

    (column, row) + 10⁻³·f_px·((A_c − 1/F)·(x, y) + ∇W(p))          [px]

(F the light field's zero-disparity depth, A_c = A + the ray's chromatic defocus), so a point at
depth z moves by −10⁻³·f_px·(ΔD·(x, y) + ∇W(p)) with ΔD = A_c − 1/z: the ray rule of sections 6
and 7, the same as :mod:`vrr.methods.reference`. The weighted average over the rays is the image.

Where a nearer surface hides something in the centre view, the views from the rest of the pupil
see it, so a blurred foreground's edge shows what lies behind it — what slicing one RGB-D image
must guess. What limits it: the light field's views must span the pupil (a pupil wider than the
camera grid is refused), and a view between data views is interpolated with a depth map, whose
errors at occlusion edges carry over.

Sub-pixel shifts are read from the nearest pixel (as the reference does by default): the average
over the pupil converges to the geometric PSF integrated over the pixel, the convention of
vrr's PSFs. Diffraction is not modelled (geometric optics): it matters where the Airy disc,
2.44·λ/D, is not small against a pixel (:func:`diffraction_note`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from vrr.checks import callables, count
from vrr.checks import seed as check_seed
from vrr.errors import VrrInputError
from vrr.lightfield.field import LightField, check_depth_map
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics, as_eye_optics
from vrr.optics.pupil import Rays

#: How the view from a pupil point is made from the light field's views.
VIEWS = {
    "lumigraph": "depth-corrected interpolation of the nearby views (Gortler et al.'s lumigraph)",
    "levoy": "quadrilinear interpolation of the views (Levoy & Hanrahan), no depth",
    "nearest": "the nearest data view, uninterpolated (a discrete aperture: ghosts where views "
               "lie more than a pixel apart)",
    "warped": "the nearest data view carried to the pupil point by its depth (the centre "
              "disparity forward-warped there) and read once, by cubic convolution",
}


#: How each ray's view is moved by its sub-pixel shear and aberration.
SHIFTS = {
    "cubic": "Keys's cubic convolution: sharp, so content in focus keeps the views' sharpness",
    "nearest": "the nearest pixel: converges to the pixel-integrated PSF (as vrr.reference), but "
               "jitters content in focus by up to half a pixel",
}


def diffraction_note(pupil_mm: float, pixel_pitch_rad: float, wavelength_nm: float = 555.0
                     ) -> str:
    """One line: diffraction is not in a geometric render, and whether it would show.

    The Airy disc (to its first dark ring) is ``2.44·λ/D`` rad across; against a pixel of
    ``pixel_pitch_rad`` it is negligible below about one pixel. Pupil in mm, wavelength in nm.
    """
    airy = 2.44 * wavelength_nm * 1e-9 / (pupil_mm * 1e-3)
    ratio = airy / pixel_pitch_rad
    verdict = ("below a pixel: it would hardly show" if ratio < 1.0 else
               f"{ratio:.1f} pixels: it would blur what is in focus, which this render shows "
               "sharper than the eye sees it")
    return (f"diffraction: not modelled (geometric optics, as vrr.reference); the Airy disc "
            f"2.44·λ/D at {wavelength_nm:g} nm through {pupil_mm:g} mm is "
            f"{airy * 1e3:.3g} mrad, the pixel {pixel_pitch_rad * 1e3:.3g} mrad: {verdict}")


def pupil_average(view_from: Callable | None, rays: Rays, *, shape, focal_px: float,
                  focus_distance_m: float, accommodation_d: float,
                  view_at: Callable | None = None, shift: str = "cubic",
                  progress: Callable | None = None) -> np.ndarray:
    """The eye's image from views: the weighted average over ``rays`` of each ray's view, sheared
    and translated (module notes).

    Parameters
    ----------
    view_from : callable
        ``view_from(x_mm, y_mm) -> (H, W, C)`` float32: the view from camera-plane point (x, y)
        mm (x right, y up), zero disparity at ``focus_distance_m``. A light field's interpolated
        views, or exact views of a layered scene (a reference).
    rays : vrr.optics.pupil.Rays
        The eye's rays (pupil points mm, slopes mrad, chromatic defocus D, weights).
    shape : (H, W, C)
    focal_px : float
        Focal length in pixels (1/pixel pitch).
    focus_distance_m : float
        The views' zero-disparity depth F, m (inf allowed).
    accommodation_d : float
        The eye's accommodation A, D.
    view_at : callable, optional
        Instead of ``view_from``: ``view_at(x_mm, y_mm, dcol, drow) -> (H, W, C)``, the view from
        (x, y) read at every pixel + (dcol, drow) px (fractional): a view that can be evaluated
        anywhere (exact views of layers) is then sampled once, with no rounding — the ground
        truth of the definition.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
    """
    h, w, channels = shape
    if shift not in SHIFTS:
        raise VrrInputError(f"`shift` must be one of {', '.join(map(repr, SHIFTS))}; got "
                            f"{shift!r}")
    k = 1e-3 * focal_px  # px per mrad
    f_d = 0.0 if math.isinf(focus_distance_m) else 1.0 / focus_distance_m
    acc = np.zeros((h, w, channels), np.float64)
    total = np.zeros(channels, np.float64)
    n = rays.ux.size
    if (view_from is None) == (view_at is None):
        raise VrrInputError("give one of `view_from` and `view_at`")
    for s in range(n):
        x, y = -rays.ux[s], rays.uy[s]
        view = None if view_from is None else np.asarray(view_from(x, y), dtype=np.float32)
        groups: dict[float, list[int]] = {}
        for ch in range(channels):
            groups.setdefault(float(rays.defocus_d[s, ch]), []).append(ch)
        for chroma, chans in groups.items():
            g = accommodation_d + chroma - f_d
            o_c = k * (rays.gx[s] + g * rays.ux[s])
            o_r = k * (rays.gy[s] + g * rays.uy[s])
            if view is None:
                shifted = np.asarray(view_at(x, y, o_c, o_r), np.float32)[:, :, chans]
            elif shift == "nearest":
                shifted = _read(view[:, :, chans], int(math.floor(o_r + 0.5)),
                                int(math.floor(o_c + 0.5)))
            else:
                from vrr.lightfield.warp import cubic_shift  # compiled loops (numba)

                shifted = cubic_shift(view[:, :, chans], o_c, o_r)
            acc[:, :, chans] += shifted * rays.weight[s, chans]
        total += rays.weight[s]
        if progress is not None:
            progress(s + 1, n)
    return (acc / total).astype(np.float32)


def _read(image, o_r: int, o_c: int) -> np.ndarray:
    """out(p) = image(p + o), whole pixels, edge pixels replicated."""
    h, w = image.shape[:2]
    rows = np.clip(np.arange(h) + o_r, 0, h - 1)
    cols = np.clip(np.arange(w) + o_c, 0, w - 1)
    return image[rows[:, None], cols[None, :]]


def warped_view_at(field: LightField, disparity_px) -> Callable:
    """``view_at(x_mm, y_mm, dcol, drow)`` for :func:`pupil_average`: the view from (x, y) mm
    read at pixel + (dcol, drow), made from the nearest data view k: the point seen there from
    (x, y), of disparity d (the centre view's ``disparity_px`` forward-warped to (x, y),
    :func:`vrr.lightfield.depth.forward_warp_disparity`), lies in view k at
    (column + dcol + o_x·d, row + drow − o_y·d), o = (x, y)/b − k in view steps; that view is
    read there once by Keys's cubic convolution (no second resampling). Where view k's own
    surface there is nearer (by :data:`vrr.lightfield.views.OCCLUSION_TOLERANCE_PX`: it sees an
    occluder, not the point) the second-nearest view, on the point's side, is read instead
    when it sees the point. One compiled pass per call (:func:`vrr.lightfield.warp.
    warped_read`)."""
    from vrr.lightfield.depth import forward_warp_disparity
    from vrr.lightfield.views import OCCLUSION_TOLERANCE_PX

    r0, c0 = field.centre_index
    b = field.baseline_mm
    disparity = np.asarray(disparity_px, np.float32)
    warps: dict = {}  # disparity seen from each data view (fixed) and from the last pupil point

    def warp(sx, sy):
        key = (float(sx), float(sy))
        if key not in warps:
            warps[key] = forward_warp_disparity(disparity, steps_x=sx, steps_y=sy)
        return warps[key]

    def grid(sx, sy):
        # the data views nearest (sx, sy), nearest first, inside the grid
        kx0, ky0 = math.floor(sx), math.floor(sy)
        near = [(kx, ky) for kx in (kx0, kx0 + 1) for ky in (ky0, ky0 + 1)
                if -c0 <= kx <= field.cols - 1 - c0 and -r0 <= ky <= field.rows - 1 - r0]
        near.sort(key=lambda k: (k[0] - sx) ** 2 + (k[1] - sy) ** 2)
        if not near:  # outside the grid (the pupil check prevents it): the clamped view
            near = [(min(max(round(sx), -c0), field.cols - 1 - c0),
                     min(max(round(sy), -r0), field.rows - 1 - r0))]
        return near[:2]

    last: list = []

    def view_at(x, y, dcol, drow):
        from vrr.lightfield.warp import warped_read  # compiled loops (numba)

        sx, sy = x / b, y / b
        if last and last[0] != (sx, sy):  # forget the previous pupil point's warp
            warps.pop((float(last[0][0]), float(last[0][1])), None)
        last[:] = [(sx, sy)]
        near = [(field.views[r0 - ky, c0 + kx], warp(kx, ky), sx - kx, sy - ky)
                for kx, ky in grid(sx, sy)]
        return warped_read(warp(sx, sy), dcol, drow, *near, tolerance_px=OCCLUSION_TOLERANCE_PX)

    return view_at


def _view_source(field: LightField, views: str, depth_m):
    """``view_from(x, y)`` over the light field."""
    if views == "nearest":
        r0, c0 = field.centre_index
        b = field.baseline_mm

        def nearest(x, y):
            c = min(max(round(x / b) + c0, 0), field.cols - 1)
            r = min(max(r0 - round(y / b), 0), field.rows - 1)
            return field.views[r, c]

        return nearest
    from vrr.lightfield.views import LumigraphViewer, levoy_view  # new views (the survey's §5)

    if views == "lumigraph":  # one viewer: each data view's depth is warped once, not per ray
        viewer = LumigraphViewer(field, depth_m=depth_m)
        return lambda x, y: viewer.view(x_mm=x, y_mm=y)
    return lambda x, y: levoy_view(field, x_mm=x, y_mm=y)


def see_through(field: LightField, eye: Eye | EyeOptics | None = None, *, depth_m=None,
                n_pupil: int = 64, views: str = "warped", shift: str = "cubic", seed: int = 0,
                explain: Callable | None = None, progress: Callable | None = None,
                **eye_options) -> np.ndarray:
    """What ``eye`` sees looking through ``field``: geometric optics, occlusion-correct.

    Parameters
    ----------
    field : vrr.lightfield.field.LightField
        The light field; its centre view is the eye's position and framing.
    eye : vrr.optics.eye.Eye, vrr.optics.eye_optics.EyeOptics or None
        The measured eye (default aberration-free) with the options below, or an EyeOptics.
    pupil_mm, focus_m, accommodation_d, age_years, accommodation_max_d, monochromatic_nm, lca,
    keep_tilt, correct, sce
        As for ``vrr.simulate``: pupil diameter (mm, within the camera grid), fixation (m) or
        accommodation (D), amplitude, one wavelength (nm), chromatic aberration (default on),
        tilt, correction, Stiles–Crawford weights.
    depth_m : ndarray (H, W), optional
        Depth of the centre view, metres, for the lumigraph's interpolation; default the field's
        own, else estimated from the light field (``explain`` says so).
    n_pupil : int
        Rays (pupil points) per channel, ≥ 1; one interpolated view each.
    views : {'warped', 'lumigraph', 'levoy', 'nearest'}
        How the view from a pupil point is interpolated (:data:`VIEWS`). ``warped`` (default:
        the nearest view carried there by depth, read once) measured 0.3–1.5 dB above the
        lumigraph and 1.1–1.5× faster (``benchmarks/lightfield_eye.py``).
    shift : {'cubic', 'nearest'}
        How each ray's view is moved by its sub-pixel shear and aberration (:data:`SHIFTS`).
    seed : int
        The pupil sampler's replica (0: the plain sunflower spiral).
    explain, progress : callable, optional
        ``explain(line)``: the set-up; ``progress(done, total)`` after each pupil point.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light, framed as the centre view (patient's view: column 0 on the left).
    """
    if not isinstance(field, LightField):
        raise VrrInputError(f"`field` must be a vrr.LightField (vrr.load_lightfield); got "
                            f"{type(field).__name__}")
    callables(explain=explain, progress=progress)
    n = count(n_pupil, "n_pupil")
    seed = check_seed(seed)
    if shift not in SHIFTS:
        raise VrrInputError(f"`shift` must be one of {', '.join(map(repr, SHIFTS))}; got "
                            f"{shift!r}")
    if views not in VIEWS:
        raise VrrInputError(f"`views` must be one of {', '.join(map(repr, VIEWS))}; got "
                            f"{views!r}")
    optics = as_eye_optics(eye, eye_options, caller="see_through")
    channels = field.channels
    state, _ = optics.light(channels)
    radius = state.pupil_mm / 2.0
    reach_x = (field.cols - 1) / 2 * field.baseline_mm
    reach_y = (field.rows - 1) / 2 * field.baseline_mm
    if radius > min(reach_x, reach_y) * (1 + 1e-9):
        raise VrrInputError(f"`pupil_mm` {state.pupil_mm:g}: the light field's views span only "
                            f"±{reach_x:g} × ±{reach_y:g} mm around the centre view; give a pupil "
                            f"of at most {2 * min(reach_x, reach_y):g} mm (or a light field with "
                            "a wider camera grid)")
    depth, how = _depth(field, depth_m, views)
    rays = optics.rays(n, channels=channels, seed=seed)
    if views == "nearest":  # each pupil point moves to its data view (the parallax it has)
        b = field.baseline_mm
        rays = replace(rays, ux=np.floor(rays.ux / b + 0.5) * b, uy=np.floor(rays.uy / b + 0.5) * b)
    if explain is not None:
        optics.explain(explain, channels=channels)
        explain(f"light field: {field.cols}×{field.rows} views {field.baseline_mm:g} mm apart, "
                f"{field.width}×{field.height} px, pixel {field.pixel_pitch_rad * 1e3:.4g} mrad, "
                f"zero disparity at {field.focus_distance_m:g} m")
        explain(f"views: one per pupil point, {VIEWS[views]}" + (f"; depth {how}" if how else ""))
        explain(f"rays: {n} sunflower pupil points per channel, seed {seed}; each view sheared "
                f"to zero parallax at 1/A = {_metres(state.accommodation_d)} and moved by ∇W(p) "
                f"({SHIFTS[shift]})")
        explain(diffraction_note(state.pupil_mm, field.pixel_pitch_rad,
                                 optics.eye.wavelength_nm))
    common = dict(shape=(field.height, field.width, channels), focal_px=field.focal_px,
                  focus_distance_m=field.focus_distance_m,
                  accommodation_d=state.accommodation_d, progress=progress)
    if views == "warped":
        at = warped_view_at(field, field.disparity_px(depth))
        return np.maximum(pupil_average(None, rays, view_at=at, **common), 0.0)
    return pupil_average(_view_source(field, views, depth), rays, shift=shift, **common)


def _metres(vergence_d: float) -> str:
    return "inf" if vergence_d <= 0 else f"{1.0 / vergence_d:.4g} m"


def _depth(field: LightField, depth_m, views: str):
    if views not in ("lumigraph", "warped"):
        return None, ""
    if depth_m is not None:
        return check_depth_map(depth_m, (field.height, field.width), "`depth_m`"), "given"
    if field.depth_m is not None:
        return field.depth_m, "the light field's own"
    from vrr.lightfield.depth import estimate_depth  # A's plane sweep

    return estimate_depth(field), "estimated from the light field (no depth map given)"


__all__ = ["see_through", "pupil_average", "warped_view_at", "diffraction_note", "VIEWS",
           "SHIFTS"]
