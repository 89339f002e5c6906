"""The ``vrr`` command line: a thin layer over the Python API.

Every physical option carries its unit in its name, and those with bounds on what any eye or
scene can be (vrr.checks) state them in their help. A user's mistake prints one line on stderr,
naming the file or the flag (``--pupil-mm``, where the API says `pupil_mm`), and exits with
status 2; an internal failure exits with status 1 (the traceback only with ``--debug``). Warnings
are one line each, once. Ctrl-C exits with 130, SIGTERM with 143, leaving no partial file. No
command overwrites a file without ``--force`` or ever writes over one of its inputs, and that is
checked before any work.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings

import numpy as np

from vrr import __version__
from vrr.checks import (
    MAX_ACCOMMODATION_D,
    MAX_APERTURE_MM,
    MAX_BLUR_FRAMES,
    MAX_STEP_D,
    MIN_DEPTH_M,
    MIN_FIXATION_M,
    PUPIL_MM_RANGE,
)
from vrr.errors import VrrInputError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake on one line, exit status 2."""

    def error(self, message):
        raise VrrInputError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def _number(kind, *, allow_inf=False, minimum=None, maximum=None, unit="", why=""):
    """A number parser: ``kind`` 'positive', 'nonnegative' or 'any'; optional bounds (inclusive)
    on what any eye or scene can be (vrr.checks), stated with their ``unit`` and ``why``."""
    because = f" ({why})" if why else ""

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if kind == "positive" and not v > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        if kind == "nonnegative" and not v >= 0:
            raise argparse.ArgumentTypeError(f"must be ≥ 0, got {text!r}")
        if maximum is not None and v > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:g} {unit}{because}, "
                                             f"got {text!r}")
        if minimum is not None and v < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum:g} {unit}{because}, "
                                             f"got {text!r}")
        return v

    parse.__name__ = f"{kind} number"
    return parse


def _integer(minimum, note=""):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be ≥ {minimum}{note}, got {text!r}")
        return v

    parse.__name__ = "whole number"
    return parse


_count = _integer(1)
_index = _integer(0, " (0-based)")

# Options bounded by what any eye or scene can be (vrr.checks documents each bound).
_pupil_mm = _number("positive", minimum=PUPIL_MM_RANGE[0], maximum=PUPIL_MM_RANGE[1], unit="mm",
                    why="a human pupil spans about 1.5–9 mm")
_PUPIL_HELP = f"{PUPIL_MM_RANGE[0]:g}–{PUPIL_MM_RANGE[1]:g}"
_NO_EYE = (f"no eye accommodates more than {MAX_ACCOMMODATION_D:g} D, Hofstetter's maximum "
           "amplitude at birth")


def _add_eye_options(p, *, positional=False):
    if positional:
        p.add_argument("eye", metavar="FILE",
                       help="coefficient file (formats: wavefronts/README.md)")
    else:
        p.add_argument("--eye", metavar="FILE",
                       help="coefficient file; without it, an aberration-free eye (data at 555 nm)")
    p.add_argument("--eye-pupil-mm", type=_number("positive"), metavar="P0",
                   help="pupil diameter the coefficients were measured over, mm")
    p.add_argument("--eye-wavelength-nm", type=_number("positive"), metavar="W0",
                   help="wavelength the coefficients refer to, nm")
    p.add_argument("--eye-index", type=_index, metavar="K",
                   help="which eye of a multi-eye file (0-based, in the file's own layout)")
    p.add_argument("--eye-side", choices=("OD", "OS"),
                   help="show the eye as this side: an eye recorded as the other side is "
                        "mirrored; an eye whose file records no side (ISETBio's eyes, bare "
                        "lists) is taken as this side, labelled, not mirrored")


def _load_eye(args, path):
    from vrr.optics.eye import Eye

    if path is None:
        if args.eye_pupil_mm or args.eye_wavelength_nm or args.eye_index is not None:
            raise VrrInputError(
                "--eye-pupil-mm, --eye-wavelength-nm and --eye-index need --eye FILE")
        return Eye.aberration_free()
    eye = Eye.from_file(path, pupil_mm=args.eye_pupil_mm, wavelength_nm=args.eye_wavelength_nm,
                        eye_index=args.eye_index)
    if args.eye_side:
        eye = eye.as_side(args.eye_side)
    return eye


