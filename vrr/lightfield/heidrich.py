"""Heidrich et al.'s image-based lens model: a real lens looking at a light field (issue 12 §2).

A lens prescription (:mod:`vrr.optics.lens`) is placed with its paraxial entrance pupil on the
light field's camera plane, centred on the centre view (lens axes = light-field axes: x right,
y up, the scene towards −z). The film sits where the object plane at ``focus_m`` is imaged; its
pixels have the pitch that makes the paraxial image the centre view's framing (upright: the film
image is turned 180°, as a camera's is). Each film point's light is the integral, over the rear
element's clear aperture, of the radiance of the object-space rays the lens makes of the rays
from that point, with the radiometric weight cos θ·cos θ′/d² = Δz²/d⁴ (normalised so that the
film centre of a uniform white light field reads 1; natural and optical vignetting fall off
from there).

Two ways to get those object-space rays:

- **exact** (:func:`exact_image`): every ray of every pixel traced through every surface
  (:func:`vrr.optics.raytrace.trace_lens`);
- **Heidrich** (:func:`heidrich_image`): the film is covered by square cells; at each cell corner
  the rays are traced once and a *virtual centre of projection* V is fitted (the point nearest
  all of them in the least-squares sense: for a sharp lens, the film point's conjugate); inside
  a cell V and the rays' camera-plane crossings and weights are interpolated bilinearly from
  the corners, and each ray is the line from V through its crossing — the light field resampled
  through the cell's virtual camera. A cell whose rays (at its centre) deviate from that model by
  more than ``max_error_mrad`` is split in four, down to ``min_cell_px``.

Both read the light field the same way (:func:`radiance`: quadrilinear in the camera-plane
position and the pixel, Levoy and Hanrahan's interpolation), so their difference is the lens
model's error alone. With an ideal thin lens every V lies on the focal plane and the model is
exact: it is Isaksen's refocusing with the same aperture.

References
----------
- Heidrich, W., Slusallek, P., Seidel, H.-P. (1997). An image-based model for realistic lens
  systems in interactive computer graphics. Graphics Interface '97, 68–75.
- Kolb, C., Mitchell, D., Hanrahan, P. (1995). A realistic camera model for computer graphics.
  SIGGRAPH '95 (radiometry of the film).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vrr.checks import callables, count
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.lightfield.field import LightField
from vrr.optics.lens import Lens
from vrr.optics.pupil import pupil_samples
from vrr.optics.raytrace import RayBundle, trace_lens

#: How much wider than the paraxial exit pupil the film's rays are aimed: off axis the real pupil
#: moves and changes shape (pupil aberration, vignetting); what misses it is traced and lost.
PUPIL_MARGIN = 1.25


@dataclass(frozen=True, eq=False)
class LensCamera:
    """A lens placed on a light field's camera plane, focused at ``focus_m`` (module notes).

    Attributes
    ----------
    lens : Lens
    field : LightField
    focus_m : float
        Focused object distance from the camera plane (entrance pupil), m.
    pupil_z_mm : float
        The entrance pupil's z in lens coordinates (the camera plane), mm.
    film_z_mm : float
        The film's z in lens coordinates, mm.
    film_pitch_mm : float
        Film pixel pitch, mm (the paraxial image of a centre-view pixel at the focus).
    """

    lens: Lens
    field: LightField
    focus_m: float
    pupil_z_mm: float
    film_z_mm: float
    film_pitch_mm: float

    @classmethod
    def place(cls, lens: Lens, field: LightField, *, focus_m: float) -> LensCamera:
        """Put ``lens`` on ``field``'s camera plane, focused at ``focus_m`` m (finite)."""
        if not isinstance(lens, Lens):
            raise VrrInputError(f"`lens` must be a vrr.Lens (vrr.read_lens); got "
                                f"{type(lens).__name__}")
        if not isinstance(field, LightField):
            raise VrrInputError(f"`field` must be a vrr.LightField; got {type(field).__name__}")
        focus = check_number(focus_m, "focus_m", "metres", allow_inf=True)
        if focus > 1e4:
            raise VrrInputError(f"`focus_m` {focus:g}: a focus at infinity (or beyond 10 km) "
                                "has no centre of projection to fit; give a finite distance")
        z_ep, d_ep = lens.entrance_pupil()
        s = focus * 1000.0 - z_ep  # object distance in front of the first vertex, mm
        if s <= 0:
            raise VrrInputError(f"`focus_m` {focus:g}: the focus lies inside the lens")
        v = lens.film_distance_mm(s)
        film_z = lens.length_mm + v
        # Paraxial magnification: a ray from height 1 at the object plane, parallel to the axis.
        (a, b), (c, d) = lens.system_matrix()
        y, nu = a * 1.0, c * 1.0
        m = y + v * nu  # image space is air: u = nu
        pitch = abs(m) * focus * 1000.0 * field.pixel_pitch_rad
        reach = min((field.cols - 1) / 2, (field.rows - 1) / 2) * field.baseline_mm
        if d_ep / 2 > reach * (1 + 1e-9):
            # the advice rounded down, so that following it works
            stop = math.floor(_stop_for(lens, 2 * reach) * 100) / 100
            raise VrrInputError(f"lens {lens.name or lens.path}: its entrance pupil is "
                                f"{d_ep:.3f} mm across, the light field's views span only "
                                f"±{reach:g} mm; stop it down to at most {stop:.2f} mm "
                                "(--stop-mm) or use a light field with a wider camera grid")
        return cls(lens, field, focus, float(z_ep), float(film_z), float(pitch))

    def film_points(self, cols, rows) -> np.ndarray:
        """Film points (n, 3), lens coordinates, of output pixel positions (columns, rows):
        the image turned 180° so that the output is upright and framed as the centre view."""
        f = self.field
        cx, cy = (f.width - 1) / 2.0, (f.height - 1) / 2.0
        x = -(np.asarray(cols, dtype=np.float64) - cx) * self.film_pitch_mm
        y = (np.asarray(rows, dtype=np.float64) - cy) * self.film_pitch_mm
        return np.stack([x, y, np.full_like(x, self.film_z_mm)], axis=-1)

    def rear_samples(self, n: int) -> np.ndarray:
        """n points (n, 3) that the film's rays aim at: a sunflower spiral (equal areas) over
        the paraxial exit pupil widened by :data:`PUPIL_MARGIN` (rays the stop or another
        aperture blocks carry no light), or over the last surface's clear aperture if that is
        smaller."""
        u, v, _ = pupil_samples(n)
        z, d = self.lens.exit_pupil()
        rear = self.lens.surfaces[-1].aperture_mm
        if d * PUPIL_MARGIN >= rear or z >= self.film_z_mm:
            z, r = self.lens.length_mm, rear / 2.0
        else:
            r = d * PUPIL_MARGIN / 2.0
        return np.stack([u * r, v * r, np.full_like(u, z)], axis=-1)

    def object_rays(self, film: np.ndarray, rear: np.ndarray):
        """Trace the rays from each film point (m, 3) through each rear sample (n, 3) exactly.

        Returns ``origins, directions`` (m, n, 3) in object space (towards the scene) and the
        radiometric ``weight`` (m, n): Δz²/d⁴ for rays that pass, 0 for vignetted ones.
        """
        m, n = film.shape[0], rear.shape[0]
        o = np.repeat(film, n, axis=0)
        d = np.tile(rear, (m, 1)) - o
        out = trace_lens(self.lens, RayBundle.make(o, d), backwards=True)
        weight = np.where(out.alive.reshape(m, n), self.film_weights(film, rear), 0.0)
        return out.origins.reshape(m, n, 3), out.directions.reshape(m, n, 3), weight

    @staticmethod
    def film_weights(film: np.ndarray, rear: np.ndarray) -> np.ndarray:
        """The radiometric weight cos θ·cos θ′/d² = Δz²/d⁴ of each film point (m, 3) and aim
        point (n, 3), mm⁻²: (m, n)."""
        d = rear[None, :, :] - film[:, None, :]
        dist2 = np.sum(d * d, axis=-1)
        return d[..., 2] ** 2 / dist2 ** 2

    def crossings(self, origins, directions):
        """Where object-space rays cross the camera plane: (x, y) mm in light-field axes."""
        t = (self.pupil_z_mm - origins[..., 2]) / directions[..., 2]
        return origins[..., 0] + t * directions[..., 0], origins[..., 1] + t * directions[..., 1]

    def pixels(self, x_mm, y_mm, directions):
        """The light-field pixel (columns, rows) that a ray from camera-plane point (x, y) mm in
        ``directions`` (towards the scene, −z) samples in the view from there: the view's
        sensor shift puts it at (c_x + f_px·(t_x + x/F), c_y − f_px·(t_y + y/F)), t the
        direction's slopes per unit depth."""
        f = self.field
        fd = 0.0 if math.isinf(f.focus_distance_m) else 1.0 / f.focus_distance_m
        tx = directions[..., 0] / -directions[..., 2]
        ty = directions[..., 1] / -directions[..., 2]
        cx, cy = (f.width - 1) / 2.0, (f.height - 1) / 2.0
        return (cx + f.focal_px * (tx + x_mm * 1e-3 * fd),
                cy - f.focal_px * (ty + y_mm * 1e-3 * fd))

    def describe(self) -> str:
        return (f"{self.lens.describe()}; entrance pupil on the camera plane, focused at "
                f"{self.focus_m:g} m, film {self.film_z_mm - self.lens.length_mm:.3f} mm behind "
                f"the last vertex, {self.film_pitch_mm * 1e3:.3g} µm pixels")


