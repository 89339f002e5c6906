"""Benchmark: vrr's PSFs against hcipy and prysm, same eye, same grid, same run.

Run by hand from the repository root (not part of the test suite)::

    pip install hcipy prysm          # benchmark-only: NOT dependencies of vrr
    python benchmarks/psf.py                  # prints the tables (~3-4 min on 2 cores)
    python benchmarks/psf.py --write-readme   # ... and rewrites the results block of
                                              # benchmarks/README.md
    python benchmarks/psf.py --quick          # smoke run: small bank, one repeat

What is compared (see benchmarks/README.md for the reasoning):

* a PSF bank, 33 defocus values (−1 … +1 D) × 3 wavelengths (450, 550, 650 nm), 6 mm pupil,
  1′ pixels, 257 × 257, eye ``wavefronts/isetbio_eye1.csv``: vrr's ``PsfBank`` (point-sampled
  and pixel-integrated) against a loop over defocus × wavelength in hcipy and in prysm;
* single PSFs at the same settings (0 D, 550 nm), median of several repeats, from scratch and
  with the geometry already prepared, plus a pupil-sampling scan of each library;
* accuracy: every result against a converged reference (vrr at 769 × 769 — a 3× longer PSF
  period and 3× finer pupil sampling — cropped to the centre 257 × 257).

Every library gets the SAME total coefficient vector: ``eye.coefficients_for(6, wavelength_nm=w)``
(tilt dropped, chromatic defocus re the eye's 550 nm added) plus ``c₂⁰ += ΔD·r²/(4√3)``. The
pupil function is ``A·exp(−2πi·W/λ)`` for all; PSFs are shown in vrr's ``view='isetbio'``
(row 0 = +θy, centre at (N//2, N//2)): hcipy and prysm store y increasing with the row index,
so their PSFs are flipped upside down (rows reversed) before comparing. Each PSF is normalised
to sum 1 over the 257 × 257 window before differences are taken.

hcipy and prysm are imported only here. If either is not installed the script stops with one
line on stderr (exit status 2). If prysm is installed but cannot run (its last release, 0.21.1,
predates numpy 2), it is reported as unavailable and the comparison goes on with hcipy only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import itertools
import math
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

try:
    import hcipy
    import prysm
except ModuleNotFoundError as _exc:  # one line, no traceback
    sys.stderr.write(f"benchmarks/psf.py: {_exc.name} is not installed; the benchmark needs hcipy "
                     "and prysm (benchmark-only, not vrr dependencies): pip install hcipy prysm\n")
    raise SystemExit(2) from None

import numpy as np
import scipy
import scipy.fft as sfft

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import vrr  # noqa: E402
import vrr.optics.chromatic  # noqa: E402
import vrr.optics.eye  # noqa: E402
import vrr.optics.psf  # noqa: E402
import vrr.wavefront.zernike  # noqa: E402
from vrr.optics.eye import Eye  # noqa: E402
from vrr.optics.focus import defocus_coefficient_um  # noqa: E402
from vrr.optics.psf import ARCMIN, PsfBank, psf_from_coefficients  # noqa: E402

# ---- the problem --------------------------------------------------------------------------------
EYE_FILE = ROOT / "wavefronts" / "isetbio_eye1.csv"
PUPIL_MM = 6.0
PIXEL_ARCMIN = 1.0
SIZE = 257
WAVELENGTHS_NM = (450.0, 550.0, 650.0)
SINGLE = (0.0, 550.0)  # (ΔD, wavelength) of the single-PSF tests
#: Accuracy subset of the bank (each needs a costly reference): the corners and the centre.
SUBSET = ((-1.0, 450.0), (1.0, 450.0), (-1.0, 650.0), (1.0, 650.0), (0.0, 550.0))
REF_SIZE = 769  # converged reference: vrr on 769 × 769, cropped to the centre SIZE × SIZE
#: Pupil samples across the 6 mm pupil for hcipy and prysm in the bank: one grid for all three
#: wavelengths (so the Zernike basis is built once). The aliasing rule (PSF period λ/dx longer
#: than the 257′ field) needs D·field/λ = 997 samples at 450 nm (816 at 550, 690 at 650).
#: Both grids are symmetric about the axis: hcipy's make_pupil_grid is symmetric for any n but
#: has a sample on the axis only for odd n, where its Zernike recursion returns NaN (0/0 at r = 0,
#: hcipy 0.7.1) — so even n; prysm's make_xy_grid always puts a sample on the axis and is
#: symmetric only for odd n.
N_PUPIL = {"hcipy": 1024, "prysm": 1025}
#: Pupil-sampling scan (single PSF, 550 nm).
SCAN_PUPIL = {"hcipy": (816, 1024, 1536, 2048), "prysm": (817, 1025, 1537, 2049)}
SCAN_VRR_SIZE = (257, 321, 385)  # vrr computed on a larger window (longer period), cropped
BIN_FACTORS = (3, 5, 9)  # oversample-and-bin factors for hcipy/prysm "pixel-integrated"
BANK_BIN = 5  # the factor used for their pixel-integrated bank rows
EFL_MM = 1000.0  # prysm needs a focal length; any value, the output is set in angle

FIELD_RAD = SIZE * PIXEL_ARCMIN * ARCMIN


def min_pupil_samples(wavelength_nm):
    """Samples across the pupil for a PSF period λ/dx ≥ the field (the aliasing rule)."""
    return PUPIL_MM * FIELD_RAD / (wavelength_nm * 1e-6)


# ---- helpers ------------------------------------------------------------------------------------
def clear_vrr_caches():
    """Empty vrr's lru caches (pupil grids, wavefronts, slopes), so a timing starts cold."""
    for mod in (vrr.optics.psf, vrr.wavefront.zernike, vrr.optics.eye):
        for name in dir(mod):
            obj = getattr(mod, name)
            if callable(getattr(obj, "cache_clear", None)) and \
                    getattr(obj, "__module__", None) == mod.__name__:
                obj.cache_clear()


