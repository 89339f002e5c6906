"""``vrr fit``: Zernike coefficients from a wavefront map or Shack–Hartmann slopes (nlopt fit).

::

    vrr fit FILE [--kind auto|map|slopes] [--pupil-mm P] [--sample-mm S] [--max-order K]
            [--robust] [--fit-centre] [--out EYEFILE [--force]] [--json]
            [--wavelength-nm W] [--strict] [--lenslet-average]

``--json`` prints one object with at least ``coefficients_um`` (OSA j from 0, µm),
``pupil_mm``, ``residual_rms_um`` (µm for a map; for slopes the slope residual in mrad = µm/mm,
as ``residual_rms_unit`` says), ``max_order`` and ``condition_number``. When the data do not
support ``--max-order``, the highest supported order is fitted with a warning on stderr (exit 0);
``--strict`` refuses instead (exit 2). ``--out`` writes the eye in the vrr self-describing
format (.csv or .json), never over the input, replacing a file only with ``--force``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vrr.errors import VrrInputError

__all__ = ["add_fit_command"]


def add_fit_command(sub, *, number, count):
    """Add the ``fit`` subcommand to ``sub`` (argparse subparsers of ``vrr``).

    ``number(kind)`` and ``count`` are the CLI's value parsers (``_number``, ``_count``).
    """
    p = sub.add_parser(
        "fit", help="fit Zernike coefficients to a wavefront map or Shack-Hartmann slopes",
        description="Fit OSA Zernike coefficients (µm) to a gridded wavefront map or to "
                    "Shack-Hartmann slopes / spot displacements (formats: wavefronts/README.md).")
    p.add_argument("file", metavar="FILE", help="wavefront map (CSV, .npy) or slope/spot table")
    p.add_argument("--kind", choices=("auto", "map", "slopes"), default="auto",
                   help="what FILE holds (default: decided from its content)")
    p.add_argument("--pupil-mm", type=number("positive"), metavar="P",
                   help="pupil diameter, mm: for a map the diameter its valid samples span; for "
                        "slopes it overrides the header (not larger)")
    p.add_argument("--sample-mm", type=number("positive"), metavar="S",
                   help="map sample spacing, mm (then --pupil-mm, if given, is the pupil fitted)")
    p.add_argument("--max-order", type=count, default=6, metavar="K",
                   help="highest radial Zernike order to fit (default 6)")
    p.add_argument("--robust", action="store_true",
                   help="robust loss (Huber then Tukey biweight, MAD scale): outliers ignored")
    p.add_argument("--fit-centre", "--fit-center", dest="fit_centre", action="store_true",
                   help="find the pupil centre from where the data are (decentred pupil)")
    p.add_argument("--lenslet-average", action="store_true",
                   help="slopes: model each as the mean over its lenslet square (side = the "
                        "header's lenslet_pitch_mm) instead of the slope at the lenslet centre")
    p.add_argument("--wavelength-nm", type=number("positive"), metavar="W",
                   help="measurement wavelength, nm (overrides the file's)")
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 2) instead of lowering an order the data do not support")
    p.add_argument("--out", metavar="EYEFILE",
                   help="write the fitted eye (.csv or .json, vrr self-describing format)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_fit)
    return p


def _cmd_fit(args):
    from vrr.files import check_output
    from vrr.wavefront.coefficients import read_zemax_zernike, write_eye
    from vrr.wavefront.fit import fit, fit_listing
    from vrr.wavefront.measurements import detect_kind, read_measurement

    if args.force and not args.out:
        raise VrrInputError("--force applies to --out; give --out EYEFILE or leave --force out")
    if args.out:
        out = check_output(args.out, force=args.force, inputs=[args.file])
        if out.suffix.lower() not in (".csv", ".json"):
            raise VrrInputError(f"--out {out}: an eye file is .csv or .json (the vrr "
                                "self-describing format); choose one of those names")
    kind = args.kind
    if kind == "auto":
        kind = detect_kind(args.file)
        if kind == "coefficients":  # not a measurement: read_measurement says why, on one line
            read_measurement(args.file)
    if kind == "zemax":
        if (args.sample_mm is not None or args.robust or args.fit_centre or args.strict
                or args.lenslet_average):
            raise VrrInputError(f"{args.file}: a Zemax coefficient listing is converted, not "
                                "fitted; --sample-mm, --robust, --fit-centre, --strict and "
                                "--lenslet-average do not apply (leave them out)")
        record = read_zemax_zernike(args.file, pupil_mm=args.pupil_mm,
                                    wavelength_nm=args.wavelength_nm)
        result = fit_listing(record, max_order=args.max_order)
    else:
        # `auto` again when the file's kind was detected: the reader then checks it looks like one
        measurement = read_measurement(args.file, kind=args.kind, pupil_mm=args.pupil_mm,
                                       sample_mm=args.sample_mm,
                                       wavelength_nm=args.wavelength_nm)
        if args.out and measurement.wavelength_nm is None:
            raise VrrInputError(f"{args.file}: the file does not say its wavelength, which an eye "
                                "file needs; pass --wavelength-nm")
        lenslet = None
        if args.lenslet_average:
            if measurement.kind != "slopes":
                raise VrrInputError(f"{args.file}: --lenslet-average applies to slopes, not a "
                                    "wavefront map; leave it out")
            if "lenslet_pitch_mm" not in measurement.meta:
                raise VrrInputError(f"{args.file}: --lenslet-average needs the lenslet size; add "
                                    "'# lenslet_pitch_mm: …' to the header")
            lenslet = float(measurement.meta["lenslet_pitch_mm"])
        result = fit(measurement, max_order=args.max_order, robust=args.robust,
                     fit_centre=args.fit_centre, strict=args.strict, lenslet_mm=lenslet)
    if args.out:
        write_eye(args.out, result.to_record(), force=args.force, inputs=[args.file])
    if args.json:
        s = result.summary()
        s["out"] = str(args.out) if args.out else None
        print(json.dumps(s, indent=2))
        return 0
    print(_text(result, args))
    return 0


def _text(result, args):
    from vrr.wavefront.fit import COND_MAX, mode_labels

    unit = "µm" if result.residual_unit == "um" else "mrad"
    what = {"map": "wavefront map", "slopes": "slopes", "listing": "coefficient listing"}
    wl = f", {result.wavelength_nm:g} nm" if result.wavelength_nm else ""
    lowered = (f" (asked {result.requested_order}; the data support no more)"
               if result.max_order < result.requested_order else "")
    piston = "; piston not fitted from slopes (0)" if result.kind == "slopes" else ""
    dx, dy = result.centre_offset_mm
    lines = [
        f"fit           {what[result.kind]} {Path(args.file).name}: {result.n_used} of "
        f"{result.n_values} values, {result.pupil_mm:g} mm pupil{wl}",
        f"order         {result.max_order}{lowered}, {result.coefficients_um.size} "
        f"coefficients{piston}",
        f"residual RMS  {result.residual_rms:.4g} {unit}"
        + (f" (robust scale {result.robust_scale:.4g} {unit})" if result.robust_scale else ""),
        f"condition     {result.condition_number:.3g} (column-normalised design matrix; "
        f"supported up to {COND_MAX:g})",
        f"centre        offset ({dx:+.4f}, {dy:+.4f}) mm"
        + (" (fitted)" if args.fit_centre else ""),
        "  j   n   m   coefficient (µm)",
    ]
    for (j, n, m), c in zip(mode_labels(result.coefficients_um.size), result.coefficients_um,
                            strict=True):
        lines.append(f"{j:3d} {n:3d} {m:+3d}   {c:+.6f}")
    if args.out:
        lines.append(f"wrote {args.out}")
    return "\n".join(lines)
