"""Benchmark: can fewer wavelengths stand for the 31-wavelength channel sums? (issue 13, goal 3c)

Run by hand (not part of the test suite), from the repository root::

    python benchmarks/spectral_nodes.py [--eye wavefronts/indiana_60_OD_r00.csv] [--pupil-mm 5]

A rendering kernel of an sRGB channel is Σ_λ w_cλ·PSF(ΔD, λ) over 400–700 nm in 10 nm steps
(:func:`vrr.color.srgb_channel_weights`, 31 PSFs a slice): the PSF bank's cost. A cheaper
spectral integration would compute the PSFs at fewer nodes and weight them so that the channel
sums stay those of the 31: here the nodes are every 20, 30 or 50 nm and each grid wavelength's
PSF is interpolated from its nearest nodes (Lagrange, order 1–3), which folds into new weights on
the nodes (a quadrature built from the channel's weight curve). The error is the L1 distance of
the channel kernels (each summing to 1) from the 31-wavelength ones, worst over the slices
(−1 … +2 D in 1/4 D steps) and channels, on the 1 MP benchmark's pixel pitch (2.5′).

Budget (issue 13): ≤ 0.2 % in L1, far below the 3-wavelength setting's 0.41 dB (docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import math
import warnings

import numpy as np

from vrr.color import CHANNEL_WAVELENGTHS_NM as WL
from vrr.color import srgb_channel_weights
from vrr.optics.eye import Eye
from vrr.optics.psf import ARCMIN, KernelBank, TruncationWarning


def interpolation_matrix(nodes, order):
    """(31, n_nodes): row i holds the Lagrange weights of grid wavelength i on the ``order`` + 1
    nearest nodes (1 where it is a node)."""
    M = np.zeros((WL.size, nodes.size))
    for i, lam in enumerate(WL):
        j = int(np.searchsorted(nodes, lam))
        if j < nodes.size and nodes[j] == lam:
            M[i, j] = 1.0
            continue
        k = order + 1
        lo = max(0, min(j - k // 2, nodes.size - k))
        idx = range(lo, lo + k)
        for a in idx:
            M[i, a] = np.prod([(lam - nodes[b]) / (nodes[a] - nodes[b]) for b in idx if b != a])
    return M


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eye", default="wavefronts/indiana_60_OD_r00.csv")
    p.add_argument("--pupil-mm", type=float, default=5.0)
    p.add_argument("--size", type=int, default=1000, help="image side (px) over 40°")
    args = p.parse_args(argv)
    warnings.simplefilter("ignore", TruncationWarning)
    pitch = 2 * math.tan(math.radians(20)) / args.size
    W = srgb_channel_weights(WL)
    bank = KernelBank(Eye.from_file(args.eye), pupil_mm=args.pupil_mm,
                      pixel_arcmin=pitch / ARCMIN, weights=W, wavelengths_nm=WL)
    dense = {d: bank.bank.psfs([d], bank.size_for(d))[0] for d in np.arange(-4, 9) * 0.25}
    print(f"eye {args.eye}, pupil {args.pupil_mm:g} mm, pixel {pitch / ARCMIN:.2f}′, "
          f"{len(dense)} slices")
    print("| nodes | PSFs a slice | interpolation order | worst L1 vs 31 λ | budget 0.2 % |")
    print("|---|---|---|---|---|")
    for step in (20, 30, 50):
        nodes = np.arange(400.0, 701.0, step)
        sel = [int(np.flatnonzero(WL == x)[0]) for x in nodes]
        for order in (1, 2, 3):
            Wn = W @ interpolation_matrix(nodes, order)
            worst = max(np.abs(np.einsum("cw,wij->cij", W, P)
                               - np.einsum("cw,wij->cij", Wn, P[sel])).sum(axis=(1, 2)).max()
                        for P in dense.values())
            print(f"| every {step} nm | {nodes.size} | {order} | {worst:.2%} | "
                  f"{'met' if worst <= 0.002 else 'not met'} |")


if __name__ == "__main__":
    main()