def _stop_for(lens: Lens, pupil_mm: float) -> float:
    """The stop diameter (mm) whose entrance pupil is ``pupil_mm`` across."""
    _, d = lens.entrance_pupil()
    return lens.surfaces[lens.stop_index].aperture_mm * pupil_mm / d


def radiance(field: LightField, x_mm, y_mm, cols, rows) -> np.ndarray:
    """Light-field radiance of rays: quadrilinear in the camera-plane point (x, y) mm and the
    pixel (columns, rows) (Levoy and Hanrahan's interpolation), edge pixels and edge views
    replicated outside. Shape of the inputs + (C,), float32."""
    r0, c0 = field.centre_index
    b = field.baseline_mm
    s = np.clip(np.asarray(x_mm) / b + c0, 0, field.cols - 1)
    t = np.clip(r0 - np.asarray(y_mm) / b, 0, field.rows - 1)
    s0 = np.minimum(np.floor(s).astype(np.intp), max(field.cols - 2, 0))
    t0 = np.minimum(np.floor(t).astype(np.intp), max(field.rows - 2, 0))
    fs, ft = s - s0, t - t0
    h, w = field.height, field.width
    u = np.clip(np.asarray(cols, dtype=np.float64), 0, w - 1)
    v = np.clip(np.asarray(rows, dtype=np.float64), 0, h - 1)
    u0 = np.minimum(np.floor(u).astype(np.intp), max(w - 2, 0))
    v0 = np.minimum(np.floor(v).astype(np.intp), max(h - 2, 0))
    fu, fv = u - u0, v - v0
    views = field.views
    out = np.zeros(np.shape(u) + (field.channels,), np.float64)
    for dt, wt in ((0, 1 - ft), (1, ft)):
        tt = np.minimum(t0 + dt, field.rows - 1)
        for ds, ws in ((0, 1 - fs), (1, fs)):
            ss = np.minimum(s0 + ds, field.cols - 1)
            for dv, wv in ((0, 1 - fv), (1, fv)):
                vv = np.minimum(v0 + dv, h - 1)
                for du, wu in ((0, 1 - fu), (1, fu)):
                    uu = np.minimum(u0 + du, w - 1)
                    out += (wt * ws * wv * wu)[..., None] * views[tt, ss, vv, uu]
    return out.astype(np.float32)


