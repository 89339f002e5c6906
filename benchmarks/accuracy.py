"""Benchmark: the accuracy–time study — what each fast-path shortcut costs against ground truth.

Run by hand (not part of the test suite); it needs matplotlib, which is **not** a vrr dependency::

    pip install matplotlib                  # benchmark only
    python benchmarks/accuracy.py           # full study: rewrites docs/accuracy.md and
                                            # docs/accuracy_pareto.png (about 7 min, 2 cores)
    python benchmarks/accuracy.py --quick   # smoke run on 64 px scenes, written to --out
                                            # (default: a temporary folder), docs/ untouched

What is compared
----------------
Ground truth: :func:`vrr.methods.reference.render_reference` on
:class:`vrr.scenes.layers.LayeredScene` scenes (accumulation over the pupil, geometric optics), the
mean of two randomised replicas (``seed`` 1 and 2, ``--rays`` pupil points each, one wavelength per
ray drawn from each channel's spectral weight, i.e. the full spectrum). Half their difference has
the same spread as the reference's own error: its PSNR, max and edge error are reported as the
*reference noise*, and differences below it mean nothing.

Fast path: exactly what :func:`vrr.methods.slices.simulate` does —
:class:`vrr.optics.psf.KernelBank` kernels (pixel-integrated diffraction PSFs of the eye, LCA
on, patient view) and :func:`vrr.engine.composite.render_slices` — on the flattened RGB-D scene
(``LayeredScene.flatten()``), with each setting changed:

- ``step_d``: slice spacing 1/2, 1/4, 1/8 (vrr's default), 1/16, 1/32 D;
- ``crop_energy``: 0.99, 0.999 (default), 0.9999, 1 (no crop);
- wavelengths per channel: ``spectral`` (default: 31 wavelengths, 400–700 nm in 10 nm steps,
  weighted by :func:`vrr.color.srgb_channel_weights`), ``3`` (each channel's weight cut into 3
  strata of equal weight, each traced at its weighted-mean wavelength with weight 1/3), ``1``
  (each channel monochromatic at its weighted-mean wavelength): the nodes of ``simulate``'s
  ``wavelengths_per_channel`` option (:func:`vrr.color.channel_wavelengths`, which
  :func:`spectral_nodes` returns; it carries the same rule for older checkouts) handed to
  ``KernelBank``;
- PSF precision: ``single`` (complex64 FFTs, the default) or ``double``, set on the bank's
  ``precision`` as ``simulate(quality=...)`` sets it from its preset (``simulate`` has no
  separate precision option). Compositing is float32 always;
- methods: the slicing engine's settings above, and each other image method of
  ``vrr.methods.METHODS`` (potmesil, rokita, shinya) at its defaults with 1/8 D bins and 0.999
  crops where it takes them, the eye given as :class:`vrr.optics.eye_optics.EyeOptics`.

The settings 1/8 D and 0.999 with 1, 3 and 31 wavelengths per channel are checked to reproduce
``simulate()`` to float32 round-off (``simulate(wavelengths_per_channel=1 | 3 | 'spectral')``).

Time: per scene, the cost a cold ``simulate()`` call pays — the PSF kernels of the slices the
render asks for plus the compositing. Each slice kernel is computed once per (wavelength set,
precision), with the PSF engine's caches emptied before each set, and its time is recorded;
FFTs are single-threaded (``workers=1``), so that other work on a shared machine disturbs the
numbers less. A setting's time is the sum of the recorded times of the kernels it uses plus its
own compositing time (the best of :data:`RENDER_REPEATS` renders). The eye's best-focus search
(shared by every setting, cached) is excluded. Reported times are sums over the study scenes;
kernel times are single measurements, so ties within ~10 % are noise.

Errors, per scene, against the reference (both clipped to [0, 1] and sRGB-encoded: the image as
shown, peak 1):

- PSNR (dB) over all pixels and channels;
- max error: the largest |Δ| of any pixel and channel;
- edge RMSE: the RMS error over the *edge band*, the pixels within ``--band`` px (default 6,
  Euclidean) of a depth discontinuity of the flattened scene — a pixel whose vergence differs
  from a 4-neighbour's by more than 0.1 D (a tilted plane's neighbours differ by < 0.03 D);
- ΔE2000: CIEDE2000 between the two images in CIELAB (linear sRGB → XYZ → L*a*b*, D65, via
  colour-science), mean over the pixels.

Scenes (1′ pixels unless said otherwise; measured eye ``wavefronts/isetbio_eye2.csv``, 6 mm
pupil, fixating as stated so ``simulate``'s accommodation rule applies): *sharp occluder* (a
textured bar at 0.5 m, fixated, in front of a wall at 1 m: +1 D), *blurred occluder* (the same,
fixating the wall: the bar is at −1 D), *tilted plane* (0.4 m at the left to 2 m at the right,
fixating ∞: −2.5 … −0.5 D), *deep* (ground from 0.25 m at the bottom to ∞ at the top with a
box at 0.3 m, fixating 0.5 m: −2 … +2 D; 2′ pixels). Controls, not in the totals: one textured
plane in focus (ΔD = 0) and 1 D out of focus, accommodation given so the plane lies on a slice
centre at every step — their error is only the missing diffraction of the reference plus the
kernel crop (and, in the study scenes, the same diffraction difference sits under every setting).
Gap scenes, only for the occlusion gap and not in the totals: the bar 0.375 D in front of the wall
(at 0.727 m), fixated and blurred — an occluding edge whose jump lies between the 0.25 D default
gap and 0.5 D, which a 0.5 D gap would blend instead of occluding.

Where the reference is no ground truth: it has no diffraction. At 6 mm the Airy disc is
0.22 mrad (0.77′, under a pixel) and geometric blur dominates beyond |ΔD| ≈ 0.04 D
(:func:`vrr.methods.reference.diffraction_defocus_d`); the in-focus parts (the bar of *sharp
occluder*, the wall of *blurred occluder*, a band of *deep*) are where the two differ by the eye's
diffraction PSF, and the in-focus control measures how much.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("benchmarks/accuracy.py needs matplotlib for the Pareto plot: pip install matplotlib "
          "(benchmark only, not a vrr dependency)", file=sys.stderr)
    raise SystemExit(2) from None

import numpy as np
import scipy

import vrr
from vrr.color import CHANNEL_WAVELENGTHS_NM, colour_science, encode, srgb_channel_weights
from vrr.engine.composite import render_slices
from vrr.methods.compare import vergence_edge_band
from vrr.methods.reference import diffraction_blur_mrad, diffraction_defocus_d, render_reference
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.optics.focus import defocus_map, eye_state
from vrr.optics.psf import ARCMIN, KernelBank
from vrr.scenes import layers as L

ROOT = Path(__file__).resolve().parents[1]
EYE_FILE = "wavefronts/isetbio_eye2.csv"
PUPIL_MM = 6.0
STEPS = (1 / 2, 1 / 4, 1 / 8, 1 / 16, 1 / 32)
CROPS = (0.99, 0.999, 0.9999, 1.0)
WAVELENGTHS = (1, 3, "spectral")
PRECISIONS = ("single", "double")
BASELINE = (1 / 8, 0.999, "spectral", "single")
#: Vergence jump between 4-neighbours (D) that makes a depth discontinuity.
EDGE_JUMP_D = 0.1
WORKERS = 1
#: Compositing is timed as the best of this many renders (kernels: their one computation).
RENDER_REPEATS = 3
#: The most accurate setting of the grid.
FINEST = (1 / 32, 1.0, "spectral", "single")
#: Differences in mean PSNR (dB) and mean ΔE₀₀ below which two settings count as equally good
#: (the Pareto front keeps the faster one): well above the reference noise, well below what a
#: viewer sees.
PARETO_TOLERANCE = (0.05, 0.01)
#: Relative time difference below which two settings count as equally fast (kernel times are
#: single measurements on a shared machine).
TIME_TIE = 0.10
#: Image size for the extrapolated time column: kernels as measured, compositing scaled by the
#: pixel count (FFT work grows a little faster than that, so it is a lower bound).
LARGE_PX = 1024 * 1024
#: Occlusion gaps (D) tried at the default setting (vrr's default: 0.25 D).
GAPS = (0.25, 0.5, 1.0)
#: Depth jump (D) of the gap scenes' occluding edge: between the default gap and 0.5 D.
SHALLOW_JUMP_D = 0.375


# --------------------------------------------------------------------------------------------
# Settings


@dataclass(frozen=True)
class Setting:
    step_d: float
    crop: float
    wavelengths: int | str   # 1, 3 or 'spectral'
    precision: str

    @property
    def label(self) -> str:
        step = f"1/{round(1 / self.step_d)}"
        wl = "spec" if self.wavelengths == "spectral" else f"{self.wavelengths}wl"
        prec = "f32" if self.precision == "single" else "f64"
        return f"{step} D · {self.crop:g} · {wl} · {prec}"


def settings(quick: bool) -> list[Setting]:
    """The grid: every step × crop × wavelength set in single precision, and double precision
    for the spectral kernels at steps of 1/2–1/8 D (float64 changes the kernels by ~1e-7 of their
    peak; finer steps would only repeat that at the price of 100+ more float64 slice kernels)."""
    steps, crops = (STEPS[:3], CROPS[:2]) if quick else (STEPS, CROPS)
    out = [Setting(s, c, w, "single") for w in WAVELENGTHS for s in steps for c in crops]
    out += [Setting(s, c, "spectral", "double") for s in steps[:3] for c in crops]
    return out


def spectral_nodes(per_channel) -> tuple[np.ndarray, np.ndarray]:
    """Wavelengths (nm) and channel weights for ``per_channel`` wavelengths per sRGB channel.

    ``'spectral'``: vrr's default, :data:`CHANNEL_WAVELENGTHS_NM` with the sRGB channel weights.
    An integer m: each channel's weight over that grid, read as a distribution, is cut into m
    strata of equal weight (bins split where a stratum boundary falls inside them), and each
    stratum is traced at its weighted-mean wavelength with weight 1/m (m = 1: the channel's
    centroid wavelength). Returns ``(wavelengths (C·m,), weights (C, C·m))``, rows summing to 1.
    """
    try:
        from vrr.color import channel_wavelengths
    except ImportError:  # an older checkout: the same rule, here
        pass
    else:
        return channel_wavelengths(per_channel)
    wl = CHANNEL_WAVELENGTHS_NM
    w = srgb_channel_weights(wl)
    if per_channel == "spectral":
        return wl, w
    m = int(per_channel)
    nodes = []
    for ch in range(w.shape[0]):
        p = w[ch] / w[ch].sum()
        hi = np.cumsum(p)
        lo = hi - p
        for j in range(m):
            a, b = j / m, (j + 1) / m
            share = np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, None)
            nodes.append(float(np.sum(share * wl) / np.sum(share)))
    nodes = np.array(nodes)
    weights = np.zeros((w.shape[0], nodes.size))
    for ch in range(w.shape[0]):
        weights[ch, ch * m:(ch + 1) * m] = 1.0 / m
    return nodes, weights


def cold_caches() -> None:
    """Empty the PSF engine's caches (pupil grids, wavefronts, sizes): each kernel bank then
    starts as a fresh ``simulate()`` process would, not helped by the previous bank."""
    import vrr.optics.psf
    import vrr.wavefront.zernike

    for module in (vrr.optics.psf, vrr.wavefront.zernike):
        for obj in vars(module).values():
            if callable(getattr(obj, "cache_clear", None)):
                obj.cache_clear()


class TimedBank:
    """A :class:`KernelBank` that records how long each slice's kernels took to compute."""

    def __init__(self, eye, pitch_arcmin, per_channel, precision):
        wl, weights = spectral_nodes(per_channel)
        self.bank = KernelBank(eye, pupil_mm=PUPIL_MM, pixel_arcmin=pitch_arcmin,
                                weights=weights, wavelengths_nm=wl, lca=True, keep_tilt=False,
                                sce=False, max_memory_bytes=None, workers=WORKERS)
        # complex64 FFTs by default (what simulate and its presets use); the study also tries
        # complex128, set on the bank as simulate(quality=...) sets a preset's precision.
        self.bank.precision = precision
        self.times: dict[float, float] = {}
        self.used: set[float] = set()
        self.spent = 0.0

    def __call__(self, d, channel):
        key = round(float(d), 9)
        self.used.add(key)
        if key not in self.bank.sizes:
            t0 = time.perf_counter()
            self.bank.kernels(d)
            dt = time.perf_counter() - t0
            self.times[key] = dt
            self.spent += dt
        return self.bank(d, channel)


