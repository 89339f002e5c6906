"""Benchmark: the light-field methods of issue 12 (§5 figures, §6 speed) on exact light fields.

Run by hand (not part of the test suite)::

    python benchmarks/lightfield.py [--quick] [--speed]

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
   scipy.ndimage.shift, order 1) in the same run, with the difference; one new view (the
   lumigraph once, and prepared: vrr.lightfield.views.LumigraphViewer; Levoy–Hanrahan).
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
from vrr.lightfield.views import LumigraphViewer, bilinear_view, levoy_view, lumigraph_view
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


class NumpyStrips:
    """The NumPy strip-wise separable shift-and-add that the compiled Refocuser replaced (the
    same plan: per strip of rows and grid row, each view's whole-pixel slice times its two x
    weights added into a float32 accumulator, the row's sum blended along y; four NumPy passes
    per view), kept here as the baseline of the compiled loop."""

    def __init__(self, lightfield, pad=16, strip=32):
        self.lightfield, self.pad, self.strip = lightfield, pad, strip
        self.padded = np.pad(lightfield.views, ((0, 0), (0, 0), (pad, pad), (pad, pad), (0, 0)),
                             mode="edge")

    def refocus(self, *, focus_m, aperture_mm, aperture="disc"):
        lf = self.lightfield
        weights = aperture_views(lf, aperture_mm=aperture_mm, aperture=aperture)
        d = float(lf.disparity_px(focus_m))
        r0, c0 = lf.centre_index
        p = self.pad
        assert int(math.ceil(max(r0, c0) * abs(d))) + 2 <= p
        plan = []
        for r in range(lf.rows):
            row = []
            for c in range(lf.cols):
                wk = float(weights[r, c])
                if wk > 0:
                    start = p - (c - c0) * d
                    i = int(math.floor(start))
                    f = start - i
                    row.append((self.padded[r, c], i, np.float32(wk * (1 - f)),
                                np.float32(wk * f)))
            if row:
                start = p - (r - r0) * d
                j = int(math.floor(start))
                plan.append((row, j, np.float32(start - j)))
        h, w, ch = lf.height, lf.width, lf.channels
        out = np.empty((h, w, ch), np.float32)
        for y0 in range(0, h, self.strip):
            y1 = min(h, y0 + self.strip)
            m = y1 - y0
            acc = np.empty((m + 1, w, ch), np.float32)
            tmp = np.empty((m + 1, w, ch), np.float32)
            dest = out[y0:y1]
            dest[:] = 0
            for row, j, g in plan:
                acc[:] = 0
                for src, i, w0, w1 in row:
                    block = src[j + y0:j + y1 + 1]
                    np.multiply(block[:, i:i + w], w0, out=tmp)
                    acc += tmp
                    if w1:
                        np.multiply(block[:, i + 1:i + 1 + w], w1, out=tmp)
                        acc += tmp
                np.multiply(acc[:m], np.float32(1) - g, out=tmp[:m])
                dest += tmp[:m]
                np.multiply(acc[1:], g, out=tmp[:m])
                dest += tmp[:m]
        return out


class FourierSlice:
    """Ng's Fourier slice photography (2005), a benchmark prototype for the full square aperture
    (every view, equal weights): the 4-D spectrum prepared once (each view padded by edge
    replication and 2-D FFT'd, then FFT'd over the grid zero-padded to P = 2×views per side, the
    views pre-divided by the gridding kernel's transform: deapodization); a refocus with
    disparity d px per view step is the 2-D slice (f_y·d, f_x·d) of that spectrum, interpolated
    with a 4×4 Kaiser–Bessel kernel, and one inverse 2-D FFT per channel. It equals per-view
    shifting by the Fourier shift theorem (band-limited) up to the gridding error."""

    def __init__(self, views, *, taps=4, pad=8):
        rows, cols, h, w, ch = views.shape
        self.h, self.w, self.ch, self.pad, self.taps, self.n = h, w, ch, pad, taps, rows * cols
        self.p = p = 2 * max(rows, cols)
        self.beta = math.pi * math.sqrt((taps / 2) ** 2 * 1.5 ** 2 - 0.8)  # Beatty et al. 2005
        phi = np.linspace(-taps / 2, taps / 2, 4001) / p
        k = self.kernel(phi * p)
        r0, c0 = rows // 2, cols // 2
        khat = [np.array([np.trapezoid(k * np.cos(2 * np.pi * phi * j), phi) * p
                          for j in np.arange(m) - m // 2]) for m in (rows, cols)]
        self.hp, self.wp = h + 2 * pad, w + 2 * pad
        self.wr = self.wp // 2 + 1
        spectrum = np.zeros((p, p, self.hp, self.wr, ch), np.complex64)
        for r in range(rows):
            for c in range(cols):
                v = np.pad(views[r, c], ((pad, pad), (pad, pad), (0, 0)), mode="edge")
                spectrum[(r - r0) % p, (c - c0) % p] = (np.fft.rfft2(v, axes=(0, 1))
                                                       / (khat[0][r] * khat[1][c]))
        spectrum = np.fft.fft(np.fft.fft(spectrum, axis=0), axis=1)
        # channels first, then frequency, then the grid: one frequency's taps lie together
        self.spectrum = np.ascontiguousarray(np.transpose(spectrum, (4, 2, 3, 0, 1))
                                             ).reshape(ch, -1)
        self.fy = np.fft.fftfreq(self.hp)[:, None]
        self.fx = np.fft.rfftfreq(self.wp)[None, :]

    def kernel(self, x):
        t = 1 - (2 * np.asarray(x) / self.taps) ** 2
        return np.where(t > 0, np.i0(self.beta * np.sqrt(np.maximum(t, 0))), 0) / np.i0(self.beta)

    def refocus(self, d):
        p, taps = self.p, self.taps
        pa = self.fy * d * p + 0 * self.fx  # the slice's grid position, per frequency
        pb = self.fx * d * p + 0 * self.fy
        ma = np.floor(pa).astype(np.intp) - taps // 2 + 1
        mb = np.floor(pb).astype(np.intp) - taps // 2 + 1
        base = ((np.arange(self.hp)[:, None] * self.wr + np.arange(self.wr)[None, :])
                * (p * p)).ravel()
        wb = [self.kernel(pb - (mb + j)).astype(np.float32).ravel() for j in range(taps)]
        ib = [((mb + j) % p).ravel() for j in range(taps)]
        acc = np.zeros((self.ch, base.size), np.complex64)
        for i in range(taps):
            wa = self.kernel(pa - (ma + i)).astype(np.float32).ravel()
            row = base + ((ma + i) % p).ravel() * p
            for j in range(taps):
                acc += (wa * wb[j]) * np.take(self.spectrum, row + ib[j], axis=1)
        acc /= self.n
        img = np.fft.irfft2(acc.reshape(self.ch, self.hp, self.wr), s=(self.hp, self.wp),
                            axes=(1, 2))
        q = self.pad
        return np.ascontiguousarray(np.moveaxis(img[:, q:q + self.h, q:q + self.w], 0, -1),
                                    dtype=np.float32)


def fourier_shift_and_add(views, d, pad=8):
    """Per-view shifting by the Fourier shift theorem (band-limited), every view, equal weights:
    the reference of the Fourier slice."""
    rows, cols, h, w, _ = views.shape
    fy = np.fft.fftfreq(h + 2 * pad)[:, None, None]
    fx = np.fft.rfftfreq(w + 2 * pad)[None, :, None]
    out = np.zeros(views.shape[2:], np.float64)
    for r in range(rows):
        for c in range(cols):
            v = np.pad(views[r, c], ((pad, pad), (pad, pad), (0, 0)), mode="edge")
            phase = np.exp(-2j * np.pi * (fx * (c - cols // 2) * d + fy * (r - rows // 2) * d))
            img = np.fft.irfft2(np.fft.rfft2(v, axes=(0, 1)) * phase, s=v.shape[:2], axes=(0, 1))
            out += img[pad:pad + h, pad:pad + w]
    return (out / (rows * cols)).astype(np.float32)


def fourier_figures(n):
    """Ng's Fourier slice against the separable path and per-view shifting, 9×9 views of n²."""
    rng = np.random.default_rng(2)
    views = rng.random((9, 9, n, n, 3), dtype=np.float32)
    lf = vrr.LightField(views, 5.0, 1.0 / (50 / 36 * n), 2.0)
    d = float(lf.disparity_px(1.5))
    t0 = time.perf_counter()
    ng = FourierSlice(views)
    prep = time.perf_counter() - t0
    fast = Refocuser(lf, threads=1)
    opts = {"focus_m": 1.5, "aperture_mm": 45.0, "aperture": "square"}  # every view
    t_ng = timed(lambda: ng.refocus(d), 3)
    t_fast = timed(lambda: fast.refocus(**opts), 3)
    t_plain = timed(lambda: shift_and_add(lf, **opts), 1)
    got, sep, plain = ng.refocus(d), fast.refocus(**opts), shift_and_add(lf, **opts)
    band = fourier_shift_and_add(views, d)
    m = MARGIN

    def err(a, b):
        e = (a - b)[m:-m, m:-m]
        return f"max {np.abs(e).max():.1e}, RMS {np.sqrt(np.mean(e ** 2)):.1e}"

    print(f"\nNg's Fourier slice, 9×9 views of {n}×{n} RGB (noise, the hardest content), all 81 "
          f"views: 4-D spectrum {ng.spectrum.nbytes / 2**20:.0f} MiB complex64 (P = {ng.p} per "
          f"grid side; for 512² it would be "
          f"{ng.spectrum.nbytes * ((512 + 16) / (n + 16)) ** 2 / 2**30:.1f} GiB), prepared in "
          f"{prep:.1f} s\n")
    print("| refocus, every view | s | vs per-view shift | against band-limited per-view "
          "shifting | against vrr's per-view (linear) shift |")
    print("|---|---|---|---|---|")
    print(f"| Fourier slice (Ng 2005, 4×4 Kaiser–Bessel) | {t_ng:.3f} | {t_plain / t_ng:.1f}× | "
          f"{err(got, band)} | {err(got, plain)} |")
    print(f"| Refocuser (separable, compiled, 1 thread) | {t_fast:.3f} | {t_plain / t_fast:.1f}× | "
          f"{err(sep, band)} | {err(sep, plain)} |")
    print(f"| shift_and_add (per-view linear shift) | {t_plain:.3f} | 1.0× | {err(plain, band)} "
          "| 0 |")


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def new_view_figures(lf, depth, x, y, repeats=7):
    """Prepared lumigraph views: the compiled pass (vrr.lightfield.warp) against the former
    NumPy passes (benchmarks/lumigraph_numpy.py), medians of ``repeats``, in alternation."""
    import subprocess
    import sys

    from lumigraph_numpy import NumpyLumigraph

    load = ("import time; t = time.perf_counter(); import numpy as np, vrr; "
            "lf = vrr.LightField(np.ones((3, 3, 8, 8, 3), np.float32), 1.0, 0.01, 2.0); "
            "vrr.lumigraph_view(lf, x_mm=0.5, y_mm=0.5, depth_m=np.ones((8, 8))); "
            "print(time.perf_counter() - t)")
    t_load = float(subprocess.run([sys.executable, "-c", load], capture_output=True, text=True,
                                  check=True).stdout)
    t0 = time.perf_counter()
    first_call = lumigraph_view(lf, x_mm=x, y_mm=y, depth_m=depth)
    t_once = time.perf_counter() - t0
    t_once_again = median_time(lambda: lumigraph_view(lf, x_mm=x, y_mm=y, depth_m=depth), 1)
    viewers = {"compiled, 1 thread": LumigraphViewer(lf, depth_m=depth),
               "compiled, 2 threads": LumigraphViewer(lf, depth_m=depth, threads=2),
               "NumPy (former)": NumpyLumigraph(lf, depth_m=depth)}
    first, again, other = {}, {name: [] for name in viewers}, {}
    for name, viewer in viewers.items():
        t0 = time.perf_counter()
        viewer.view(x_mm=x, y_mm=y)
        first[name] = time.perf_counter() - t0
    for _ in range(repeats):  # the viewers in alternation: the machine's load is shared alike
        for name, viewer in viewers.items():
            t0 = time.perf_counter()
            viewer.view(x_mm=x, y_mm=y)
            again[name].append(time.perf_counter() - t0)
    for name, viewer in viewers.items():
        other[name] = median_time(lambda v=viewer: v.view(x_mm=-3.0, y_mm=1.5), 1)
    base = viewers["NumPy (former)"]
    same = max(float(np.abs(v.view(x_mm=x, y_mm=y) - base.view(x_mm=x, y_mm=y)).max())
               for v in list(viewers.values())[:2])
    same_once = float(np.abs(first_call - viewers["compiled, 1 thread"].view(x_mm=x, y_mm=y)
                             ).max())
    t_base = float(np.median(again["NumPy (former)"]))
    print(f"\n| one new view, 9×9 views of {lf.width}² (medians of {repeats}, in alternation) | "
          "first view (s) | a new view after that (s) | vs NumPy | a view needing "
          f"{len(viewers['compiled, 1 thread'].own_maps)} maps in all (s) |")
    print("|---|---|---|---|---|")
    for name in viewers:
        t = float(np.median(again[name]))
        print(f"| LumigraphViewer, {name} | {first[name]:.3f} | {t:.3f} | {t_base / t:.1f}× | "
              f"{other[name]:.3f} |")
    print(f"| lumigraph_view, one call (given depth; warps what it needs), twice | "
          f"{t_once:.3f}, {t_once_again:.3f} | | | |")
    print(f"\nA fresh process: `import vrr` and a first lumigraph view of 3×3 views of 8² (numba's "
          f"cached loops loaded: `import numba` and the kernels) {t_load:.2f} s")
    print(f"\ncompiled − NumPy: max |difference| {same:.1e}; LumigraphViewer − lumigraph_view: "
          f"{same_once:.1e}")
    print("\n| other new views | s |\n|---|---|")


def speed_figures(quick):
    from functools import partial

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
    t0 = time.perf_counter()
    fast.refocus(focus_m=focus, aperture_mm=aperture)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    strips = NumpyStrips(lf)
    prep_strips = time.perf_counter() - t0

    def scipy_plain(aperture_mm=aperture, shape="disc"):
        weights = aperture_views(lf, aperture_mm=aperture_mm, aperture=shape)
        out = np.zeros((n, n, 3), np.float32)
        for r in range(9):
            for c in range(9):
                if weights[r, c] > 0:
                    out += weights[r, c] * nd_shift(views[r, c], ((r - 4) * d, (c - 4) * d, 0),
                                                    order=1, mode="nearest")
        return out

    print(f"prepare once: Refocuser {prep:.2f} s (loading numba and its compiled loop, from "
          f"numba's cache if it was compiled before, else compiling it; nothing copied), then "
          f"its first refocus {first:.3f} s; the NumPy strips {prep_strips:.2f} s (views padded "
          f"by {strips.pad} px on every side, {strips.padded.nbytes / 2**20:.0f} MiB); "
          f"disparity of the focus {d:+.2f} px per view step")
    print("\n| aperture | views | Refocuser, 1 thread (s) | Refocuser, 2 threads (s) | "
          "NumPy strips, the path it replaced (s) | shift_and_add, per-view NumPy shift (s) | "
          "scipy.ndimage.shift per view (s) | Refocuser vs NumPy strips, vs per-view shift | "
          "max |Refocuser − shift_and_add| |")
    print("|---|---|---|---|---|---|---|---|---|")
    for a, shape in ((aperture, "disc"), (45.0, "square"), (aperture, "gaussian")):
        inside = int((aperture_views(lf, aperture_mm=a, aperture=shape) > 0).sum())
        opts = {"focus_m": focus, "aperture_mm": a, "aperture": shape}
        fast.threads = 1
        t1 = timed(partial(fast.refocus, **opts), 5)
        fast.threads = 2
        t2 = timed(partial(fast.refocus, **opts), 5)
        t_strips = timed(partial(strips.refocus, **opts), 3)
        t_numpy = timed(partial(shift_and_add, lf, **opts), 1 if quick else 2)
        t_scipy = timed(partial(scipy_plain, a, shape), 1)
        err = np.abs(fast.refocus(**opts) - shift_and_add(lf, **opts)).max()
        best = min(t1, t2)
        print(f"| {shape} {a:g} mm | {inside} | {t1:.3f} | {t2:.3f} | {t_strips:.3f} | "
              f"{t_numpy:.3f} | {t_scipy:.3f} | {t_strips / best:.1f}×, {t_numpy / best:.1f}× | "
              f"{err:.1e} |")
    depth = np.full((n, n), 2.5, np.float32)
    depth[:, : n // 2] = 1.2
    x, y = 2.5, -2.5
    new_view_figures(lf, depth, x, y)
    t_levoy = timed(lambda: levoy_view(lf, x_mm=x, y_mm=y), 3)
    t_levoy_z = timed(lambda: levoy_view(lf, x_mm=x, y_mm=y, z_mm=300.0), 1)
    t_bilinear = timed(lambda: bilinear_view(lf, x_mm=x, y_mm=y), 3)
    print(f"| Levoy–Hanrahan on the camera plane | {t_levoy:.3f} |")
    print(f"| Levoy–Hanrahan 300 mm off the plane (per-pixel (s, t), resampling) | "
          f"{t_levoy_z:.3f} |")
    print(f"| bilinear of 4 | {t_bilinear:.3f} |")
    fourier_figures(n // 2)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller, fewer cases")
    parser.add_argument("--speed", action="store_true", help="the speed section (4.) alone")
    parser.add_argument("--new-views", action="store_true",
                        help="only the new-view speed figures (9×9 views of 512²)")
    args = parser.parse_args()
    if args.new_views:
        n = 256 if args.quick else 512
        views = np.random.default_rng(1).random((9, 9, n, n, 3), dtype=np.float32)
        depth = np.full((n, n), 2.5, np.float32)
        depth[:, : n // 2] = 1.2
        new_view_figures(vrr.LightField(views, 5.0, 1.0 / (50 / 36 * n), 2.0), depth, 2.5, -2.5)
        return
    print(f"# vrr light-field benchmark ({platform.machine()}, {os.cpu_count()} CPUs, "
          f"numpy {np.__version__}, load average {os.getloadavg()[0]:.1f})")
    if args.speed:
        speed_figures(args.quick)
        return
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