def _normaliser(camera: LensCamera, rear: np.ndarray) -> float:
    f = camera.field
    centre = camera.film_points([(f.width - 1) / 2.0], [(f.height - 1) / 2.0])
    _, _, w = camera.object_rays(centre, rear)
    total = float(w.sum())
    if total <= 0:
        raise VrrInputError(f"lens {camera.lens.name}: no ray from the film centre passes the "
                            "lens (check the prescription's apertures)")
    return total


def _stopped(lens: Lens, stop_mm) -> Lens:
    if stop_mm is None:
        return lens
    if not isinstance(lens, Lens):
        raise VrrInputError(f"`lens` must be a vrr.Lens (vrr.read_lens); got "
                            f"{type(lens).__name__}")
    return lens.with_stop(check_number(stop_mm, "stop_mm", "mm"))


def exact_lens_image(field: LightField, lens: Lens, **options) -> np.ndarray:
    """:func:`exact_image` under the facade's name (``vrr.exact_lens_image``)."""
    return exact_image(field, lens, **options)


def exact_image(field: LightField, lens: Lens, *, focus_m: float, stop_mm=None,
                n_rays: int = 64, rows_per_batch: int = 8,
                progress: Callable | None = None) -> np.ndarray:
    """The light field seen through ``lens`` focused at ``focus_m`` m, every ray traced exactly.

    ``stop_mm``: the stop's diameter (mm), default the prescription's. ``n_rays`` rays per
    pixel over the rear element (vignetted ones carry no light). Returns (H, W, C) float32,
    linear; the film centre of a uniform white field reads 1.
    """
    callables(progress=progress)
    camera = LensCamera.place(_stopped(lens, stop_mm), field, focus_m=focus_m)
    rear = camera.rear_samples(count(n_rays, "n_rays"))
    norm = _normaliser(camera, rear)
    h, w = field.height, field.width
    out = np.zeros((h, w, field.channels), np.float32)
    cols = np.arange(w, dtype=np.float64)
    for r0 in range(0, h, rows_per_batch):
        rows = np.arange(r0, min(r0 + rows_per_batch, h), dtype=np.float64)
        cc, rr = np.meshgrid(cols, rows)
        film = camera.film_points(cc.ravel(), rr.ravel())
        o, d, wt = camera.object_rays(film, rear)
        x, y = camera.crossings(o, d)
        u, v = camera.pixels(x, y, d)
        lum = radiance(field, x, y, u, v)
        img = np.einsum("mn,mnc->mc", wt, lum) / norm
        out[r0:r0 + rows.size] = img.reshape(rows.size, w, -1)
        if progress is not None:
            progress(min(r0 + rows_per_batch, h), h)
    return out


