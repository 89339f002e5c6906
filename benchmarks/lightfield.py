"""Benchmark: the light-field methods of issue 12 (§5 figures, §6 speed) on exact light fields.

Run by hand (not part of the test suite)::

    python benchmarks/lightfield.py [--quick]

Scene (every figure): a textured plane at 4 m, a textured bar at 1 m in front of it and a
textured square at 1.6 m, 96 × 128 px per view at f_px = 150 (pitch 1/150 rad), 9 × 9 views. The
light field is exact (vrr.lightfield.synthetic: every view the layers re-projected); so are the
references: exact views from any camera-plane point, and the thin-lens image as a dense average
of exact views over the aperture (neighbouring samples ≤ 0.5 px apart).

1. Refocus (§5): PSNR against the thin-lens reference of plain shift-and-add (the views inside
   the aperture, sheared, averaged) and of Isaksen refocusing with the aperture filled between
   views (given depth; estimated depth), refocused on each layer with apertures of 4 and 8 view
   steps; content out of focus moves 2–4 px between neighbouring views.
2. New views (§5): PSNR against exact held-back views between the data views of bilinear
   interpolation of the four nearest views, Levoy–Hanrahan (with and without the 4-D aperture
   prefilter) and the lumigraph (given depth; depth estimated by the plane sweep).
3. Depth (docs/lightfield.md): the plane sweep's disparity error on the same scene.
4. Speed (§6): 9 × 9 views of 512 × 512 (RGB): a new focus or aperture after preparing
   (vrr.lightfield.refocus.Refocuser) against plain per-view shifting (vrr's own NumPy shift, and
   scipy.ndimage.shift, order 1) in the same run; and the time of one new view.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

import vrr
from vrr.lightfield.depth import estimate_disparity
from vrr.lightfield.refocus import Refocuser, aperture_views, refocus, shift_and_add
from vrr.lightfield.synthetic import layered_lens_image, layered_view
from vrr.lightfield.views import bilinear_view, levoy_view, lumigraph_view
from vrr.scenes.layers import bar, layered_scene, occluder, plane, texture

MARGIN = 6  # px left out at the frame's edges (edge replication is not the scene)


def make_scene(h, w, pitch):
    far = plane(texture("brick", shape=(h, w)), depth_m=4.0, name="plane 4 m")
    mask = np.zeros((h, w), bool)
    mask[h // 5:h // 2, w * 3 // 5:w * 5 // 6] = True
    square = occluder((h, w), depth_m=1.6, mask=mask, rgb=texture("chelsea", shape=(h, w)),
                      name="square 1.6 m")
    near = bar((h, w), depth_m=1.0, columns=(w // 4, w // 4 + w // 6),
               rgb=texture("astronaut", shape=(h, w)), name="bar 1 m")
    return layered_scene([near, square, far], pixel_pitch_rad=pitch)


def psnr(a, ref):
    m = MARGIN
    err = np.mean((a[m:-m, m:-m] - ref[m:-m, m:-m]) ** 2)
    return 10 * math.log10(1.0 / max(err, 1e-20))


def refocus_figures(scene, lf, depth_est, quick):
    print("\n## 1. Refocus against the continuous thin lens (PSNR, dB)\n")
    print("| focus | aperture | moves between views | reference noise | shift-and-add | "
          "Isaksen, given depth | Isaksen, estimated depth | gain (given / estimated) |")
    print("|---|---|---|---|---|---|---|---|")
    b = lf.baseline_mm
    steps = (4,) if quick else (4, 8)
    disparities = lf.disparity_px(np.array([1.0, 1.6, 4.0]))
    for focus in (4.0, 1.6, 1.0):
        for n_steps in steps:
            a = n_steps * b
            spread = float(np.max(np.abs(disparities - lf.disparity_px(focus))))
            # samples so that neighbouring aperture samples move ≤ 0.5 px
            n = int(min(81, max(9, math.ceil(2 * spread * n_steps))))
            n += 1 - n % 2
            ref = layered_lens_image(scene, focus_m=focus, aperture_mm=a, samples=n)
            ref2 = layered_lens_image(scene, focus_m=focus, aperture_mm=a, samples=n // 2 * 2 + 5)
            plain = shift_and_add(lf, focus_m=focus, aperture_mm=a)
            given = refocus(lf, focus_m=focus, aperture_mm=a)
            est = refocus(lf, focus_m=focus, aperture_mm=a, depth_m=depth_est)
            p, g, e = psnr(plain, ref), psnr(given, ref), psnr(est, ref)
            print(f"| {focus:g} m | {a:g} mm ({n_steps} steps) | up to {spread:.1f} px | "
                  f"{psnr(ref2, ref):.1f} | {p:.2f} | {g:.2f} | {e:.2f} | "
                  f"{g - p:+.2f} / {e - p:+.2f} |")


def view_figures(scene, lf, depth_est):
    print("\n## 2. New views against exact held-back views (PSNR, dB)\n")
    print("| position (view steps) | bilinear of 4 | Levoy, prefilter | Levoy, no prefilter | "
          "lumigraph, given depth | lumigraph, estimated depth |")
    print("|---|---|---|---|---|---|")
    b = lf.baseline_mm
    rows = []
    for sx, sy in ((0.5, 0.5), (-1.5, 0.5), (0.25, -0.75), (2.5, 2.5), (-3.5, -0.5)):
        x, y = sx * b, sy * b
        exact = layered_view(scene, x_mm=x, y_mm=y, focus_distance_m=lf.focus_distance_m)
        row = [psnr(bilinear_view(lf, x_mm=x, y_mm=y), exact),
               psnr(levoy_view(lf, x_mm=x, y_mm=y), exact),
               psnr(levoy_view(lf, x_mm=x, y_mm=y, prefilter=False), exact),
               psnr(lumigraph_view(lf, x_mm=x, y_mm=y), exact),
               psnr(lumigraph_view(lf, x_mm=x, y_mm=y, depth_m=depth_est), exact)]
        rows.append(row)
        print(f"| ({sx:+g}, {sy:+g}) | " + " | ".join(f"{v:.2f}" for v in row) + " |")
    mean = np.mean(rows, axis=0)
    print("| mean | " + " | ".join(f"{v:.2f}" for v in mean) + " |")
    print(f"\nLevoy (prefilter) − bilinear: {mean[1] - mean[0]:+.2f} dB; lumigraph − bilinear: "
          f"{mean[3] - mean[0]:+.2f} dB (given depth), {mean[4] - mean[0]:+.2f} dB (estimated)")


def depth_figures(lf):
    print("\n## 3. Depth from the light field (plane sweep)\n")
    true = lf.disparity_px(lf.depth_m)
    t0 = time.perf_counter()
    est = estimate_disparity(lf)
    took = time.perf_counter() - t0
    err = np.abs(est - true)[MARGIN:-MARGIN, MARGIN:-MARGIN]
    print(f"{lf.rows}×{lf.cols} views of {lf.width}×{lf.height} px, true disparities "
          f"{', '.join(f'{d:+.2f}' for d in np.unique(np.round(true, 2)))} px per view step; "
          f"{took:.1f} s")
    print(f"median |error| {np.median(err):.3f} px, mean {err.mean():.3f} px; within 0.1 px: "
          f"{np.mean(err < 0.1):.1%}, within 0.25 px: {np.mean(err < 0.25):.1%}, within 0.5 px: "
          f"{np.mean(err < 0.5):.1%}; worst {err.max():.2f} px")
    z = lf.depth_of_disparity(est)
    rel = np.abs(z - lf.depth_m)[MARGIN:-MARGIN, MARGIN:-MARGIN] / \
        lf.depth_m[MARGIN:-MARGIN, MARGIN:-MARGIN]
    print(f"depth: median relative error {np.median(rel):.1%}, within 5 %: "
          f"{np.mean(rel < 0.05):.1%}")
    return np.asarray(z, np.float32)


def timed(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def speed_figures(quick):
    from scipy.ndimage import shift as nd_shift

    n = 256 if quick else 512
    print(f"\n## 4. Speed: 9×9 views of {n}×{n} RGB (best of 3)\n")
    rng = np.random.default_rng(1)
    views = rng.random((9, 9, n, n, 3), dtype=np.float32)
    lf = vrr.LightField(views, 5.0, 1.0 / (50 / 36 * n), 2.0)
    t0 = time.perf_counter()
    fast = Refocuser(lf)
    prep = time.perf_counter() - t0
    focus, aperture = 1.5, 40.0
    d = lf.disparity_px(focus)

    def scipy_plain():
        weights = aperture_views(lf, aperture_mm=aperture)
        out = np.zeros((n, n, 3), np.float32)
        for r in range(9):
            for c in range(9):
                if weights[r, c] > 0:
                    out += weights[r, c] * nd_shift(views[r, c], ((r - 4) * d, (c - 4) * d, 0),
                                                    order=1, mode="nearest")
        return out

    t_fast = timed(lambda: fast.refocus(focus_m=focus, aperture_mm=aperture), 3)
    t_numpy = timed(lambda: shift_and_add(lf, focus_m=focus, aperture_mm=aperture), 3)
    t_scipy = timed(scipy_plain, 1 if quick else 2)
    same = np.abs(fast.refocus(focus_m=focus, aperture_mm=aperture)
                  - shift_and_add(lf, focus_m=focus, aperture_mm=aperture)).max()
    inside = int((aperture_views(lf, aperture_mm=aperture) > 0).sum())
    print(f"aperture {aperture:g} mm: {inside} views; prepare once {prep:.2f} s")
    print("| refocus (new focus or aperture) | s | vs scipy.ndimage.shift per view |")
    print("|---|---|---|")
    print(f"| Refocuser (separable, prepared, {fast.threads} threads) | {t_fast:.3f} | "
          f"{t_scipy / t_fast:.1f}× |")
    print(f"| shift_and_add (per-view NumPy shift) | {t_numpy:.3f} | {t_scipy / t_numpy:.1f}× |")
    print(f"| scipy.ndimage.shift per view (order 1) | {t_scipy:.3f} | 1.0× |")
    print(f"Refocuser − shift_and_add: max |difference| {same:.1e}")
    full = Refocuser(lf)
    t_all = timed(lambda: full.refocus(focus_m=focus, aperture_mm=1000.0, aperture="square"), 3)
    print(f"all 81 views (square aperture): Refocuser {t_all:.3f} s")
    depth = np.full((n, n), 2.5, np.float32)
    depth[:, : n // 2] = 1.2
    t_view = timed(lambda: lumigraph_view(lf, x_mm=2.5, y_mm=-2.5, depth_m=depth), 1)
    t_levoy = timed(lambda: levoy_view(lf, x_mm=2.5, y_mm=-2.5), 3)
    print(f"one new view: lumigraph (given depth) {t_view:.2f} s, Levoy–Hanrahan {t_levoy:.3f} s")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller, fewer cases")
    args = parser.parse_args()
    print(f"# vrr light-field benchmark ({platform.machine()}, {os.cpu_count()} CPUs, "
          f"numpy {np.__version__})")
    h, w = (64, 88) if args.quick else (96, 128)
    scene = make_scene(h, w, 1.0 / 150)
    lf = vrr.lightfield_from_layers(scene, views=9, baseline_mm=26.0, focus_distance_m=2.0)
    print(f"light field: 9×9 views of {w}×{h} px, baseline {lf.baseline_mm:g} mm, f_px "
          f"{lf.focal_px:g}, F = 2 m; disparities per view step: bar 1 m "
          f"{lf.disparity_px(1.0):+.2f} px, square 1.6 m {lf.disparity_px(1.6):+.2f} px, "
          f"plane 4 m {lf.disparity_px(4.0):+.2f} px")
    depth_est = depth_figures(lf)
    view_figures(scene, lf, depth_est)
    refocus_figures(scene, lf, depth_est, args.quick)
    speed_figures(args.quick)


if __name__ == "__main__":
    main()