def _check_pupil(eye, pupil_mm, path):
    if not math.isinf(eye.pupil_mm) and pupil_mm > eye.pupil_mm * (1 + 1e-12):
        raise VrrInputError(
            f"--pupil-mm {pupil_mm:g}: larger than the pupil the eye was measured over "
            f"({eye.pupil_mm:g} mm in {path}); use --pupil-mm ≤ {eye.pupil_mm:g}")


def _cmd_psf(args):
    from vrr.files import atomic_write, check_output

    out = check_output(args.out, force=args.force, inputs=[args.eye])
    if out.suffix.lower() != ".npy":
        raise VrrInputError(f"--out {out}: the PSF is written as a NumPy array; use a .npy name")
    from vrr.optics.psf import DEFAULT_MAX_MEMORY_BYTES

    need = 16 * args.size**2  # the float64 array and its copy, before any FFT buffer
    if need > DEFAULT_MAX_MEMORY_BYTES:
        raise VrrInputError(f"--size {args.size}: the PSF array alone takes {_size(need)}, more "
                            f"than a PSF's budget of {_size(DEFAULT_MAX_MEMORY_BYTES)}; use a "
                            "smaller --size or a larger --pixel-arcmin")
    eye = _load_eye(args, args.eye)
    _check_pupil(eye, args.pupil_mm, args.eye)
    from vrr.optics.psf import psf as eye_psf

    psf = eye_psf(eye, pupil_mm=args.pupil_mm, wavelength_nm=args.wavelength_nm,
                  pixel_arcmin=args.pixel_arcmin, size=args.size, defocus_d=args.defocus_d,
                  lca=not args.no_lca, keep_tilt=args.keep_tilt, sce=args.sce, view=args.view,
                  integrate=not args.point)
    psf = np.asarray(psf, dtype=np.float64)
    if not np.all(np.isfinite(psf)):
        raise RuntimeError("PSF has non-finite values")
    atomic_write(out, lambda tmp: np.save(tmp, psf), force=args.force, inputs=[args.eye])
    return 0


def _cmd_eye(args):
    eye = _load_eye(args, args.eye)
    _check_pupil(eye, args.pupil_mm, args.eye)
    s = eye.summary(args.pupil_mm)
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    r, p = s["refraction"], s["paraxial_refraction"]
    lines = [
        f"eye           {s['name']} ({eye.side_label}), data at {s['wavelength_nm']:g} nm, "
        f"measured over {s['measured_pupil_mm']} mm",
        f"pupil         {s['pupil_mm']:g} mm",
        f"refraction    {r['sphere']:+.2f} DS {r['cylinder']:+.2f} DC × {r['axis']:.0f}°   "
        f"(M {r['M']:+.3f}, J0 {r['J0']:+.3f}, J45 {r['J45']:+.3f} D; second order)",
        f"paraxial      {p['sphere']:+.2f} DS {p['cylinder']:+.2f} DC × {p['axis']:.0f}°   "
        f"(M {p['M']:+.3f}, J0 {p['J0']:+.3f}, J45 {p['J45']:+.3f} D)",
        f"best focus    {s['best_focus_d']:+.3f} D (maximum Strehl)",
        f"RMS           {s['rms_um']:.4f} µm (all but piston and tilt); "
        f"higher order {s['hoa_rms_um']:.4f} µm",
        f"Strehl        {s['strehl']:.4f}",
    ]
    print("\n".join(lines))
    return 0


def _size(nbytes) -> str:
    if nbytes >= 2**40:
        return f"{nbytes / 2**40:.3g} TiB"
    return f"{nbytes / 2**30:.1f} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.0f} MiB"


def _available_memory_bytes() -> int:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 8 * 2**30


class _Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, label):
        self.label = label
        self.live = sys.stderr.isatty()

    def __call__(self, done, total):
        if not self.live or total <= 0:
            return
        n = int(30 * done / total)
        sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


#: The rendering options of ``vrr simulate`` and the method option (vrr.methods) each one sets.
_RENDER_FLAGS = {"--step-d": "step_d", "--tile-px": "tile_px",
                 "--max-memory-gb": "max_memory_bytes"}