def fit_centre(origins, directions, weights):
    """The virtual centre of projection of each film point: the point nearest its rays.

    ``origins``, ``directions`` (m, n, 3), ``weights`` (m, n) (0: vignetted). Minimises
    Σ w·|(I − d dᵀ)(V − o)|² in closed form. Returns V (m, 3), mm.
    """
    d = directions
    w = weights / np.maximum(weights.max(axis=1, keepdims=True), 1e-300)
    proj = np.eye(3) - d[..., :, None] * d[..., None, :]  # (m, n, 3, 3)
    wp = w[..., None, None] * proj
    a = wp.sum(axis=1)
    b = np.einsum("mnij,mnj->mi", wp, origins)
    # Nearly parallel rays leave the depth poorly determined (a_zz ~ (aperture/distance)²):
    # regularise far below that, relative to the matrix itself, only so that no ray is singular.
    a = a + 1e-18 * np.trace(a, axis1=1, axis2=2)[:, None, None] * np.eye(3)
    return np.linalg.solve(a, b[..., None])[..., 0]


def model_error_mrad(camera: LensCamera, centre, x_mm, y_mm, directions, weights) -> np.ndarray:
    """Angle (mrad) between each real ray and the model's ray from ``centre`` V through its
    camera-plane crossing (x, y); the largest per film point over rays that pass. (m,)"""
    p = np.stack([x_mm, y_mm, np.full_like(x_mm, camera.pupil_z_mm)], axis=-1)
    model = p - centre[:, None, :]
    model /= np.linalg.norm(model, axis=-1, keepdims=True)
    cos = np.abs(np.sum(model * directions, axis=-1))
    angle = np.arccos(np.clip(cos, -1.0, 1.0)) * 1e3
    return np.where(weights > 0, angle, 0.0).max(axis=1)


@dataclass
class Cells:
    """The film's cells after subdivision.

    Attributes
    ----------
    cells : list of (row, col, size)
        Each cell's first pixel and side, pixels.
    centres, x_mm, y_mm, weights : ndarray
        At every traced film point (a cell corner or centre): the virtual centre of projection
        (K, 3) mm, the rays' camera-plane crossings (K, n) mm and radiometric weights (K, n).
    index : dict
        Film point (row, col) in pixels (corners at half-pixel positions) → its row in those.
    interpolation_error_mrad : float
        The largest deviation, over the cells kept, between the rays of the cell's model at
        its centre (interpolated from its corners) and those of the centre's own fit.
    fit_error_mrad : float
        The largest angle between a real ray and its model ray at a traced point: how far the
        lens's rays from one film point are from meeting in one point (aberrations); no
        subdivision reduces it.
    """

    cells: list
    centres: np.ndarray
    x_mm: np.ndarray
    y_mm: np.ndarray
    weights: np.ndarray
    index: dict
    interpolation_error_mrad: float
    fit_error_mrad: float


