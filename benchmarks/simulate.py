"""Benchmark: vrr's patient simulation against the straightforward layered blur, in one run.

Run by hand (not part of the test suite)::

    python benchmarks/simulate.py [--size 1000] [--repeats 1]
    python benchmarks/simulate.py --whole-process [--rounds 5] [--jobs deep,main,1mp]

``--whole-process`` (issue 13, goals 4 and 6) times what a user waits for: whole processes, run
in alternation round after round (medians), on scene files written once: ``vrr simulate``
without its kernel cache (``--no-cache``: cold) and with a warm one (a second render with the
same eye), against ``benchmarks/straightforward.py`` (the straightforward method, its own
process). Jobs: ``deep`` — 1400 × 1400 px (1.96 MP) 0.4–4 m (19 slices), monochromatic 555 nm,
accommodation 1 D; ``main`` — the README's main job (demo:motorcycle, the −3 D myope, 4 mm,
fixating 3 m, 31 wavelengths) against a straightforward RGB version (three PSFs a slice);
``1mp`` — the objects scene at 1000 × 1000, RGB, accommodation 1 D; ``16mp`` — 4000 × 4000.

Scene: 1 megapixel (default 1000 × 1000, 40° wide) spanning 0.4–4 m: a textured floor receding
from 0.4 m to 4 m, a wall at 4 m and three textured boxes at 0.6, 1.2 and 2.5 m (scikit-image
images as textures). Eye: a measured Indiana eye (wavefronts/indiana_60_OD_r00.csv) at a 5 mm
pupil, fixating 1 m, with chromatic aberration (sRGB channels weighted over 31 wavelengths).

The straightforward method is what layered-blur code written by hand does: every slice in the
scene's dioptric range, every colour channel, blurred full-frame by FFT with the same kernels,
the blurred layers (colour·weight) simply added — no bounding boxes, no crop, no occlusion
handling. Both use the same PSF bank, computed once and timed separately ("where the time goes").
Artifacts are counted on the in-focus occluder edge: the straightforward sum lets the blurred
background bleed over the in-focus box (a bright halo) where vrr's compositing does not.

Also reported: the FFT floor (one forward and one inverse transform per active slice and channel
over its box and kernel support), vrr's own transforms (counted from its layer plan, and timed
alone: the lower bound of its method) and the render's peak memory (tracemalloc).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
import warnings

import numpy as np
import scipy
import scipy.fft as sfft
from skimage import data, transform

from vrr.color import CHANNEL_WAVELENGTHS_NM, srgb_channel_weights
from vrr.engine.composite import render_slices, transform_plan
from vrr.engine.slicing import plan_slices
from vrr.engine.tiles import render_tiled
from vrr.optics.eye import Eye
from vrr.optics.focus import defocus_map, eye_state
from vrr.optics.psf import ARCMIN, KernelBank, TruncationWarning
from vrr.scenes.scene import scene_from_arrays


def make_ramp_scene(n):
    """A textured plane receding from 0.4 m (bottom row) to 4 m (top row), linear in vergence."""
    tex = transform.resize(data.astronaut() / 255.0, (n, n), anti_aliasing=True)
    vergence = np.linspace(0.25, 2.5, n, dtype=np.float32)[:, None]
    depth = np.broadcast_to(1.0 / vergence, (n, n)).astype(np.float32)
    return tex.astype(np.float32), depth


def make_scene(n):
    tex = [transform.resize(img, (n, n), anti_aliasing=True).astype(np.float32)
           for img in (data.astronaut() / 255.0, data.coffee() / 255.0, data.chelsea() / 255.0)]
    rgb = np.empty((n, n, 3), np.float32)
    depth = np.empty((n, n), np.float32)
    rows = np.arange(n)[:, None]
    # floor on the lower half, receding linearly in vergence from 0.4 m (bottom) to 4 m (middle)
    floor = rows >= n // 2
    t = (rows - n // 2) / max(n - 1 - n // 2, 1)
    vergence = 0.25 + t * (2.5 - 0.25)
    depth[:] = 4.0
    depth[floor[:, 0]] = np.broadcast_to(1.0 / vergence[floor[:, 0]], (floor.sum(), n))
    rgb[:] = tex[0] * 0.8
    rgb[floor[:, 0]] = tex[1][floor[:, 0]]
    for (r0, c0, size, z, k) in ((0.55, 0.1, 0.3, 0.6, 2), (0.3, 0.45, 0.25, 1.2, 0),
                                 (0.15, 0.75, 0.2, 2.5, 1)):
        r, c, s = int(r0 * n), int(c0 * n), int(size * n)
        rgb[r:r + s, c:c + s] = tex[k][r:r + s, c:c + s]
        depth[r:r + s, c:c + s] = z
    return rgb, depth


def straightforward(rgb, dmap, bank, step_d, workers):
    """Every slice in range × every channel, full frame, edge-padded linear FFT blur, summed."""
    plan = plan_slices(dmap, step_d=step_d)
    ks = [s.index for s in plan.slices]
    h, w, nc = rgb.shape
    out = np.zeros_like(rgb)
    k_all = range(min(ks), max(ks) + 1)
    for k in k_all:
        d = k * step_d
        wgt = np.clip(1.0 - np.abs(dmap - d) / step_d, 0.0, None).astype(np.float32)
        kernels = bank.kernels(d)
        r = kernels.shape[-1] // 2
        shape = (sfft.next_fast_len(h + 4 * r, real=True), sfft.next_fast_len(w + 4 * r, real=True))
        for c in range(nc):
            layer = np.pad(rgb[..., c] * wgt, r, mode="edge")
            spec = sfft.rfft2(layer, shape, workers=workers)
            spec *= sfft.rfft2(kernels[c], shape, workers=workers)
            full = sfft.irfft2(spec, shape, workers=workers)
            out[..., c] += full[2 * r:2 * r + h, 2 * r:2 * r + w]
    return out, len(k_all)


def _timed(items, one, workers, threads):
    """Seconds for ``one(item, w)`` (which times its own transforms) over the items: run one
    after another (``threads`` = 1, scipy.fft ``workers`` each) or shared out over ``threads``
    threads with one worker each — whichever a renderer would choose."""
    from concurrent.futures import ThreadPoolExecutor

    if threads == 1:
        return sum(one(item, workers) for item in items)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda item: one(item, 1), items))
    return time.perf_counter() - t0


def _time_planes(grids, nc, workers, threads):
    """Seconds for one forward and one inverse rfft2 of ``nc`` float32 planes on each grid
    (:func:`_timed`)."""
    def one(shape, w):
        planes = np.zeros((nc,) + tuple(shape), np.float32)
        t0 = time.perf_counter()
        sfft.irfft2(sfft.rfft2(planes, workers=w), shape, workers=w)
        return time.perf_counter() - t0

    return _timed(grids, one, workers, threads)


def fft_floor(rgb, dmap, bank, step_d, workers, crop_energy=0.999):
    """Time of the transforms the active slices cannot avoid: per slice and channel, one forward
    and one inverse real FFT over the slice's bounding box plus its cropped kernel's support.

    Timed both ways (all slices in turn with ``workers`` threads per FFT, and slices shared out
    over the cores with one thread each); the faster is the floor. Returns (seconds, grids)."""
    from vrr.engine.blur import crop_kernel

    plan = plan_slices(dmap, step_d=step_d)
    nc = rgb.shape[2]
    grids = []
    for sl in plan.slices:
        r0, r1, c0, c1 = sl.box
        r = max(crop_kernel(k, energy=crop_energy).shape[0] // 2
                for k in bank.kernels(sl.defocus_d))
        grids.append((sfft.next_fast_len(r1 - r0 + 4 * r, real=True),
                      sfft.next_fast_len(c1 - c0 + 4 * r, real=True)))
    cores = os.cpu_count() or 1
    best = min(_time_planes(grids, nc, workers, 1),
               _time_planes(grids, nc, workers, cores) if cores > 1 else math.inf)
    return best, grids


def vrr_transforms(rgb, dmap, bank, step_d, crop_energy=0.999, gap_d=0.25):
    """Plane transforms (forward, inverse, kernel spectra) vrr's compositing does and their
    volume in grid pixels, from its own plan (vrr.engine.composite.transform_plan); with the
    list of (grid, forward, inverse) per strip, to time them alone."""
    count = volume = 0
    jobs = []
    for layer in transform_plan(rgb, dmap, bank, step_d=step_d, crop_energy=crop_energy,
                                occlusion_gap_d=gap_d):
        strips, forward, inverse = layer.strips, layer.forward, layer.inverse
        kernels = 0.5 * layer.kernel_spectra  # once per layer, half a transform each
        grid = layer.fft_shape[0] * layer.fft_shape[1]
        count += (forward + inverse) * strips + kernels
        volume += ((forward + inverse) * strips + kernels) * grid
        jobs += [(layer.fft_shape, forward, inverse)] * strips
    return count, volume, jobs


def _time_jobs(jobs, workers, threads):
    """Seconds for the strips' transforms alone (``forward`` rfft2 and ``inverse`` irfft2 of
    float32 planes on each grid; :func:`_timed`)."""
    def one(job, w):
        shape, forward, inverse = job
        plane = np.zeros(shape, np.float32)
        t0 = time.perf_counter()
        for _ in range(forward):
            spec = sfft.rfft2(plane, workers=w)
        for _ in range(inverse):
            sfft.irfft2(spec, shape, workers=w)
        return time.perf_counter() - t0

    return _timed(jobs, one, workers, threads)


def _peak_rss(argv, env):
    """(seconds, peak RSS in bytes) of one whole process, the peak from GNU time's ``%M``
    (a small process of its own forks the command: the resource usage of a child forked from
    this benchmark would count this process's memory at the fork)."""
    import subprocess

    t0 = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-f", "vrr-peak-kb %M", *argv], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - t0
    lines = proc.stderr.strip().splitlines()
    if proc.returncode != 0 or not lines or not lines[-1].startswith("vrr-peak-kb"):
        raise SystemExit(f"{' '.join(map(str, argv))} failed:\n{proc.stderr}")
    return seconds, int(lines[-1].split()[1]) * 1024


def whole_process(args):
    """Whole-process timings: vrr cold and warm against the straightforward method."""
    import shutil
    import statistics
    import sys
    import tempfile
    from pathlib import Path

    from vrr.scenes.io import write_image

    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # an installed package has its bytecode (pip writes it): let the first round write it here
    # too, so no process but the first compiles vrr from source (a shell may forbid it)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    work = Path(tempfile.mkdtemp(prefix="vrr-bench-"))
    env["VRR_CACHE_DIR"] = str(work / "cache")
    py = sys.executable
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor())
    print(f"machine: {cpu}, {os.cpu_count()} cores; load average at the start "
          f"{os.getloadavg()[0]:.2f}; medians of {args.rounds} alternating rounds")
    jobs = {}
    for name in args.jobs.split(","):
        if name == "main":
            eye = "wavefronts/case_myope_-3D.csv"
            vrr_args = ["--scene", "demo:motorcycle", "--eye", eye, "--pupil-mm", "4",
                        "--focus-m", "3"]
            # the straightforward script needs files and a given accommodation: the same
            # scene, and the A that the eye reaches fixating 3 m (what vrr finds)
            from vrr.optics.eye import Eye
            from vrr.scenes.scene import demo_scene

            sc = demo_scene("motorcycle")
            a = Eye.from_file(eye).accommodation_d(3.0, pupil_mm=4.0)
            fov = math.degrees(2 * math.atan(sc.pixel_pitch_rad * sc.rgb.shape[1] / 2))
            write_image(work / "main.png", sc.rgb)
            np.save(work / "main.npy", sc.depth_m)
            straight = ["--scene", str(work / "main.png"), "--depth", str(work / "main.npy"),
                        "--fov-deg", repr(fov), "--eye", eye, "--pupil-mm", "4",
                        "--accommodation-d", repr(a)]
        else:
            n, mono = {"deep": (1400, True), "1mp": (1000, False), "16mp": (4000, False)}[name]
            rgb, depth = (make_ramp_scene if name == "deep" else make_scene)(n)
            write_image(work / f"{name}.png", rgb)
            np.save(work / f"{name}.npy", depth)
            common = ["--scene", str(work / f"{name}.png"), "--depth", str(work / f"{name}.npy"),
                      "--fov-deg", "40", "--eye", "wavefronts/indiana_60_OD_r00.csv",
                      "--pupil-mm", "5", "--accommodation-d", "1.0"]
            if mono:
                common += ["--monochromatic-nm", "555"]
            vrr_args, straight = common, common
        out = str(work / f"{name}_out.png")
        budget = ["--max-memory-gb", str(args.max_memory_gb)] if args.max_memory_gb else []
        jobs[name] = {
            "vrr cold (--no-cache)": [py, "-m", "vrr.cli", "simulate", *vrr_args, "--out", out,
                                      "--force", "--quiet", "--no-cache", *budget],
            "vrr warm cache": [py, "-m", "vrr.cli", "simulate", *vrr_args, "--out", out,
                               "--force", "--quiet", *budget],
            "straightforward": [py, str(root / "benchmarks" / "straightforward.py"), *straight,
                                "--out", str(work / f"{name}_straight.png")],
        }
    try:
        for name, cases in jobs.items():
            _peak_rss(cases["vrr warm cache"], env)  # fills the cache (and the file cache)
            times = {c: [] for c in cases}
            peaks = {c: 0 for c in cases}
            for _ in range(args.rounds):
                for case, argv in cases.items():
                    t, rss = _peak_rss(argv, env)
                    times[case].append(t)
                    peaks[case] = max(peaks[case], rss)
            med = {c: statistics.median(v) for c, v in times.items()}
            base = med["straightforward"]
            print(f"\n{name}: load average now {os.getloadavg()[0]:.2f}")
            print("| case | median s | runs s | straightforward / it | peak RSS GB |")
            print("|---|---|---|---|---|")
            for case in cases:
                runs = ", ".join(f"{t:.1f}" for t in times[case])
                print(f"| {case} | {med[case]:.2f} | {runs} | {base / med[case]:.2f}× | "
                      f"{peaks[case] / 2**30:.2f} |")
            print(f"second render (warm) / first (cold): "
                  f"{med['vrr warm cache'] / med['vrr cold (--no-cache)']:.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--whole-process", action="store_true",
                   help="whole processes: vrr simulate cold and warm against the "
                        "straightforward script (see the module notes)")
    p.add_argument("--rounds", type=int, default=5, help="--whole-process: alternating rounds")
    p.add_argument("--jobs", default="deep,main,1mp",
                   help="--whole-process: comma-separated jobs among deep, main, 1mp, 16mp")
    p.add_argument("--max-memory-gb", type=float, default=None,
                   help="--whole-process: passed to vrr simulate")
    p.add_argument("--size", type=int, default=1000, help="image side, pixels (default 1000)")
    p.add_argument("--repeats", type=int, default=3, help="renders of each method; the fastest "
                   "is reported (default 3)")
    p.add_argument("--scene", choices=("objects", "ramp"), default="objects",
                   help="objects: floor, wall and boxes; ramp: one plane receding 0.4–4 m")
    p.add_argument("--tile-px", type=int, default=None,
                   help="render vrr in tiles of this side (vrr.methods.slices.render_tiled), as "
                        "`vrr simulate --tile-px` does; for the 24-megapixel run")
    p.add_argument("--skip-straightforward", action="store_true",
                   help="time vrr only (the full-frame method needs C·(slices) frame-sized "
                        "FFTs, too slow and too big at 24 megapixels)")
    args = p.parse_args(argv)
    if args.whole_process:
        return whole_process(args)
    n = args.size
    rgb, depth = (make_scene if args.scene == "objects" else make_ramp_scene)(n)
    pitch = 2 * math.tan(math.radians(20)) / n
    scene = scene_from_arrays(rgb, depth, pixel_pitch_rad=pitch)
    eye = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    pupil = 5.0
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor())
    print(f"machine: {cpu}, {os.cpu_count()} cores; numpy {np.__version__}, "
          f"scipy {scipy.__version__}; load average {os.getloadavg()[0]:.2f}")
    print(f"scene: {n}×{n} px ({args.scene}), 0.4–4 m, pixel {pitch / ARCMIN:.2f}′; eye "
          f"{eye.name}, pupil {pupil} mm, fixating 1 m")
    t0 = time.perf_counter()
    a, bf, _ = eye_state(eye, pupil_mm=pupil, focus_m=1.0)
    t_focus = time.perf_counter() - t0
    dmap = defocus_map(scene.depth_m, a)
    bank = KernelBank(eye, pupil_mm=pupil, pixel_arcmin=pitch / ARCMIN,
                       weights=srgb_channel_weights(CHANNEL_WAVELENGTHS_NM),
                       wavelengths_nm=CHANNEL_WAVELENGTHS_NM, lca=True, keep_tilt=False,
                       sce=False, max_memory_bytes=None, workers=-1)
    plan = plan_slices(dmap, step_d=0.125)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        for k in range(min(s.index for s in plan.slices), max(s.index for s in plan.slices) + 1):
            bank.kernels(k * 0.125)
    t_bank = time.perf_counter() - t0
    print(f"best focus {bf:+.3f} D, accommodation {a:.3f} D ({t_focus:.2f} s); PSF bank: "
          f"{len(bank.sizes)} slices × 31 wavelengths → 3 channels in {t_bank:.1f} s "
          f"(sizes {min(bank.sizes.values())}–{max(bank.sizes.values())} px)")

    def ours():
        if args.tile_px:
            return render_tiled(scene.rgb, dmap, bank, tile_px=args.tile_px, step_d=0.125,
                                workers=-1)
        return render_slices(scene.rgb, dmap, bank, step_d=0.125, workers=-1)

    times_v, times_s = [], []
    for _ in range(args.repeats):  # interleaved, so that load falls on both alike
        t0 = time.perf_counter()
        out_v = ours()
        times_v.append(time.perf_counter() - t0)
        if not args.skip_straightforward:
            t0 = time.perf_counter()
            naive, n_slices = straightforward(scene.rgb, dmap, bank, 0.125, -1)
            times_s.append(time.perf_counter() - t0)
    tv = min(times_v)
    floor, grids = min((fft_floor(scene.rgb, dmap, bank, 0.125, -1)
                        for _ in range(args.repeats)), key=lambda f: f[0])
    count, volume, jobs = vrr_transforms(scene.rgb, dmap, bank, 0.125)
    cores = os.cpu_count() or 1
    own_fft = min(min(_time_jobs(jobs, -1, 1),
                      _time_jobs(jobs, -1, cores) if cores > 1 else math.inf)
                  for _ in range(args.repeats))
    floor_volume = sum(2 * 3 * g[0] * g[1] for g in grids)
    import tracemalloc

    tracemalloc.start()
    ours()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    scene_rgb = scene.rgb.nbytes
    scene_rgbd = scene_rgb + scene.rgb.shape[0] * scene.rgb.shape[1] * 4
    tiles = f" in tiles of {args.tile_px} px" if args.tile_px else ""
    print(f"render: vrr{tiles} {tv:.3f} s (best of {args.repeats}: "
          f"{', '.join(f'{t:.3f}' for t in times_v)})")
    print(f"PSF bank / render: {t_bank / tv:.2f}; the bank's share of bank + render "
          f"{t_bank / (t_bank + tv):.0%} (issue 13, goal 3: the bank ≤ a quarter of the render)")
    if times_s:
        ts = min(times_s)
        print(f"straightforward {ts:.3f} s ({n_slices} slices × 3 channels full-frame) → vrr is "
              f"{ts / tv:.1f}× faster")
    print(f"FFT floor {floor:.3f} s ({len(grids)} slices × 3 channels, forward + inverse on box "
          f"+ kernel support) → vrr at {tv / floor:.1f}× the floor")
    print(f"vrr's own transforms: {count:.0f} plane transforms (kernel spectra as ½), volume "
          f"{volume / 1e6:.1f} Mpx against the floor's {floor_volume / 1e6:.1f} Mpx "
          f"({volume / floor_volume:.2f}×); timed alone, with nothing else: {own_fft:.3f} s = "
          f"{own_fft / floor:.1f}× the floor, {own_fft / tv:.0%} of vrr's render")
    print(f"peak memory of the render: {peak / 2**20:.0f} MiB = {peak / scene_rgbd:.1f}× the "
          f"RGB-D scene's float32 size ({peak / scene_rgb:.1f}× its RGB alone)")
    if times_s:
        print(f"with the PSF bank included: vrr {tv + t_bank:.1f} s, straightforward "
              f"{ts + t_bank:.1f} s → {(ts + t_bank) / (tv + t_bank):.1f}×")
    else:
        print(f"with the PSF bank included: vrr {tv + t_bank:.1f} s")
    white = np.ones_like(rgb)
    err_v = np.abs(render_slices(white, dmap, bank, workers=-1) - 1).max()
    line = f"white-world check (an artifact count): vrr max |1 − out| = {err_v:.2e}"
    if times_s:
        err_s = np.abs(straightforward(white, dmap, bank, 0.125, -1)[0] - 1).max()
        line += f", straightforward = {err_s:.2e}"
        print(line)
        print(f"mean |vrr − straightforward| over the image: {np.abs(out_v - naive).mean():.4f}")
    else:
        print(line)


if __name__ == "__main__":
    main()
