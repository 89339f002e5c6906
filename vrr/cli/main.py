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
import os
import sys
import warnings

import numpy as np

from vrr import __version__
from vrr.cli.common import (
    PUPIL_HELP,
    Parser,
    add_eye_options,
    check_pupil,
    count,
    flags,
    load_eye,
    name_flags,
    number,
    one_line,
    pupil_mm,
    show_warning,
    shown,
    size,
)
from vrr.cli.render import add_compare, add_simulate
from vrr.errors import VrrInputError


def _cmd_psf(args):
    from vrr.files import atomic_write, check_output

    out = check_output(args.out, force=args.force, inputs=[args.eye])
    if out.suffix.lower() != ".npy":
        raise VrrInputError(f"--out {out}: the PSF is written as a NumPy array; use a .npy name")
    from vrr.optics.psf import DEFAULT_MAX_MEMORY_BYTES

    need = 16 * args.size**2  # the float64 array and its copy, before any FFT buffer
    if need > DEFAULT_MAX_MEMORY_BYTES:
        raise VrrInputError(f"--size {args.size}: the PSF array alone takes {size(need)}, more "
                            f"than a PSF's budget of {size(DEFAULT_MAX_MEMORY_BYTES)}; use a "
                            "smaller --size or a larger --pixel-arcmin")
    eye = load_eye(args, args.eye)
    check_pupil(eye, args.pupil_mm, args.eye)
    from vrr.optics.psf import psf as eye_psf

    psf = eye_psf(eye, pupil_mm=args.pupil_mm, wavelength_nm=args.wavelength_nm,
                  pixel_arcmin=args.pixel_arcmin, size=args.size, defocus_d=args.defocus_d,
                  lca=not args.no_lca, keep_tilt=args.keep_tilt, sce=args.sce, view=args.view,
                  integrate=not args.point, aliasing=args.aliasing)
    psf = np.asarray(psf, dtype=np.float64)
    if not np.all(np.isfinite(psf)):
        raise RuntimeError("PSF has non-finite values")
    atomic_write(out, lambda tmp: np.save(tmp, psf), force=args.force, inputs=[args.eye])
    return 0


def _cmd_eye(args):
    eye = load_eye(args, args.eye)
    check_pupil(eye, args.pupil_mm, args.eye)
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


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vrr", description="Vision-realistic rendering: what this eye sees.")
    parser.add_argument("--version", action="version", version=f"vrr {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    p = sub.add_parser("psf", help="write an eye's PSF as an N×N .npy array",
                       description="Write the PSF (sum 1, centre at N//2) of an eye as .npy.")
    add_eye_options(p)
    p.add_argument("--pupil-mm", type=pupil_mm, required=True, metavar="P",
                   help=f"pupil diameter, mm ({PUPIL_HELP})")
    p.add_argument("--wavelength-nm", type=number("positive"), required=True, metavar="W",
                   help="wavelength, nm")
    p.add_argument("--defocus-d", type=number("any"), default=0.0, metavar="D",
                   help="added defocus, diopters (positive = myopic)")
    p.add_argument("--no-lca", action="store_true",
                   help="no longitudinal chromatic aberration re the eye data's wavelength")
    p.add_argument("--keep-tilt", action="store_true", help="keep tilt (j = 1, 2)")
    p.add_argument("--sce", action="store_true", help="Stiles–Crawford apodisation")
    p.add_argument("--view", choices=("isetbio", "patient"), default="isetbio",
                   help="orientation: ISETBio's (default) or the patient's (rows reversed)")
    p.add_argument("--pixel-arcmin", type=number("positive"), required=True, metavar="A",
                   help="pixel pitch, arcmin")
    p.add_argument("--size", type=count, required=True, metavar="N", help="pixels per side")
    p.add_argument("--point", action="store_true",
                   help="point samples at pixel centres instead of pixel-integrated values")
    p.add_argument("--aliasing", choices=("bounded", "kernel"), default="bounded",
                   help="bounded (default): within 1%% of peak of the true PSF; kernel: the "
                        "rendering kernel's shorter period, what vrr simulate convolves with "
                        "(docs/psf_period.md)")
    p.add_argument("--out", required=True, metavar="FILE.npy", help="output file")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_psf)

    p = sub.add_parser("eye", help="refraction, RMS, Strehl and best focus of an eye",
                       description="Describe an eye over a pupil.")
    add_eye_options(p, positional=True)
    p.add_argument("--pupil-mm", type=number("positive"), required=True, metavar="P",
                   help="pupil diameter, mm")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_eye)

    add_simulate(sub)
    add_compare(sub)
    from vrr.cli.lightfield import add_lightfield
    add_lightfield(sub)
    from vrr.cli.fit import add_fit_command
    add_fit_command(sub, number=number, count=count)
    return parser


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
    shown.clear()
    flags.clear()
    # SIGTERM (kill, a scheduler's time limit) ends the run as Ctrl-C does: files half written
    # are removed on the way out (vrr.files.atomic_write).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        with warnings.catch_warnings():
            # Here a warning is a message to the user (one line on stderr), never an error.
            warnings.simplefilter("default")
            warnings.showwarning = show_warning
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
            flags.update(_command_flags(parser, args))
            return int(args.func(args) or 0)
    except VrrInputError as exc:
        print(f"vrr: error: {name_flags(one_line(exc), flags)}", file=sys.stderr)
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
                 if "--max-memory-gb" in flags else "")
        print(f"vrr: error: out of memory ({one_line(exc)}); ask for less: a smaller image, "
              f"pupil or blur{tiles}", file=sys.stderr)
        return 2
    except Exception as exc:  # an internal failure, not the user's
        if debug:
            raise
        print(f"vrr: internal error: {type(exc).__name__}: {one_line(exc)} (rerun with --debug "
              "for the traceback)", file=sys.stderr)
        return 1
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    sys.exit(main())