def _trace_points(camera, rear, keys, cache):
    """Trace and fit the film points ``keys`` ((row, col) pixel positions) not yet cached."""
    todo = [k for k in keys if k not in cache]
    if todo:
        rr = np.array([k[0] for k in todo])
        cc = np.array([k[1] for k in todo])
        film = camera.film_points(cc, rr)
        o, d, w = camera.object_rays(film, rear)
        x, y = camera.crossings(o, d)
        v = fit_centre(o, d, w)
        err = model_error_mrad(camera, v, x, y, d, w)
        for i, k in enumerate(todo):
            cache[k] = (v[i], x[i], y[i], w[i], float(err[i]))


def _corners(r, c, s, h, w):
    r1, c1 = min(r + s, h) - 1, min(c + s, w) - 1
    return ((r - 0.5, c - 0.5), (r - 0.5, c1 + 0.5), (r1 + 0.5, c - 0.5), (r1 + 0.5, c1 + 0.5),
            ((r + r1) / 2, (c + c1) / 2))


def _model_rays(camera, centre, x, y):
    """Unit directions (…, n, 3) from the centre of projection through the crossings, towards
    the scene."""
    p = np.stack([x, y, np.full_like(x, camera.pupil_z_mm)], axis=-1)
    d = p - centre[..., None, :]
    d *= np.where(d[..., 2:3] > 0, -1.0, 1.0)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def film_cells(camera: LensCamera, rear: np.ndarray, *, cell_px: int = 16,
               max_error_mrad: float = 0.5, min_cell_px: int = 2) -> Cells:
    """Cover the film with cells; split those whose interpolated model errs by more than
    ``max_error_mrad`` (mrad) at their centre, down to ``min_cell_px`` (pixels)."""
    f = camera.field
    h, w = f.height, f.width
    cache: dict = {}
    todo = [(r, c, cell_px) for r in range(0, h, cell_px) for c in range(0, w, cell_px)]
    done = []
    worst = 0.0
    while todo:
        _trace_points(camera, rear, sorted({k for t in todo for k in _corners(*t, h, w)}), cache)
        nxt = []
        for r, c, s in todo:
            keys = _corners(r, c, s, h, w)
            quad, mid = [cache[k] for k in keys[:4]], cache[keys[4]]
            v = 0.25 * sum(q[0] for q in quad)
            x = 0.25 * sum(q[1] for q in quad)
            y = 0.25 * sum(q[2] for q in quad)
            model = _model_rays(camera, v, x, y)
            own = _model_rays(camera, mid[0], mid[1], mid[2])
            ok = (mid[3] > 0) & (0.25 * sum(q[3] for q in quad) > 0)
            cos = np.clip(np.sum(model * own, axis=-1)[ok], -1.0, 1.0)
            err = float(np.arccos(cos).max() * 1e3) if cos.size else 0.0
            if err > max_error_mrad and s > min_cell_px:
                half = (s + 1) // 2
                nxt += [(r + dr, c + dc, half) for dr in (0, half) for dc in (0, half)
                        if r + dr < min(r + s, h) and c + dc < min(c + s, w)]
            else:
                done.append((r, c, s))
                worst = max(worst, err)
        todo = nxt
    keys = sorted(cache)
    index = {k: i for i, k in enumerate(keys)}
    stack = [np.stack([cache[k][j] for k in keys]) for j in range(4)]
    return Cells(done, stack[0], stack[1], stack[2], stack[3], index, worst,
                 max(cache[k][4] for k in keys))


