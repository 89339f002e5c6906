"""Benchmark: Heidrich et al.'s image-based lens model against vrr's exact sequential trace.

Run by hand (not part of the test suite)::

    python benchmarks/lightfield_lens.py [--size 96] [--rays 64]

Scene: a textured wall at 2 m behind a red bar at 0.8 m, as an exact layered light field
(vrr.lightfield.synthetic; 9 × 9 views spanning the lens's entrance pupil, zero disparity at
2 m, a 30° field). Lenses: the bundled double-Gauss 50 mm (stopped to an 8 mm stop, f/4.3,
so that its pupil fits the camera grid), the Muller fish-eye (f/4, wide open) and an ideal thin
lens of 50 mm (4 mm aperture), each focused at 2 m. For each: the exact image (every ray of
every pixel traced through every surface) and Heidrich's model at several cell-error
thresholds — PSNR against the exact image, cells, traced film points, time (same machine, same
run). Both read the light field identically (quadrilinear), so the difference is the lens
model's. The ideal thin lens is also compared with vrr.lightfield.refocus (Isaksen's refocusing
with the same aperture).
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

from vrr.lightfield.heidrich import LensCamera, exact_image, film_cells, heidrich_image
from vrr.lightfield.refocus import refocus
from vrr.lightfield.synthetic import lightfield_from_layers
from vrr.optics.lens import read_lens, thin_lens
from vrr.scenes.layers import bar, layered_scene, plane, texture


def psnr(a, b):
    rms = float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))
    return 20 * math.log10(1.0 / rms) if rms else math.inf


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--rays", type=int, default=64)
    args = ap.parse_args()
    n = args.size
    print(f"machine: {platform.processor() or platform.machine()}, shared; {n}², "
          f"{args.rays} rays per film point")
    scene = layered_scene([bar((n, n), depth_m=0.8, columns=(int(0.4 * n), int(0.55 * n)),
                               colour=(0.9, 0.2, 0.1)),
                           plane(texture("camera", shape=(n, n)), depth_m=2.0)],
                          fov_deg=30.0)
    cases = [("double-gauss-50mm", read_lens("double-gauss-50mm"), 8.0),
             ("fisheye-10mm", read_lens("fisheye-10mm"), None),
             ("ideal thin lens 50 mm", thin_lens(50.0, aperture_mm=4.0), None)]
    for name, lens, stop in cases:
        stopped = lens if stop is None else lens.with_stop(stop)
        pupil = stopped.entrance_pupil()[1]
        field = lightfield_from_layers(scene, views=9, baseline_mm=pupil / 8 * 1.001,
                                       focus_distance_m=2.0)
        t = time.perf_counter()
        exact = exact_image(field, stopped, focus_m=2.0, n_rays=args.rays)
        t_exact = time.perf_counter() - t
        camera = LensCamera.place(stopped, field, focus_m=2.0)
        print(f"\n{name}: {camera.describe()}")
        print(f"  exact trace: {t_exact:.2f} s")
        print(f"  {'threshold mrad':>14s} {'cells':>6s} {'points':>7s} {'PSNR dB':>8s} "
              f"{'time s':>7s} {'speed-up':>8s}")
        for threshold in (2.0, 0.5, 0.1):
            t = time.perf_counter()
            model = heidrich_image(field, stopped, focus_m=2.0, n_rays=args.rays,
                                   max_error_mrad=threshold)
            dt = time.perf_counter() - t
            cells = film_cells(camera, camera.rear_samples(args.rays), max_error_mrad=threshold)
            print(f"  {threshold:14g} {len(cells.cells):6d} {len(cells.index):7d} "
                  f"{psnr(model, exact):8.2f} {dt:7.2f} {t_exact / dt:8.2f}")
        print(f"  the rays' own spread about their centres of projection: up to "
              f"{cells.fit_error_mrad:.3g} mrad (no subdivision reduces it)")
        if name.startswith("ideal"):
            t = time.perf_counter()
            iso = refocus(field, focus_m=2.0, aperture_mm=4.0)
            dt = time.perf_counter() - t
            white = heidrich_image(field.with_views(np.ones_like(field.views)), stopped,
                                   focus_m=2.0, n_rays=args.rays)
            print(f"  vs Isaksen refocus (vrr.lightfield.refocus, 4 mm disc): "
                  f"{psnr(model / white, iso):.2f} dB with the lens's radiometric fall-off "
                  f"(cos⁴, to {white.min():.3f} in the corners) divided out, "
                  f"{psnr(model, iso):.2f} dB with it; refocus {dt:.2f} s")


if __name__ == "__main__":
    main()
