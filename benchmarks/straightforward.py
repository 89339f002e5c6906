"""The straightforward patient simulation a competent user writes from Barsky et al.'s survey.

The baseline of ``benchmarks/simulate.py --whole-process`` (issue 13, goal 4), run as its own
process: read the scene, cut it into slices 1/8 D apart (each pixel to its nearest slice), and
for each slice make one PSF per channel (vrr's pixel-integrated PSF, sized to its blur), blur the
slice's masked colour planes and its mask full-frame by FFT (scipy.fft, float32, fast lengths,
all cores, zero padding beyond the kernel's reach), and composite back to front with the blurred
mask as alpha. RGB: each channel's PSF at its centroid wavelength (602, 541, 452 nm) with the
eye's chromatic defocus; ``--monochromatic-nm W``: one PSF at W for every channel.

    python benchmarks/straightforward.py --scene RGB.png --depth D.npy --fov-deg F --eye EYE \\
        --pupil-mm P --accommodation-d A [--monochromatic-nm W] --out OUT.png
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import OpenImageIO as oiio
import scipy.fft as sfft

import vrr
from vrr import color
from vrr.optics.psf import required_size

CHANNEL_NM = (602.0, 541.0, 452.0)  # the sRGB channels' centroid wavelengths
STEP_D = 0.125


def blur(plane, spectrum, shape, r):
    """``plane`` convolved with the kernel whose rfft2 on ``shape`` is ``spectrum`` (same size)."""
    h, w = plane.shape
    out = sfft.irfft2(sfft.rfft2(plane, shape, workers=-1) * spectrum, shape, workers=-1)
    return out[r:r + h, r:r + w]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("--scene", "--depth", "--eye", "--out"):
        ap.add_argument(name, required=True)
    for name in ("--fov-deg", "--pupil-mm", "--accommodation-d"):
        ap.add_argument(name, type=float, required=True)
    ap.add_argument("--monochromatic-nm", type=float)
    args = ap.parse_args()

    pixels, _, meta = vrr.read_image(args.scene)
    rgb = color.decode(pixels[..., :3], meta["encoding"])
    depth = np.load(args.depth).astype(np.float64)
    h, w, channels = rgb.shape
    pitch_rad = 2 * math.tan(math.radians(args.fov_deg) / 2) / w
    pitch_arcmin = pitch_rad * 10800 / math.pi
    eye = vrr.Eye.from_file(args.eye)
    wavelengths = ([args.monochromatic_nm] * 3 if args.monochromatic_nm else list(CHANNEL_NM))

    index = np.rint((args.accommodation_d - 1.0 / depth) / STEP_D).astype(int)
    out = np.zeros((h, w, channels), np.float32)
    for k in sorted(np.unique(index), reverse=True):  # larger ΔD is farther: back to front
        d = k * STEP_D
        mask = (index == k).astype(np.float32)
        psfs = {}
        for wl in set(wavelengths):
            c = eye.coefficients_for(args.pupil_mm, wavelength_nm=wl, defocus_d=d)
            size = required_size(c, pupil_mm=args.pupil_mm, wavelength_nm=wl,
                                 pixel_arcmin=pitch_arcmin)
            psfs[wl] = vrr.psf(eye, pupil_mm=args.pupil_mm, wavelength_nm=wl,
                               pixel_arcmin=pitch_arcmin, size=size, defocus_d=d,
                               view="patient").astype(np.float32)
        alphas = {}
        for ch in range(channels):
            kernel = psfs[wavelengths[ch]]
            r = kernel.shape[0] // 2
            shape = (sfft.next_fast_len(h + 2 * r, real=True),
                     sfft.next_fast_len(w + 2 * r, real=True))
            spectrum = sfft.rfft2(kernel, shape, workers=-1)
            if wavelengths[ch] not in alphas:
                alphas[wavelengths[ch]] = np.clip(blur(mask, spectrum, shape, r), 0, 1)
            alpha = alphas[wavelengths[ch]]
            colour = blur(rgb[..., ch] * mask, spectrum, shape, r)
            out[..., ch] = out[..., ch] * (1 - alpha) + colour
    # written as a user would, with OpenImageIO's defaults (vrr.write_image picks a faster zlib
    # level): 8-bit sRGB
    counts = np.rint(np.clip(color.encode(out, "srgb"), 0, 1) * 255).astype(np.uint8)
    spec = oiio.ImageSpec(w, h, channels, oiio.TypeUInt8)
    spec.attribute("oiio:ColorSpace", "sRGB")
    writer = oiio.ImageOutput.create(args.out)
    if not (writer.open(args.out, spec) and writer.write_image(counts) and writer.close()):
        raise SystemExit(f"{args.out}: {oiio.geterror()}")


if __name__ == "__main__":
    main()
