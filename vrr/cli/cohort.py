"""``vrr cohort``: one scene as many eyes see it, on Dask (vrr.population.cohort).

Every option of ``vrr simulate`` applies to each eye; ``--eyes`` names the eyes. What can be
checked without rendering is, before the cluster starts: the options (on an aberration-free
eye), the output folder, the eyes' files (an unreadable one is recorded as a failed eye).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys

from vrr.checks import MAX_STEP_D
from vrr.cli.common import (
    Progress,
    add_scene_optics,
    available_memory_bytes,
    count,
    explainer,
    eye_optics_keywords,
    number,
)
from vrr.cli.render import check_render_options
from vrr.errors import VrrInputError


def _settings(args) -> dict:
    """The per-eye settings: EyeOptics keywords (less the eye) and the render's options."""
    eye_options = eye_optics_keywords(args)
    render = {}
    if args.method == "slices":
        render["step_d"] = 0.125 if args.step_d is None else args.step_d
        if args.quality is not None:
            render["quality"] = args.quality
        if args.tile_px is not None:
            render["tile_px"] = args.tile_px
    elif args.step_d is not None:
        render["step_d"] = args.step_d
    if args.max_memory_gb is not None and args.method == "slices":
        render["max_memory_bytes"] = int(args.max_memory_gb * 2**30)
    return {"eye_options": eye_options, "render_options": render, "method": args.method}


def _check(args):
    if args.eye is not None or args.eye_index is not None:
        raise VrrInputError("--eye, --eye-index: vrr cohort takes its eyes from --eyes "
                            "FILE|DIR|virtual:N[:SEED]")
    if args.optics != "eye" or args.aperture_mm is not None or args.idf is not None:
        raise VrrInputError("--optics, --aperture-mm, --idf: a cohort is of eyes; drop them")
    if args.pupil_mm is None:
        raise VrrInputError("--pupil-mm is required (the pupil diameter, mm)")
    if (args.focus_m is None) == (args.accommodation_d is None):
        raise VrrInputError("give one of --focus-m M (the fixated distance) and "
                            "--accommodation-d A")
    if args.scheduler is not None and args.workers is not None:
        raise VrrInputError("--workers: the cluster at --scheduler has its own workers; drop "
                            "--workers (or --scheduler, for a LocalCluster)")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise VrrInputError(f"--scheduler {args.scheduler}: give the scheduler's address, "
                            "tcp://HOST:PORT (printed by `dask scheduler`)")
    check_render_options(args)
    if importlib.util.find_spec("distributed") is None:
        raise VrrInputError('vrr cohort runs on Dask: pip install "vrr[cohort]" '
                            "(dask.distributed)")


class _CohortProgress:
    """A bar on a terminal; otherwise one line per finished eye (stderr)."""

    def __init__(self):
        self.bar = Progress("vrr cohort")

    def __call__(self, done, total, record):
        if self.bar.live:
            self.bar(done, total)
        elif record is not None:
            what = "ok" if record["status"] == "ok" else f"failed: {record['error']}"
            print(f"vrr cohort: {done}/{total} {record['eye']} {what} "
                  f"({record['seconds']:.1f} s)", file=sys.stderr, flush=True)


def _remove_empty_folders(folder) -> None:
    """``folder`` and the folders under it, where empty (deepest first); files are kept."""
    for sub in sorted((p for p in folder.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
        if not any(sub.iterdir()):
            sub.rmdir()
    if not any(folder.iterdir()):
        folder.rmdir()


def _cmd_cohort(args):
    _check(args)
    from pathlib import Path

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise VrrInputError(f"--out {out}: not a folder; give a folder for the cohort's images")
    settings = _settings(args)
    # The shared options, checked once on an aberration-free eye before any work.
    from vrr.optics.eye_optics import EyeOptics

    EyeOptics(None, **settings["eye_options"])
    from vrr.population.cohort import eye_tasks, run_cohort
    from vrr.scenes.scene import load_scene

    scene = load_scene(args.scene, depth=args.depth, depth_scale_m=args.depth_scale_m,
                       disparity=args.disparity, baseline_mm=args.baseline_mm,
                       focal_px=args.focal_px, doffs_px=args.doffs_px, fov_deg=args.fov_deg)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        tasks = eye_tasks(args.eyes, out=out, eye_pupil_mm=args.eye_pupil_mm,
                          eye_wavelength_nm=args.eye_wavelength_nm, eye_side=args.eye_side,
                          force=args.force)
        settings["scene"] = str(args.scene)
        result = run_cohort(scene, tasks, out=out, settings=settings,
                            scheduler=args.scheduler, workers=args.workers, force=args.force,
                            memory_bytes=available_memory_bytes(),
                            progress=None if args.quiet else _CohortProgress(),
                            explain=explainer() if args.explain else None)
    except BaseException:
        if created:  # a run refused or stopped before it wrote anything leaves no folders
            _remove_empty_folders(out)
        raise
    print(f"vrr cohort: {len(result.records) - result.failed} of {len(result.records)} eyes ok "
          f"({result.rendered} rendered, {result.skipped} already done); {result.manifest}",
          file=sys.stderr)
    if result.failed:
        raise VrrInputError(f"{result.failed} of {len(result.records)} eyes failed (their "
                            f"errors are in {result.manifest})")
    return 0


def _add_rendering_options(p):
    """vrr simulate's rendering options, applied to every eye."""
    g = p.add_argument_group("rendering (as vrr simulate, for every eye)")
    g.add_argument("--method", choices=("slices", "potmesil", "rokita", "shinya", "reference"),
                   default="slices", help="rendering method (default slices)")
    g.add_argument("--step-d", metavar="S",
                   type=number("positive", maximum=MAX_STEP_D, unit="D"),
                   help="slice spacing, diopters (default 0.125)")
    g.add_argument("--quality", choices=("draft", "standard", "high"),
                   help="a measured accuracy–time preset (docs/accuracy.md)")
    g.add_argument("--max-memory-gb", type=number("positive"), metavar="G",
                   help="memory budget of one eye's render, GiB")
    g.add_argument("--tile-px", type=count, metavar="T", help="render in tiles of T×T pixels")
    g.add_argument("--explain", action="store_true",
                   help="print the plan: eyes, workers, estimated memory per worker")
    g.add_argument("--quiet", action="store_true", help="no progress")


def add_cohort(sub):
    p = sub.add_parser("cohort", help="a scene as a population of eyes sees it (Dask)",
                       description="Render one scene through many eyes, one Dask task per eye, "
                                   "on a LocalCluster or an existing cluster; resumable.")
    p.add_argument("--eyes", required=True, metavar="FILE|DIR|virtual:N[:SEED]",
                   help="an eye file, a folder of eye files, or N Indiana virtual eyes drawn "
                        "with SEED (default 0; written to OUT/eyes)")
    add_scene_optics(p)
    _add_rendering_options(p)
    g = p.add_argument_group("cluster")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT (default: a LocalCluster "
                        "on this machine)")
    g.add_argument("--workers", type=count, metavar="N",
                   help="LocalCluster worker processes (default: one per two cores, fewer "
                        "when half the memory would not hold their renders)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: images/NAME.exr, cohort.json, mean/p10/p90, "
                        "contact_sheet.png")
    p.add_argument("--force", action="store_true", help="redo every eye")
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_cohort)
