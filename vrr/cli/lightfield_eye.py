"""``vrr simulate --lightfield`` (an eye through a light field) and ``vrr lightfield lens``.

Two hooks for the commands that own the parsers: :func:`add_simulate_lightfield` adds
``--lightfield`` (and its options) to ``vrr simulate``, whose command hands such a run to
:func:`simulate_lightfield`; :func:`add_lens` registers ``lens`` in the ``vrr lightfield``
subcommands. Light fields: docs/conventions.md, sections 16 and 19; the eye through one, 21;
lenses, 20.
"""

from __future__ import annotations

import argparse
import sys

from vrr.cli.common import Progress, count, explainer, flags, number, simulation_optics
from vrr.errors import VrrInputError

#: The ``vrr simulate`` options that mean nothing for a light field (it has its own geometry and
#: no slices), refused by name.
_SCENE_ONLY = {"--depth-scale-m": "depth_scale_m", "--disparity": "disparity",
               "--baseline-mm": "baseline_mm", "--focal-px": "focal_px",
               "--fov-deg": "fov_deg", "--step-d": "step_d", "--quality": "quality",
               "--tile-px": "tile_px", "--max-memory-gb": "max_memory_gb"}

_IMAGE_SUFFIXES = (".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


def add_simulate_lightfield(p) -> None:
    """Add the light-field options to ``vrr simulate``'s parser ``p`` (and make ``--scene``
    optional: a run gives one of ``--scene`` and ``--lightfield``)."""
    for action in p._actions:  # argparse offers no public way to relax a required option
        if "--scene" in action.option_strings:
            action.required = False
            action.help = (action.help or "") + " (or --lightfield)"
    g = p.add_argument_group("light field (instead of --scene)")
    g.add_argument("--lightfield", metavar="LF",
                   help="an HCI light-field folder or a .npy light field: the eye looks through "
                        "it from its centre view (occlusion-correct; --depth is its centre "
                        "view's depth, else its own or estimated)")
    g.add_argument("--n-pupil", type=count, metavar="N",
                   help="pupil points (rays per channel), one interpolated view each "
                        "(default 64; --lightfield)")
    g.add_argument("--views", choices=("warped", "lumigraph", "levoy", "nearest"),
                   help="how the view from a pupil point is made: warped (default: the nearest "
                        "view carried there by depth), lumigraph (depth-corrected blend of "
                        "views), levoy (no depth) or nearest (the nearest data view)")


def simulate_lightfield(args) -> int:
    """Run ``vrr simulate --lightfield``: the eye of the options looking through the light field."""
    from vrr.files import check_output

    if args.scene is not None:
        raise VrrInputError("--scene and --lightfield: give one of them (a scene with depth, or "
                            "a light field)")
    given = [flag for flag, name in _SCENE_ONLY.items()
             if getattr(args, name, None) is not None]
    if given:
        raise VrrInputError(f"{', '.join(given)}: {'it does' if len(given) == 1 else 'they do'}"
                            " not apply to --lightfield (the light field has its own geometry "
                            "and the eye is traced, not sliced); drop "
                            f"{'it' if len(given) == 1 else 'them'}")
    if getattr(args, "method", "slices") not in ("slices", None):
        raise VrrInputError(f"--method {args.method}: --lightfield renders with its own method "
                            "(the eye's rays through the light field); drop --method")
    if args.optics != "eye":
        raise VrrInputError("--optics thinlens with --lightfield: a thin lens through a light "
                            "field is `vrr lightfield refocus`; drop --optics")
    from vrr.lightfield.formats import lightfield_files

    inputs = [*lightfield_files(args.lightfield), *(p for p in (args.depth, args.eye) if p)]
    out = check_output(args.out, force=args.force, inputs=inputs)
    if out.suffix.lower() not in _IMAGE_SUFFIXES:
        raise VrrInputError(f"--out {out}: unknown image type {out.suffix.lower()!r}; use .exr "
                            "(linear) or .png, .jpg, .tif (display-encoded)")
    optics = simulation_optics(args)
    from vrr.lightfield.eye import see_through
    from vrr.lightfield.formats import load_lightfield
    from vrr.scenes.io import write_image

    field = load_lightfield(args.lightfield, depth=args.depth)
    explain = explainer() if args.explain else None
    progress = None if args.quiet else Progress("vrr simulate (light field)")
    image = see_through(field, optics, n_pupil=args.n_pupil or 64,
                        views=args.views or "warped", explain=explain, progress=progress)
    write_image(out, image, force=args.force, inputs=inputs)
    if args.explain:
        print(f"wrote {out}", file=sys.stderr)
    return 0


def _cmd_lens(args) -> int:
    from vrr.files import check_output

    flags.update(args.lens_parser._option_string_actions)  # messages name --focus-m, not focus_m
    from vrr.lightfield.formats import lightfield_files
    from vrr.optics.lens import LENSES

    inputs = [*lightfield_files(args.lightfield),
              *(p for p in (args.lens, args.depth) if p and p not in LENSES)]
    out = check_output(args.out, force=args.force, inputs=inputs)
    if out.suffix.lower() not in _IMAGE_SUFFIXES:
        raise VrrInputError(f"--out {out}: unknown image type {out.suffix.lower()!r}; use .exr "
                            "(linear) or .png, .jpg, .tif (display-encoded)")
    from vrr.lightfield.formats import load_lightfield
    from vrr.lightfield.heidrich import exact_image, heidrich_image
    from vrr.optics.lens import read_lens
    from vrr.scenes.io import write_image

    lens = read_lens(args.lens)
    field = load_lightfield(args.lightfield, depth=args.depth)
    explain = explainer() if args.explain else None
    progress = None if args.quiet else Progress(f"vrr lightfield lens ({args.method})")
    if args.method == "heidrich":
        image = heidrich_image(field, lens, focus_m=args.focus_m, stop_mm=args.stop_mm,
                               n_rays=args.n_rays, max_error_mrad=args.max_error_mrad,
                               explain=explain, progress=progress)
    else:
        if args.max_error_mrad != _DEFAULT_ERROR_MRAD:
            raise VrrInputError("--max-error-mrad is for --method heidrich (the exact trace "
                                "has no cells); drop it")
        if explain is not None:
            explain(f"{lens.describe()}; exact trace: {args.n_rays} rays per pixel")
        image = exact_image(field, lens, focus_m=args.focus_m, stop_mm=args.stop_mm,
                            n_rays=args.n_rays, progress=progress)
    write_image(out, image, encoding=field.encoding if field.encoding != "linear" else "auto",
                force=args.force, inputs=inputs)
    if args.explain:
        print(f"wrote {out}", file=sys.stderr)
    return 0


_DEFAULT_ERROR_MRAD = 0.5


def add_lens(sub) -> None:
    """Register ``lens`` in the ``vrr lightfield`` subcommands ``sub`` (an argparse
    subparsers object)."""
    p = sub.add_parser("lens", help="the light field through a real lens (Heidrich et al.)",
                       description="Render what a camera with a real lens (a prescription: "
                                   "surfaces, glasses, apertures) sees of a light field, by "
                                   "Heidrich et al.'s image-based lens model or the exact trace. "
                                   "The lens's entrance pupil sits on the camera plane at the "
                                   "centre view.")
    p.add_argument("lightfield", metavar="LF", help="an HCI light-field folder or a .npy")
    p.add_argument("--lens", required=True, metavar="FILE",
                   help="a lens prescription (radius_mm thickness_mm nd vd aperture_mm per "
                        "surface; vrr/optics/data/lenses/README.md) or a bundled lens: "
                        "double-gauss-50mm, fisheye-10mm")
    p.add_argument("--focus-m", required=True, metavar="F",
                   type=number("positive", unit="m"),
                   help="focused distance from the camera plane, metres (finite)")
    p.add_argument("--stop-mm", type=number("positive", unit="mm"), metavar="S",
                   help="aperture stop diameter, mm (default the prescription's; its entrance "
                        "pupil must fit inside the camera grid)")
    p.add_argument("--method", choices=("heidrich", "exact"), default="heidrich",
                   help="heidrich (default: virtual centres of projection per film cell) or "
                        "exact (every ray traced)")
    p.add_argument("--n-rays", type=count, default=64, metavar="N",
                   help="rays per film point over the exit pupil (default 64)")
    p.add_argument("--max-error-mrad", type=number("positive", unit="mrad"),
                   default=_DEFAULT_ERROR_MRAD, metavar="E",
                   help="split a film cell while its model errs by more, mrad (default 0.5)")
    p.add_argument("--depth", metavar="FILE", help="the centre view's depth map (metres)")
    p.add_argument("--explain", action="store_true", help="print the lens, film and cells")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output image: .exr (linear) or .png/.jpg/.tif (display-encoded)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_lens, lens_parser=p)


__all__ = ["add_simulate_lightfield", "simulate_lightfield", "add_lens"]
