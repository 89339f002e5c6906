"""Benchmark: a measured eye through a light field against slicing the centre view with its depth.

Run by hand (not part of the test suite)::

    python benchmarks/lightfield_eye.py [--size 64] [--views 7] [--rays 128] [--dense 512]

Scenes (layered, so every view is exact): *occluder* — a textured background at 2.5 m behind a
textured bar at 0.4 m and a second one at 1 m; *plane* — the background alone (no occlusion);
each with sharp textures and with textures blurred by a σ = 0.7 px Gaussian (a camera's MTF).
Light field: views × views exact views (vrr.lightfield.synthetic) spanning the pupil, zero
disparity at 1 m and (a second light field) at the fixated 2.5 m. Eye: the bundled −3 D
myope wearing its ideal sphero-cylindrical correction (its higher-order aberrations left;
``--all-eyes`` adds an aberration-free one), fixating the background at 2.5 m through a 5 mm
pupil, chromatic aberration on.

Ground truth: a dense pupil average of exact views (``--dense`` rays of the same eye, another
replica of the sampler) through the same definition (vrr.lightfield.eye.pupil_average), each
exact view read once at the ray's landing point (no rounding, no second resampling). Methods:

- ``lightfield (warped)``: ``vrr.lightfield.see_through`` (default: the nearest view carried to
  each pupil point by the centre view's true depth, read once);
- ``lightfield (lumigraph)``, ``(levoy)``: the same with A's lumigraph or Levoy–Hanrahan views;
- ``lightfield (nearest view)``: each ray reading its nearest data view;
- ``slicing``: ``vrr.simulate`` of the centre view and its depth (what an RGB-D image allows).

Reported: PSNR overall and in a band around the centre view's depth edges (vrr.methods.compare's
edge band, half-width the foreground's blur radius), the gains of the light field over slicing,
and the times side by side. Where nothing is occluded (*plane*) the two differ by the views'
resampling (content in focus lies between pixels in every view but the centre one, unless the
light field's zero disparity is at the fixation), the rays' sampling noise, and the slicing
engine's diffraction PSFs against geometric rays (the Airy disc is a sixth of a pixel here).
"""

from __future__ import annotations

import argparse
import itertools
import math
import platform
import time

import numpy as np
from scipy import ndimage

from vrr.lightfield.eye import pupil_average, see_through
from vrr.lightfield.resample import sample
from vrr.lightfield.synthetic import lightfield_from_layers
from vrr.methods.compare import edge_band, errors
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.scenes.layers import bar, layered_scene, plane, texture
from vrr.scenes.scene import scene_from_arrays

PUPIL_MM = 5.0
FOCUS_M = 2.5
NEAR_M = 0.4
#: Pixel pitch, rad: the Airy disc at 5 mm (0.27 mrad) is a sixth of a pixel, so the slicing
#: engine's diffraction PSFs and the geometric truth differ little where nothing is occluded.
PITCH_RAD = 1.6e-3
#: The second set of scenes blurs its textures by a Gaussian of this σ (px): what a camera's
#: optics do to real views (the first set is sharp to the pixel, aliasing-level detail that no
#: resampling between views reconstructs exactly).
TEXTURE_BLUR_PX = 0.7


def scenes(n, blur_px=0.0):
    def tex(name):
        t = texture(name, shape=(n, n))
        return ndimage.gaussian_filter(t, (blur_px, blur_px, 0)) if blur_px else t

    back = plane(tex("brick"), depth_m=FOCUS_M, name="wall")
    near = bar((n, n), depth_m=NEAR_M, columns=(int(0.40 * n), int(0.58 * n)),
               rgb=tex("camera"), name="bar 0.4 m")
    mid = bar((n, n), depth_m=1.0, rows=(int(0.15 * n), int(0.30 * n)),
              rgb=tex("coffee"), name="bar 1 m")
    return {"occluder": layered_scene([near, mid, back], pixel_pitch_rad=PITCH_RAD),
            "plane": layered_scene([back], pixel_pitch_rad=PITCH_RAD)}


