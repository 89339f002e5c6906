"""``vrr simulate`` and ``vrr compare``: a scene rendered through an eye or a thin lens.

The options a method or optics would not use are refused by name, the output is checked before
any work, and the memory budget decides tiling (README, "Memory")."""

from __future__ import annotations

import argparse
import math
import sys

from vrr.checks import (
    MAX_BLUR_FRAMES,
    MAX_STEP_D,
)
from vrr.cli.common import (
    Progress,
    add_scene_optics,
    available_memory_bytes,
    count,
    explainer,
    number,
    simulation_optics,
    size,
)
from vrr.cli.lightfield_eye import add_simulate_lightfield, simulate_lightfield
from vrr.errors import VrrInputError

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


def check_render_options(args):
    """Refuse the rendering options the method or optics would not use (vrr cohort's too)."""
    _check_render_options(args)


#: Bytes per pixel that loading a scene holds at its peak: linear float32 RGB (decoded in place),
#: the depth map read and filled (float32, float64 on the way) and its mask; measured 0.73 GB
#: for a 24-megapixel PNG with a .npy depth map, read and written (about 30 bytes a pixel).
LOAD_BYTES_PER_PX = 32


def _check_scene_fits(scene_path, budget: int) -> None:
    """Refuse, from the image's header and before its pixels are read, a scene that cannot even
    be loaded within the memory budget (bytes)."""
    from vrr.scenes.io import image_shape

    height, width, _ = image_shape(scene_path)
    need = LOAD_BYTES_PER_PX * height * width
    if need > budget:
        raise VrrInputError(
            f"--max-memory-gb: loading this {width}×{height} scene ({scene_path}) needs about "
            f"{size(need)}, over the budget of {size(budget)}; raise --max-memory-gb or use a "
            "smaller image")


