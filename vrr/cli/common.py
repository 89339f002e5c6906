"""What the ``vrr`` commands share: value parsers with units and bounds, the eye and scene
options, the optics they describe, progress, and one-line messages naming the flags."""

from __future__ import annotations

import argparse
import math
import sys

from vrr.checks import (
    MAX_ACCOMMODATION_D,
    MAX_APERTURE_MM,
    MIN_DEPTH_M,
    MIN_FIXATION_M,
    PUPIL_MM_RANGE,
)
from vrr.errors import VrrInputError


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake on one line, exit status 2."""

    def error(self, message):
        if message.endswith("expected one argument"):  # a value that starts with '-'
            flag = message.split(":")[0].split()[-1]
            example = "-1,2" if flag == "--position-mm" else "-1"
            message += f"; a negative value is written {flag}=VALUE (e.g. {flag}={example})"
        raise VrrInputError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def number(kind, *, allow_inf=False, minimum=None, maximum=None, unit="", why=""):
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


count = _integer(1)


_index = _integer(0, " (0-based)")


# Options bounded by what any eye or scene can be (vrr.checks documents each bound).
pupil_mm = number("positive", minimum=PUPIL_MM_RANGE[0], maximum=PUPIL_MM_RANGE[1], unit="mm",
                    why="a human pupil spans about 1.5–9 mm")


PUPIL_HELP = f"{PUPIL_MM_RANGE[0]:g}–{PUPIL_MM_RANGE[1]:g}"


_NO_EYE = (f"no eye accommodates more than {MAX_ACCOMMODATION_D:g} D, Hofstetter's maximum "
           "amplitude at birth")


def add_eye_options(p, *, positional=False, eye_flag=True):
    """The eye file and how to read it; ``eye_flag`` False: the command adds ``--eye`` itself."""
    if positional:
        p.add_argument("eye", metavar="FILE",
                       help="coefficient file (formats: wavefronts/README.md)")
    elif eye_flag:
        p.add_argument("--eye", metavar="FILE",
                       help="coefficient file; without it, an aberration-free eye (data at 555 nm)")
    p.add_argument("--eye-pupil-mm", type=number("positive"), metavar="P0",
                   help="pupil diameter the coefficients were measured over, mm")
    p.add_argument("--eye-wavelength-nm", type=number("positive"), metavar="W0",
                   help="wavelength the coefficients refer to, nm")
    p.add_argument("--eye-index", type=_index, metavar="K",
                   help="which eye of a multi-eye file (0-based, in the file's own layout)")
    p.add_argument("--eye-side", choices=("OD", "OS"),
                   help="show the eye as this side: an eye recorded as the other side is "
                        "mirrored; an eye whose file records no side (ISETBio's eyes, bare "
                        "lists) is taken as this side, labelled, not mirrored")


def load_eye(args, path):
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


def check_pupil(eye, pupil_mm, path):
    if not math.isinf(eye.pupil_mm) and pupil_mm > eye.pupil_mm * (1 + 1e-12):
        raise VrrInputError(
            f"--pupil-mm {pupil_mm:g}: larger than the pupil the eye was measured over "
            f"({eye.pupil_mm:g} mm in {path}); use --pupil-mm ≤ {eye.pupil_mm:g}")


def size(nbytes) -> str:
    if nbytes >= 2**40:
        return f"{nbytes / 2**40:.3g} TiB"
    return f"{nbytes / 2**30:.1f} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.0f} MiB"


def available_memory_bytes() -> int:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 8 * 2**30


class Progress:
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


def simulation_optics(args):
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
    eye = load_eye(args, args.eye)
    check_pupil(eye, args.pupil_mm, args.eye)
    from vrr.optics.eye_optics import EyeOptics

    return EyeOptics(eye, **eye_optics_keywords(args))


def eye_optics_keywords(args) -> dict:
    """The EyeOptics keywords (all but the eye) that the eye flags and --quality give."""
    from vrr.methods.quality import preset

    quality = getattr(args, "quality", None)
    wavelengths = "spectral" if quality is None else preset(quality).wavelengths_per_channel
    return dict(pupil_mm=args.pupil_mm, focus_m=args.focus_m,
                accommodation_d=args.accommodation_d, age_years=args.age,
                accommodation_max_d=args.accommodation_max_d,
                monochromatic_nm=args.monochromatic_nm, lca=not args.no_lca,
                keep_tilt=args.keep_tilt, correct=args.correct, sce=args.sce,
                wavelengths_per_channel=wavelengths)


def add_scene_optics(p):
    """The scene, eye and camera options that simulate and compare share."""
    g = p.add_argument_group("scene")
    g.add_argument("--scene", required=True, metavar="SCENE",
                   help="EXR with R,G,B,Z; an image with --depth or --disparity; "
                        "or demo:motorcycle. Depths nearer than "
                        f"{MIN_DEPTH_M * 100:g} cm are refused (nothing an eye sees is that "
                        "close: a unit slip)")
    g.add_argument("--depth", metavar="FILE", help="depth map in metres (EXR, TIFF, PNG, .npy)")
    g.add_argument("--depth-scale-m", type=number("positive"), metavar="S",
                   help="metres per count of an integer depth map (0.001 for millimetres)")
    g.add_argument("--disparity", metavar="FILE", help="disparity map in pixels")
    g.add_argument("--baseline-mm", type=number("positive"), metavar="B",
                   help="stereo baseline, mm (with --disparity)")
    g.add_argument("--focal-px", type=number("positive"), metavar="F",
                   help="focal length, pixels (sets the field of view)")
    g.add_argument("--doffs-px", type=number("any"), metavar="O", default=0.0,
                   help="disparity offset, pixels (Middlebury's doffs)")
    g.add_argument("--fov-deg", type=number("positive"), metavar="F",
                   help="horizontal field of view, degrees")
    g = p.add_argument_group("eye")
    add_eye_options(g)
    g.add_argument("--pupil-mm", type=pupil_mm, metavar="P",
                   help=f"pupil diameter, mm ({PUPIL_HELP}; required for eye optics)")
    focus = g.add_mutually_exclusive_group()
    focus.add_argument("--focus-m", type=number("positive", allow_inf=True), metavar="M",
                       help="fixated distance, metres (inf allowed): the eye accommodates, "
                            "clamped to its amplitude with a warning when it cannot reach it; "
                            f"an eye fixates no nearer than {MIN_FIXATION_M:g} m. For a thin "
                            "lens, its focus distance")
    focus.add_argument("--accommodation-d", metavar="A",
                       type=number("nonnegative", maximum=MAX_ACCOMMODATION_D, unit="D",
                                    why=_NO_EYE),
                       help="accommodation, diopters (no best-focus search; at most "
                            f"{MAX_ACCOMMODATION_D:g})")
    amp = g.add_mutually_exclusive_group()
    amp.add_argument("--age", type=number("nonnegative"), metavar="Y",
                     help="age, years (0–120): amplitude of accommodation 18.5 − 0.3·age D")
    amp.add_argument("--accommodation-max-d", metavar="X",
                     type=number("nonnegative", maximum=MAX_ACCOMMODATION_D, unit="D",
                                  why=_NO_EYE),
                     help="amplitude of accommodation, diopters (default 10, or the file's age; "
                          f"at most {MAX_ACCOMMODATION_D:g})")
    g.add_argument("--correct", action="store_true",
                   help="the eye wears its ideal sphero-cylindrical correction")
    g.add_argument("--no-lca", action="store_true", help="no longitudinal chromatic aberration")
    g.add_argument("--keep-tilt", action="store_true", help="keep tilt (j = 1, 2)")
    g.add_argument("--sce", action="store_true", help="Stiles–Crawford apodisation")
    g.add_argument("--monochromatic-nm", type=number("positive"), metavar="W",
                   help="every channel uses the monochromatic PSF at W nm")
    g = p.add_argument_group("camera (instead of an eye)")
    g.add_argument("--optics", choices=("eye", "thinlens"), default="eye",
                   help="a measured eye (default) or a thin-lens camera")
    g.add_argument("--aperture-mm", metavar="A",
                   type=number("positive", maximum=MAX_APERTURE_MM, unit="mm",
                                why="no camera lens is a metre across"),
                   help=f"thin-lens aperture diameter, mm (at most {MAX_APERTURE_MM:g})")
    g.add_argument("--idf", choices=("disc", "gaussian", "airy"),
                   help="thin lens: intensity distribution across the circle of confusion "
                        "(default disc)")


#: Warnings printed in this run (each is printed once; ``--explain`` does not repeat them).
shown: set = set()


#: The flags of the command being run (messages name them instead of API parameters).
flags: set = set()


def show_warning(message, category, filename, lineno, file=None, line=None):
    text = one_line(message)
    if text in shown:
        return
    shown.add(text)
    print(f"vrr: warning: {name_flags(text, flags)}", file=sys.stderr)


def explainer():
    """``--explain``'s printer: the plan on stderr, less what says nothing (a range with no
    empty slice) and the lines a warning has just printed."""

    def explain(line):
        text = one_line(line)
        if text.startswith("skipped no slice") or text in shown:
            return
        print(line, file=sys.stderr)

    return explain


#: API parameters whose command-line flag is not ``--`` + the name with dashes.
_FLAG_OF = {"max_memory_bytes": "--max-memory-gb", "age_years": "--age"}


def one_line(message: str) -> str:
    """A message on one line: the whitespace of embedded newlines (libraries') collapsed."""
    return " ".join(str(message).split())


def name_flags(message: str, flags) -> str:
    """Say ``--pupil-mm`` where the API said `pupil_mm`, for the flags of this command."""
    import re

    def flag(match):
        name = match.group(1)
        f = _FLAG_OF.get(name, "--" + name.replace("_", "-"))
        return f if f in flags else match.group(0)

    message = re.sub(r"`(--[a-z][a-z0-9-]*)`", r"\1", message)
    return re.sub(r"`([A-Za-z_][A-Za-z0-9_]*)`", flag, message)