def heidrich_image(field: LightField, lens: Lens, *, focus_m: float, stop_mm=None,
                   n_rays: int = 64, cell_px: int = 16, max_error_mrad: float = 0.5,
                   min_cell_px: int = 2, rows_per_batch: int = 8,
                   explain: Callable | None = None, progress: Callable | None = None
                   ) -> np.ndarray:
    """The light field through ``lens`` by Heidrich et al.'s model (module notes).

    Parameters
    ----------
    field : LightField
    lens : vrr.optics.lens.Lens
    focus_m : float
        Focused distance from the camera plane, m (finite).
    stop_mm : float, optional
        The aperture stop's diameter, mm (default the prescription's).
    n_rays : int
        Rays per film point over the exit pupil.
    cell_px, min_cell_px : int
        Initial and smallest cell side, pixels.
    max_error_mrad : float
        A cell is split while its interpolated model deviates from the exact fit at its centre
        by more, mrad.

    Returns
    -------
    ndarray, float32, (H, W, C)
        Linear light; the film centre of a uniform white field reads 1.
    """
    callables(explain=explain, progress=progress)
    camera = LensCamera.place(_stopped(lens, stop_mm), field, focus_m=focus_m)
    rear = camera.rear_samples(count(n_rays, "n_rays"))
    cell_px = count(cell_px, "cell_px")
    min_cell_px = count(min_cell_px, "min_cell_px")
    threshold = check_number(max_error_mrad, "max_error_mrad", "mrad")
    norm = _normaliser(camera, rear)
    cells = film_cells(camera, rear, cell_px=cell_px, max_error_mrad=threshold,
                       min_cell_px=min_cell_px)
    if explain is not None:
        explain(camera.describe())
        sizes = sorted({s for _, _, s in cells.cells})
        explain(f"Heidrich cells: {len(cells.cells)} (sides {', '.join(map(str, sizes))} px), "
                f"{len(cells.index)} film points traced × {rear.shape[0]} rays; interpolation "
                f"error ≤ {cells.interpolation_error_mrad:.3g} mrad (threshold {threshold:g}), "
                f"the rays' own spread about their centre of projection ≤ "
                f"{cells.fit_error_mrad:.3g} mrad")
    h, w = field.height, field.width
    corner = np.zeros((h, w, 4), np.intp)
    weight = np.zeros((h, w, 4), np.float64)
    for r, c, s in cells.cells:
        keys = _corners(r, c, s, h, w)
        r1, c1 = min(r + s, h) - 1, min(c + s, w) - 1
        fr = ((np.arange(r, r1 + 1) - (r - 0.5)) / (r1 - r + 1))[:, None]
        fc = ((np.arange(c, c1 + 1) - (c - 0.5)) / (c1 - c + 1))[None, :]
        corner[r:r1 + 1, c:c1 + 1] = [cells.index[k] for k in keys[:4]]
        weight[r:r1 + 1, c:c1 + 1] = np.stack([(1 - fr) * (1 - fc), (1 - fr) * fc,
                                               fr * (1 - fc), fr * fc], axis=-1)
    out = np.zeros((h, w, field.channels), np.float32)
    for r0 in range(0, h, rows_per_batch):
        r1 = min(r0 + rows_per_batch, h)
        idx, wts = corner[r0:r1].reshape(-1, 4), weight[r0:r1].reshape(-1, 4)

        def lerp(a, idx=idx, wts=wts):
            return np.einsum("mk,mk...->m...", wts, a[idx])

        # the film-side geometry is exact and cheap: only the lens's transmission (which rays
        # pass its apertures) is interpolated, the cos·cos/d² weight computed per pixel
        rr, cc = np.meshgrid(np.arange(r0, r1, dtype=np.float64),
                             np.arange(w, dtype=np.float64), indexing="ij")
        film = camera.film_points(cc.ravel(), rr.ravel())
        v, x, y = lerp(cells.centres), lerp(cells.x_mm), lerp(cells.y_mm)
        wt = lerp((cells.weights > 0).astype(np.float64)) * camera.film_weights(film, rear)
        d = _model_rays(camera, v, x, y)
        u, vv = camera.pixels(x, y, d)
        lum = radiance(field, x, y, u, vv)
        out[r0:r1] = (np.einsum("mn,mnc->mc", wt, lum) / norm).reshape(r1 - r0, w, -1)
        if progress is not None:
            progress(r1, h)
    return out


__all__ = ["LensCamera", "radiance", "exact_image", "exact_lens_image", "heidrich_image",
           "fit_centre", "model_error_mrad", "film_cells", "Cells", "PUPIL_MARGIN"]
