"""The survey's image-based methods on one 512² layered scene: time and error vs the reference.

Usage::

    python benchmarks/methods.py                  # thin lens (disc IDF); prints the tables
    python benchmarks/methods.py --eye            # also a measured eye (isetbio_eye2, LCA, RGB)
    python benchmarks/methods.py --write-readme   # ... and rewrites the results block of
                                                  # benchmarks/README.md
    python benchmarks/methods.py --quick          # smoke run: 128², one repeat, same reference

The scene (vrr.scenes.layers): a dark bar at 0.5 m, in focus, 32 px wide; in front of the lower half
a tilted plane (coffee texture) receding from 0.7 m to 1.5 m; behind, the astronaut at 2 m. 20°
field of view. The thin lens: 8 mm aperture focused at 0.5 m, uniform-disc IDF — circles of
confusion of 6.6–15.5 px on the tilted plane and 17.4 px on the background.

Each method gets the flattened RGB-D image (what a pinhole camera sees); the ground truth, the
reference renderer (`vrr.methods.reference`, accumulation over :data:`TRUTH_PUPIL` = 1024 lens
points, ``--quick`` too) gets the layers, so it sees what the bar hides. The table's *reference*
row is the same renderer at :data:`ROW_PUPIL` = 256 lens points (its default), scored against
that 1024-point truth: its error is the sampling noise of a 256-point reference (the two sample
sets are different sunflower spirals). Errors: RMS over the frame and over the *edge band*
(pixels within the largest circle's radius of a depth edge, a jump of more than 0.25 D between
neighbours), in linear light (the scene's range is 0–1). Times: the fastest of ``--repeats``
runs, each with fresh optics (its kernels built inside the timing), wall clock on a shared
machine; "whole script" is the wall time from the script's start (imports included) to the end.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

#: When the script started (before numpy and vrr are imported), for its whole wall time.
SCRIPT_START = time.perf_counter()

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vrr.methods import METHODS  # noqa: E402
from vrr.methods.compare import vergence_edge_band  # noqa: E402
from vrr.optics.camera import ThinLens  # noqa: E402
from vrr.optics.eye import Eye  # noqa: E402
from vrr.optics.eye_optics import EyeOptics  # noqa: E402
from vrr.scenes import layers as L  # noqa: E402

#: What the survey reports for each method (Barsky et al. 2003, §§2–4).
HISTORICAL = {
    "slices": "156 s: 11 slices, teapot, 600 MHz G3 iBook (2003)",
    "potmesil": "3–125 min: 512², Prime 750 (1981), by aperture",
    "rokita": "— (none given)",
    "shinya": "155–213 s: 150 MHz R4400 (1994); 1321 s linear filtering",
    "reference": "— (distributed ray tracing)",
}

EDGE_JUMP_D = 0.25

#: Lens points of the ground truth every row is scored against (full and --quick runs alike).
TRUTH_PUPIL = 1024

#: Lens points of the table's "reference" row (the renderer at its default).
ROW_PUPIL = 256


def scene(n: int):
    back = L.plane(L.texture("astronaut", shape=(n, n)), depth_m=2.0, name="astronaut")
    lower = (np.arange(n) >= n // 2)[:, None] * np.ones(n, np.float32)
    tilted = L.tilted_plane(L.texture("coffee", shape=(n, n)), depth_first_m=0.7,
                            depth_last_m=1.5, alpha=lower, name="tilted plane")
    c0 = int(round(n * 200 / 512))
    bar = L.bar((n, n), depth_m=0.5, columns=(c0, c0 + max(1, n // 16)),
                colour=(0.02, 0.02, 0.02), name="bar")
    return L.layered_scene([bar, tilted, back], fov_deg=20.0, name="bar, tilted plane, astronaut")


def edge_band(optics, flat) -> np.ndarray:
    """Pixels within the largest circle's radius of a defocus jump > 0.25 D between neighbours."""
    d = optics.defocus_map(flat.depth_m)
    radius = float(np.max(optics.blur_diameter_px(d, pixel_pitch_rad=flat.pixel_pitch_rad))) / 2
    return vergence_edge_band(d, width_px=radius, jump_d=EDGE_JUMP_D)