#: The slice step ``vrr simulate`` uses when none is given (the engine's default).
_DEFAULT_STEP_D = 0.125


def _check_render_options(args):
    """Refuse the rendering options that the method or optics asked for would not use."""
    from vrr.methods import method_options

    takes = method_options(args.method)
    unused = [flag for flag, option in _RENDER_FLAGS.items()
              if getattr(args, flag[2:].replace("-", "_")) is not None and option not in takes]
    if unused:
        it = "it" if len(unused) == 1 else "them"
        raise VrrInputError(f"{', '.join(unused)}: --method {args.method} does not use {it}; "
                            f"drop {it}")
    if args.quality is not None:
        if args.method != "slices" or args.optics != "eye":
            raise VrrInputError("--quality: the presets are for --method slices with eye optics; "
                                f"drop it (or --method {args.method}, --optics {args.optics})")
        if args.step_d is not None:
            raise VrrInputError("--quality sets the slice step itself; drop --step-d "
                                "(or --quality)")


def _cmd_simulate(args):
    from vrr.files import check_output

    inputs = [args.scene, args.depth, args.disparity, args.eye]
    inputs = [p for p in inputs if p and not str(p).startswith("demo:")]
    # Everything that can be checked without the scene is, before it is loaded.
    out = check_output(args.out, force=args.force, inputs=inputs)
    suffix = out.suffix.lower()
    if suffix not in (".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff"):
        raise VrrInputError(f"--out {out}: unknown image type {suffix!r}; use .exr (linear) or "
                            ".png, .jpg, .tif (display-encoded)")
    _check_render_options(args)
    from vrr.methods.slices import check_blur, simulate
    from vrr.scenes.io import write_image
    from vrr.scenes.scene import load_scene

    scene = load_scene(args.scene, depth=args.depth, depth_scale_m=args.depth_scale_m,
                       disparity=args.disparity, baseline_mm=args.baseline_mm,
                       focal_px=args.focal_px, doffs_px=args.doffs_px, fov_deg=args.fov_deg)
    optics = _simulation_optics(args)
    budget = (int(args.max_memory_gb * 2**30) if args.max_memory_gb is not None
              else _available_memory_bytes() // 2)
    # Measured peak of an untiled render: 6.3–7.8× the float32 RGB frame (README, "Memory").
    per_px = 10 * scene.rgb.itemsize * scene.rgb.shape[2]  # with a margin
    resident = scene.rgb.nbytes * 2 + scene.depth_m.size * 12  # scene, output, defocus map
    tile = args.tile_px
    if scene.depth_m.size * per_px + resident > budget:
        room = budget - resident
        if room <= 0:
            raise VrrInputError(
                f"--max-memory-gb: this {scene.rgb.shape[1]}×{scene.rgb.shape[0]} scene needs "
                f"{_size(resident)} just to hold it and its result, over the budget of "
                f"{_size(budget)}; raise --max-memory-gb or use a smaller image")
        if tile is None and args.method == "slices":
            tile = max(64, int(math.sqrt(room / per_px) / 2))  # the tile with its margins fits
    frame = resident
    explain = _explainer() if args.explain else None
    progress = None if args.quiet else _Progress(f"vrr simulate ({args.method})")
    step_d = _DEFAULT_STEP_D if args.step_d is None else args.step_d
    if args.method == "slices" and args.optics == "eye":
        image = simulate(scene, optics, step_d=step_d, max_memory_bytes=budget - frame,
                         explain=explain, tile_px=tile, quality=args.quality,
                         wavelengths_per_channel=optics.wavelengths_per_channel,
                         progress=progress)
    else:
        from vrr.methods import render

        options = {"explain": explain, "progress": progress}
        if args.method == "slices":
            options.update(step_d=step_d, max_memory_bytes=budget - frame, tile_px=tile)
        else:  # the other methods' own checks do not weigh the blur against the frame
            check_blur(scene, optics, max_memory_bytes=budget - frame)
            if args.step_d is not None:  # potmesil, rokita (others are refused above)
                options.update(step_d=args.step_d)
        image = render(scene, optics, method=args.method, **options)
    write_image(out, image, force=args.force, inputs=inputs)
    if args.explain:
        print(f"wrote {out}", file=sys.stderr)
    return 0


def _simulation_optics(args):
    """The optics (a ThinLens or an EyeOptics) the simulate and compare options describe."""
    if args.optics == "thinlens":
        from vrr.optics.camera import ThinLens

        eye_only = [name for name, value in (
            ("--eye", args.eye), ("--pupil-mm", args.pupil_mm),
            ("--accommodation-d", args.accommodation_d), ("--age", args.age),
            ("--accommodation-max-d", args.accommodation_max_d),
            ("--monochromatic-nm", args.monochromatic_nm), ("--correct", args.correct),
            ("--no-lca", args.no_lca), ("--keep-tilt", args.keep_tilt), ("--sce", args.sce))
            if value not in (None, False)]
        if eye_only:
            raise VrrInputError(f"{', '.join(eye_only)}: eye options do not apply to "
                                "--optics thinlens (a thin lens has --aperture-mm, --focus-m "
                                "and --idf)")
        if args.aperture_mm is None or args.focus_m is None:
            raise VrrInputError("--optics thinlens needs --aperture-mm A and --focus-m M "
                                "(the focus distance)")
        return ThinLens(args.aperture_mm, args.focus_m, idf=args.idf or "disc")
    if args.aperture_mm is not None or args.idf is not None:
        raise VrrInputError("--aperture-mm and --idf are for --optics thinlens; an eye has "
                            "--pupil-mm")
    if args.pupil_mm is None:
        raise VrrInputError("--pupil-mm is required for eye optics (the pupil diameter, mm)")
    if (args.focus_m is None) == (args.accommodation_d is None):
        raise VrrInputError("give one of --focus-m M (the fixated distance) and "
                            "--accommodation-d A")
    eye = _load_eye(args, args.eye)
    _check_pupil(eye, args.pupil_mm, args.eye)
    from vrr.methods.quality import preset
    from vrr.optics.eye_optics import EyeOptics

    quality = getattr(args, "quality", None)
    wavelengths = "spectral" if quality is None else preset(quality).wavelengths_per_channel
    return EyeOptics(eye, pupil_mm=args.pupil_mm, focus_m=args.focus_m,
                     accommodation_d=args.accommodation_d, age_years=args.age,
                     accommodation_max_d=args.accommodation_max_d,
                     monochromatic_nm=args.monochromatic_nm, lca=not args.no_lca,
                     keep_tilt=args.keep_tilt, correct=args.correct, sce=args.sce,
                     wavelengths_per_channel=wavelengths)


def _add_scene_optics(p):
    """The scene, eye and camera options that simulate and compare share."""
    g = p.add_argument_group("scene")
    g.add_argument("--scene", required=True, metavar="SCENE",
                   help="EXR with R,G,B,Z; an image with --depth or --disparity; "
                        "or demo:motorcycle. Depths nearer than "
                        f"{MIN_DEPTH_M * 100:g} cm are refused (nothing an eye sees is that "
                        "close: a unit slip)")
    g.add_argument("--depth", metavar="FILE", help="depth map in metres (EXR, TIFF, PNG, .npy)")
    g.add_argument("--depth-scale-m", type=_number("positive"), metavar="S",
                   help="metres per count of an integer depth map (0.001 for millimetres)")
    g.add_argument("--disparity", metavar="FILE", help="disparity map in pixels")
    g.add_argument("--baseline-mm", type=_number("positive"), metavar="B",
                   help="stereo baseline, mm (with --disparity)")
    g.add_argument("--focal-px", type=_number("positive"), metavar="F",
                   help="focal length, pixels (sets the field of view)")
    g.add_argument("--doffs-px", type=_number("any"), metavar="O", default=0.0,
                   help="disparity offset, pixels (Middlebury's doffs)")
    g.add_argument("--fov-deg", type=_number("positive"), metavar="F",
                   help="horizontal field of view, degrees")
    g = p.add_argument_group("eye")
    _add_eye_options(g)
    g.add_argument("--pupil-mm", type=_pupil_mm, metavar="P",
                   help=f"pupil diameter, mm ({_PUPIL_HELP}; required for eye optics)")
    focus = g.add_mutually_exclusive_group()
    focus.add_argument("--focus-m", type=_number("positive", allow_inf=True), metavar="M",
                       help="fixated distance, metres (inf allowed): the eye accommodates, "
                            "clamped to its amplitude with a warning when it cannot reach it; "
                            f"an eye fixates no nearer than {MIN_FIXATION_M:g} m. For a thin "
                            "lens, its focus distance")
    focus.add_argument("--accommodation-d", metavar="A",
                       type=_number("nonnegative", maximum=MAX_ACCOMMODATION_D, unit="D",
                                    why=_NO_EYE),
                       help="accommodation, diopters (no best-focus search; at most "
                            f"{MAX_ACCOMMODATION_D:g})")
    amp = g.add_mutually_exclusive_group()
    amp.add_argument("--age", type=_number("nonnegative"), metavar="Y",
                     help="age, years (0–120): amplitude of accommodation 18.5 − 0.3·age D")
    amp.add_argument("--accommodation-max-d", metavar="X",
                     type=_number("nonnegative", maximum=MAX_ACCOMMODATION_D, unit="D",
                                  why=_NO_EYE),
                     help="amplitude of accommodation, diopters (default 10, or the file's age; "
                          f"at most {MAX_ACCOMMODATION_D:g})")
    g.add_argument("--correct", action="store_true",
                   help="the eye wears its ideal sphero-cylindrical correction")
    g.add_argument("--no-lca", action="store_true", help="no longitudinal chromatic aberration")
    g.add_argument("--keep-tilt", action="store_true", help="keep tilt (j = 1, 2)")
    g.add_argument("--sce", action="store_true", help="Stiles–Crawford apodisation")
    g.add_argument("--monochromatic-nm", type=_number("positive"), metavar="W",
                   help="every channel uses the monochromatic PSF at W nm")
    g = p.add_argument_group("camera (instead of an eye)")
    g.add_argument("--optics", choices=("eye", "thinlens"), default="eye",
                   help="a measured eye (default) or a thin-lens camera")
    g.add_argument("--aperture-mm", metavar="A",
                   type=_number("positive", maximum=MAX_APERTURE_MM, unit="mm",
                                why="no camera lens is a metre across"),
                   help=f"thin-lens aperture diameter, mm (at most {MAX_APERTURE_MM:g})")
    g.add_argument("--idf", choices=("disc", "gaussian", "airy"),
                   help="thin lens: intensity distribution across the circle of confusion "
                        "(default disc)")


def _add_simulate(sub):
    p = sub.add_parser("simulate", help="an RGB-D scene as this eye sees it",
                       description="Render a scene with depth as a measured eye sees it, focused "
                                   "at a distance (blurring by discrete depth, 1/8 D slices).")
    _add_scene_optics(p)
    g = p.add_argument_group("rendering")
    g.add_argument("--method", choices=("slices", "potmesil", "rokita", "shinya", "reference"),
                   default="slices",
                   help="slices (default: blurring by discrete depth), the survey's potmesil, "
                        "rokita, shinya, or the slow ground-truth reference")
    g.add_argument("--step-d", metavar="S",
                   type=_number("positive", maximum=MAX_STEP_D, unit="D",
                                why="slices farther apart blur each plane with kernels that far "
                                    "off"),
                   help=f"slice spacing, diopters (default 0.125, at most {MAX_STEP_D:g}); "
                        "--method slices, potmesil and rokita")
    g.add_argument("--quality", choices=("draft", "standard", "high"),
                   help="a preset on the measured accuracy–time front (docs/accuracy.md): "
                        "slice step, kernel crop, wavelengths; --explain shows its expected "
                        "error")
    g.add_argument("--max-memory-gb", type=_number("positive"), metavar="G",
                   help="memory budget of --method slices, GiB (default: half the available "
                        "memory). A scene whose kernels cannot fit the budget, or whose blur is "
                        f"more than {MAX_BLUR_FRAMES}× the frame's larger side, is refused "
                        "before any work")
    g.add_argument("--tile-px", type=_count, metavar="T",
                   help="render in tiles of T×T pixels (default: only when the memory budget "
                        "needs it; --method slices)")
    g.add_argument("--explain", action="store_true",
                   help="print the plan: eye state, slices used and skipped, PSF sizes")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output image: .exr (linear) or .png/.jpg/.tif (display-encoded)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_simulate)


