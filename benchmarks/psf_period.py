"""Benchmark: PSF windows against an unaliased reference, 'bounded' period against 'kernel'.

Run by hand from the repository root (not part of the test suite)::

    python benchmarks/psf_period.py            # prints the table (~2 min on 2 cores)
    python benchmarks/psf_period.py --write    # ... and rewrites docs/psf_period.md

For each case: the peak error (max |ours − reference| / reference peak) and the L1 error
(Σ |ours − reference|, both windows summing to 1) of vrr's PSF with ``aliasing='bounded'`` (what
PSFs returned to the user use) and ``aliasing='kernel'`` (the Nyquist period of rendering
kernels), the periods L chosen, and the time of each (median of 3, same run). The reference is
``reference_psf`` of tests/test_psf_aliasing.py: a direct matrix DFT of a finely sampled pupil at
every output angle (sub-pixel means for pixel integration), so nothing wraps.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_psf_aliasing import reference_psf  # noqa: E402

from vrr.optics.eye import Eye  # noqa: E402
from vrr.optics.psf import (  # noqa: E402
    TAIL_MARGIN,
    geometric_half_width_mrad,
    psf_from_coefficients,
    required_size,
    sampling_plan,
)

FREE = np.zeros(6)


def cases():
    eye3 = Eye.from_file(ROOT / "wavefronts/isetbio_eye3.csv")
    myope = Eye.from_file(ROOT / "wavefronts/case_myope_-3D.csv")
    kc = Eye.from_file(ROOT / "wavefronts/case_keratoconus_like.csv")
    # name, coefficients, pupil mm, wavelength nm, pixel arcmin, size (None: smallest), D
    return [
        ("isetbio eye 3, 3 mm, 450 nm, 0.25′, 129 px",
         eye3.coefficients_for(3.0, wavelength_nm=450), 3.0, 450.0, 0.25, 129, 0.0),
        ("aberration-free 1 mm, +20 D, 1′", FREE, 1.0, 555.0, 1.0, None, 20.0),
        ("aberration-free 4 mm, 3 D, 1′", FREE, 4.0, 555.0, 1.0, None, 3.0),
        ("aberration-free 6 mm, 2 D, 1′", FREE, 6.0, 555.0, 1.0, None, 2.0),
        ("−3 D myope (README eye), 4 mm, 0 D, 1′", myope.coefficients_for(4.0, wavelength_nm=555),
         4.0, 555.0, 1.0, None, 0.0),
        ("isetbio eye 3, 2 mm, −8 D, 1′", eye3.coefficients_for(2.0, wavelength_nm=555),
         2.0, 555.0, 1.0, None, -8.0),
        ("keratoconus-like, 5 mm, 0 D, 1′", kc.coefficients_for(5.0, wavelength_nm=555),
         5.0, 555.0, 1.0, None, 0.0),
    ]


def timed(fn, repeats=3):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="rewrite docs/psf_period.md")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    rows = []
    for name, c, pupil, wl, pixel, size, d in cases():
        for window in ("smallest", "kernel"):
            margin = 2.0 if window == "smallest" else TAIL_MARGIN
            n = size if (size and window == "smallest") else required_size(
                c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, defocus_d=d,
                margin=margin)
            g = geometric_half_width_mrad(c, pupil_mm=pupil, defocus_d=d) * 1e-3
            samples = int(max(768, 16 * 2.2 * g / (wl * 1e-6 / pupil)))
            ref = reference_psf(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, size=n,
                                defocus_d=d, samples=samples, sub_pixels=9)
            row = [name, f"{n} ({window})"]
            times = {}
            for aliasing in ("bounded", "kernel"):
                kw = dict(pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, size=n,
                          defocus_d=d, aliasing=aliasing)
                out, times[aliasing] = timed(lambda kw=kw, c=c: psf_from_coefficients(c, **kw))
                L = sampling_plan(c, **kw).period_px
                peak = np.abs(out - ref).max() / ref.max()
                l1 = np.abs(out - ref).sum()
                row += [f"{L}", f"{peak:.2%}", f"{l1:.2%}"]
            row += [f"{times['bounded'] * 1e3:.0f} / {times['kernel'] * 1e3:.0f} ms",
                    f"{times['bounded'] / times['kernel']:.1f}×"]
            rows.append(row)
            print(" | ".join(row), flush=True)
    head = ("| case | window px | L bounded | peak err | L1 err | L kernel | peak err | L1 err "
            "| time bounded / kernel | ratio |\n|" + "---|" * 10)
    table = head + "\n" + "\n".join("| " + " | ".join(r) + " |" for r in rows)
    print(table)
    if args.write:
        commit = os.popen(f"git -C {ROOT} rev-parse --short HEAD").read().strip()
        text = f"""# PSF period: what wraps onto a window, and what it costs

Written by `benchmarks/psf_period.py --write` ({dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M}
UTC, vrr {commit}, {os.cpu_count()}-core machine shared with other work: times ±30 %).

A sampled pupil makes the PSF periodic; what the true PSF has beyond the period wraps back onto
the window. The hard pupil edge scatters light far outside the geometric blur, and those edge
waves wrap back *coherently*: in a strongly defocused PSF they take 10–25 % off the bright
on-axis Fresnel spot even when the period is several windows long. The error is set by the phase
step between pupil samples along the rim, Δφ = 2π·g_rim·dx/λ, where g_rim is the rim's mean radial
wavefront slope (defocus included: the part common to the whole rim, whose edge waves add up
coherently; the rest scatters them): measured, about 3.5 % of peak × Δφ² (rad).

- `aliasing='bounded'` (PSFs returned as PSFs: `vrr.psf`, `psf_from_coefficients`, `PsfBank`,
  `vrr psf`) holds Δφ ≤ 0.4 rad (`vrr.optics.psf.RIM_PHASE`), which keeps every window within
  1 % of peak of the true PSF (tests/test_psf_aliasing.py). Where the memory budget cannot hold
  that period, the longest that fits is used and an `AliasingWarning` gives the expected error.
- `aliasing='kernel'` (rendering kernels: `KernelBank`, the thin lens's Airy kernels) keeps the
  Nyquist rules alone. Its peak error is large at strong defocus, but a convolution sees a
  kernel's L1 error, which stays near 1 % or under: the bounded period would cost the render's
  bank the ratio in the last column to remove at most the L1 error in the table.

Reference: a direct matrix DFT of a pupil sampled 768+ times across, at every output angle, with
9 × 9 sub-pixel means (`reference_psf` in tests/test_psf_aliasing.py; its own floor ~0.3 % of peak).

{table}
"""
        (ROOT / "docs" / "psf_period.md").write_text(text, encoding="utf-8")
        print("wrote docs/psf_period.md")


if __name__ == "__main__":
    main()
