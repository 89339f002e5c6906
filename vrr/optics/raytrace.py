"""Exact sequential ray tracing through a lens: vector refraction at spherical surfaces.

Rays are traced surface by surface through a :class:`vrr.optics.lens.Lens` (coordinates of
docs/conventions.md, "Lens prescriptions": the axis z, light travelling +z from the scene to the
film, the first vertex at z = 0, lengths in mm). At each surface the ray is intersected with the
sphere (or plane) exactly, vignetted where it meets the surface outside its clear aperture (or
misses the sphere), and refracted by the vector form of Snell's law,

    t = η·d + (η·cos θᵢ − √(1 − η²·(1 − cos² θᵢ)))·n,     η = n₁/n₂,  cos θᵢ = −n·d

(n the unit normal facing the incoming ray; a negative root is total internal reflection, and
the ray is lost). Rays can be traced forwards (scene → film) or backwards (film → scene, as a
renderer does: :func:`trace_lens` with ``backwards=True``); both are the same paths.

This is the exact reference of the image-based lens model (:mod:`vrr.lightfield.heidrich`) and of
its tests: paraxial limits (:meth:`vrr.optics.lens.Lens.focal_length_mm`), Snell's law at a plane,
the lensmaker formula.

Speed: vectorised over rays with NumPy, about 0.1 µs per ray and surface on one core
(``benchmarks/lightfield_lens.py``).

References
----------
- Spencer, G. H., Murty, M. V. R. K. (1962). General ray-tracing procedure. JOSA 52, 672–678.
- Kolb, C., Mitchell, D., Hanrahan, P. (1995). A realistic camera model for computer graphics.
  SIGGRAPH '95, 317–324.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrr.optics.lens import Lens


@dataclass(frozen=True, eq=False)
class RayBundle:
    """Rays: origins (n, 3) mm, unit directions (n, 3), and which still carry light (n,)."""

    origins: np.ndarray
    directions: np.ndarray
    alive: np.ndarray

    @classmethod
    def make(cls, origins, directions) -> RayBundle:
        o = np.atleast_2d(np.asarray(origins, dtype=np.float64))
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        o, d = np.broadcast_arrays(o, d)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return cls(np.array(o), np.array(d), np.ones(o.shape[0], dtype=bool))


def refract(directions, normals, eta):
    """Vector Snell's law: refracted unit directions and which rays refract (no TIR).

    ``directions`` (n, 3) unit incoming directions, ``normals`` (n, 3) unit normals on the
    incoming side (n·d < 0), ``eta`` = n₁/n₂ (scalar or (n,)).
    """
    d = np.asarray(directions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)[..., None] if np.ndim(eta) else float(eta)
    cos_i = -np.sum(n * d, axis=-1, keepdims=True)
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    ok = k[..., 0] >= 0.0
    t = eta * d + (eta * cos_i - np.sqrt(np.maximum(k, 0.0))) * n
    return t / np.linalg.norm(t, axis=-1, keepdims=True), ok


def intersect(origins, directions, *, vertex_z, radius_mm):
    """Where rays meet a surface with its vertex at ``vertex_z`` (mm) on the axis.

    Returns ``(t, points, normals, hit)``: the distance along each ray (mm), the points (n, 3),
    unit normals pointing towards −z (against light travelling +z), and which rays meet the
    surface's cap next to the vertex (a sphere missed is no hit).
    """
    o, d = origins, directions
    if np.isinf(radius_mm):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (vertex_z - o[:, 2]) / d[:, 2]
        hit = np.isfinite(t) & (t > 0)
        p = o + np.where(hit, t, 0.0)[:, None] * d
        normals = np.broadcast_to(np.array([0.0, 0.0, -1.0]), p.shape)
        return t, p, normals, hit
    r = float(radius_mm)
    centre = np.array([0.0, 0.0, vertex_z + r])
    oc = o - centre
    b = np.sum(oc * d, axis=1)
    c = np.sum(oc * oc, axis=1) - r * r
    disc = b * b - c
    hit = disc >= 0.0
    root = np.sqrt(np.maximum(disc, 0.0))
    # The cap at the vertex: for light going +z it is the near side of a sphere whose centre lies
    # beyond the vertex (r > 0) and the far side of one before it (r < 0); reversed for −z.
    near = (d[:, 2] > 0) == (r > 0)
    t = np.where(near, -b - root, -b + root)
    hit &= t > 1e-12
    p = o + np.where(hit, t, 0.0)[:, None] * d
    normals = (p - centre) / r  # unit; points towards −z at the vertex for either sign of r
    return t, p, normals, hit


def trace_lens(lens: Lens, rays: RayBundle, *, backwards=False,
               stop_scale: float = 1.0) -> RayBundle:
    """Trace rays through every surface of ``lens`` (exactly), forwards or backwards.

    Parameters
    ----------
    lens : vrr.optics.lens.Lens
    rays : RayBundle
        Forwards: rays in object space travelling +z (before the first vertex). Backwards: rays
        in image space travelling −z (from the film towards the last surface).
    backwards : bool
        Trace film → scene (surfaces in reverse order).
    stop_scale : float
        The stop's aperture times this (a stopped-down lens), > 0.

    Returns
    -------
    RayBundle
        The rays after the last surface traced (object space when ``backwards``), on it;
        ``alive`` False for those vignetted by an aperture, missing a surface or totally
        internally reflected.
    """
    z = lens.vertices_mm
    n_before = lens.indices_before
    order = range(len(lens.surfaces) - 1, -1, -1) if backwards else range(len(lens.surfaces))
    o, d = rays.origins.copy(), rays.directions.copy()
    alive = rays.alive.copy()
    for i in order:
        s = lens.surfaces[i]
        _, p, normals, hit = intersect(o, d, vertex_z=z[i], radius_mm=s.radius_mm)
        half = s.aperture_mm / 2.0 * (stop_scale if s.stop else 1.0)
        hit &= p[:, 0] ** 2 + p[:, 1] ** 2 <= half * half
        alive &= hit
        o = np.where(alive[:, None], p, o)
        n1, n2 = (s.index, n_before[i]) if backwards else (n_before[i], s.index)
        if s.ideal_focal_mm is not None:  # slopes change by ∓(x, y)/f (module notes)
            sign = np.sign(d[:, 2:3])
            with np.errstate(divide="ignore", invalid="ignore"):
                m = d[:, :2] / d[:, 2:3]
            m = m + (1.0 if backwards else -1.0) * p[:, :2] / s.ideal_focal_mm
            t = np.concatenate([m, np.ones((m.shape[0], 1))], axis=1) * sign
            t /= np.linalg.norm(t, axis=1, keepdims=True)
            alive &= np.isfinite(t).all(axis=1)
            d = np.where(alive[:, None], t, d)
        elif n1 != n2:
            facing = np.where(np.sum(normals * d, axis=1, keepdims=True) > 0, -normals, normals)
            t, ok = refract(d, facing, n1 / n2)
            alive &= ok
            d = np.where(alive[:, None], t, d)
    return RayBundle(o, d, alive)


def focal_point_mm(lens: Lens, *, height_mm: float) -> tuple[float, float]:
    """Trace a ray parallel to the axis at ``height_mm`` (mm): (z where it crosses the axis
    behind the lens, its effective focal length h/tan(u′)), mm. At small heights these are the
    paraxial back focus and EFL; at larger ones they show the lens's spherical aberration."""
    rays = RayBundle.make([[0.0, height_mm, -1.0]], [[0.0, 0.0, 1.0]])
    out = trace_lens(lens, rays)
    if not out.alive[0]:
        raise ValueError(f"a ray at {height_mm:g} mm is vignetted by lens {lens.name!r}")
    o, d = out.origins[0], out.directions[0]
    t = -o[1] / d[1]
    return float(o[2] + t * d[2]), float(height_mm / (-d[1] / d[2]))


__all__ = ["RayBundle", "refract", "intersect", "trace_lens", "focal_point_mm"]