def run_case(label, make_optics, layered, *, repeats, ref_pupil, say):
    flat = layered.flatten()
    optics = make_optics()
    band = edge_band(optics, flat)
    t = time.perf_counter()
    truth = METHODS["reference"](layered, make_optics(), n_pupil=ref_pupil)
    t_truth = time.perf_counter() - t
    rows = []
    for name, method in METHODS.items():
        kw = {"n_pupil": ROW_PUPIL} if name == "reference" else {}
        src = layered if name == "reference" else flat
        best, img = math.inf, None
        for _ in range(repeats):
            o = make_optics()
            t = time.perf_counter()
            img = method(src, o, **kw)
            best = min(best, time.perf_counter() - t)
        err = img.astype(np.float64) - truth
        rms = float(np.sqrt(np.mean(err**2)))
        rms_band = float(np.sqrt(np.mean(err[band] ** 2)))
        rms_rest = float(np.sqrt(np.mean(err[~band] ** 2)))
        rows.append((name, best, rms, rms_band, rms_rest))
    h, w = flat.rgb.shape[:2]
    say(f"#### {label}")
    say("")
    say(f"{w}×{h} px, {flat.rgb.shape[2]} channels, pixel {flat.pixel_pitch_rad * 1e3:.4f} mrad; "
        f"{optics.describe().removeprefix('optics: ')}. Edge band: {band.mean():.1%} of the "
        f"frame. Errors against the reference renderer at {ref_pupil} lens points "
        f"({t_truth:.1f} s); the reference row is the same renderer at {ROW_PUPIL} points.")
    say("")
    say("| method | time (s) | survey's figure | RMS | RMS, edge band | RMS, elsewhere |")
    say("|---|---:|---|---:|---:|---:|")
    for name, best, rms, rb, rr in rows:
        extra = f" ({ROW_PUPIL} points)" if name == "reference" else ""
        say(f"| {name}{extra} | {best:.2f} | {HISTORICAL[name]} | {rms:.4f} | {rb:.4f} | "
            f"{rr:.4f} |")
    say("")
    return rows


def run(args):
    lines = []

    def say(line=""):
        print(line)
        lines.append(line)

    n = 128 if args.quick else 512
    repeats = 1 if args.quick else args.repeats
    ref_pupil = TRUTH_PUPIL  # --quick too: the truth must be finer than the row it scores
    layered = scene(n)
    say("#### Machine")
    say("")
    say(f"- cpu: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs; "
        f"python {platform.python_version()}, numpy {np.__version__}")
    say("")
    run_case("Thin lens, uniform disc", lambda: ThinLens(8.0, 0.5), layered, repeats=repeats,
             ref_pupil=ref_pupil, say=say)
    if args.eye:
        eye = replace(Eye.from_file(ROOT / "wavefronts" / "isetbio_eye2.csv"),
                      name="isetbio_eye2")
        run_case("Measured eye (isetbio_eye2), 6 mm pupil, fixating 0.5 m, LCA, sRGB",
                 lambda: EyeOptics(eye, pupil_mm=6.0, focus_m=0.5), layered,
                 repeats=repeats, ref_pupil=ref_pupil, say=say)
    say(f"Whole script {time.perf_counter() - SCRIPT_START:.1f} s (wall time from its start, "
        "imports included); load average at the end (1, 5, 15 min): "
        + ", ".join(f"{x:.2f}" for x in os.getloadavg()) + ".")
    return lines


README_BEGIN = "<!-- methods-benchmark:begin (written by benchmarks/methods.py --write-readme) -->"
README_END = "<!-- methods-benchmark:end -->"


def write_readme(lines, argv):
    path = ROOT / "benchmarks" / "README.md"
    text = path.read_text()
    cmd = ("python benchmarks/methods.py " + " ".join(argv)).strip()
    block = "\n".join([README_BEGIN, "", f"Command: `{cmd}` — run {_dt.date.today().isoformat()}",
                       "", *lines, README_END])
    if README_BEGIN not in text or README_END not in text:
        raise SystemExit("benchmarks/README.md has no methods-benchmark block; add the section")
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(head + block + tail)
    os.replace(tmp, path)
    print(f"wrote {path.relative_to(ROOT)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 128², one repeat (the same 1024-point reference)")
    ap.add_argument("--eye", action="store_true", help="also a measured eye (slower)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per method (fastest reported)")
    ap.add_argument("--write-readme", action="store_true",
                    help="rewrite the results block of benchmarks/README.md")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")
    lines = run(args)
    if args.write_readme:
        write_readme(lines, argv if argv is not None else sys.argv[1:])


if __name__ == "__main__":
    main()