# --------------------------------------------------------------------------------------------
# Scenes


@dataclass
class Study:
    name: str
    scene: L.LayeredScene
    what: str
    focus_m: float | None = None
    accommodation_d: float | None = None
    control: bool = False
    gap_only: bool = False  # rendered only for the occlusion gap, not in the sweep or totals

    @property
    def focus(self) -> dict:
        if self.focus_m is not None:
            return {"focus_m": self.focus_m}
        return {"accommodation_d": self.accommodation_d}


def build_scenes(n: int) -> list[Study]:
    arcmin = ARCMIN
    wall = L.texture("astronaut", shape=(n, n))
    coffee = L.texture("coffee", shape=(n, n))
    c0, c1 = int(0.375 * n), int(0.625 * n)

    def bar_scene(depth_m=0.5):
        return L.layered_scene([L.bar((n, n), depth_m=depth_m, columns=(c0, c1), rgb=coffee,
                                      name="bar"),
                                L.plane(wall, depth_m=1.0, name="wall")],
                               pixel_pitch_rad=arcmin)

    shallow = 1 / (1 + SHALLOW_JUMP_D)  # the bar SHALLOW_JUMP_D in front of the wall at 1 m

    box = np.zeros((n, n), bool)
    box[int(0.3 * n):int(0.6 * n), int(0.55 * n):int(0.85 * n)] = True
    deep = L.layered_scene(
        [L.occluder((n, n), depth_m=0.3, mask=box, rgb=coffee, name="box"),
         L.tilted_plane(L.texture("brick", shape=(n, n)), depth_first_m=math.inf,
                        depth_last_m=0.25, along="rows", name="ground")],
        pixel_pitch_rad=2 * arcmin)
    tilted = L.layered_scene(
        [L.tilted_plane(L.texture("chelsea", shape=(n, n)), depth_first_m=0.4,
                        depth_last_m=2.0, name="receding plane")], pixel_pitch_rad=arcmin)
    plane = L.layered_scene([L.plane(wall, depth_m=1.0, name="wall")], pixel_pitch_rad=arcmin)
    return [
        Study("sharp occluder", bar_scene(), "bar at 0.5 m fixated, wall at 1 m (+1 D)",
              focus_m=0.5),
        Study("blurred occluder", bar_scene(), "bar at 0.5 m (−1 D), wall at 1 m fixated",
              focus_m=1.0),
        Study("tilted plane", tilted, "0.4 m (left) to 2 m (right), fixating ∞ (−2.5…−0.5 D)",
              focus_m=math.inf),
        Study("deep", deep, "ground 0.25 m (bottom) to ∞ (top), box at 0.3 m, fixating 0.5 m "
              "(−2…+2 D), 2′ pixels", focus_m=0.5),
        Study("control: plane in focus", plane, "one plane at 1 m, A = 1 D (ΔD = 0)",
              accommodation_d=1.0, control=True),
        Study("control: plane at −1 D", plane, "one plane at 1 m, A = 0 D (ΔD = −1 D)",
              accommodation_d=0.0, control=True),
        Study("gap: shallow sharp occluder", bar_scene(shallow),
              f"bar at {shallow:.3f} m fixated, wall at 1 m (+{SHALLOW_JUMP_D:g} D)",
              focus_m=shallow, gap_only=True),
        Study("gap: shallow blurred occluder", bar_scene(shallow),
              f"bar at {shallow:.3f} m (−{SHALLOW_JUMP_D:g} D), wall at 1 m fixated",
              focus_m=1.0, gap_only=True),
    ]