def timed(fn):
    gc.collect()
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def crop(p, n=SIZE):
    m = p.shape[-1]
    c0 = m // 2 - n // 2
    w = p[..., c0:c0 + n, c0:c0 + n]
    return w / w.sum(axis=(-2, -1), keepdims=True)


def diff(p, ref):
    """(max |Δ| / peak, Σ|Δ| / Σ) of two PSFs, each normalised to sum 1 first."""
    p = p / p.sum()
    ref = ref / ref.sum()
    d = np.abs(p - ref)
    return float(d.max() / ref.max()), float(d.sum())


def bin_sum(p, s):
    if s == 1:
        return p
    n = p.shape[0] // s
    return p.reshape(n, s, n, s).sum(axis=(1, 3))


def vrr_pupil_samples(wavelength_nm, size=SIZE):
    """Samples across the pupil vrr uses: dx = λ/(L·pixel) with L = next_fast_len(size)."""
    L = sfft.next_fast_len(size, real=False)
    return PUPIL_MM * L * PIXEL_ARCMIN * ARCMIN / (wavelength_nm * 1e-6)


# ---- hcipy --------------------------------------------------------------------------------------
class HcipyPSF:
    """hcipy: pupil grid of n samples across D, supersampled circular aperture, ANSI Zernike basis,
    Fraunhofer propagation onto a (257·s)² focal grid at 1′/s (radians, focal length 1)."""

    def __init__(self, n, n_modes, s=1, radial_cutoff=False):
        self.n, self.s = n, s
        grid = hcipy.make_pupil_grid(n, PUPIL_MM)  # mm; n samples across exactly D
        self.aperture = hcipy.evaluate_supersampled(
            hcipy.make_circular_aperture(PUPIL_MM), grid, 8)
        # radial_cutoff=False: the modes are evaluated on the grey edge samples too (hcipy's
        # default, True, sets W = 0 on edge samples whose centre lies outside the disc: ~10× the
        # error at 1025 samples, see the README).
        self.basis = hcipy.make_zernike_basis(n_modes, PUPIL_MM, grid, starting_mode=0, ansi=True,
                                              radial_cutoff=radial_cutoff)
        focal = hcipy.make_focal_grid(q=s, num_airy=SIZE / 2.0,
                                      spatial_resolution=PIXEL_ARCMIN * ARCMIN)
        self.prop = hcipy.FraunhoferPropagator(grid, focal, focal_length=1.0)
        self.grid, self.focal = grid, focal

    def wavefront(self, c):
        return self.basis.linear_combination(c)  # µm

    def defocus_mode(self):
        """Z₂⁰ on the grid (µm per µm of c₂⁰)."""
        e = np.zeros(self.basis.num_modes)
        e[4] = 1.0
        return self.basis.linear_combination(e)

    def psf(self, c, wavelength_nm):
        return self.psf_w(self.wavefront(c), wavelength_nm)

    def psf_w(self, W, wavelength_nm):
        field = self.aperture * np.exp(-2j * np.pi * W / (wavelength_nm * 1e-3))
        wf = hcipy.Wavefront(field, wavelength_nm * 1e-6)  # wavelength in the grid's mm
        p = np.asarray(self.prop(wf).power.shaped)[::-1]  # hcipy row 0 is −y: flip to vrr's view
        p = bin_sum(p, self.s)
        return p / p.sum()

    def method(self, wavelength_nm):
        try:
            ft = self.prop.get_instance_data(self.grid, self.focal,
                                             wavelength_nm * 1e-6).fourier_transform
            return type(ft).__name__
        except Exception:  # noqa: BLE001 - informational only
            return "?"