def _cmd_compare(args):
    from vrr.files import check_output

    inputs = [p for p in (args.scene, args.depth, args.disparity, args.eye)
              if p and not str(p).startswith("demo:")]
    # Everything that can be checked without the scene is, before it is loaded (and before
    # matplotlib is imported).
    out = check_output(args.out, force=args.force, inputs=inputs)
    if out.suffix.lower() != ".png":
        raise VrrInputError(f"--out {out}: the figure is a PNG; use a .png name")
    from vrr.methods import METHODS

    names = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS or m == "reference"]
    if not names or bad:
        raise VrrInputError(f"--methods {args.methods!r}: give a comma-separated list of "
                            f"{', '.join(m for m in METHODS if m != 'reference')}")
    from vrr.methods.compare import compare, figure
    from vrr.methods.slices import check_blur
    from vrr.scenes.scene import load_scene

    scene = load_scene(args.scene, depth=args.depth, depth_scale_m=args.depth_scale_m,
                       disparity=args.disparity, baseline_mm=args.baseline_mm,
                       focal_px=args.focal_px, doffs_px=args.doffs_px, fov_deg=args.fov_deg)
    optics = _simulation_optics(args)
    check_blur(scene, optics)
    explain = _explainer() if args.explain else None
    result = compare(scene, optics, methods=names, reference=not args.no_reference,
                     n_pupil=args.n_pupil, explain=explain)
    print(result.table())
    figure(result, out, encoding=scene.encoding if scene.encoding != "linear" else "srgb",
           title=f"{scene.name}: {optics!r}", force=args.force, inputs=inputs)
    return 0