def swept(studies) -> list[str]:
    """Names of the study scenes the settings are swept on and totalled over."""
    return [s.name for s in studies if not (s.control or s.gap_only)]


def smallest_jump(depth_m) -> float:
    """The smallest vergence jump (D) between 4-neighbours that counts as a depth edge."""
    with np.errstate(divide="ignore"):
        v = 1.0 / np.asarray(depth_m, dtype=np.float64)
    jumps = np.concatenate([np.abs(np.diff(v, axis=0)).ravel(),
                            np.abs(np.diff(v, axis=1)).ravel()])
    jumps = jumps[jumps > EDGE_JUMP_D]
    return float(jumps.min()) if jumps.size else math.nan


# --------------------------------------------------------------------------------------------
# Metrics


def _lab(linear_rgb):
    xyz = colour_science().RGB_to_XYZ(np.clip(linear_rgb, 0.0, 1.0).astype(np.float64), "sRGB",
                            apply_cctf_decoding=False)
    return colour_science().XYZ_to_Lab(xyz, colour_science().RGB_COLOURSPACES["sRGB"].whitepoint)


def psnr_of(diff) -> float:
    mse = float(np.mean(diff * diff))
    return 10.0 * math.log10(1.0 / mse) if mse > 0 else math.inf


def metrics(img, ref, band, ref_lab=None) -> dict:
    a = encode(np.clip(img, 0.0, 1.0), "srgb").astype(np.float64)
    b = encode(np.clip(ref, 0.0, 1.0), "srgb").astype(np.float64)
    d = a - b
    mse = float(np.mean(d * d))
    sq = np.sum(d * d, axis=-1)  # per pixel, over channels
    out = {"psnr": 10.0 * math.log10(1.0 / mse) if mse > 0 else math.inf,
           "max": float(np.abs(d).max()),
           "edge": float(np.sqrt(np.mean(d[band] ** 2))) if band.any() else math.nan,
           # share of the squared error inside the edge band, and the PSNR outside it
           "band_share": float(sq[band].sum() / sq.sum()) if band.any() and sq.sum() > 0
           else 0.0,
           "psnr_out": psnr_of(d[~band]) if (~band).any() else math.nan}
    ref_lab = _lab(ref) if ref_lab is None else ref_lab
    out["de"] = float(np.mean(colour_science().difference.delta_E(_lab(img), ref_lab,
                                                        method="CIE 2000")))
    return out


# --------------------------------------------------------------------------------------------
# The run


def machine() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    try:
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "vrr", "benchmarks"],
                               cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split("\n")
        dirty = sorted(line[3:] for line in dirty if line.strip())
    except (OSError, subprocess.CalledProcessError):
        dirty = []
    if dirty:
        commit += f" (with uncommitted changes in the shared checkout: {', '.join(dirty)})"
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu, "cores": f"{usable} usable ({os.cpu_count()} logical)",
            "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "colour-science": colour_science().__version__,
            "matplotlib": matplotlib.__version__, "vrr": vrr.__version__,
            "os": f"{platform.system()} {platform.release()}", "vrr commit": commit,
            "load average at start (1, 5, 15 min)":
                ", ".join(f"{x:.2f}" for x in os.getloadavg()),
            "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")}


def other_methods() -> dict:
    """The image-based methods of ``vrr.methods.METHODS`` besides the slices (studied through
    their settings above) and the reference (the ground truth itself)."""
    from vrr.methods import METHODS

    return {name: fn for name, fn in METHODS.items() if name not in ("slices", "reference")}


def run_method(fn, study, eye, flat, ref, band, ref_lab) -> dict:
    """One method at its defaults, with 1/8 D bins and 0.999 crops where it takes them."""
    import inspect

    from vrr.optics.eye_optics import EyeOptics

    optics = EyeOptics(eye, pupil_mm=PUPIL_MM, workers=WORKERS, **study.focus)
    cold_caches()
    params = inspect.signature(fn).parameters
    kw = {k: v for k, v in (("step_d", BASELINE[0]), ("crop_energy", BASELINE[1]),
                            ("workers", WORKERS)) if k in params}
    t0 = time.perf_counter()  # kernels are computed lazily: inside the timing, as for the grid
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        img = fn(flat, optics, **kw)
    t = time.perf_counter() - t0
    m = metrics(np.asarray(img, dtype=np.float32), ref, band, ref_lab)
    m.update(time=t, kwargs=", ".join(f"{k}={v:g}" for k, v in kw.items()))
    return m


def check_against_simulate(study, eye, flat, s: Setting, img) -> None:
    """The script's render of setting ``s`` must be what ``simulate()`` gives for it."""
    import inspect

    kw = {}
    if s.wavelengths != "spectral":
        if "wavelengths_per_channel" not in inspect.signature(simulate).parameters:
            return
        kw["wavelengths_per_channel"] = s.wavelengths
    sim = simulate(flat, eye, pupil_mm=PUPIL_MM, step_d=s.step_d, crop_energy=s.crop,
                   workers=WORKERS, **kw, **study.focus)
    diff = float(np.abs(sim - img).max())
    if diff > 1e-5:
        raise SystemExit(f"{study.name}, {s.label}: differs from simulate() by {diff:.2e}; "
                         "the script no longer mirrors simulate")


