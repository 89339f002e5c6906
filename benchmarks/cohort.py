"""vrr cohort throughput: eyes per minute with 1 and 2 LocalCluster workers, and where the time
goes (cluster start, scattering the scene, rendering, writing, summaries).

Usage (from the repository root)::

    python benchmarks/cohort.py [--eyes 8] [--width 185] [--quality draft]

Both runs render the same virtual eyes through the same scene in the same process, so their
ratio is what the machine gives; the absolute numbers depend on its load.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import vrr
from vrr.population.cohort import eye_tasks, run_cohort


def cluster_start_s(workers):
    """Seconds to start (and close) a LocalCluster of ``workers`` processes, no task run."""
    import logging

    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(workers)
        started = time.perf_counter() - t0
    return started


def one_run(scene, n_eyes, workers, settings):
    with tempfile.TemporaryDirectory() as tmp:
        tasks = eye_tasks(f"virtual:{n_eyes}:1", out=tmp)
        marks = {}
        lines = []
        start = time.perf_counter()
        result = run_cohort(scene, tasks, out=tmp, settings=settings, workers=workers,
                            progress=lambda done, total, rec: marks.setdefault(
                                "first" if rec is not None else "started",
                                time.perf_counter()),
                            explain=lines.append)
        end = time.perf_counter()
        doc = json.loads(Path(tmp, "cohort.json").read_text())
        render_s = sum(r["seconds"] for r in doc["eyes"])
        # The summaries are written after the last eye; time them again on the same images.
        t0 = time.perf_counter()
        from vrr.population.cohort import write_summaries

        write_summaries(tmp, [Path(tmp, r["output"]) for r in doc["eyes"]])
        summaries_s = time.perf_counter() - t0
    assert result.failed == 0
    return {"workers": workers, "wall_s": end - start, "render_s": render_s,
            "start_s": cluster_start_s(workers),
            "first_eye_s": marks["first"] - start, "summaries_s": summaries_s,
            "eyes_per_min": 60 * n_eyes / (end - start)}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eyes", type=int, default=8)
    p.add_argument("--width", type=int, default=185)
    p.add_argument("--quality", default="draft")
    a = p.parse_args()
    scene = vrr.load_scene("demo:motorcycle").resized(width=a.width)
    settings = {"eye_options": {"pupil_mm": 4.0, "focus_m": 3.0, "wavelengths_per_channel": 1},
                "render_options": {"quality": a.quality}, "method": "slices"}
    h, w = scene.rgb.shape[:2]
    print(f"{a.eyes} Indiana virtual eyes, motorcycle {w}×{h}, 4 mm pupil, fixating 3 m, "
          f"--quality {a.quality}")
    rows = [one_run(scene, a.eyes, n, settings) for n in (1, 2)]
    print("| workers | wall s | eyes/min | cluster start s | first eye back s | "
          "per-eye render s (mean) | summaries s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['workers']} | {r['wall_s']:.1f} | {r['eyes_per_min']:.1f} | "
              f"{r['start_s']:.1f} | {r['first_eye_s']:.1f} | {r['render_s'] / a.eyes:.2f} | "
              f"{r['summaries_s']:.2f} |")
    ratio = rows[1]["eyes_per_min"] / rows[0]["eyes_per_min"]
    print(f"2 workers / 1 worker throughput: {ratio:.2f}×")


if __name__ == "__main__":
    main()