def _add_compare(sub):
    p = sub.add_parser("compare", help="methods side by side with their errors, as a figure",
                       description="Render one scene with several methods and the same optics; "
                                   "write the images side by side (PNG) and print the errors "
                                   "against the reference renderer.")
    _add_scene_optics(p)
    g = p.add_argument_group("comparison")
    g.add_argument("--methods", default="slices,potmesil,rokita,shinya", metavar="A,B,C",
                   help="comma-separated methods (default: slices,potmesil,rokita,shinya)")
    g.add_argument("--no-reference", action="store_true",
                   help="skip the (slow) reference renderer and its error metrics")
    g.add_argument("--n-pupil", type=_count, default=256, metavar="N",
                   help="lens samples of the reference (default 256)")
    g.add_argument("--explain", action="store_true", help="print each method's time")
    p.add_argument("--out", required=True, metavar="FIGURE.png", help="output figure")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_compare)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vrr", description="Vision-realistic rendering: what this eye sees.")
    parser.add_argument("--version", action="version", version=f"vrr {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("psf", help="write an eye's PSF as an N×N .npy array",
                       description="Write the PSF (sum 1, centre at N//2) of an eye as .npy.")
    _add_eye_options(p)
    p.add_argument("--pupil-mm", type=_pupil_mm, required=True, metavar="P",
                   help=f"pupil diameter, mm ({_PUPIL_HELP})")
    p.add_argument("--wavelength-nm", type=_number("positive"), required=True, metavar="W",
                   help="wavelength, nm")
    p.add_argument("--defocus-d", type=_number("any"), default=0.0, metavar="D",
                   help="added defocus, diopters (positive = myopic)")
    p.add_argument("--no-lca", action="store_true",
                   help="no longitudinal chromatic aberration re the eye data's wavelength")
    p.add_argument("--keep-tilt", action="store_true", help="keep tilt (j = 1, 2)")
    p.add_argument("--sce", action="store_true", help="Stiles–Crawford apodisation")
    p.add_argument("--view", choices=("isetbio", "patient"), default="isetbio",
                   help="orientation: ISETBio's (default) or the patient's (rows reversed)")
    p.add_argument("--pixel-arcmin", type=_number("positive"), required=True, metavar="A",
                   help="pixel pitch, arcmin")
    p.add_argument("--size", type=_count, required=True, metavar="N", help="pixels per side")
    p.add_argument("--point", action="store_true",
                   help="point samples at pixel centres instead of pixel-integrated values")
    p.add_argument("--out", required=True, metavar="FILE.npy", help="output file")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_psf)

    p = sub.add_parser("eye", help="refraction, RMS, Strehl and best focus of an eye",
                       description="Describe an eye over a pupil.")
    _add_eye_options(p, positional=True)
    p.add_argument("--pupil-mm", type=_number("positive"), required=True, metavar="P",
                   help="pupil diameter, mm")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_eye)

    _add_simulate(sub)
    _add_compare(sub)
    from vrr.cli.fit import add_fit_command
    add_fit_command(sub, number=_number, count=_count)
    return parser


