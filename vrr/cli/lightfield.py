"""``vrr lightfield info|refocus|view|depth``: light fields on the command line (issue 12, §4).

``LF`` is an HCI-layout folder or a ``.npy`` light field with its JSON side-car
(docs/conventions.md, section 19). Outputs are ``.exr`` (linear) or ``.png`` (sRGB), written
atomically, replaced only with ``--force``, never over an input; a user's mistake is one line,
exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from vrr.checks import MAX_APERTURE_MM, MIN_DEPTH_M
from vrr.cli.common import Parser, explainer, flags, number
from vrr.errors import VrrInputError

_IMAGE_TYPES = (".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


def _position(text):
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in mm (e.g. 2.5,-1; write "
                                         f"--position-mm=-3,2 when X is negative), got "
                                         f"{text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y in mm, got {text!r}")
    return x, y


def _inputs(args):
    from vrr.lightfield.formats import lightfield_files

    found = lightfield_files(args.lf)
    if getattr(args, "depth", None):
        found.append(Path(args.depth))
    return found


def _image_out(args):
    from vrr.files import check_output

    out = check_output(args.out, force=args.force, inputs=_inputs(args))
    if out.suffix.lower() not in _IMAGE_TYPES:
        raise VrrInputError(f"--out {out}: unknown image type {out.suffix.lower()!r}; use .exr "
                            "(linear) or .png, .jpg, .tif (display-encoded)")
    return out


def _load(args):
    from vrr.lightfield.formats import load_lightfield

    return load_lightfield(args.lf, depth=getattr(args, "depth", None))


def _cmd_info(args):
    lf = _load(args)
    info = lf.describe()
    info["source"] = str(args.lf)
    r0, c0 = lf.centre_index
    near = lf.disparity_px(1.0)  # for scale
    if args.json:  # JSON has no infinity: a focus at infinity is written "inf"
        if math.isinf(info["focus_distance_m"]):
            info["focus_distance_m"] = "inf"
        if info["depth"] and math.isinf(info["depth"]["max_m"]):
            info["depth"]["max_m"] = "inf"
        if info["depth"] and math.isinf(info["depth"]["min_m"]):
            info["depth"]["min_m"] = "inf"
        print(json.dumps(info, indent=2, allow_nan=False))
        return 0
    lines = [
        f"light field   {args.lf} ({lf.encoding} views)",
        f"views         {lf.rows}×{lf.cols}, centre ({r0}, {c0}), each {lf.width}×{lf.height} px, "
        f"{lf.channels} channel{'s' if lf.channels > 1 else ''}",
        f"baseline      {lf.baseline_mm:g} mm (camera plane {(lf.cols - 1) * lf.baseline_mm:g} × "
        f"{(lf.rows - 1) * lf.baseline_mm:g} mm)",
        f"focal length  {lf.focal_px:.2f} px (field of view {lf.fov_deg:.2f}° across)",
        f"focus         {lf.focus_distance_m:g} m has zero disparity; a point at 1 m moves "
        f"{near:+.3f} px per view step",
    ]
    if info["depth"]:
        lines.append(f"depth         {info['depth']['min_m']:.3g}–{info['depth']['max_m']:.3g} m "
                     "(centre view)")
    else:
        lines.append("depth         none given (methods that need it estimate it)")
    print("\n".join(lines))
    return 0


def _cmd_refocus(args):
    out = _image_out(args)
    if args.method == "levoy" and args.depth:
        raise VrrInputError("--depth: --method levoy (plain shift-and-add) uses no depth; drop "
                            "--depth or use --method isaksen")
    lf = _load(args)
    from vrr.lightfield.refocus import refocus
    from vrr.scenes.io import write_image

    explain = explainer() if args.explain else None
    if explain and args.method == "isaksen" and lf.depth_m is None:
        explain("no --depth: the depth that fills the aperture is estimated from the light "
                "field (plane sweep)")
    image = refocus(lf, focus_m=args.focus_m, aperture_mm=args.aperture_mm,
                    aperture=args.aperture, method=args.method, explain=explain)
    write_image(out, image, force=args.force, inputs=_inputs(args))
    if explain:
        explain(f"wrote {out}")
    return 0


def _cmd_view(args):
    out = _image_out(args)
    if args.method == "levoy" and args.depth:
        raise VrrInputError("--depth: --method levoy interpolates without depth; drop --depth "
                            "or use --method lumigraph")
    lf = _load(args)
    from vrr.lightfield.views import levoy_view, lumigraph_view
    from vrr.scenes.io import write_image

    x, y = args.position_mm
    half = ((lf.cols - 1) / 2 * lf.baseline_mm, (lf.rows - 1) / 2 * lf.baseline_mm)
    if abs(x) > half[0] + 1e-9 or abs(y) > half[1] + 1e-9:
        raise VrrInputError(f"--position-mm {x:g},{y:g}: outside the camera plane's views "
                            f"(|X| ≤ {half[0]:g} mm, |Y| ≤ {half[1]:g} mm); choose a position "
                            "inside the grid")
    explain = explainer() if args.explain else None
    if args.method == "levoy":
        if explain:
            explain(f"Levoy–Hanrahan view at ({x:g}, {y:g}) mm: quadrilinear interpolation "
                    "with the 4-D aperture prefilter, no depth")
        image = levoy_view(lf, x_mm=x, y_mm=y)
    else:
        if explain and lf.depth_m is None:
            explain("no --depth: the depth proxy is estimated from the light field (plane "
                    "sweep)")
        image = lumigraph_view(lf, x_mm=x, y_mm=y, explain=explain)
    write_image(out, image, force=args.force, inputs=_inputs(args))
    if explain:
        explain(f"wrote {out}")
    return 0


def _cmd_depth(args):
    from vrr.files import atomic_write, check_output

    out = check_output(args.out, force=args.force, inputs=_inputs(args))
    if out.suffix.lower() not in (".exr", ".npy"):
        raise VrrInputError(f"--out {out}: depth is written as .exr (one Z channel, metres) or "
                            ".npy; use one of those")
    lf = _load(args)
    from vrr.lightfield.depth import estimate_depth

    explain = explainer() if args.explain else None
    if explain:
        explain(f"plane sweep over {lf.rows}×{lf.cols} views of {lf.width}×{lf.height} px: "
                "disparities −4…4 px per view step, 1/4 px apart, refined by a parabola; "
                "docs/lightfield.md gives its accuracy")
    depth = estimate_depth(lf)
    if out.suffix.lower() == ".npy":
        import numpy as np

        atomic_write(out, lambda tmp: np.save(tmp, depth), force=args.force,
                     inputs=_inputs(args))
    else:
        from vrr.scenes.io import write_depth

        write_depth(out, depth, force=args.force, inputs=_inputs(args))
    if explain:
        explain(f"wrote {out}")
    return 0


def with_action_flags(func):
    """Run ``func`` with this action's flags known, so messages name ``--focus-m`` where the
    API says `focus_m`."""

    def run(args):
        flags.update(args.lightfield_parser._option_string_actions)
        return func(args)

    return run


def _no_action(args):
    raise VrrInputError("vrr lightfield: give an action: info, refocus, view or depth (see "
                        "`vrr lightfield --help`)")


def add_lightfield(sub):
    """Register ``vrr lightfield`` and its actions; returns the actions' sub-parser group (where
    ``lens`` is added)."""
    p = sub.add_parser("lightfield", help="light fields: info, refocus, new views, depth",
                       description="Light fields (HCI folders or .npy + JSON): describe, "
                                   "refocus, render new views, estimate depth.")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_no_action)
    actions = p.add_subparsers(dest="lightfield_action", metavar="ACTION", parser_class=Parser)

    def action(name, func, help_text, description):
        q = actions.add_parser(name, help=help_text, description=description)
        q.add_argument("lf", metavar="LF", help="HCI light-field folder or .npy light field")
        q.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
        q.set_defaults(func=with_action_flags(func), lightfield_parser=q)
        return q

    def outputs(q, what="image"):
        q.add_argument("--out", required=True, metavar="OUT",
                       help=f"output {what} (.exr linear, .png sRGB)" if what == "image"
                       else "output depth map (.exr Z channel, metres; or .npy)")
        q.add_argument("--force", action="store_true", help="replace an existing output")
        q.add_argument("--explain", action="store_true", help="print what is done on stderr")

    def depth_option(q):
        q.add_argument("--depth", metavar="FILE",
                       help="the centre view's depth, metres (EXR, the benchmark's PFM, .npy); "
                            "without it, estimated where needed")

    q = action("info", _cmd_info, "describe a light field",
               "Print a light field's views, baseline, focal length and focus distance.")
    depth_option(q)
    q.add_argument("--json", action="store_true", help="print one JSON object")

    q = action("refocus", _cmd_refocus, "refocus with a thin-lens aperture",
               "The thin-lens image from the centre view through a circular aperture of "
               "diameter A mm focused at F m, framed as the centre view (Isaksen et al. 2000).")
    q.add_argument("--focus-m", type=number("positive", allow_inf=True, minimum=MIN_DEPTH_M,
                                            unit="m", why="nothing lies nearer than 1 cm"),
                   required=True, metavar="F", help="focus distance, m (inf allowed)")
    q.add_argument("--aperture-mm", type=number("positive", maximum=MAX_APERTURE_MM, unit="mm",
                                                why="no camera lens is a metre across"),
                   required=True, metavar="A", help="aperture diameter, mm")
    q.add_argument("--aperture", choices=("disc", "square", "gaussian"), default="disc",
                   help="aperture shape (a square's side, a Gaussian's 4σ = A; default disc)")
    q.add_argument("--method", choices=("isaksen", "levoy"), default="isaksen",
                   help="isaksen: the aperture filled between views (default); levoy: plain "
                        "shift-and-add of the views")
    depth_option(q)
    outputs(q)

    q = action("view", _cmd_view, "render a new view",
               "A new view from a point on the camera plane (x right, y up, origin at the "
               "centre view); zero disparity at the data's focus distance.")
    q.add_argument("--position-mm", type=_position, required=True, metavar="X,Y",
                   help="camera-plane position, mm (write --position-mm=-3,2 when X < 0)")
    q.add_argument("--method", choices=("levoy", "lumigraph"), default="levoy",
                   help="levoy: quadrilinear with the aperture prefilter (default); lumigraph: "
                        "depth-corrected, occlusion-aware")
    depth_option(q)
    outputs(q)

    q = action("depth", _cmd_depth, "estimate the centre view's depth",
               "Estimate the centre view's depth from the light field (plane sweep).")
    outputs(q, what="depth")
    return actions


__all__ = ["add_lightfield", "with_action_flags"]
