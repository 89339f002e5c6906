"""Benchmark: issue 12's §5 light-field figures on a ray-traced (Mitsuba 3) light field.

Run by hand (not part of the test suite; needs ``pip install mitsuba``, CPU ``scalar_rgb``)::

    python benchmarks/lightfield_raytraced.py [--quick] [--keep DIR]

Without Mitsuba 3 it prints one line and exits (status 0). The light field is
examples/mitsuba_lightfield.py's scene (back plane 4 m, tilted plane 1.8–3 m, sphere 1.5 m, bar
1 m; emissive textures), 7 × 7 views of 160 × 120 px, b = 18 mm, F = 2 m, 64 samples per pixel,
with the centre view's ray-traced depth. The references are Mitsuba renders too, each made twice
with different seeds: their mean is the reference, and the PSNR of one render against the other
+ 6.02 dB is the reference's own Monte Carlo noise level (the mean of two has a quarter of the
difference's variance). The same figures on exact layered light fields: benchmarks/lightfield.py.

1. Depth: vrr's plane sweep against the ray-traced depth.
2. New views against views rendered between the grid views: bilinear of the four nearest views,
   Levoy–Hanrahan (prefilter), the lumigraph with the given (ray-traced) and estimated depth.
3. Refocus against Mitsuba's thin-lens camera at the centre view (disc aperture, focus on the
   back plane, sphere and bar): plain shift-and-add of the views inside the aperture against
   Isaksen refocusing with the aperture filled between views (given and estimated depth).
4. A measured eye through a light field (§3) against slicing the centre view with its depth:
   a second, narrow light field (7 × 7 views over a 5 mm pupil, 96 × 72 px at f_px = 1000,
   framed on the bar's right edge against the back plane; zero disparity at the fixated 4 m),
   the bundled −3 D myope with its sphero-cylindrical correction, 5 mm pupil, chromatic
   aberration on (each truth ray rendered once per channel with its chromatic shear; ``--no-lca``
   turns it off: one render per ray). Truth: vrr.lightfield.eye.pupil_average
   over 256 rays whose views are Mitsuba renders from each ray's pupil point, the ray's shear
   and transverse aberration applied as a further sensor shift (so nothing is resampled), twice
   with different rays and seeds.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "examples")]  # benchmarks/lightfield.py, the script

import mitsuba_lightfield as mlf  # noqa: E402  (examples/, beside this folder)
from lightfield import MARGIN, psnr  # noqa: E402  (benchmarks/lightfield.py)

from vrr.lightfield.depth import estimate_disparity  # noqa: E402
from vrr.lightfield.eye import pupil_average, see_through  # noqa: E402
from vrr.lightfield.refocus import refocus, shift_and_add  # noqa: E402
from vrr.lightfield.views import bilinear_view, levoy_view, lumigraph_view  # noqa: E402
from vrr.methods.compare import edge_band, errors  # noqa: E402
from vrr.methods.slices import simulate  # noqa: E402
from vrr.optics.eye import Eye  # noqa: E402
from vrr.optics.eye_optics import EyeOptics  # noqa: E402
from vrr.scenes.scene import scene_from_arrays  # noqa: E402

NOISE_OF_MEAN_DB = 10 * math.log10(4.0)  # PSNR(mean of 2 renders) − PSNR(one against other)


def reference(mi, scene, seeds=(1001, 2002), **cam):
    """The mean of two renders with different seeds, and its noise PSNR (dB, against the
    noise-free image, estimated from the two renders' difference)."""
    a, b = (mlf.render(mi, scene, mlf.sensor(mi, seed=s, **cam)) for s in seeds)
    return 0.5 * (a + b), psnr(a, b) + NOISE_OF_MEAN_DB


def depth_figures(lf):
    """The plane sweep's error against the ray-traced depth; returns the estimated depth, m."""
    print("\n## 1. Depth from the light field (plane sweep) against the ray-traced depth\n")
    true = lf.disparity_px(lf.depth_m)
    t0 = time.perf_counter()
    est = estimate_disparity(lf)
    took = time.perf_counter() - t0
    inner = (slice(MARGIN, -MARGIN),) * 2
    err = np.abs(est - true)[inner]
    print(f"{lf.rows}×{lf.cols} views, true disparities {true.min():+.2f}…{true.max():+.2f} px "
          f"per view step; {took:.1f} s")
    print(f"median |error| {np.median(err):.3f} px, mean {err.mean():.3f} px; within 0.1 px: "
          f"{np.mean(err < 0.1):.1%}, within 0.25 px: {np.mean(err < 0.25):.1%}, within 0.5 px: "
          f"{np.mean(err < 0.5):.1%}; worst {err.max():.2f} px")
    z = lf.depth_of_disparity(est)
    rel = (np.abs(z - lf.depth_m) / lf.depth_m)[inner]
    print(f"depth: median relative error {np.median(rel):.1%}, within 5 %: "
          f"{np.mean(rel < 0.05):.1%}")
    return np.asarray(z, np.float32)


def view_figures(mi, scene, lf, depth_est, spp, quick):
    print("\n## 2. New views against Mitsuba views rendered between the grid views (PSNR, dB)\n")
    print("| position (view steps) | reference noise | bilinear of 4 | Levoy, prefilter | "
          "lumigraph, given depth | lumigraph, estimated depth |")
    print("|---|---|---|---|---|---|")
    b = lf.baseline_mm
    size = (lf.width, lf.height)
    rows = []
    positions = ((0.5, 0.5), (-1.5, 0.5), (0.25, -0.75), (2.5, 2.5), (-2.5, -0.5))
    for sx, sy in positions[:2] if quick else positions:
        x, y = sx * b, sy * b
        ref, noise = reference(mi, scene, x_mm=x, y_mm=y, size=size,
                               focus_m=lf.focus_distance_m, spp=spp)
        row = [psnr(bilinear_view(lf, x_mm=x, y_mm=y), ref),
               psnr(levoy_view(lf, x_mm=x, y_mm=y), ref),
               psnr(lumigraph_view(lf, x_mm=x, y_mm=y), ref),
               psnr(lumigraph_view(lf, x_mm=x, y_mm=y, depth_m=depth_est), ref)]
        rows.append([noise] + row)
        print(f"| ({sx:+g}, {sy:+g}) | {noise:.1f} | " + " | ".join(f"{v:.2f}" for v in row)
              + " |")
    mean = np.mean(rows, axis=0)
    print("| mean | " + " | ".join(f"{v:.2f}" for v in mean) + " |")
    print(f"\nLevoy (prefilter) − bilinear: {mean[2] - mean[1]:+.2f} dB; lumigraph − bilinear: "
          f"{mean[3] - mean[1]:+.2f} dB (given depth), {mean[4] - mean[1]:+.2f} dB (estimated)")


def refocus_figures(mi, scene, lf, depth_est, spp, quick):
    print("\n## 3. Refocus against Mitsuba's thin lens at the centre view (PSNR, dB)\n")
    print("| focus | aperture (disc) | moves between views | reference noise | shift-and-add | "
          "Isaksen, given depth | Isaksen, estimated depth | gain (given / estimated) |")
    print("|---|---|---|---|---|---|---|---|")
    b = lf.baseline_mm
    size = (lf.width, lf.height)
    disparities = lf.disparity_px(np.array([mlf.DEPTHS[k] for k in mlf.DEPTHS]))
    focuses = (mlf.DEPTHS["back"], mlf.DEPTHS["sphere"], mlf.DEPTHS["bar"])
    for focus in focuses[:1] if quick else focuses:
        n_steps = 4
        a = n_steps * b
        spread = float(np.max(np.abs(disparities - lf.disparity_px(focus))))
        ref, noise = reference(mi, scene, x_mm=0.0, y_mm=0.0, size=size,
                               focus_m=lf.focus_distance_m, spp=spp, aperture_mm=a,
                               lens_focus_m=focus)
        plain = shift_and_add(lf, focus_m=focus, aperture_mm=a)
        given = refocus(lf, focus_m=focus, aperture_mm=a)
        est = refocus(lf, focus_m=focus, aperture_mm=a, depth_m=depth_est)
        p, g, e = psnr(plain, ref), psnr(given, ref), psnr(est, ref)
        print(f"| {focus:g} m | {a:g} mm ({n_steps} steps) | up to {spread:.1f} px | "
              f"{noise:.1f} | {p:.2f} | {g:.2f} | {e:.2f} | {g - p:+.2f} / {e - p:+.2f} |")


EYE = {"views": 7, "size": (96, 72), "pupil_mm": 5.0, "focus_m": 4.0, "focal_mm": 375.0,
       "centre_m": (-0.12, 0.0)}  # f_px = 375/36·96 = 1000; the bar's right edge mid-frame


def eye_figures(mi, out, spp, rays, quick, near_bar, lca=True):
    e = EYE
    scene = mi.load_dict(mlf.scene_dict(mi, near_bar=near_bar))
    near_m = 0.4 if near_bar else mlf.DEPTHS["bar"]
    n_views, size = (5 if quick else e["views"]), e["size"]
    baseline = e["pupil_mm"] / (n_views - 1)
    print(f"\n## 4. A measured eye through the light field against slicing (PSNR, dB): "
          f"{'with the near bar at 0.4 m' if near_bar else 'the bar at 1 m'}\n")
    t0 = time.perf_counter()
    mlf.render_lightfield(out, views=n_views, near_bar=near_bar, size=size, baseline_mm=baseline,
                          focus_m=e["focus_m"], spp=spp, force=True, log=lambda s: None,
                          focal_mm=e["focal_mm"], centre_m=e["centre_m"])
    field = vrr_read(out)
    print(f"{n_views}×{n_views} views of {size[0]}×{size[1]} px over the {e['pupil_mm']:g} mm "
          f"pupil (b = {baseline:.3f} mm), f_px {field.focal_px:g}, zero disparity at "
          f"{e['focus_m']:g} m; rendered in {time.perf_counter() - t0:.0f} s")
    optics = EyeOptics(Eye.from_file(str(HERE.parent / "wavefronts" / "case_myope_-3D.csv")),
                       pupil_mm=e["pupil_mm"], focus_m=e["focus_m"], correct=True, lca=lca)
    a = optics.accommodation_d
    blur_px = e["pupil_mm"] * abs(a - 1.0 / near_m) * 1e-3 * field.focal_px
    band = edge_band(field.depth_m, width_px=max(3.0, blur_px / 2))
    seeds = iter(range(10_000, 20_000))

    def view_at(x, y, dcol, drow):
        cam = mlf.sensor(mi, x_mm=x, y_mm=y, size=size, focus_m=e["focus_m"], spp=16,
                         seed=next(seeds), focal_mm=e["focal_mm"], centre_m=e["centre_m"],
                         dcol=dcol, drow=drow)
        return mlf.render(mi, scene, cam)

    t0 = time.perf_counter()
    truths = [pupil_average(None, optics.rays(rays, channels=3, seed=seed),
                            shape=field.views.shape[2:], focal_px=field.focal_px,
                            focus_distance_m=e["focus_m"], accommodation_d=a, view_at=view_at)
              for seed in (1, 2)]
    truth = 0.5 * (truths[0] + truths[1])
    t_truth = time.perf_counter() - t0
    noise = errors(truths[0], truths[1], band=band)
    print(f"eye: myope −3 D corrected (its higher-order aberrations left), A = {a:.3f} D, "
          f"5 mm pupil, {'chromatic aberration on' if lca else 'no LCA'}; the nearest bar's blur "
          f"{blur_px:.1f} px (in the eye's focused channel); edge band "
          f"{int(band.sum())} px of {band.size}; truth: 2 × {rays} rays × 16 spp Mitsuba "
          f"renders ({'one per ray and channel' if lca else 'one per ray'}), {t_truth:.0f} s")
    print(f"truth's noise (mean of two, from their difference): "
          f"{20 * math.log10(1 / noise['rms']) + NOISE_OF_MEAN_DB:.1f} dB overall, "
          f"{20 * math.log10(1 / noise['band_rms']) + NOISE_OF_MEAN_DB:.1f} dB at edges\n")
    print(f"| method | PSNR | edge band | PSNR, {MARGIN} px border left out | away from edges and "
          "border | time s |")
    print("|---|---|---|---|---|---|")
    away = ~band
    away[:MARGIN] = away[-MARGIN:] = False
    away[:, :MARGIN] = away[:, -MARGIN:] = False
    results = {}
    for label, views in (("light field (warped)", "warped"),
                         ("light field (lumigraph)", "lumigraph")):
        t0 = time.perf_counter()
        img = see_through(field, optics, n_pupil=128, views=views)
        results[label] = (img, time.perf_counter() - t0)
    flat = scene_from_arrays(field.centre_view, field.depth_m,
                             pixel_pitch_rad=field.pixel_pitch_rad)
    t0 = time.perf_counter()
    img = simulate(flat, optics)
    results["slicing (centre view + depth)"] = (img, time.perf_counter() - t0)
    scores = {}
    for label, (img, dt) in results.items():
        err = errors(img, truth, band=band)
        inner = errors(img[MARGIN:-MARGIN, MARGIN:-MARGIN], truth[MARGIN:-MARGIN, MARGIN:-MARGIN])
        off = errors(img, truth, band=away)["band_rms"]
        scores[label] = (err["psnr_db"], 20 * math.log10(1 / err["band_rms"]), inner["psnr_db"],
                         20 * math.log10(1 / off))
        print(f"| {label} | {scores[label][0]:.2f} | {scores[label][1]:.2f} | "
              f"{scores[label][2]:.2f} | {scores[label][3]:.2f} | {dt:.2f} |")
    sl = scores["slicing (centre view + depth)"]
    for label in ("light field (warped)", "light field (lumigraph)"):
        lf = scores[label]
        print(f"{label} over slicing: {lf[0] - sl[0]:+.2f} dB overall, {lf[1] - sl[1]:+.2f} dB "
              f"at edges, {lf[2] - sl[2]:+.2f} dB with the border left out, "
              f"{lf[3] - sl[3]:+.2f} dB away from edges and border")


def vrr_read(out):
    from vrr.lightfield.formats import read_hci

    return read_hci(out, depth=Path(out) / "gt_depth_lowres.pfm")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5×5 views, fewer cases")
    parser.add_argument("--keep", help="render the light field into this folder and keep it")
    parser.add_argument("--spp", type=int, default=64, help="samples per pixel of the views")
    parser.add_argument("--eye-rays", type=int, default=256,
                        help="pupil rays of each of the eye's two truths")
    parser.add_argument("--only", choices=("eye",), help="run only this part")
    parser.add_argument("--no-lca", action="store_true",
                        help="the eye without chromatic aberration (one render per truth ray)")
    parser.add_argument("--lens-spp", type=int, default=512,
                        help="samples per pixel of the thin-lens references")
    args = parser.parse_args()
    mi = mlf.import_mitsuba("scalar_rgb")
    if mi is None:
        print("lightfield_raytraced: skipped: Mitsuba 3 is not installed (pip install mitsuba)")
        return 0
    print(f"# vrr light-field benchmark, ray-traced (Mitsuba {mi.__version__}, scalar_rgb; "
          f"{platform.machine()}, {os.cpu_count()} CPUs, numpy {np.__version__})")
    views = 5 if args.quick else 7
    scene = mi.load_dict(mlf.scene_dict(mi))
    if args.only == "eye":
        for near_bar in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                eye_figures(mi, Path(tmp) / "eye_lf", args.spp, args.eye_rays, args.quick,
                            near_bar, lca=not args.no_lca)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp) / "mitsuba_lf"
        t0 = time.perf_counter()
        mlf.render_lightfield(out, views=views, size=(160, 120), baseline_mm=18.0, focus_m=2.0,
                              spp=args.spp, force=bool(args.keep), log=lambda s: None)
        took = time.perf_counter() - t0
        lf, dx, dy = mlf.check(out)
    print(f"rendered {views}×{views} views of {lf.width}×{lf.height} px at {args.spp} spp in "
          f"{took:.0f} s; disparities per view step: bar 1 m {lf.disparity_px(1.0):+.2f} px, "
          f"sphere 1.5 m {lf.disparity_px(1.5):+.2f} px, tilted plane 1.8–3 m "
          f"{lf.disparity_px(1.8):+.2f}…{lf.disparity_px(3.0):+.2f} px, back 4 m "
          f"{lf.disparity_px(4.0):+.2f} px; pixels left out at the border: {MARGIN}")
    depth_est = depth_figures(lf)
    view_figures(mi, scene, lf, depth_est, args.spp, args.quick)
    refocus_figures(mi, scene, lf, depth_est, args.lens_spp, args.quick)
    for near_bar in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            eye_figures(mi, Path(tmp) / "eye_lf", args.spp, args.eye_rays, args.quick, near_bar,
                        lca=not args.no_lca)
    return 0


if __name__ == "__main__":
    sys.exit(main())