#: Warnings printed in this run (each is printed once; ``--explain`` does not repeat them).
_shown: set = set()

#: The flags of the command being run (messages name them instead of API parameters).
_flags: set = set()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    text = _one_line(message)
    if text in _shown:
        return
    _shown.add(text)
    print(f"vrr: warning: {_name_flags(text, _flags)}", file=sys.stderr)


def _explainer():
    """``--explain``'s printer: the plan on stderr, less what says nothing (a range with no
    empty slice) and the lines a warning has just printed."""

    def explain(line):
        text = _one_line(line)
        if text.startswith("skipped no slice") or text in _shown:
            return
        print(line, file=sys.stderr)

    return explain


#: API parameters whose command-line flag is not ``--`` + the name with dashes.
_FLAG_OF = {"max_memory_bytes": "--max-memory-gb", "age_years": "--age"}


def _one_line(message: str) -> str:
    """A message on one line: the whitespace of embedded newlines (libraries') collapsed."""
    return " ".join(str(message).split())


def _name_flags(message: str, flags) -> str:
    """Say ``--pupil-mm`` where the API said `pupil_mm`, for the flags of this command."""
    import re

    def flag(match):
        name = match.group(1)
        f = _FLAG_OF.get(name, "--" + name.replace("_", "-"))
        return f if f in flags else match.group(0)

    message = re.sub(r"`(--[a-z][a-z0-9-]*)`", r"\1", message)
    return re.sub(r"`([A-Za-z_][A-Za-z0-9_]*)`", flag, message)