# ---- prysm --------------------------------------------------------------------------------------
class PrysmPSF:
    """prysm: make_xy_grid of n samples across D (origin on a sample), truecircle (anti-aliased)
    or circle (binary) aperture, Zernikes zernike_nm_sequence (ANSI j → n, m, unit RMS), Wavefront
    .from_amp_and_phase, focus_fixed_sampling (matrix DFT) onto (257·s)² samples at 1′/s."""

    def __init__(self, n, n_modes, s=1, aperture="truecircle"):
        from prysm.coordinates import cart_to_polar, make_xy_grid
        from prysm.geometry import circle, truecircle
        from prysm.polynomials import ansi_j_to_nm, zernike_nm_sequence

        self.n, self.s = n, s
        self.dx = PUPIL_MM / n
        x, y = make_xy_grid(n, dx=self.dx)
        r, t = cart_to_polar(x, y)
        rn = r / (PUPIL_MM / 2.0)
        self.amp = (truecircle(1.0, rn) if aperture == "truecircle"
                    else circle(1.0, rn).astype(float))
        nms = [ansi_j_to_nm(j) for j in range(n_modes)]
        self.modes = np.asarray(list(zernike_nm_sequence(nms, rn, t)))  # unit RMS (norm=True)

    def wavefront(self, c):
        from prysm.polynomials import sum_of_2d_modes

        return sum_of_2d_modes(self.modes, c)  # µm

    def defocus_mode(self):
        """Z₂⁰ on the grid (µm per µm of c₂⁰)."""
        return self.modes[4]

    def psf(self, c, wavelength_nm):
        return self.psf_w(self.wavefront(c), wavelength_nm)

    def psf_w(self, W, wavelength_nm):
        from prysm.propagation import Wavefront

        # prysm's pupil function is amp·exp(+2πi·OPD/λ), OPD in nm: pass −W for A·exp(−2πi W/λ).
        wf = Wavefront.from_amp_and_phase(self.amp, -W * 1e3, wavelength_nm * 1e-3, self.dx)
        out = wf.focus_fixed_sampling(EFL_MM, PIXEL_ARCMIN * ARCMIN / self.s * EFL_MM * 1e3,
                                      SIZE * self.s)
        p = (out.data.real**2 + out.data.imag**2)[::-1]  # prysm row 0 is −y: flip to vrr's view
        p = bin_sum(p, self.s)
        return p / p.sum()


def prysm_clear():
    from prysm.fttools import mdft

    mdft.clear()


def prysm_check():
    """None if prysm runs here, else the reason it cannot."""
    try:
        p = PrysmPSF(65, 6)
        c = np.zeros(6)
        c[4] = 0.1
        out = p.psf(c, 550.0)
        if not np.all(np.isfinite(out)):
            return "prysm produced non-finite values"
    except Exception as exc:  # noqa: BLE001 - reported, not hidden
        return f"prysm {getattr(prysm, '__version__', '?')} cannot run here: " \
               f"{type(exc).__name__}: {exc}"
    return None


# ---- machine ------------------------------------------------------------------------------------
def machine():
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "?"
    try:
        avail = len(os.sched_getaffinity(0))
    except AttributeError:
        avail = os.cpu_count()
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas = f"{blas.get('name')} {blas.get('version')}"
    except Exception:  # noqa: BLE001
        blas = "?"
    return {
        "cpu": cpu,
        "cores": f"{avail} usable ({os.cpu_count()} logical)",
        "python": platform.python_version(),
        "numpy": f"{np.__version__} (BLAS: {blas})",
        "scipy": scipy.__version__,
        "vrr": getattr(vrr, "__version__", "?"),
        "hcipy": getattr(hcipy, "__version__", "?"),
        "prysm": getattr(prysm, "__version__", "?"),
        "os": f"{platform.system()} {platform.release()}",
        "vrr commit": vrr_commit(),
        "load average at start (1, 5, 15 min)": ", ".join(f"{x:.2f}" for x in os.getloadavg()),
    }


PSF_CODE = ("vrr/psf.py", "vrr/zernike.py", "vrr/eye.py", "vrr/chromatic.py")


def vrr_commit():
    import subprocess

    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", *PSF_CODE],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "?"
    return (head or "?") + (f" ({', '.join(PSF_CODE)}: uncommitted changes)" if dirty else
                            f" ({', '.join(PSF_CODE)} as committed)")


# ---- formatting ---------------------------------------------------------------------------------
def fmt_t(sec):
    if sec is None:
        return "–"
    return f"{sec * 1e3:.0f} ms" if sec < 10 else f"{sec:.1f} s"


def fmt_e(x):
    return "–" if x is None else f"{x:.1e}"


def fmt_r(x):
    return "–" if x is None else f"{x:.2g}×" if x < 10 else f"{x:.0f}×"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


