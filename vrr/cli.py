"""The ``vrr`` command line: a thin layer over the Python API.

Every physical option carries its unit in its name. A user's mistake prints one line on stderr and
exits with status 2; an internal failure exits with status 1 (the traceback only with ``--debug``).
No command overwrites a file without ``--force`` or ever writes over one of its inputs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np

from .errors import VrrInputError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake on one line, exit status 2."""

    def error(self, message):
        raise VrrInputError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def _number(kind, *, allow_inf=False):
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
        return v

    parse.__name__ = f"{kind} number"
    return parse


def _count(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {text!r}")
    return v


def _index(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0 (0-based), got {text!r}")
    return v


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
                   help="show the eye as this side (mirrors the data when it is the other side)")


def _load_eye(args, path):
    from .eye import Eye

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
    from ._files import atomic_write, check_output

    out = check_output(args.out, force=args.force, inputs=[args.eye])
    if out.suffix.lower() != ".npy":
        raise VrrInputError(f"--out {out}: the PSF is written as a NumPy array; use a .npy name")
    eye = _load_eye(args, args.eye)
    _check_pupil(eye, args.pupil_mm, args.eye)
    psf = eye.psf(pupil_mm=args.pupil_mm, wavelength_nm=args.wavelength_nm,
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
        f"eye           {s['name']} ({s['side']}), data at {s['wavelength_nm']:g} nm, "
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vrr", description="Vision-realistic rendering: what this eye sees.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("psf", help="write an eye's PSF as an N×N .npy array",
                       description="Write the PSF (sum 1, centre at N//2) of an eye as .npy.")
    _add_eye_options(p)
    p.add_argument("--pupil-mm", type=_number("positive"), required=True, metavar="P",
                   help="pupil diameter, mm")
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

    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"vrr: warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        with warnings.catch_warnings():
            # Here a warning is a message to the user (one line on stderr), never an error.
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            parser = build_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "command", None):
                parser.print_help(sys.stderr)
                return 2
            return int(args.func(args) or 0)
    except VrrInputError as exc:
        print(f"vrr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vrr: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal failure, not the user's
        if debug:
            raise
        print(f"vrr: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