def exact_view_at(scene, *, focus_distance_m):
    """``view_at(x, y, dcol, drow)``: the exact view of ``scene``'s fronto-parallel layers from
    (x, y) mm, read at pixel + (dcol, drow): each layer (the bilinear surface of its pixels, as
    vrr.lightfield.synthetic makes the light field's views) sampled once where the ray lands."""
    k = 1.0 / (1000.0 * scene.pixel_pitch_rad)
    h, w = scene.height, scene.width
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    layers = [(layer.vergence_d - 1.0 / focus_distance_m,
               np.concatenate([layer.rgb * layer.alpha[..., None], layer.alpha[..., None]], 2))
              for layer in scene.layers]

    def view_at(x, y, dcol, drow):
        out = np.zeros((h, w, scene.channels), np.float32)
        through = np.ones((h, w, 1), np.float32)
        for g, premultiplied in layers:
            s = sample(premultiplied, cols + dcol + x * k * g, rows + drow - y * k * g)
            out += through * s[..., :-1]
            through *= 1.0 - s[..., -1:]
        return out

    return view_at


def psnr(e):
    return 20 * math.log10(1.0 / e) if e else math.inf


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--views", type=int, default=7)
    ap.add_argument("--rays", type=int, default=128)
    ap.add_argument("--dense", type=int, default=512)
    ap.add_argument("--all-eyes", action="store_true",
                    help="also the aberration-free eye (default: the measured eye only)")
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, shared; size {args.size}², "
          f"{args.views}×{args.views} views, {args.rays} rays, reference {args.dense} rays")
    eyes = {"myope, corrected (HOA)": Eye.from_file("wavefronts/case_myope_-3D.csv")}
    if args.all_eyes:
        eyes["aberration-free"] = None
    baseline = PUPIL_MM / (args.views - 1)
    variants = [(f"{name}, {'sharp' if blur == 0 else f'σ {blur:g} px'} textures", scene, blur)
                for blur in (0.0, TEXTURE_BLUR_PX)
                for name, scene in scenes(args.size, blur).items()]
    for (sname, scene, _), lf_focus in itertools.product(variants, (1.0, FOCUS_M)):
        field = lightfield_from_layers(scene, views=args.views, baseline_mm=baseline,
                                       focus_distance_m=lf_focus)
        flat = scene_from_arrays(field.centre_view, field.depth_m,
                                 pixel_pitch_rad=field.pixel_pitch_rad)
        for ename, eye in eyes.items():
            opts = dict(pupil_mm=PUPIL_MM, focus_m=FOCUS_M, correct=eye is not None)
            optics = EyeOptics(eye, **opts)
            a = optics.accommodation_d
            blur_px = PUPIL_MM * abs(a - 1 / NEAR_M) * 1e-3 / field.pixel_pitch_rad
            band = edge_band(field.depth_m, width_px=max(3.0, blur_px / 2))
            t = time.perf_counter()
            truth = pupil_average(
                None, optics.rays(args.dense, channels=3, seed=1), shape=field.views.shape[2:],
                focal_px=field.focal_px, focus_distance_m=lf_focus, accommodation_d=a,
                view_at=exact_view_at(scene, focus_distance_m=lf_focus))
            t_truth = time.perf_counter() - t
            results = {}
            for label, views in (("lightfield (warped)", "warped"),
                                 ("lightfield (lumigraph)", "lumigraph"),
                                 ("lightfield (levoy)", "levoy"),
                                 ("lightfield (nearest view)", "nearest")):
                t = time.perf_counter()
                img = see_through(field, optics, n_pupil=args.rays, views=views)
                results[label] = (img, time.perf_counter() - t)
            t = time.perf_counter()
            img = simulate(flat, EyeOptics(eye, **opts))
            results["slicing (centre view + depth)"] = (img, time.perf_counter() - t)
            print(f"\n{sname}, light field's zero disparity at {lf_focus:g} m / {ename}: "
                  f"A = {a:.3f} D, foreground blur {blur_px:.1f} px, edge band "
                  f"{int(band.sum())} px; truth {t_truth:.1f} s")
            print(f"  {'method':32s} {'PSNR dB':>8s} {'edge dB':>8s} {'time s':>7s}")
            for label, (img, dt) in results.items():
                e = errors(img, truth, band=band if band.any() else None)
                edge = psnr(e["band_rms"]) if e["band_rms"] is not None else float("nan")
                results[label] = (img, dt, e["psnr_db"], edge)
                print(f"  {label:32s} {e['psnr_db']:8.2f} {edge:8.2f} {dt:7.2f}")
            sl = results["slicing (centre view + depth)"]
            for label in ("lightfield (warped)", "lightfield (lumigraph)"):
                lf = results[label]
                print(f"  {label} over slicing: {lf[2] - sl[2]:+.2f} dB overall, "
                      f"{lf[3] - sl[3]:+.2f} dB at edges; time ×{lf[1] / sl[1]:.2f}")

if __name__ == "__main__":
    main()