def run_scene(study: Study, grid, eye, rays, band_px, methods, log) -> dict:
    flat = study.scene.flatten()
    a, _, _ = eye_state(eye, pupil_mm=PUPIL_MM, **study.focus)
    dmap = defocus_map(flat.depth_m, a)
    band = vergence_edge_band(dmap, width_px=band_px, jump_d=EDGE_JUMP_D)  # ΔD's jumps: 1/z's
    min_jump = smallest_jump(flat.depth_m)
    t0 = time.perf_counter()
    reps = [render_reference(study.scene, eye, pupil_mm=PUPIL_MM, n_pupil=rays, seed=s,
                             **study.focus) for s in (1, 2)]
    t_ref = time.perf_counter() - t0
    ref = 0.5 * (reps[0] + reps[1])
    ref_lab = _lab(ref)
    noise = metrics(reps[0], ref, band, ref_lab)  # r1 − mean = (r1 − r2)/2: the mean's error
    log(f"  reference: 2 × {rays} rays in {t_ref:.1f} s; its noise: PSNR {noise['psnr']:.1f} dB, "
        f"max {noise['max']:.4f}, edge {noise['edge']:.4f}, ΔE00 {noise['de']:.3f}")
    pitch = study.scene.pixel_pitch_rad / ARCMIN
    banks = {}
    rows = {}
    if study.gap_only:
        grid, methods = (), {}
        banks[(BASELINE[2], BASELINE[3])] = TimedBank(eye, pitch, BASELINE[2], BASELINE[3])
    for s in grid:
        key = (s.wavelengths, s.precision)
        if key not in banks:
            cold_caches()
            banks[key] = TimedBank(eye, pitch, s.wavelengths, s.precision)
        bank = banks[key]
        bank.used, bank.spent = set(), 0.0
        t_render = math.inf
        for _ in range(RENDER_REPEATS):  # the first also computes the kernels it lacks
            spent = bank.spent
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                img = render_slices(flat.rgb, dmap, bank, step_d=s.step_d,
                                    depth_order="descending", occlusion_gap_d=0.25,
                                    shared_kernel=False, crop_energy=s.crop, workers=WORKERS)
            t_render = min(t_render, time.perf_counter() - t0 - (bank.spent - spent))
        t_psf = sum(bank.times[k] for k in bank.used)
        m = metrics(img, ref, band, ref_lab)
        m.update(t_psf=t_psf, t_render=t_render, time=t_psf + t_render, slices=len(bank.used))
        rows[s] = m
        if (s.step_d, s.crop, s.precision) == (BASELINE[0], BASELINE[1], BASELINE[3]):
            check_against_simulate(study, eye, flat, s, img)
    # Not a time trade, but an accuracy setting of the same engine: the occlusion gap.
    gaps = {}
    bank = banks[(BASELINE[2], BASELINE[3])]
    for gap in GAPS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            img = render_slices(flat.rgb, dmap, bank, step_d=BASELINE[0],
                                depth_order="descending", occlusion_gap_d=gap,
                                shared_kernel=False, crop_energy=BASELINE[1], workers=WORKERS)
        gaps[gap] = metrics(img, ref, band, ref_lab)
    done = {}
    for name, fn in methods.items():
        if isinstance(fn, Exception):
            done[name] = f"does not import: {type(fn).__name__}: {fn}"
            continue
        try:
            done[name] = run_method(fn, study, eye, flat, ref, band, ref_lab)
        except Exception as exc:  # a method still being written must not stop the study
            done[name] = f"failed: {type(exc).__name__}: {exc}"
        r = done[name]
        log(f"  method {name}: " + (r if isinstance(r, str) else
                                    f"PSNR {r['psnr']:.1f} dB, edge {fmt(r['edge'], '.4f')}, "
                                    f"ΔE00 {r['de']:.3f}, {r['time']:.2f} s"))
    return {"rows": rows, "methods": done, "gaps": gaps, "noise": noise, "t_ref": t_ref,
            "band_px": int(band.sum()), "min_jump": min_jump,
            "pixels": band.size, "a": a,
            "vergence": (float((a - dmap).min()), float((a - dmap).max()))}


def aggregate(results, studies, grid) -> dict:
    """Per setting: time summed over the study scenes; errors averaged (max: the largest)."""
    names = swept(studies)
    edged = [n for n in names if results[n]["band_px"] > 0]
    out = {}
    for s in grid:
        r = [results[n]["rows"][s] for n in names]
        large = sum(x["t_psf"] + x["t_render"] * LARGE_PX / results[n]["pixels"]
                    for n, x in zip(names, r, strict=True))
        out[s] = {"time": sum(x["time"] for x in r), "t_psf": sum(x["t_psf"] for x in r),
                  "t_large": large,
                  "t_render": sum(x["t_render"] for x in r),
                  "psnr": float(np.mean([x["psnr"] for x in r])),
                  "psnr_min": min(x["psnr"] for x in r),
                  "max": max(x["max"] for x in r),
                  "edge": float(np.mean([results[n]["rows"][s]["edge"] for n in edged])),
                  "de": float(np.mean([x["de"] for x in r]))}
    return out


def method_aggregates(results, studies, methods) -> dict:
    """Per method that ran on every study scene: mean PSNR and ΔE₀₀, total time."""
    names = swept(studies)
    out = {}
    for m in methods:
        rs = [results[n]["methods"].get(m) for n in names]
        if all(isinstance(r, dict) for r in rs):
            out[m] = {"psnr": float(np.mean([r["psnr"] for r in rs])),
                      "de": float(np.mean([r["de"] for r in rs])),
                      "time": sum(r["time"] for r in rs)}
    return out


def _nominally_cheaper(sa: Setting, sb: Setting) -> bool:
    """``sa`` asks for no more work than ``sb`` in any setting (and they differ)."""
    count = {1: 1, 3: 3, "spectral": 31}
    return (sa != sb and count[sa.wavelengths] <= count[sb.wavelengths]
            and sa.step_d >= sb.step_d and sa.crop <= sb.crop
            and (sa.precision == "single" or sb.precision == "double"))


def dominates(a: dict, b: dict, key: str, sa: Setting | None = None,
              sb: Setting | None = None) -> bool:
    """``a`` is at least as good as ``b`` on mean PSNR and mean ΔE₀₀ (within
    :data:`PARETO_TOLERANCE`) and either clearly faster (by more than :data:`TIME_TIE`) or tied
    on time while asking for no more work in any setting: b is then not worth its time."""
    tol_db, tol_de = PARETO_TOLERANCE
    if not (a["psnr"] >= b["psnr"] - tol_db and a["de"] <= b["de"] + tol_de):
        return False
    if a[key] * (1 + TIME_TIE) < b[key]:
        return True
    tied = a[key] <= b[key] * (1 + TIME_TIE) and b[key] <= a[key] * (1 + TIME_TIE)
    return tied and sa is not None and sb is not None and _nominally_cheaper(sa, sb)


def pareto(agg, key="time") -> list[Setting]:
    """Settings no other one dominates (:func:`dominates`), fastest first."""
    front = [s for s in agg
             if not any(dominates(agg[t], agg[s], key, t, s) for t in agg if t != s)]
    return sorted(front, key=lambda s: (agg[s][key], -agg[s]["psnr"]))