def _usage(parser) -> str:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return (f"usage: vrr [--version] COMMAND [options]\n"
            f"commands: {', '.join(sub.choices)}\n"
            "  vrr COMMAND --help   that command's options\n"
            "  vrr --help           what each command does")


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that every ``finally`` (temporary files) runs."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _command_flags(parser, args) -> set:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    command = sub.choices.get(getattr(args, "command", None) or "")
    return set(command._option_string_actions) if command is not None else set()


def main(argv=None) -> int:
    import signal
    import threading

    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    _shown.clear()
    _flags.clear()
    # SIGTERM (kill, a scheduler's time limit) ends the run as Ctrl-C does: files half written
    # are removed on the way out (vrr.files.atomic_write).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        with warnings.catch_warnings():
            # Here a warning is a message to the user (one line on stderr), never an error.
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            parser = build_parser()
            if not argv:
                print(_usage(parser), file=sys.stderr)
                return 2
            try:
                args = parser.parse_args(argv)
            except SystemExit as done:  # --help, --version
                return int(done.code or 0)
            if not getattr(args, "command", None):
                print(_usage(parser), file=sys.stderr)
                return 2
            _flags.update(_command_flags(parser, args))
            return int(args.func(args) or 0)
    except VrrInputError as exc:
        print(f"vrr: error: {_name_flags(_one_line(exc), _flags)}", file=sys.stderr)
        return 2
    except _Terminated:
        print("vrr: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("vrr: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`vrr fit … | head`): not an error of ours
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (silence the flush at exit)
        return 0
    except MemoryError as exc:  # an allocation the checks did not foresee: too large a request
        if debug:
            raise
        tiles = (", or a lower --max-memory-gb (the render is then tiled)"
                 if "--max-memory-gb" in _flags else "")
        print(f"vrr: error: out of memory ({_one_line(exc)}); ask for less: a smaller image, "
              f"pupil or blur{tiles}", file=sys.stderr)
        return 2
    except Exception as exc:  # an internal failure, not the user's
        if debug:
            raise
        print(f"vrr: internal error: {type(exc).__name__}: {_one_line(exc)} (rerun with --debug "
              "for the traceback)", file=sys.stderr)
        return 1
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    sys.exit(main())
