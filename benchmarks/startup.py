"""Benchmark: what a user waits for before vrr does anything — whole processes, in one run.

Run by hand (not part of the test suite), from the repository root::

    python benchmarks/startup.py [--repeats 7]

Each case is a fresh interpreter (``sys.executable``) with this checkout first on ``PYTHONPATH``;
the cases run in turn, round after round (so a change of load hits all of them alike), and each
is reported as the median of its rounds and as the difference against the bare baseline
``python -c "import numpy, scipy.fft"`` of the same run — the goal of issue 13:

- ``vrr --help`` and ``import vrr`` + a first use of the API (reading an eye, its refraction):
  ≤ 0.3 s above the baseline;
- ``vrr eye FILE --pupil-mm 6 --json`` (its best focus included): ≤ 0.5 s above it.

Also timed: ``import vrr.methods.slices`` (what ``vrr.simulate`` loads) and a tiny render, and
which heavy packages each case imported (colour-science, matplotlib, scipy.optimize). On a
machine shared with other work every process slows alike: the ratio to the baseline is the
figure that carries over; the load average is printed with it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EYE = "wavefronts/case_myope_-3D.csv"
HEAVY = ("colour", "matplotlib", "scipy.optimize", "skimage", "nlopt")

#: name → (argv after the interpreter, goal in seconds above the baseline or None)
CASES = {
    "bare: import numpy, scipy.fft": (["-c", "import numpy, scipy.fft"], None),
    "vrr --help": (["-m", "vrr.cli", "--help"], 0.3),
    "import vrr; Eye.from_file; refraction": (
        ["-c", f"import vrr; vrr.Eye.from_file({EYE!r}).refraction()"], 0.3),
    "vrr eye FILE --pupil-mm 6 --json": (
        ["-m", "vrr.cli", "eye", EYE, "--pupil-mm", "6", "--json"], 0.5),
    "import vrr.methods.slices": (["-c", "import vrr.methods.slices"], None),
    "a 16 x 16 render (monochromatic)": (
        ["-c", "import numpy as np, vrr; s = vrr.scene_from_arrays(np.ones((16, 16, 3)), "
               "np.full((16, 16), 2.0), fov_deg=2.0); vrr.simulate(s, None, pupil_mm=3.0, "
               "accommodation_d=0.5, monochromatic_nm=555.0)"], None),
}


def run(argv, env):
    t = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=ROOT, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def heavy_imports(argv, env):
    """The heavy packages a case imports (from ``-X importtime``)."""
    out = subprocess.run([sys.executable, "-X", "importtime", *argv], cwd=ROOT, env=env,
                         check=True, capture_output=True, text=True).stderr
    names = {line.rsplit("|", 1)[-1].strip() for line in out.splitlines() if "|" in line}
    return [h for h in HEAVY if h in names]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="rounds (default 7)")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode
    for argv, _ in CASES.values():  # warm the file cache and the bytecode
        run(argv, env)
    times = {name: [] for name in CASES}
    for _ in range(args.repeats):
        for name, (argv, _) in CASES.items():
            times[name].append(run(argv, env))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} cores, load average {load:.2f} at the end; median of "
          f"{args.repeats} alternating rounds, whole processes\n")
    base = statistics.median(times["bare: import numpy, scipy.fft"])
    print("| case | median s | / baseline | above the baseline s | goal | heavy imports |")
    print("|---|---|---|---|---|---|")
    for name, (argv, goal) in CASES.items():
        med = statistics.median(times[name])
        extra = med - base
        verdict = "" if goal is None else f"≤ {goal:g}: " + ("met" if extra <= goal else "NOT met")
        heavy = ", ".join(heavy_imports(argv, env)) or "none"
        print(f"| {name} | {med:.3f} | {med / base:.2f} | {extra:+.3f} | {verdict} | {heavy} |")


if __name__ == "__main__":
    main()