def plot(agg, front, baseline, path: Path, title: str, magg=None):
    fig, axes = plt.subplots(1, 2, figsize=(12, 6.2), constrained_layout=True)
    markers = {1: "v", 3: "s", "spectral": "o"}
    step_colours = dict(zip(STEPS, ["#d62728", "#ff7f0e", "#2ca02c", "#1f77b4", "#9467bd"],
                            strict=True))
    for ax, key, label in ((axes[0], "psnr", "mean PSNR over the scenes, dB (higher is better)"),
                           (axes[1], "de", "mean CIEDE2000 ΔE₀₀ (lower is better)")):
        for s, r in agg.items():
            ax.scatter(r["time"], r[key], marker=markers[s.wavelengths],
                       facecolors=step_colours[s.step_d] if s.precision == "single" else "none",
                       edgecolors=step_colours[s.step_d], s=20 + 60 * (s.crop - 0.99) / 0.01,
                       alpha=0.8, linewidths=1.0)
        xs = [agg[s]["time"] for s in front]
        ys = [agg[s][key] for s in front]
        ax.plot(xs, ys, "-", color="black", lw=0.8, zorder=0)
        ax.scatter(xs, ys, s=140, facecolors="none", edgecolors="black", linewidths=1.2,
                   zorder=4)
        for i, s in enumerate(front, start=1):
            ax.annotate(str(i), (agg[s]["time"], agg[s][key]), fontsize=8, weight="bold",
                        xytext=(6, -12 if key == "psnr" else 6), textcoords="offset points")
        b = agg[baseline]
        ax.scatter([b["time"]], [b[key]], marker="*", s=220, color="gold", edgecolors="black",
                   zorder=5, label="vrr default (1/8 D · 0.999 · spectral · f32)")
        if magg:
            # Other methods: far below the grid's accuracy; drawn at the edge, value written.
            lo, hi = ax.get_ylim()
            for i, (m, r) in enumerate(magg.items()):
                v = r[key]
                below, above = v < lo, v > hi
                y = lo if below else hi if above else v
                ax.scatter([r["time"]], [y], marker="X", s=70, color="black", zorder=5,
                           clip_on=False)
                text = f"{m} ({v:.1f} dB)" if key == "psnr" else f"{m} (ΔE₀₀ {v:.2f})"
                ax.annotate(text + (" ↓" if below else " ↑" if above else ""), (r["time"], y),
                            fontsize=7, textcoords="offset points",
                            xytext=(5, 6 + 11 * i if below else -10 - 11 * i if above else 4))
            ax.set_ylim(lo, hi)
        ax.set_xscale("log")
        ax.set_xlabel("time summed over the 4 scenes, s (PSF kernels + compositing; log)")
        ax.set_title("numbers: the Pareto front's settings, as in docs/accuracy.md", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], ls="", marker="o", color=c, label=f"step 1/{round(1 / st)} D")
               for st, c in step_colours.items()]
    handles += [Line2D([], [], ls="", marker=m, color="grey",
                       label=("spectral (31 λ)" if w == "spectral" else f"{w} λ per channel"))
                for w, m in markers.items()]
    handles += [Line2D([], [], ls="", marker="o", mfc="none", color="grey",
                       label="hollow: float64 PSFs"),
                Line2D([], [], ls="", marker="o", color="grey", markersize=3,
                       label="size: crop energy 0.99 → 1"),
                Line2D([], [], color="black", marker="o", mfc="none", markersize=10,
                       label="Pareto front (time, PSNR, ΔE₀₀)"),
                Line2D([], [], ls="", marker="*", color="gold", mec="black", markersize=12,
                       label="vrr default")]
    if magg:
        handles.append(Line2D([], [], ls="", marker="X", color="black",
                              label="other methods (value in brackets; at the edge if off "
                                    "the scale)"))
    fig.legend(handles=handles, fontsize=8, loc="outside lower center", ncol=5, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt(x, spec):
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def write_markdown(path: Path, png: Path, info, args, studies, results, grid, agg, front,
                   elapsed, methods):
    names = swept(studies)
    gapped = [s.name for s in studies if s.gap_only]
    base = agg[Setting(*BASELINE)]
    lines = [
        "# Accuracy against time",
        "",
        f"<!-- written by benchmarks/accuracy.py; rerun it to regenerate (command: "
        f"`python benchmarks/accuracy.py{' ' + ' '.join(args.argv) if args.argv else ''}`) -->",
        "",
        "What each shortcut of the fast path (`vrr simulate`, the slicing engine) costs: its "
        "time, and its error against the ground-truth reference renderer (`vrr.methods.reference`, "
        "accumulation over the pupil) on layered scenes. How the study is made is in the "
        "docstring of `benchmarks/accuracy.py`; in short:",
        "",
        "- **Error** is measured on the displayed image (both clipped to [0, 1], sRGB-encoded, "
        "peak 1): PSNR (dB), the largest error of any pixel and channel, the RMS error in the "
        f"**edge band** (pixels within {args.band} px of a depth discontinuity of the flattened "
        f"scene, i.e. a vergence jump > {EDGE_JUMP_D} D between 4-neighbours), and the mean "
        "CIEDE2000 ΔE₀₀ (colour-science, CIELAB from linear sRGB, D65).",
        "- **Time** is what a cold `simulate()` pays for the setting: the PSF kernels of the "
        "slices it uses plus the compositing, single-threaded FFTs, summed over the "
        f"{len(names)} study scenes (the best-focus search, common to all, is left out).",
        f"- Eye `{EYE_FILE}`, {PUPIL_MM:g} mm pupil, chromatic aberration on; scenes "
        f"{args.size}×{args.size} px.",
        "",
        "## Machine",
        "",
    ]
    lines += [f"- {k}: {v}" for k, v in info.items()]
    lines += [f"- run time of the whole study: {elapsed / 60:.1f} min", ""]
    lines += ["## Scenes and the reference's own error", "",
              f"Reference: mean of two randomised replicas of {args.rays} pupil rays each. Its "
              "*noise* is measured as the error of one replica against the mean (which has the "
              "spread of the mean's own error): differences from the fast path smaller than it "
              "are not resolved.", "",
              "| scene | what | vergence range | edge band | reference time | ref. noise PSNR "
              "| max | edge RMSE | ΔE₀₀ |",
              "|---|---|---|---|---|---|---|---|---|"]
    for st in studies:
        r = results[st.name]
        n = r["noise"]
        lo, hi = r["vergence"]
        lines.append(f"| {st.name} | {st.what} | {lo:.2f}–{hi:.2f} D | "
                     f"{100 * r['band_px'] / r['pixels']:.0f} % | {r['t_ref']:.1f} s | "
                     f"{n['psnr']:.1f} dB | {n['max']:.4f} | {fmt(n['edge'], '.4f')} | "
                     f"{n['de']:.3f} |")
    lines += ["", "Both geometric and diffraction blur are present in the fast path, only "
              "geometric blur in the reference. At "
              f"{PUPIL_MM:g} mm the Airy disc is {diffraction_blur_mrad(PUPIL_MM):.2f} mrad "
              f"and geometric blur dominates beyond |ΔD| ≈ {diffraction_defocus_d(PUPIL_MM):.2f} "
              "D; the study scenes are mostly ≥ 0.5 D out of focus, except the fixated bar "
              "(*sharp occluder*), the fixated wall (*blurred occluder*) and the band of the "
              "ground near 0.5 m (*deep*).", ""]

    # Controls: the diffraction floor.
    lines += ["## What is diffraction and what is the method", "",
              "The controls are one plane on a slice centre, so slicing does nothing to them: "
              "their error is the kernel crop plus the diffraction the reference lacks (and the "
              "reference noise). With no crop it is diffraction alone; a 0.999 crop can score "
              "a little better than none, because it trims diffraction tails that the "
              "reference does not have.", "",
              "| control | setting | PSNR | max | ΔE₀₀ |", "|---|---|---|---|---|"]
    for st in studies:
        if not st.control:
            continue
        for crop in CROPS:
            s = Setting(1 / 8, crop, "spectral", "single")
            if s in results[st.name]["rows"]:
                r = results[st.name]["rows"][s]
                lines.append(f"| {st.name} | 1/8 D · crop {crop:g} · spectral | "
                             f"{r['psnr']:.1f} dB | {r['max']:.4f} | {r['de']:.3f} |")
    finest = Setting(*FINEST)
    if finest not in agg:  # --quick: the finest of its sub-grid
        finest = max((s for s in agg if s.wavelengths == "spectral"),
                     key=lambda s: (1 / s.step_d, s.crop, s.precision == "single"))
    ctrl = [st for st in studies if st.control]
    floor = {st.name: results[st.name]["rows"][Setting(*BASELINE)] for st in ctrl}
    lines += ["", "In each study scene, at the default setting and at the most accurate one "
              f"({finest.label}): the PSNR over the whole image and outside the edge band, the "
              "share of the squared error that lies in the band, and the edge RMSE. Outside "
              "the band the occluder scenes are single planes, so there the error should fall "
              "to the controls' level ("
              + ", ".join(f"{n}: {r['psnr']:.1f} dB" for n, r in floor.items())
              + " at the default): what remains above it is the method.", "",
              "| scene | setting | PSNR | PSNR outside the band | error in the band "
              "| edge RMSE | ΔE₀₀ |", "|---|---|---|---|---|---|---|"]
    for n in names:
        for label, s in (("default", Setting(*BASELINE)), ("finest", finest)):
            x = results[n]["rows"][s]
            lines.append(f"| {n} | {label} | {x['psnr']:.1f} dB | {fmt(x['psnr_out'], '.1f')} "
                         f"dB | {100 * x['band_share']:.0f} % of it in "
                         f"{100 * results[n]['band_px'] / results[n]['pixels']:.0f} % of the "
                         f"pixels | {fmt(x['edge'], '.4f')} | {x['de']:.3f} |")

    # One factor at a time.
    lines += ["", "## One setting at a time", "",
              "From the default (1/8 D · 0.999 · spectral · float32), one setting changed; "
              "errors are means over the study scenes (edge RMSE: over the scenes with depth "
              "edges), max error the largest; time summed.", "",
              "| changed | setting | time | kernels | compositing | 1 MP | × default time "
              "| mean PSNR | worst PSNR | max error | edge RMSE | ΔE₀₀ |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    b = Setting(*BASELINE)
    oat = [("step", Setting(st, b.crop, b.wavelengths, b.precision)) for st in STEPS]
    oat += [("crop", Setting(b.step_d, c, b.wavelengths, b.precision)) for c in CROPS]
    oat += [("wavelengths", Setting(b.step_d, b.crop, w, b.precision)) for w in WAVELENGTHS]
    oat += [("precision", Setting(b.step_d, b.crop, b.wavelengths, p)) for p in PRECISIONS]
    for what, s in oat:
        if s not in agg:
            continue
        r = agg[s]
        lines.append(f"| {what} | {s.label}{' (default)' if s == b else ''} | "
                     f"{r['time']:.2f} s | {r['t_psf']:.2f} s | {r['t_render']:.2f} s | "
                     f"{r['t_large']:.1f} s | {r['time'] / base['time']:.2f} | "
                     f"{r['psnr']:.2f} dB | "
                     f"{r['psnr_min']:.2f} dB | {r['max']:.4f} | {r['edge']:.4f} | "
                     f"{r['de']:.3f} |")

    # Pareto front.
    lines += ["", "## The Pareto front", "",
              f"![Pareto plot: time against error for every setting]({png.name})", "",
              "The front holds the settings that no other setting beats: one beats another "
              "when it is as good on both mean PSNR and mean ΔE₀₀ (within "
              f"{PARETO_TOLERANCE[0]} dB and {PARETO_TOLERANCE[1]} ΔE₀₀, below which two "
              f"settings count as equally good) and either more than {100 * TIME_TIE:.0f} % "
              "faster, or as fast within that and asking for no more work in any setting "
              "(step, crop, wavelengths, precision). Fastest first; every other setting is "
              "slower without being better. *1 MP* is the time extrapolated to a "
              "1024×1024 scene: kernels as measured, compositing scaled by the pixel count "
              "(a lower bound).",
              "", "| # | setting | time | 1 MP | mean PSNR | worst PSNR | max error | edge RMSE "
              "| ΔE₀₀ |", "|---|---|---|---|---|---|---|---|---|"]
    for i, s in enumerate(front, start=1):
        r = agg[s]
        lines.append(f"| {i} | {s.label} | {r['time']:.2f} s | {r['t_large']:.1f} s | "
                     f"{r['psnr']:.2f} dB | {r['psnr_min']:.2f} dB | {r['max']:.4f} | "
                     f"{r['edge']:.4f} | {r['de']:.3f} |")
    front_large = pareto(agg, "t_large")
    lines += ["", "With the 1 MP cost instead, the front is: "
              + "; ".join(f"{s.label} ({agg[s]['t_large']:.1f} s, {agg[s]['psnr']:.2f} dB)"
                          for s in front_large) + "."]
    lines += ["", "## Conclusions", ""]
    lines += conclusions(agg, front, results, studies, grid, methods)

    # Presets.
    lines += presets_section(agg, front, results, studies)

    # Methods.
    lines += ["", "## Methods", ""]
    if methods:
        lines += ["Each method of `vrr/methods/` at its defaults (1/8 D bins and 0.999 crops "
                  "where it takes them, the eye's kernels through `vrr.optics.camera.EyeOptics`), "
                  "beside the slicing engine at its default. Per scene: PSNR (dB) / edge RMSE / "
                  "ΔE₀₀ / time (kernels included).", "",
                  "| method | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        row = ["slicing engine (default)"]
        for n in names:
            x = results[n]["rows"][Setting(*BASELINE)]
            row.append(f"{x['psnr']:.1f} / {fmt(x['edge'], '.4f')} / {x['de']:.2f} / "
                       f"{x['time']:.2f} s")
        lines.append("| " + " | ".join(row) + " |")
        for m in methods:
            row = [f"`{m}`"]
            for n in names:
                x = results[n]["methods"].get(m)
                row.append(x if isinstance(x, str) or x is None else
                           f"{x['psnr']:.1f} / {fmt(x['edge'], '.4f')} / {x['de']:.2f} / "
                           f"{x['time']:.2f} s")
            lines.append("| " + " | ".join(row) + " |")
    else:
        lines.append("Only the slicing engine exists (no `vrr/methods/`), so it is the only "
                     "method swept.")

    # Occlusion gap.
    lines += ["", "## The occlusion gap (accuracy only)", "",
              "Not a time trade, but the one other accuracy setting of the slicing engine "
              "(`occlusion_gap_d`, vrr.engine.composite): slices closer in depth than the gap "
              "blend as one surface, farther ones occlude. At the default setting, per scene "
              "(the study scenes, then the gap scenes: an occluding edge "
              f"{SHALLOW_JUMP_D:g} D deep) PSNR (dB) / edge RMSE / ΔE₀₀:", "",
              "| gap | " + " | ".join(names + gapped) + " |",
              "|---|" + "---|" * len(names + gapped)]
    for gap in GAPS:
        cells = []
        for n in names + gapped:
            x = results[n]["gaps"][gap]
            cells.append(f"{x['psnr']:.1f} / {fmt(x['edge'], '.4f')} / {x['de']:.2f}")
        lines.append(f"| {gap:g} D{' (default)' if gap == 0.25 else ''} | "
                     + " | ".join(cells) + " |")

    # Full table.
    lines += ["", "## Every setting", "",
              "Sorted by total time. Per scene: PSNR (dB) / edge RMSE / ΔE₀₀; ★ = on the front.",
              "", "| setting | time | 1 MP | mean PSNR | max error | ΔE₀₀ | "
              + " | ".join(names) + " |", "|---|---|---|---|---|---|" + "---|" * len(names)]
    for s in sorted(agg, key=lambda s: agg[s]["time"]):
        r = agg[s]
        cells = []
        for n in names:
            x = results[n]["rows"][s]
            cells.append(f"{x['psnr']:.1f} / {fmt(x['edge'], '.4f')} / {x['de']:.2f}")
        lines.append(f"| {'★ ' if s in front else ''}{s.label} | {r['time']:.2f} s | "
                     f"{r['t_large']:.1f} s | {r['psnr']:.2f} | {r['max']:.4f} | "
                     f"{r['de']:.3f} | " + " | ".join(cells) + " |")
    lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")


def presets_section(agg, front, results=None, studies=()) -> list[str]:
    """This run's numbers for the presets of vrr.methods.quality beside the constants stored."""
    try:
        from vrr.methods import quality
    except ImportError:
        return []
    base = agg[Setting(*BASELINE)]
    lines = ["", "## Quality presets", "",
             "vrr's presets (`--quality draft|standard|high`) names three points of the front; "
             "its constants (in brackets) were measured by " + quality.MEASURED_BY + ". This "
             "run:", "",
             "| preset | setting | on the front | time (× default) | mean PSNR | worst PSNR "
             "| edge RMSE | ΔE₀₀ |", "|---|---|---|---|---|---|---|---|"]
    for name in quality.names():
        p = quality.preset(name)
        st = Setting(p.step_d, p.crop_energy, p.wavelengths_per_channel, p.precision)
        r = agg.get(st)
        if r is None:
            lines.append(f"| {name} | {st.label} | not in this run's grid | | | | | |")
            continue
        lines.append(
            f"| {name} | {st.label} | {'yes' if st in front else 'no'} | {r['time']:.2f} s "
            f"({r['time'] / base['time']:.2g}×; [{p.relative_time:.2g}×]) | {r['psnr']:.2f} dB "
            f"[{p.psnr_db:.2f}] | {r['psnr_min']:.2f} dB [{p.worst_psnr_db:.2f}] | "
            f"{r['edge']:.4f} [{p.edge_rmse:.4f}] | {r['de']:.3f} [{p.delta_e2000:.2f}] |")
    ctrl = [st for st in studies if st.control]
    if results is not None and ctrl:
        loss = [results[c.name]["rows"][Setting(1 / 8, 0.999, "spectral", "single")]["psnr"]
                - results[c.name]["rows"][Setting(1 / 8, 0.99, "spectral", "single")]["psnr"]
                for c in ctrl]
        lines += ["", "Front points with 0.99 crops are not used: they reach the front only "
                  "because the study scenes' method error hides the crop, and on the lone "
                  f"planes, where nothing else errs, 0.99 costs {min(loss):.1f}–"
                  f"{max(loss):.1f} dB against 0.999."]
    return lines


def _jumps(result) -> float:
    """The smallest vergence jump (D) across the scene's depth edges."""
    return result["min_jump"]


def _share(x, total):
    return 100.0 * x / total if total > 0 else 0.0


def conclusions(agg, front, results, studies, grid, methods) -> list[str]:
    """The reading of this run's numbers (every figure below is computed, not typed in)."""
    b = Setting(*BASELINE)
    base = agg[b]
    names = swept(studies)
    out = []
    tol_db, tol_de = PARETO_TOLERANCE
    # The front.
    on = "is on the front"
    if b not in front:
        by = [t for t in grid if t != b and dominates(agg[t], base, "time", t, b)]
        t = min(by, key=lambda t: agg[t]["time"])
        on = (f"is not on the front: {t.label} is as good within the tolerances "
              f"({agg[t]['psnr']:.2f} dB, ΔE₀₀ {agg[t]['de']:.3f}) in "
              f"{agg[t]['time']:.2f} s")
    out.append(f"- **On the front** ({len(front)} of {len(grid)} settings): "
               + "; ".join(f"{i}. {s.label}" for i, s in enumerate(front, start=1))
               + f". vrr's default ({base['time']:.2f} s, {base['psnr']:.2f} dB, ΔE₀₀ "
               f"{base['de']:.3f}) {on}.")
    out.append(f"- **Where the time goes.** At {int(math.sqrt(results[names[0]]['pixels']))}² "
               f"the PSF kernels are {_share(base['t_psf'], base['time']):.0f} % of the "
               "default's time: the cost is the number of slices the scene spans times the "
               "wavelengths per channel (31 spectral, 3 or 1), and float64 adds to it. "
               "Compositing grows with the image; the *1 MP* column extrapolates it.")
    # Slice step.
    steps = [Setting(st, b.crop, b.wavelengths, b.precision) for st in STEPS]
    steps = [s for s in steps if s in agg]
    if len(steps) > 2:
        quarter = Setting(1 / 4, b.crop, b.wavelengths, b.precision)
        finer = [s for s in steps if s.step_d < 1 / 4]
        dp = max(abs(agg[s]["psnr"] - agg[quarter]["psnr"]) for s in finer)
        dd = max(agg[quarter]["de"] - agg[s]["de"] for s in finer)
        out.append("- **Slice step** (spectral, 0.999): "
                   + ", ".join(f"1/{round(1 / s.step_d)} D {agg[s]['psnr']:.2f} dB / ΔE₀₀ "
                               f"{agg[s]['de']:.3f} ({agg[s]['time']:.1f} s)" for s in steps)
                   + f". At 1/2 D the worst scene is at {agg[steps[0]]['psnr_min']:.1f} dB "
                   f"(1/4 D: {agg[quarter]['psnr_min']:.1f} dB) and the edge RMSE "
                   f"{agg[steps[0]]['edge']:.4f} (1/4 D: {agg[quarter]['edge']:.4f}); below "
                   f"1/4 D the mean PSNR moves by {dp:.2f} dB at most and ΔE₀₀ improves by "
                   f"{dd:.3f} at most, for up to "
                   f"{agg[steps[-1]]['time'] / agg[quarter]['time']:.1f}× the time.")
    # Crop energy.
    crops = [Setting(b.step_d, c, b.wavelengths, b.precision) for c in CROPS]
    crops = [s for s in crops if s in agg]
    ctrl = [s for s in studies if s.control]
    ctrl_txt = []
    for c in ctrl:
        rows = results[c.name]["rows"]
        vals = [rows[s]["psnr"] for s in crops]
        ctrl_txt.append(f"{c.name}: " + ", ".join(f"{s.crop:g} → {v:.1f} dB"
                                                  for s, v in zip(crops, vals, strict=True)))
    spread = max(agg[s]["psnr"] for s in crops) - min(agg[s]["psnr"] for s in crops)
    out.append(f"- **Crop energy** changes the study scenes' mean PSNR by {spread:.2f} dB over "
               + ", ".join(f"{s.crop:g}" for s in crops) + " (the method's error hides it), "
               "and costs nothing measurable at this size. On the controls, where nothing else "
               "differs, it shows — " + "; ".join(ctrl_txt) + ". Cropping to 0.99 loses real "
               "accuracy; beyond 0.999 nothing is gained against this reference, because the "
               "tails kept are diffraction, which the reference does not have.")
    # Wavelengths.
    wls = [Setting(b.step_d, b.crop, w, b.precision) for w in WAVELENGTHS]
    spec = agg[wls[-1]]
    out.append("- **Wavelengths per channel** (1/8 D, 0.999): "
               + ", ".join(f"{s.wavelengths} → {agg[s]['psnr']:.2f} dB, ΔE₀₀ "
                           f"{agg[s]['de']:.3f}, {agg[s]['time']:.1f} s" for s in wls)
               + f". One wavelength per channel costs {spec['psnr'] - agg[wls[0]]['psnr']:.1f} "
               f"dB and {agg[wls[0]]['de'] / spec['de']:.1f}× the colour error (the chromatic "
               "blur of each channel's band is lost); three are within "
               f"{spec['psnr'] - agg[wls[1]]['psnr']:.2f} dB and "
               f"{agg[wls[1]]['de'] - spec['de']:.2f} ΔE₀₀ of the spectrum at "
               f"{agg[wls[1]]['t_psf'] / spec['t_psf']:.2f}× its kernel time.")
    # Precision.
    d = Setting(b.step_d, b.crop, b.wavelengths, "double")
    if d in agg:
        doubles = [s for s in grid if s.precision == "double"]
        worst = max(abs(agg[s]["psnr"] - agg[Setting(s.step_d, s.crop, s.wavelengths,
                                                     "single")]["psnr"]) for s in doubles)
        out.append(f"- **float64 PSFs** change the mean PSNR by {worst:.3f} dB at most and "
                   f"take {agg[d]['time'] / base['time']:.2f}× the time: float32 kernels are "
                   "as accurate.")
    # The floor: method and diffraction.
    occl = [n for n in names if results[n]["band_px"] > 0]
    lines = []
    for n in occl:
        x = results[n]["rows"][b]
        lines.append(f"{n} {100 * x['band_share']:.0f} % of the squared error in "
                     f"{100 * results[n]['band_px'] / results[n]['pixels']:.0f} % of the "
                     f"pixels (outside the band {x['psnr_out']:.1f} dB)")
    floor = {c.name: results[c.name]["rows"][b]["psnr"] for c in ctrl}
    worst_ctrl = min(floor.values()) if floor else math.nan
    share = {n: 10 ** ((results[n]["rows"][b]["psnr"] - worst_ctrl) / 10) for n in names}
    best = max(agg, key=lambda s: (round(agg[s]["psnr"], 2), -agg[s]["time"]))
    out.append("- **The floor is the method, not the settings.** No setting takes the mean "
               f"PSNR past {agg[best]['psnr']:.2f} dB ({best.label}). Depth edges carry the "
               "error: " + "; ".join(lines) + ". There the RGB-D input lacks what a blurred "
               "occluding edge reveals (the reference has the hidden layer), which no setting "
               "restores. The diffraction the reference lacks costs the lone planes "
               + ", ".join(f"{v:.1f} dB" for v in floor.values())
               + " (default setting); if a study scene erred that much everywhere, diffraction "
               "would be " + ", ".join(f"{100 * v:.0f} % ({n})" for n, v in share.items())
               + " of its squared error — an upper estimate, as the in-focus plane is the worst "
               "case and most of each scene is out of focus.")
    g = {gap: results["tilted plane"]["gaps"][gap] for gap in GAPS} \
        if "tilted plane" in results else {}
    if g:
        occl_gap = {n: results[n]["gaps"] for n in occl}
        out.append("- **The occlusion gap** (not a time trade) limits the tilted plane: "
                   + ", ".join(f"{gap:g} D → {x['psnr']:.1f} dB" for gap, x in g.items())
                   + " — a steep surface whose depth spans more than the gap within one blur "
                   "radius occludes itself slightly. A wider gap blends real occluding edges "
                   "instead: " + "; ".join(
                       f"{n} " + ", ".join(f"{gap:g} D → {x['psnr']:.1f} dB"
                                           for gap, x in r.items())
                       for n, r in occl_gap.items()) + ".")
        default_gap = GAPS[0]
        gapped = [s.name for s in studies if s.gap_only]
        mean = {gap: {k: float(np.mean([results[n]["gaps"][gap]["psnr"] for n in ns]))
                      for k, ns in (("study", names), ("gap", gapped)) if ns} for gap in GAPS}
        if gapped:
            out.append(f"- **An occluding edge {SHALLOW_JUMP_D:g} D deep**, between the "
                       f"default gap and {GAPS[1]:g} D (the gap scenes, not in the totals): "
                       + "; ".join(f"{n.removeprefix('gap: ')} " + ", ".join(
                           f"{gap:g} D → {x['psnr']:.1f} dB"
                           for gap, x in results[n]["gaps"].items()) for n in gapped) + ".")
        for gap in GAPS[1:]:
            wins = all(results[n]["gaps"][gap]["psnr"] >= results[n]["gaps"][default_gap]["psnr"]
                       - PARETO_TOLERANCE[0] for n in names + gapped)
            if wins:
                jumps = min(_jumps(results[n]) for n in occl) if occl else math.nan
                out.append(f"- A {gap:g} D gap is as good as {default_gap:g} D or better on "
                           f"every scene here (study scenes' mean PSNR "
                           f"{mean[gap]['study']:.2f} against {mean[default_gap]['study']:.2f} "
                           f"dB), the gap scenes included: a candidate for the default. The "
                           f"study's occluding edges are jumps of {jumps:.2f} D or more.")
                break
            if gapped and mean[gap]["study"] > mean[default_gap]["study"]:
                out.append(f"- **The default gap stays {default_gap:g} D.** A {gap:g} D gap "
                           f"gains on the study scenes (mean PSNR {mean[gap]['study']:.2f} "
                           f"against {mean[default_gap]['study']:.2f} dB: their steep surfaces "
                           f"occlude themselves less) but blends an occluding edge whose depth "
                           f"jump is under {gap:g} D instead of occluding it: the gap scenes' "
                           f"mean {mean[gap]['gap']:.2f} against "
                           f"{mean[default_gap]['gap']:.2f} dB, a halo at every edge that "
                           f"shallow.")
                break
    # Methods.
    if methods:
        txt, joins = [], []
        magg = method_aggregates(results, studies, methods)
        rivals = list(agg.values()) + list(magg.values())
        for m in methods:
            if m in magg:
                r = magg[m]
                txt.append(f"`{m}` {r['psnr']:.1f} dB, ΔE₀₀ {r['de']:.2f} in {r['time']:.2f} s")
                if not any(t is not r and dominates(t, r, "time") for t in rivals):
                    joins.append(f"`{m}`")
            else:
                txt.append(f"`{m}` did not run on every scene")
        out.append(f"- **Other methods** at their defaults (mean over the scenes, total time; "
                   f"the slicing engine: {base['psnr']:.1f} dB, ΔE₀₀ {base['de']:.2f}, "
                   f"{base['time']:.1f} s): " + "; ".join(txt) + ". "
                   + (f"{', '.join(joins)} would join the front at its fast end (nothing else "
                      "is as fast and as accurate), far below the slicing engine's accuracy"
                      if joins else
                      "Some setting of the slicing engine is at least as fast and as accurate "
                      "as each of them")
                   + "; per scene in the Methods table.")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=None, help="scene side, px (default 128)")
    p.add_argument("--rays", type=int, default=None,
                   help="pupil rays per reference replica (default 16384)")
    p.add_argument("--band", type=int, default=6, help="edge band half-width, px (default 6)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 64 px, 1024 rays, a sub-grid; written to --out")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for accuracy.md and accuracy_pareto.png (default docs/, or a "
                        "temporary folder with --quick)")
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.size = args.size or (64 if args.quick else 128)
    args.rays = args.rays or (1024 if args.quick else 16384)
    out = args.out or (Path(tempfile.mkdtemp(prefix="vrr-accuracy-")) if args.quick
                       else ROOT / "docs")
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    info = machine()

    def log(line):
        print(line, flush=True)

    log(f"machine: {info['cpu']}, {info['cores']}; numpy {info['numpy']}, scipy {info['scipy']}")
    os.chdir(ROOT)
    eye = Eye.from_file(EYE_FILE)
    grid = settings(args.quick)
    studies = build_scenes(args.size)
    methods = other_methods()
    if methods:
        log(f"methods besides the slicing engine: {', '.join(methods)}")
    results = {}
    for st in studies:
        log(f"{st.name}: {st.what}")
        t0 = time.perf_counter()
        results[st.name] = run_scene(st, grid, eye, args.rays, args.band, methods, log)
        if st.gap_only:
            log("  occlusion gap only: " + ", ".join(
                f"{gap:g} D → PSNR {x['psnr']:.1f} dB" for gap, x in
                results[st.name]["gaps"].items()))
            continue
        rows = results[st.name]["rows"]
        bs = rows[Setting(*BASELINE)]
        log(f"  {len(rows)} settings in {time.perf_counter() - t0:.0f} s; default: "
            f"PSNR {bs['psnr']:.1f} dB, max {bs['max']:.4f}, edge {fmt(bs['edge'], '.4f')}, "
            f"ΔE00 {bs['de']:.3f}, {bs['time']:.2f} s")
    agg = aggregate(results, studies, grid)
    front = pareto(agg)
    log("Pareto front (time, mean PSNR, mean ΔE00):")
    for s in front:
        r = agg[s]
        log(f"  {s.label:32s} {r['time']:7.2f} s  PSNR {r['psnr']:6.2f} dB  "
            f"edge {r['edge']:.4f}  ΔE00 {r['de']:.3f}")
    png = out / "accuracy_pareto.png"
    plot(agg, front, Setting(*BASELINE), png,
         f"vrr accuracy–time study: {len(swept(studies))} layered "
         f"scenes {args.size}² px, {EYE_FILE}, {PUPIL_MM:g} mm; reference 2×{args.rays} rays; "
         f"{info['cpu']}, {info['date']}", method_aggregates(results, studies, methods))
    elapsed = time.perf_counter() - started
    write_markdown(out / "accuracy.md", png, info, args, studies, results, grid, agg, front,
                   elapsed, methods)
    log(f"wrote {out / 'accuracy.md'} and {png} in {elapsed / 60:.1f} min")


if __name__ == "__main__":
    main()
