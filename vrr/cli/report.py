"""``vrr report``: one self-contained HTML page explaining an eye (vrr.report)."""

from __future__ import annotations

import argparse
import importlib.util
import sys

from vrr.cli.common import add_eye_options, check_pupil, load_eye, number, pupil_mm
from vrr.errors import VrrInputError


def _cmd_report(args):
    from vrr.files import check_output

    out = check_output(args.out, force=args.force, inputs=[args.eye])
    if out.suffix.lower() not in (".html", ".htm"):
        raise VrrInputError(f"--out {out}: the report is an HTML page; use a .html name")
    if importlib.util.find_spec("matplotlib") is None:
        raise VrrInputError('vrr report draws with matplotlib: pip install "vrr[report]"')
    eye = load_eye(args, args.eye)
    check_pupil(eye, args.pupil_mm, args.eye)
    if args.age is not None:
        from vrr.optics.focus import accommodation_amplitude_d

        accommodation_amplitude_d(args.age)
    from vrr.report.clinic import clinical_figures
    from vrr.report.page import write_report

    figures = clinical_figures(eye, pupil_mm=args.pupil_mm, age_years=args.age)
    write_report(out, figures, force=args.force, inputs=[args.eye])
    print(f"wrote {out}", file=sys.stderr)
    return 0


def add_report(sub):
    p = sub.add_parser("report", help="an eye explained on one HTML page, for a clinician",
                       description="Write a self-contained HTML report of an eye: refraction, "
                                   "wavefront, PSF, MTF and a letter chart as the eye sees it.")
    p.add_argument("--eye", required=True, metavar="FILE",
                   help="coefficient file (formats: wavefronts/README.md)")
    add_eye_options(p, eye_flag=False)
    p.add_argument("--pupil-mm", type=pupil_mm, required=True, metavar="P",
                   help="pupil diameter, mm (≤ the measured pupil)")
    p.add_argument("--age", type=number("nonnegative"), metavar="Y",
                   help="age, years: the amplitude of accommodation (default the file's age, "
                        "else 10 D)")
    p.add_argument("--out", required=True, metavar="REPORT.html", help="output page")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_report)