# ---- the benchmark ------------------------------------------------------------------------------
def run(args):
    t_start = time.perf_counter()
    quick = args.quick
    warm_reps = 1 if quick else args.repeats
    cold_reps = 1 if quick else max(1, args.repeats // 2)
    defocus = np.linspace(-1.0, 1.0, 5 if quick else 33)
    scan = SCAN_PUPIL
    lines = []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    warnings.simplefilter("ignore", DeprecationWarning)
    trunc = []
    warnings.simplefilter("always", vrr.optics.psf.TruncationWarning)
    old_show = warnings.showwarning

    def show(message, category, *a, **k):
        if issubclass(category, vrr.optics.psf.TruncationWarning):
            trunc.append(str(message))
        else:
            old_show(message, category, *a, **k)

    warnings.showwarning = show

    m = machine()
    prysm_reason = prysm_check()
    libs = ["hcipy"] + ([] if prysm_reason else ["prysm"])
    eye = Eye.from_file(EYE_FILE)
    base = {w: eye.coefficients_for(PUPIL_MM, wavelength_nm=w, lca=True) for w in WAVELENGTHS_NM}
    n_modes = max(c.size for c in base.values())
    base = {w: np.pad(c, (0, n_modes - c.size)) for w, c in base.items()}

    def total_c(d, w):
        c = base[w].copy()
        c[4] += defocus_coefficient_um(d, PUPIL_MM)
        return c

    say("## Machine")
    say()
    for k, v in m.items():
        say(f"- {k}: {v}")
    if prysm_reason:
        say(f"- prysm: UNAVAILABLE — {prysm_reason}; compared with hcipy only")
    say()
    say(f"Eye {EYE_FILE.name} ({eye.pupil_mm:g} mm, {eye.wavelength_nm:g} nm, {n_modes} OSA "
        f"terms); pupil {PUPIL_MM:g} mm; {SIZE}×{SIZE} at {PIXEL_ARCMIN:g}′; bank "
        f"{defocus.size} defocus ({defocus[0]:+g} … {defocus[-1]:+g} D) × "
        f"{len(WAVELENGTHS_NM)} wavelengths ({', '.join(f'{w:g}' for w in WAVELENGTHS_NM)} nm); "
        f"single PSF at {SINGLE[0]:+g} D, {SINGLE[1]:g} nm.")
    say("Pupil samples across the pupil: vrr " + ", ".join(
        f"{vrr_pupil_samples(w):.0f} at {w:g} nm" for w in WAVELENGTHS_NM)
        + f" (PSF period {sfft.next_fast_len(SIZE, real=False)}′); hcipy {N_PUPIL['hcipy']}, "
        f"prysm {N_PUPIL['prysm']} at every wavelength (aliasing rule: ≥ "
        + ", ".join(f"{min_pupil_samples(w):.0f}" for w in WAVELENGTHS_NM) + ").")
    say()

    # Sanity: PsfBank equals psf_from_coefficients with the total coefficient vector.
    d0, w0 = defocus[-1], WAVELENGTHS_NM[0]
    b1 = PsfBank(eye, pupil_mm=PUPIL_MM, wavelengths_nm=[w0], pixel_arcmin=PIXEL_ARCMIN,
                 integrate=False).psfs([d0], SIZE)[0, 0]
    b2 = psf_from_coefficients(total_c(d0, w0), pupil_mm=PUPIL_MM, wavelength_nm=w0,
                               pixel_arcmin=PIXEL_ARCMIN, size=SIZE, integrate=False)
    same_c = diff(b1, b2)[0]

    # ---- converged references (subset of the bank; the single PSF is in it) ----------------
    print("references ...", flush=True)
    subset = [(d, w) for d, w in SUBSET if quick is False or (d, w) == SINGLE] or [SINGLE]
    ref = {}
    t0 = time.perf_counter()
    for w in WAVELENGTHS_NM:
        ds = [d for d, ww in subset if ww == w]
        if not ds:
            continue
        for integ in (False, True):
            r = psf_from_coefficients(base[w], pupil_mm=PUPIL_MM, wavelength_nm=w,
                                      pixel_arcmin=PIXEL_ARCMIN, size=REF_SIZE, defocus_d=ds,
                                      integrate=integ)
            for d, p in zip(ds, crop(r), strict=True):
                ref[(d, w, integ)] = p
        clear_vrr_caches()
        gc.collect()
    t_ref = time.perf_counter() - t0

    # ---- banks ---------------------------------------------------------------------------------
    # Each job computes a whole bank from cold. Jobs run round-robin, reps_bank rounds, and the
    # fastest round of each is kept, so load from other processes falls on all of them alike.
    print("banks ...", flush=True)
    n_psf = defocus.size * len(WAVELENGTHS_NM)
    bank = {}
    bank_t = {}
    bank_setup = {}
    reps_bank = 1 if quick else args.bank_repeats

    def vrr_bank(integ, size=SIZE):
        clear_vrr_caches()
        gc.collect()
        t0 = time.perf_counter()
        b = PsfBank(eye, pupil_mm=PUPIL_MM, wavelengths_nm=WAVELENGTHS_NM,
                    pixel_arcmin=PIXEL_ARCMIN, integrate=integ).psfs(defocus, size)
        t = time.perf_counter() - t0
        clear_vrr_caches()
        return t, None, (b if size == SIZE else crop(b))

    def lib_bank(lib, s, pairs):
        gc.collect()
        t0 = time.perf_counter()
        if lib == "hcipy":
            eng = HcipyPSF(N_PUPIL[lib], n_modes, s=s)
        else:
            prysm_clear()
            eng = PrysmPSF(N_PUPIL[lib], n_modes, s=s)
        t_setup = time.perf_counter() - t0
        out = {}
        # As vrr's bank does: W of each wavelength once, then only the defocus term per ΔD
        # (W of the total coefficient vector, c₂⁰ += ΔD·r²/(4√3), up to rounding).
        z4 = eng.defocus_mode()
        w_base = {}
        for d, w in pairs:
            if w not in w_base:
                w_base[w] = eng.wavefront(base[w])
            W = w_base[w] + defocus_coefficient_um(d, PUPIL_MM) * z4
            out[(d, w)] = eng.psf_w(W, w)
        t = time.perf_counter() - t0
        if lib == "hcipy":
            methods[(lib, s)] = eng.method(550.0)
        return t, t_setup, out

    def as_array(out):
        b = np.empty((defocus.size, len(WAVELENGTHS_NM), SIZE, SIZE))
        for (d, w), p in out.items():
            b[np.searchsorted(defocus, d), WAVELENGTHS_NM.index(w)] = p
        return b

    methods = {}
    all_pairs = [(d, w) for w in WAVELENGTHS_NM for d in defocus]
    jobs = {("vrr", False): lambda: vrr_bank(False),
            ("vrr", True): lambda: vrr_bank(True),
            # vrr at a longer period (a larger window, cropped): its accuracy knob
            ("vrr385", False): lambda: vrr_bank(False, size=SCAN_VRR_SIZE[-1])}
    for lib in libs:
        jobs[(lib, False)] = lambda lib=lib: lib_bank(lib, 1, all_pairs)
    for rnd in range(reps_bank):
        for key, job in jobs.items():
            print(f"  bank {key[0]}{' integrated' if key[1] else ''}, round {rnd + 1}", flush=True)
            t, ts, out = job()
            if t < bank_t.get(key, math.inf):
                bank_t[key], bank_setup[key] = t, ts
            bank[key] = out if key[0].startswith("vrr") else as_array(out)
            out = None
    # Pixel-integrated counterpart: oversample by BANK_BIN and bin, on the accuracy subset.
    for lib in libs:
        print(f"  bank {lib}, {BANK_BIN}× binned", flush=True)
        bank_t[(lib, True)], bank_setup[(lib, True)], bank[(lib, True)] = \
            lib_bank(lib, BANK_BIN, subset)
    gc.collect()

    def bank_rows():
        rows = []
        for integ in (False, True):
            tv = bank_t[("vrr", integ)] / n_psf
            bv = bank[("vrr", integ)]
            for lib in ["vrr"] + (["vrr385"] if not integ else []) + libs:
                if lib == "vrr385":
                    size = SCAN_VRR_SIZE[-1]
                    label = (f"vrr `PsfBank` on {size}×{size} (period "
                             f"{sfft.next_fast_len(size, real=False)}′) cropped to {SIZE}, "
                             "point-sampled")
                    npsf, t = n_psf, bank_t[(lib, integ)]
                    bl = bank[(lib, integ)]
                    ds = [diff(bl[i, k], bv[i, k]) for i in range(defocus.size)
                          for k in range(len(WAVELENGTHS_NM))]
                    dv = (max(x[0] for x in ds), max(x[1] for x in ds))
                    acc = [diff(bl[np.searchsorted(defocus, d), WAVELENGTHS_NM.index(w)],
                                ref[(d, w, integ)]) for d, w in subset]
                    setup = "–"
                elif lib == "vrr":
                    label = "vrr `PsfBank`, " + ("pixel-integrated (exact OTF×sinc)" if integ
                                                  else "point-sampled")
                    npsf, t = n_psf, bank_t[(lib, integ)]
                    dv = (None, None)
                    acc = [diff(bv[np.searchsorted(defocus, d), WAVELENGTHS_NM.index(w)],
                                ref[(d, w, integ)]) for d, w in subset]
                    setup = "–"
                elif not integ:
                    label = f"{lib} loop, point-sampled, {N_PUPIL[lib]} across"
                    npsf, t = n_psf, bank_t[(lib, integ)]
                    bl = bank[(lib, integ)]
                    ds = [diff(bl[i, k], bv[i, k]) for i in range(defocus.size)
                          for k in range(len(WAVELENGTHS_NM))]
                    dv = (max(x[0] for x in ds), max(x[1] for x in ds))
                    acc = [diff(bl[np.searchsorted(defocus, d), WAVELENGTHS_NM.index(w)],
                                ref[(d, w, integ)]) for d, w in subset]
                    setup = fmt_t(bank_setup[(lib, integ)])
                else:
                    label = (f"{lib} loop, {BANK_BIN}× oversampled and binned, "
                             f"{N_PUPIL[lib]} across (run on {len(subset)} PSFs, total "
                             f"extrapolated to {n_psf})")
                    # setup once + the measured mean time per PSF for all n_psf PSFs
                    ts_ = bank_setup[(lib, integ)]
                    npsf = n_psf
                    t = ts_ + (bank_t[(lib, integ)] - ts_) * n_psf / len(subset)
                    out = bank[(lib, integ)]
                    ds = [diff(out[(d, w)], bv[np.searchsorted(defocus, d),
                                                WAVELENGTHS_NM.index(w)]) for d, w in subset]
                    dv = (max(x[0] for x in ds), max(x[1] for x in ds))
                    acc = [diff(out[(d, w)], ref[(d, w, integ)]) for d, w in subset]
                    setup = fmt_t(bank_setup[(lib, integ)])
                per = t / npsf
                rows.append([label, fmt_t(t), setup, fmt_t(per), fmt_r(per / tv),
                             fmt_e(dv[0]), fmt_e(dv[1]),
                             fmt_e(max(a[0] for a in acc)), fmt_e(max(a[1] for a in acc))])
        return rows

    # ---- single PSFs ---------------------------------------------------------------------------
    # Every timing below is interleaved: each round runs every method once, so that load from
    # other processes falls on all of them alike; ratios are taken within the same rounds.
    print("single PSFs ...", flush=True)
    d1, w1 = SINGLE
    c1 = total_c(d1, w1)
    nudge = itertools.count(1)

    class Method:
        """One way to compute the single PSF. ``cold()`` starts from nothing; ``warm()`` computes
        the next PSF on prepared geometry."""

        def __init__(self, label, samples, integ, build=None, size=SIZE):
            self.label, self.samples, self.integ = label, samples, integ
            self.build, self.size, self.eng, self.psf = build, size, None, None
            self.t = {"setup": [], "first": [], "next": []}

        def _vrr(self, c):
            return crop(psf_from_coefficients(c, pupil_mm=PUPIL_MM, wavelength_nm=w1,
                                              pixel_arcmin=PIXEL_ARCMIN, size=self.size,
                                              integrate=self.integ))

        def cold(self):
            self.eng = None
            gc.collect()
            if self.build is None:
                clear_vrr_caches()
                t0 = time.perf_counter()
                self.psf = self._vrr(c1)
                self.t["first"].append(time.perf_counter() - t0)
                return
            t0 = time.perf_counter()
            self.eng = self.build()
            t1 = time.perf_counter()
            self.psf = self.eng.psf(c1, w1)
            t2 = time.perf_counter()
            self.t["setup"].append(t1 - t0)
            self.t["first"].append(t2 - t0)

        def warm(self):
            if self.build is None:
                # A new coefficient vector (a 1e-12 µm nudge defeats vrr's wavefront cache) on
                # the cached pupil grid: the situation of hcipy/prysm with their basis prepared.
                c = c1.copy()
                c[6] += 1e-12 * next(nudge)
                fn = lambda: self._vrr(c)  # noqa: E731
            else:
                fn = lambda: self.eng.psf(c1, w1)  # noqa: E731
            gc.collect()
            t0 = time.perf_counter()
            fn()
            self.t["next"].append(time.perf_counter() - t0)

        def med(self, key):
            return statistics.median(self.t[key]) if self.t[key] else None

        def release(self):
            self.eng = None
            gc.collect()

    def measure(ms, reps_cold, reps_warm):
        for _ in range(reps_cold):
            for m_ in ms:
                m_.cold()
        for _ in range(reps_warm):
            for m_ in ms:
                m_.warm()

    def lib_build(lib, n, s=1, **kw):
        if lib == "hcipy":
            return lambda: HcipyPSF(n, n_modes, s=s, **kw)

        def b():
            prysm_clear()
            return PrysmPSF(n, n_modes, s=s, **kw)
        return b

    vrr_p = Method("vrr point-sampled", vrr_pupil_samples(w1), False)
    vrr_i = Method("vrr pixel-integrated", vrr_pupil_samples(w1), True)
    single = [vrr_p, vrr_i] + [Method(f"{lib} point-sampled", N_PUPIL[lib], False,
                                      lib_build(lib, N_PUPIL[lib])) for lib in libs]
    measure(single, cold_reps, warm_reps)
    for m_ in single:
        m_.release()

    # Pupil-sampling scan (point-sampled): where does each reach vrr's accuracy, at what cost?
    # Each candidate is timed in rounds paired with vrr's default, which gives its ratio.
    print("scan ...", flush=True)
    acc_vrr = diff(vrr_p.psf, ref[(d1, w1, False)])
    scan_reps = max(1, (warm_reps + 1) // 2)

    def paired(m_, partner):
        measure([m_], 1, 0)
        start = len(partner.t["next"])
        for _ in range(scan_reps):
            partner.warm()
            m_.warm()
        m_.release()
        theirs = partner.t["next"][start:]
        del partner.t["next"][start:]  # keep the partner's own medians as measured above
        return m_.med("next") / statistics.median(theirs)

    scan_rows = []  # (method, samples, ratio)
    for size in SCAN_VRR_SIZE[1: 2 if quick else None]:
        m_ = Method(f"vrr on {size}×{size} (period {sfft.next_fast_len(size, real=False)}′), "
                    f"cropped to {SIZE}", vrr_pupil_samples(w1, size), False, size=size)
        scan_rows.append((m_, paired(m_, vrr_p)))
    variants = [("hcipy", {}, "hcipy")]
    if "prysm" in libs:
        variants += [("prysm", {"aperture": "truecircle"}, "prysm truecircle"),
                     ("prysm", {"aperture": "circle"}, "prysm circle (binary)")]
    for lib, kw, name in variants:
        for n in scan[lib][: 2 if quick else None]:
            m_ = Method(f"{name}, {n} across", n, False, lib_build(lib, n, **kw))
            scan_rows.append((m_, paired(m_, vrr_p)))
            e = diff(m_.psf, ref[(d1, w1, False)])
            if n >= N_PUPIL[lib] and e[0] <= acc_vrr[0] and e[1] <= acc_vrr[1]:
                break  # as accurate as vrr: no need to go finer
    if "hcipy" in libs and not quick:
        n = N_PUPIL["hcipy"]
        m_ = Method(f"hcipy radial_cutoff=True (its default), {n} across", n, False,
                    lib_build("hcipy", n, radial_cutoff=True))
        scan_rows.append((m_, paired(m_, vrr_p)))

    # Oversample-and-bin scan (the libraries' way to a pixel-integrated PSF), paired with vrr's
    # pixel-integrated PSF.
    print("binning ...", flush=True)
    bin_rows = []  # (method, s, ratio)
    for lib in libs:
        for s_ in BIN_FACTORS[: 2 if quick else None]:
            m_ = Method(f"{lib}, {s_}× oversampled, binned", N_PUPIL[lib], True,
                        lib_build(lib, N_PUPIL[lib], s=s_))
            bin_rows.append((m_, s_, paired(m_, vrr_i)))

    # ---- report --------------------------------------------------------------------------------
    t_total = time.perf_counter() - t_start
    say("## PSF bank")
    say()
    say(f"{n_psf} PSFs ({defocus.size} defocus × {len(WAVELENGTHS_NM)} wavelengths); time for "
        f"the whole bank (best of {reps_bank} runs), caches cold, setup (grids, Zernike basis, "
        "propagators) included. ‘× vrr’ is time per PSF over vrr's default in the same mode. "
        "Differences are max |Δ| / peak and Σ|Δ| (each PSF summing to 1), worst over the PSFs "
        "compared; "
        f"‘vs reference’ is over the {len(subset)} PSFs "
        + ", ".join(f"{d:+g} D@{w:g}" for d, w in subset) + f" (vrr at {REF_SIZE}² cropped).")
    say()
    say(table(["method", "total", "setup", "per PSF", "× vrr", "vs vrr max", "vs vrr L1",
               "vs ref max", "vs ref L1"], bank_rows()))
    say()
    say("Accuracy of each bank PSF that has a reference (max |Δ| / peak, Σ|Δ|); the total "
        "defocus includes the chromatic defocus re 550 nm:")
    say()
    rows = []
    for d, w in subset:
        i, k = np.searchsorted(defocus, d), WAVELENGTHS_NM.index(w)
        tot = d + vrr.optics.chromatic.lca_defocus_d(w, eye.wavelength_nm)
        row = [f"{d:+g} D, {w:g} nm (total {tot:+.2f} D)"]
        for lib in ["vrr", "vrr385"] + libs:
            e = diff(bank[(lib, False)][i, k], ref[(d, w, False)])
            row.append(f"{e[0]:.1e} / {e[1]:.1e}")
        e = diff(bank[("vrr", True)][i, k], ref[(d, w, True)])
        row.append(f"{e[0]:.1e} / {e[1]:.1e}")
        rows.append(row)
    say(table(["PSF", "vrr point-sampled", f"vrr on {SCAN_VRR_SIZE[-1]}², cropped"]
              + [f"{lib} point-sampled" for lib in libs]
              + ["vrr pixel-integrated"], rows))
    say()
    say("## Single PSF")
    say()
    say(f"{d1:+g} D, {w1:g} nm. ‘First’: from the coefficient vector with nothing prepared "
        f"(vrr's caches cleared; hcipy/prysm build grid, aperture, basis, propagator), median of "
        f"{cold_reps}. ‘Next’: a new coefficient vector on prepared geometry (hcipy/prysm reuse "
        f"their basis and DFT matrices, vrr its pupil grid), median of {warm_reps}. The methods "
        "run in interleaved rounds; ‘× vrr’ is over vrr in the same mode.")
    say()
    rows = []
    v_m = {False: vrr_p, True: vrr_i}
    for m_ in single:
        v = v_m[m_.integ]
        dv = diff(m_.psf, v.psf) if m_.build is not None else (None, None)
        dr = diff(m_.psf, ref[(d1, w1, m_.integ)])
        rows.append([m_.label, f"{m_.samples:.0f}", fmt_t(m_.med("setup")), fmt_t(m_.med("first")),
                     fmt_r(m_.med("first") / v.med("first")), fmt_t(m_.med("next")),
                     fmt_r(m_.med("next") / v.med("next")), fmt_e(dv[0]), fmt_e(dv[1]),
                     fmt_e(dr[0]), fmt_e(dr[1])])
    say(table(["method", "pupil samples", "setup", "first", "× vrr", "next", "× vrr",
               "vs vrr max", "vs vrr L1", "vs ref max", "vs ref L1"], rows))
    say()
    say("### Pupil sampling scan (point-sampled, single PSF)")
    say()
    say(f"Accuracy against the converged reference as the pupil sampling grows. ‘First’ is one "
        f"run; ‘next’ is the median of {scan_reps}, in rounds alternating with vrr's default "
        f"point-sampled PSF, and ‘× vrr’ is the ratio within those rounds. ✓ = at least as "
        f"accurate as vrr's default on both measures.")
    say()
    rows = []
    for m_, ratio in [(vrr_p, 1.0)] + scan_rows:
        dr = diff(m_.psf, ref[(d1, w1, False)])
        ok = "✓" if dr[0] <= acc_vrr[0] * (1 + 1e-9) and dr[1] <= acc_vrr[1] * (1 + 1e-9) else ""
        label = m_.label if m_ is not vrr_p else f"vrr default ({SIZE}×{SIZE}; as above)"
        rows.append([label, f"{m_.samples:.0f}", fmt_t(m_.med("setup")),
                     fmt_t(m_.med("first")), fmt_t(m_.med("next")), fmt_r(ratio),
                     fmt_e(dr[0]), fmt_e(dr[1]), ok])
    say(table(["method", "pupil samples", "setup", "first", "next", "× vrr", "vs ref max",
               "vs ref L1", "≥ vrr"], rows))
    say()
    say("### Pixel integration by oversampling and binning (single PSF)")
    say()
    acc_vi = diff(vrr_i.psf, ref[(d1, w1, True)])
    say(f"hcipy/prysm have no pixel-integrated PSF; the usual substitute is to compute the point "
        f"PSF s× finer and sum s×s blocks. vrr's exact pixel-integrated PSF: "
        f"{fmt_e(acc_vi[0])} / {fmt_e(acc_vi[1])} from the reference. Timing as in the scan, "
        f"alternating with vrr's pixel-integrated PSF.")
    say()
    rows = []
    for m_, _s, ratio in bin_rows:
        dr = diff(m_.psf, ref[(d1, w1, True)])
        rows.append([m_.label, fmt_t(m_.med("setup")), fmt_t(m_.med("first")),
                     fmt_t(m_.med("next")), fmt_r(ratio), fmt_e(dr[0]), fmt_e(dr[1])])
    say(table(["method", "setup", "first", "next", "× vrr", "vs ref max", "vs ref L1"], rows))
    say()
    # Extrapolate the bin factor that would match vrr (error ∝ 1/s² for the midpoint rule).
    for lib in libs:
        pts = [(s_, diff(m_.psf, ref[(d1, w1, True)])[0], m_.med("next"), ratio)
               for m_, s_, ratio in bin_rows if m_.label.startswith(lib)]
        if len(pts) >= 2:
            s_hi, e_hi, t_hi, r_hi = pts[-1]
            s_need = s_hi * math.sqrt(e_hi / acc_vi[0])
            k = (s_need / s_hi) ** 2
            say(f"- {lib}: error ∝ 1/s² ⇒ vrr's accuracy needs s ≈ {s_need:.0f} "
                f"({SIZE * s_need:.0f}² output samples); at ∝ s² cost that is roughly "
                f"{fmt_t(t_hi * k)} per PSF, ~{r_hi * k:.0f}× vrr (extrapolated, not run).")
    say()
    say("## Notes")
    say()
    say(f"- vrr `PsfBank` vs `psf_from_coefficients` with the total coefficient vector: "
        f"max |Δ| / peak = {same_c:.1e} (the same coefficients reach every library).")
    say(f"- References ({len(subset)} PSFs × 2 modes, vrr at {REF_SIZE}×{REF_SIZE}): "
        f"{fmt_t(t_ref)}.")
    if "hcipy" in libs:
        say("- hcipy's FraunhoferPropagator chose " + "; ".join(
            f"{v} for {'point samples' if k[1] == 1 else f'{k[1]}× oversampling'}"
            for k, v in methods.items()) + " (its own choice, by estimated cost).")
    if "prysm" in libs:
        say("- prysm's focus_fixed_sampling used its matrix DFT (`mdft`).")
    if trunc:
        say(f"- vrr TruncationWarning ({len(trunc)}×): {trunc[0]}")
    else:
        say("- vrr raised no TruncationWarning (every window holds ≥ 99 % of the energy).")
    say(f"- Whole script: {t_total:.0f} s; load average at the end (1, 5, 15 min): "
        + ", ".join(f"{x:.2f}" for x in os.getloadavg()) + f" on {os.cpu_count()} CPUs.")
    warnings.showwarning = old_show
    return lines, m, t_total


README_BEGIN = "<!-- psf-benchmark:begin (written by benchmarks/psf.py --write-readme) -->"
README_END = "<!-- psf-benchmark:end -->"


def write_readme(lines, argv):
    path = ROOT / "benchmarks" / "README.md"
    text = path.read_text() if path.exists() else "# Benchmarks\n\n"
    cmd = "python benchmarks/psf.py " + " ".join(argv)
    block = "\n".join([README_BEGIN, "",
                       f"Command: `{cmd.strip()}` — run {_dt.date.today().isoformat()}", "",
                       *[ln.replace("## ", "#### ", 1) if ln.startswith("## ") else
                         ln.replace("### ", "##### ", 1) if ln.startswith("### ") else ln
                         for ln in lines], "", README_END])
    if README_BEGIN in text and README_END in text:
        head, rest = text.split(README_BEGIN, 1)
        _, tail = rest.split(README_END, 1)
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    print(f"wrote {path.relative_to(ROOT)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 5 defocus, 1 repeat")
    ap.add_argument("--repeats", type=int, default=7,
                    help="repeats of each single PSF (median; from scratch: half as many)")
    ap.add_argument("--bank-repeats", type=int, default=2,
                    help="runs of each whole bank (the fastest is reported)")
    ap.add_argument("--write-readme", action="store_true",
                    help="rewrite the results block of benchmarks/README.md")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.bank_repeats < 1:
        ap.error("--repeats and --bank-repeats must be ≥ 1")
    lines, _, _ = run(args)
    if args.write_readme:
        write_readme(lines, [a for a in (argv if argv is not None else sys.argv[1:])])


if __name__ == "__main__":
    main()
