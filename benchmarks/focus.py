"""Benchmark: the best-focus search (issue 13, goal 2: ≤ 0.1 s at a 6 mm pupil), in one run.

Run by hand (not part of the test suite), from the repository root::

    python benchmarks/focus.py [--rounds 3] [--pupils 6,3]

Every bundled eye measured over at least the largest pupil asked (``wavefronts/*.csv``, one eye a
file) gets its best focus (:meth:`vrr.Eye.best_focus_d`, at its data wavelength) with the cache
cleared, round after round; each eye's time is the median of its rounds and the table gives the
median and the slowest over the eyes, and the median CPU time (both threads of the scan's FFTs
counted; less sensitive to other processes than the wall time), with the load average (on a
machine shared with other work, compare figures from one run: ``--compare DIR`` times another
checkout in alternation, in its own processes, e.g. a ``git worktree`` of an earlier commit).
The best foci are printed as a checksum, and with ``--compare`` the largest difference between
the two checkouts.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def eyes(min_pupil_mm):
    from vrr.errors import VrrInputError
    from vrr.optics.eye import Eye

    out = []
    for f in sorted(glob.glob(str(ROOT / "wavefronts" / "*.csv"))):
        try:
            e = Eye.from_file(f)
        except VrrInputError:  # files holding several eyes
            continue
        if e.pupil_mm >= min_pupil_mm:
            out.append(e)
    return out


def one_round(pupils):
    """{pupil: [(seconds, best focus D) per eye]} for this checkout, caches cleared per eye."""
    found = eyes(max(pupils))
    res = {}
    for p in pupils:
        rows = []
        for e in found:
            clear_caches()
            t, cpu = time.perf_counter(), time.process_time()
            bf = e.best_focus_d(p)
            rows.append((time.perf_counter() - t, bf, time.process_time() - cpu))
        res[p] = rows
    return res


def clear_caches():
    """Empty every lru_cache of vrr.optics.focus (the search caches its fields and results)."""
    import vrr.optics.focus as focus

    for v in vars(focus).values():
        if hasattr(v, "cache_clear") and getattr(v, "__module__", "") == focus.__name__:
            v.cache_clear()


def child(args):
    json.dump({str(k): v for k, v in one_round(args.pupil_list).items()}, sys.stdout)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--pupils", default="6,3", help="pupil diameters, mm (comma-separated)")
    p.add_argument("--compare", default=None, help="another checkout, timed in alternation")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.pupil_list = [float(x) for x in args.pupils.split(",")]
    if args.child:
        return child(args)
    checkouts = {"this": ROOT}
    if args.compare:
        checkouts["compare"] = Path(args.compare).resolve()
    print(f"load average {os.getloadavg()[0]:.2f} at the start; {os.cpu_count()} cores")
    runs = {k: [] for k in checkouts}
    for _ in range(args.rounds):
        for name, root in checkouts.items():
            env = dict(os.environ, PYTHONPATH=str(root))
            out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                                  "--pupils", args.pupils], cwd=root, env=env, check=True,
                                 capture_output=True, text=True).stdout
            runs[name].append(json.loads(out))
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    print("| checkout | pupil | eyes | median per eye | slowest | CPU time, median per eye | "
          "checksum Σ best focus (D) |")
    print("|---|---|---|---|---|---|---|")
    best = {}
    for name, rounds in runs.items():
        for pk in rounds[0]:
            per_eye = [statistics.median(r[pk][i][0] for r in rounds)
                       for i in range(len(rounds[0][pk]))]
            cpu = [statistics.median(r[pk][i][2] for r in rounds)
                   for i in range(len(rounds[0][pk]))]
            best[name, pk] = [v[1] for v in rounds[0][pk]]
            print(f"| {name} | {float(pk):g} mm | {len(per_eye)} | "
                  f"{statistics.median(per_eye):.3f} s | {max(per_eye):.3f} s | "
                  f"{statistics.median(cpu):.3f} s | {sum(best[name, pk]):.4f} |")
    if args.compare:
        for pk in runs["this"][0]:
            d = max(abs(a - b) for a, b in zip(best["this", pk], best["compare", pk], strict=True))
            print(f"{float(pk):g} mm: largest |Δ best focus| between the checkouts {d:.1e} D")


if __name__ == "__main__":
    main()
