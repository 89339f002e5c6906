"""Benchmark: the render alone (issue 13, goal 5) on frame-filling slices, against the
straightforward method and the previous engine, in one run.

Run by hand (not part of the test suite)::

    python benchmarks/render.py [--scenes motorcycle,tiles9] [--rounds 5] [--previous main]
    python benchmarks/render.py --profile tiles9      # single-core cProfile of one render
    python benchmarks/render.py --whole-process [--scenes motorcycle,tiles9,objects]

``--whole-process`` times whole ``vrr simulate`` processes of this tree and of ``--previous``
in alternation (medians of ``--rounds``; warm kernel caches, so that the difference is the
render, and any compiled code's import and cache load with it). The first run of this tree,
with empty kernel and numba caches, is reported apart.

Scenes (the kernels are made once, before any timing: only the render is timed):

- ``motorcycle`` — the README's main job: ``demo:motorcycle``, the −3 D myope
  (wavefronts/case_myope_-3D.csv), 4 mm pupil, fixating 3 m, 31 wavelengths per channel;
- ``tiles9`` — 1000 × 1000 px, 40° wide, RGB texture; depth in 40-pixel squares, each at one
  of 9 slices 1/8 D apart (seeded), so every slice's box fills the frame and most slices hide
  others (the hidden-part fill is everywhere); the Indiana eye (indiana_60_OD_r00), 5 mm, A
  = 1 D, 31 wavelengths per channel;
- ``tiles9-16mp`` — the same at 4000 × 4000 (squares of 160 px);
- ``objects`` — benchmarks/simulate.py's 1 MP objects scene (floor,
  wall, three boxes; 0.4–4 m, 19 slices), the Indiana eye, 5 mm, A = 1 D.

Methods, each timed in alternation round after round (medians):

- ``vrr``: ``vrr.engine.composite.render_slices(..., workers=-1)``, as ``vrr simulate`` runs it;
- ``straightforward``: benchmarks/straightforward.py's render with the same kernels: each pixel
  to its nearest slice, per slice its masked colour planes and its mask blurred full-frame by
  FFT (scipy.fft, float32, fast lengths, all cores), composited back to front with the blurred
  mask as alpha;
- ``transforms``: vrr's strip transforms alone (its plan's grids and counts: C + 2 forward and
  3·C inverse per strip), shared out over the cores: the most the render could gain;
- ``previous``: ``render_slices`` of the git revision ``--previous`` (default ``main``),
  extracted with ``git archive`` and run in its own process, alternating with this tree's
  process (both report their ``vrr`` and ``straightforward`` medians).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.fft as sfft

ROOT = Path(__file__).resolve().parent.parent


def tiles_scene(n, *, levels=9, step_d=0.125, accommodation_d=1.0, seed=1):
    """RGB texture (skimage's astronaut) and depth in squares of n/25 px at ``levels`` slices."""
    from skimage import data, transform

    rgb = transform.resize(data.astronaut() / 255.0, (n, n), anti_aliasing=True)
    rng = np.random.default_rng(seed)
    cell = max(n // 25, 1)
    k = rng.integers(0, levels, size=(-(-n // cell), -(-n // cell)))
    k = np.kron(k, np.ones((cell, cell), int))[:n, :n]
    vergence = accommodation_d - (k - levels // 2) * step_d  # ΔD = A − 1/z = (k − 4)·step
    return rgb.astype(np.float32), (1.0 / vergence).astype(np.float32)


def setup(name):
    """(rgb, defocus map, kernel_for, shared) for a scene, the kernels already made."""
    from vrr.optics.eye import Eye
    from vrr.optics.eye_optics import EyeOptics
    from vrr.optics.psf import TruncationWarning
    from vrr.scenes.scene import demo_scene

    if name == "motorcycle":
        sc = demo_scene("motorcycle")
        rgb, depth, pitch = sc.rgb, sc.depth_m, sc.pixel_pitch_rad
        optics = EyeOptics(Eye.from_file(str(ROOT / "wavefronts/case_myope_-3D.csv")),
                           pupil_mm=4.0, focus_m=3.0, workers=-1)
    else:
        n = {"tiles9": 1000, "tiles9-16mp": 4000, "objects": 1000}[name]
        if name == "objects":
            sys.path.insert(0, str(ROOT / "benchmarks"))
            from simulate import make_scene

            rgb, depth = make_scene(n)
        else:
            rgb, depth = tiles_scene(n)
        pitch = 2 * math.tan(math.radians(20)) / n
        optics = EyeOptics(Eye.from_file(str(ROOT / "wavefronts/indiana_60_OD_r00.csv")),
                           pupil_mm=5.0, accommodation_d=1.0, workers=-1)
    dmap = optics.defocus_map(depth)
    channels = rgb.shape[2]
    kernel_for = optics.kernel_for(pitch, channels=channels)
    shared = optics.shared_kernel(channels)
    from vrr.engine.slicing import plan_slices

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        for sl in plan_slices(dmap, step_d=0.125).slices:  # the bank, made before timing
            for c in [None] if shared else range(channels):
                kernel_for(sl.defocus_d, c)
    return rgb, dmap, kernel_for, shared


def _blur(plane, spectrum, shape, r):
    """``plane`` convolved with the kernel whose rfft2 on ``shape`` is ``spectrum`` (same size)."""
    h, w = plane.shape
    full = sfft.irfft2(sfft.rfft2(plane, shape, workers=-1) * spectrum, shape, workers=-1)
    return full[r:r + h, r:r + w]


def straightforward(rgb, dmap, kernel_for, shared, step_d=0.125):
    """benchmarks/straightforward.py's render: nearest slice, full-frame FFTs, back to front."""
    h, w, channels = rgb.shape
    index = np.rint(dmap / step_d).astype(int)
    out = np.zeros((h, w, channels), np.float32)
    for k in sorted(np.unique(index), reverse=True):  # larger ΔD is farther: back to front
        mask = (index == k).astype(np.float32)
        alpha = None
        for ch in range(channels):
            kernel = np.asarray(kernel_for(k * step_d, None if shared else ch), np.float32)
            r = kernel.shape[0] // 2
            shape = (sfft.next_fast_len(h + 2 * r, real=True),
                     sfft.next_fast_len(w + 2 * r, real=True))
            spectrum = sfft.rfft2(kernel, shape, workers=-1)
            if alpha is None or not shared:
                alpha = np.clip(_blur(mask, spectrum, shape, r), 0, 1)
            out[..., ch] = out[..., ch] * (1 - alpha) + _blur(rgb[..., ch] * mask, spectrum,
                                                              shape, r)
    return out


def transforms_alone(rgb, dmap, kernel_for, shared):
    """Seconds for vrr's strip transforms alone (its plan's grids and counts, nothing else),
    run as its render runs them: strips shared out over the cores, one scipy.fft thread each."""
    from concurrent.futures import ThreadPoolExecutor

    from vrr.engine.composite import transform_plan
    from vrr.engine.strips import thread_count

    jobs = []
    for layer in transform_plan(rgb, dmap, kernel_for, step_d=0.125, shared_kernel=shared):
        jobs += [(layer.fft_shape, layer.forward, layer.inverse)] * layer.strips

    def one(job):
        shape, forward, inverse = job
        plane = np.zeros(shape, np.float32)
        for _ in range(forward):
            spec = sfft.rfft2(plane, workers=1)
        for _ in range(inverse):
            sfft.irfft2(spec, shape, workers=1)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(thread_count(-1, len(jobs))) as pool:
        list(pool.map(one, jobs))
    return time.perf_counter() - t0


def measure(name, rounds, methods):
    """Medians (s) of each method's render, timed in alternation; JSON on stdout."""
    from vrr.engine.composite import render_slices

    rgb, dmap, kernel_for, shared = setup(name)
    run = {
        "vrr": lambda: render_slices(rgb, dmap, kernel_for, step_d=0.125, shared_kernel=shared,
                                     workers=-1),
        "straightforward": lambda: straightforward(rgb, dmap, kernel_for, shared),
        "transforms": lambda: transforms_alone(rgb, dmap, kernel_for, shared),
    }
    times = {m: [] for m in methods}
    times.update({f"{m} cpu": [] for m in methods})
    for m in methods:
        run[m]()  # warm: caches, page faults, thread pools
    for _ in range(rounds):
        for m in methods:
            t0, c0 = time.perf_counter(), time.process_time()
            run[m]()
            times[m].append(time.perf_counter() - t0)
            times[f"{m} cpu"].append(time.process_time() - c0)  # all threads: less load noise
    return times


def profile(name, sort):
    import cProfile
    import pstats

    from vrr.engine.composite import render_slices

    rgb, dmap, kernel_for, shared = setup(name)
    render_slices(rgb, dmap, kernel_for, shared_kernel=shared)  # warm
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    render_slices(rgb, dmap, kernel_for, shared_kernel=shared)  # one core
    pr.disable()
    print(f"{name}: one-core render {time.perf_counter() - t0:.2f} s (profiled)")
    pstats.Stats(pr).sort_stats(sort).print_stats(25)


def whole_process(args, trees):
    """Whole ``vrr simulate`` processes of each tree, alternating; medians."""
    import shutil

    from vrr.scenes.io import write_image

    work = Path(tempfile.mkdtemp(prefix="vrr-render-"))
    try:
        for name in args.scenes.split(","):
            if name == "motorcycle":
                scene = ["--scene", "demo:motorcycle", "--eye", "wavefronts/case_myope_-3D.csv",
                         "--pupil-mm", "4", "--focus-m", "3"]
            else:
                if name == "objects":
                    sys.path.insert(0, str(ROOT / "benchmarks"))
                    from simulate import make_scene

                    rgb, depth = make_scene(1000)  # as setup() makes it
                else:
                    rgb, depth = tiles_scene({"tiles9": 1000, "tiles9-16mp": 4000}[name])
                write_image(work / f"{name}.png", rgb)
                np.save(work / f"{name}.npy", depth)
                scene = ["--scene", str(work / f"{name}.png"), "--depth",
                         str(work / f"{name}.npy"), "--fov-deg", "40", "--eye",
                         "wavefronts/indiana_60_OD_r00.csv", "--pupil-mm", "5",
                         "--accommodation-d", "1.0"]
            times = {t: [] for t in trees}
            first = None
            for r in range(args.rounds + 1):  # round 0 fills the caches, untimed
                for tree, path in trees.items():
                    env = dict(os.environ, PYTHONPATH=str(path),
                               VRR_CACHE_DIR=str(work / f"cache-{abs(hash(tree))}"),
                               NUMBA_CACHE_DIR=str(work / f"numba-{abs(hash(tree))}"))
                    argv = [sys.executable, "-m", "vrr.cli", "simulate", *scene, "--out",
                            str(work / "out.png"), "--force", "--quiet"]
                    t0 = time.perf_counter()
                    subprocess.run(argv, env=env, check=True, cwd=ROOT)
                    t = time.perf_counter() - t0
                    if r:
                        times[tree].append(t)
                    elif tree == "this tree":
                        first = t
            med = {t: statistics.median(v) for t, v in times.items()}
            print(f"\n{name} (load average now {os.getloadavg()[0]:.2f}): whole `vrr simulate`, "
                  f"warm kernel cache")
            for tree, m in med.items():
                print(f"| {tree} | {m:.2f} s | {', '.join(f'{t:.2f}' for t in times[tree])} |")
            print(f"first run of this tree (kernel and numba caches empty): {first:.2f} s")
            if len(med) > 1:
                (_, new), (_, old) = list(med.items())[:2]
                print(f"previous / this tree: {old / new:.2f}×")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", default="motorcycle,tiles9")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--previous", default="main",
                   help="git revision whose engine is timed alongside ('' to skip)")
    p.add_argument("--profile", metavar="SCENE", help="cProfile one single-core render")
    p.add_argument("--whole-process", action="store_true",
                   help="whole `vrr simulate` processes of this tree and --previous")
    p.add_argument("--sort", default="tottime", help="--profile: pstats sort key")
    p.add_argument("--measure", metavar="SCENE", help=argparse.SUPPRESS)  # the child process
    p.add_argument("--methods", default="vrr,straightforward,transforms",
                   help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.profile:
        return profile(args.profile, args.sort)
    if args.measure:
        print(json.dumps(measure(args.measure, args.rounds, args.methods.split(","))))
        return None
    trees = {"this tree": ROOT}
    with tempfile.TemporaryDirectory(prefix="vrr-prev-") as tmp:
        if args.previous:
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.previous, "vrr"],
                                     check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
            trees[f"previous ({args.previous})"] = Path(tmp)
        print(f"{os.cpu_count()} cores; load average at the start {os.getloadavg()[0]:.2f}; "
              f"medians of {args.rounds} rounds; each tree in its own process, alternating")
        if args.whole_process:
            return whole_process(args, trees)
        for name in args.scenes.split(","):
            results = {t: {} for t in trees}
            for _ in range(args.rounds):  # one render of each method per process and round
                for tree, path in trees.items():
                    env = dict(os.environ, PYTHONPATH=f"{path}{os.pathsep}{ROOT}")
                    out = subprocess.run(
                        [sys.executable, str(Path(__file__).resolve()), "--measure", name,
                         "--rounds", "1"], env=env, check=True, capture_output=True, text=True,
                        cwd=ROOT).stdout
                    for m, v in json.loads(out.splitlines()[-1]).items():
                        results[tree].setdefault(m, []).extend(v)
            med = {t: {m: statistics.median(v) for m, v in r.items()} for t, r in results.items()}
            print(f"\n{name} (load average now {os.getloadavg()[0]:.2f})")
            print("| engine | vrr render, median s (runs) | straightforward, same process | "
                  "straightforward / vrr | vrr's transforms alone (straightforward / them) |")
            print("|---|---|---|---|---|")
            for tree, m in med.items():
                runs = ", ".join(f"{t:.2f}" for t in results[tree]["vrr"])
                print(f"| {tree} | {m['vrr']:.3f} ({runs}) | {m['straightforward']:.3f} | "
                      f"{m['straightforward'] / m['vrr']:.2f}× | {m['transforms']:.3f} "
                      f"({m['straightforward'] / m['transforms']:.2f}×) |")
            print("CPU time (all threads), medians: | engine | vrr | straightforward | ratio |")
            for tree, m in med.items():
                print(f"| {tree} | {m['vrr cpu']:.3f} | {m['straightforward cpu']:.3f} | "
                      f"{m['straightforward cpu'] / m['vrr cpu']:.2f}× |")
            if len(med) > 1:
                (_, new), (_, old) = list(med.items())[:2]
                print(f"previous / this tree: {old['vrr'] / new['vrr']:.2f}× (wall), "
                      f"{old['vrr cpu'] / new['vrr cpu']:.2f}× (CPU)")
    return None


if __name__ == "__main__":
    main()