def _cmd_simulate(args):
    from vrr.files import check_output

    if args.lightfield is not None:  # an eye through a light field: vrr/cli/lightfield_eye.py
        return simulate_lightfield(args)
    if args.scene is None:
        raise VrrInputError("give --scene SCENE (an image with depth) or --lightfield LF")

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

    budget = (int(args.max_memory_gb * 2**30) if args.max_memory_gb is not None
              else available_memory_bytes() // 2)
    if not str(args.scene).startswith("demo:"):
        _check_scene_fits(args.scene, budget)
    scene = load_scene(args.scene, depth=args.depth, depth_scale_m=args.depth_scale_m,
                       disparity=args.disparity, baseline_mm=args.baseline_mm,
                       focal_px=args.focal_px, doffs_px=args.doffs_px, fov_deg=args.fov_deg)
    optics = simulation_optics(args)
    # Measured peak of an untiled render: 6.3–7.8× the float32 RGB frame (README, "Memory").
    per_px = 10 * scene.rgb.itemsize * scene.rgb.shape[2]  # with a margin
    resident = scene.rgb.nbytes * 2 + scene.depth_m.size * 12  # scene, output, defocus map
    tile = args.tile_px
    if scene.depth_m.size * per_px + resident > budget:
        room = budget - resident
        if room <= 0:
            raise VrrInputError(
                f"--max-memory-gb: this {scene.rgb.shape[1]}×{scene.rgb.shape[0]} scene needs "
                f"{size(resident)} just to hold it and its result, over the budget of "
                f"{size(budget)}; raise --max-memory-gb or use a smaller image")
        if tile is None and args.method == "slices":
            tile = max(64, int(math.sqrt(room / per_px) / 2))  # the tile with its margins fits
    frame = resident
    explain = explainer() if args.explain else None
    progress = None if args.quiet else Progress(f"vrr simulate ({args.method})")
    step_d = _DEFAULT_STEP_D if args.step_d is None else args.step_d
    if args.method == "slices" and args.optics == "eye":
        stored = None
        if not args.no_cache:  # kernels kept on disk from earlier runs (vrr.optics.bank_cache)
            from vrr.optics.bank_cache import BankStore, StoredKernelBank

            channels = scene.rgb.shape[2]
            stored = StoredKernelBank(optics.kernel_bank(scene.pixel_pitch_rad,
                                                         channels=channels), BankStore())
            optics.use_kernel_bank(stored, pixel_pitch_rad=scene.pixel_pitch_rad,
                                   channels=channels)
        image = simulate(scene, optics, step_d=step_d, max_memory_bytes=budget - frame,
                         explain=explain, tile_px=tile, quality=args.quality,
                         wavelengths_per_channel=optics.wavelengths_per_channel,
                         progress=progress)
        if stored is not None:
            stored.save()
            if explain is not None:
                for line in [stored.describe(), *stored.store.notes]:
                    explain(line)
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


def add_simulate(sub):
    p = sub.add_parser("simulate", help="an RGB-D scene as this eye sees it",
                       description="Render a scene with depth as a measured eye sees it, focused "
                                   "at a distance (blurring by discrete depth, 1/8 D slices).")
    add_scene_optics(p)
    add_simulate_lightfield(p)
    g = p.add_argument_group("rendering")
    g.add_argument("--method", choices=("slices", "potmesil", "rokita", "shinya", "reference"),
                   default="slices",
                   help="slices (default: blurring by discrete depth), the survey's potmesil, "
                        "rokita, shinya, or the slow ground-truth reference")
    g.add_argument("--step-d", metavar="S",
                   type=number("positive", maximum=MAX_STEP_D, unit="D",
                                why="slices farther apart blur each plane with kernels that far "
                                    "off"),
                   help=f"slice spacing, diopters (default 0.125, at most {MAX_STEP_D:g}); "
                        "--method slices, potmesil and rokita")
    g.add_argument("--quality", choices=("draft", "standard", "high"),
                   help="a preset on the measured accuracy–time front (docs/accuracy.md): "
                        "slice step, kernel crop, wavelengths; --explain shows its expected "
                        "error")
    g.add_argument("--max-memory-gb", type=number("positive"), metavar="G",
                   help="memory budget of --method slices, GiB (default: half the available "
                        "memory). A scene whose kernels cannot fit the budget, or whose blur is "
                        f"more than {MAX_BLUR_FRAMES}× the frame's larger side, is refused "
                        "before any work")
    g.add_argument("--tile-px", type=count, metavar="T",
                   help="render in tiles of T×T pixels (default: only when the memory budget "
                        "needs it; --method slices)")
    g.add_argument("--explain", action="store_true",
                   help="print the plan: eye state, slices used and skipped, PSF sizes")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--no-cache", action="store_true",
                   help="neither read nor write the kernel cache (the user's cache folder, or "
                        "$VRR_CACHE_DIR): compute every kernel")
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
    from vrr.methods.compare import compare, figure, pyplot
    from vrr.methods.slices import check_blur
    from vrr.scenes.scene import load_scene

    pyplot()  # a real matplotlib, or the line that says what to install, before any rendering

    scene = load_scene(args.scene, depth=args.depth, depth_scale_m=args.depth_scale_m,
                       disparity=args.disparity, baseline_mm=args.baseline_mm,
                       focal_px=args.focal_px, doffs_px=args.doffs_px, fov_deg=args.fov_deg)
    optics = simulation_optics(args)
    check_blur(scene, optics)
    explain = explainer() if args.explain else None
    result = compare(scene, optics, methods=names, reference=not args.no_reference,
                     n_pupil=args.n_pupil, explain=explain)
    print(result.table())
    figure(result, out, encoding=scene.encoding if scene.encoding != "linear" else "srgb",
           title=f"{scene.name}: {optics!r}", force=args.force, inputs=inputs)
    return 0


def add_compare(sub):
    p = sub.add_parser("compare", help="methods side by side with their errors, as a figure",
                       description="Render one scene with several methods and the same optics; "
                                   "write the images side by side (PNG) and print the errors "
                                   "against the reference renderer.")
    add_scene_optics(p)
    g = p.add_argument_group("comparison")
    g.add_argument("--methods", default="slices,potmesil,rokita,shinya", metavar="A,B,C",
                   help="comma-separated methods (default: slices,potmesil,rokita,shinya)")
    g.add_argument("--no-reference", action="store_true",
                   help="skip the (slow) reference renderer and its error metrics")
    g.add_argument("--n-pupil", type=count, default=256, metavar="N",
                   help="lens samples of the reference (default 256)")
    g.add_argument("--explain", action="store_true", help="print each method's time")
    p.add_argument("--out", required=True, metavar="FIGURE.png", help="output figure")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_compare)
