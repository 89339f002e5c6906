"""Quality presets (``vrr simulate --quality draft|standard|high``) on the accuracy–time front.

Each preset is a setting of the slicing engine that the accuracy–time study
(``benchmarks/accuracy.py``, results in ``docs/accuracy.md``) found on its Pareto front: no
faster setting matched it on both mean PSNR and mean CIEDE2000. A preset fixes

- ``step_d``: the slice spacing, D (``simulate(step_d=...)``);
- ``crop_energy``: the energy each kernel keeps when cropped (``simulate(crop_energy=...)``);
- ``wavelengths_per_channel``: ``'spectral'`` (vrr's default: 31 wavelengths, 400–700 nm in
  10 nm steps, weighted by the sRGB channel sensitivities) or a number m: each channel's spectral
  weight cut into m strata of equal weight, each traced at its weighted-mean wavelength
  (m = 1: the channel's centroid wavelength; ``simulate(wavelengths_per_channel=...)``);
- ``precision``: the PSF FFT precision, ``'single'`` or ``'double'``
  (:data:`vrr.optics.psf.PRECISIONS`): ``simulate(quality=...)`` sets it on the eye's kernel
  bank, the one setting ``simulate`` takes only through a preset.

and carries the error the study measured for it against the ground-truth reference renderer
(mean over its four layered scenes, on the sRGB-encoded image: PSNR, RMS error in the band within
6 px of depth edges, mean ΔE₀₀) and its time relative to vrr's default setting (1/8 D, 0.999,
spectral, single), so ``--explain`` can say what a preset costs and buys. The numbers hold for
that study's scenes (128 × 128 px, a measured eye at a 6 mm pupil, chromatic aberration on,
blur mostly ≥ 0.5 D); they are a guide for other scenes, not a bound.

Nothing here renders: ``simulate(quality=...)`` maps a preset onto its options.
"""

from __future__ import annotations

from dataclasses import dataclass

from vrr.errors import VrrInputError

#: Values ``wavelengths_per_channel`` may take.
WAVELENGTH_CHOICES = (1, 3, "spectral")


@dataclass(frozen=True)
class Preset:
    """A named setting of the slicing engine and the error the accuracy study measured for it.

    Attributes
    ----------
    name : str
    step_d : float
        Slice spacing, D.
    crop_energy : float
        Kernel energy kept when cropping, in (0, 1].
    wavelengths_per_channel : int or str
        1, 3 or ``'spectral'`` (module notes).
    precision : str
        PSF FFT precision, ``'single'`` or ``'double'``.
    psnr_db : float
        Mean PSNR over the study's scenes, dB (sRGB-encoded, peak 1).
    worst_psnr_db : float
        PSNR of the study's worst scene, dB.
    edge_rmse : float
        RMS error within 6 px of depth discontinuities (sRGB-encoded, 0–1), mean over the scenes
        that have them.
    delta_e2000 : float
        Mean CIEDE2000 colour difference.
    relative_time : float
        Time over that of vrr's default setting in the same run (PSF kernels plus compositing
        on 128² scenes, where the kernels dominate).
    summary : str
        One line: what the preset is for.
    """

    name: str
    step_d: float
    crop_energy: float
    wavelengths_per_channel: int | str
    precision: str
    psnr_db: float
    worst_psnr_db: float
    edge_rmse: float
    delta_e2000: float
    relative_time: float
    summary: str

    def settings(self) -> dict:
        """The rendering settings: ``step_d``, ``crop_energy``, ``wavelengths_per_channel``,
        ``precision``."""
        return {"step_d": self.step_d, "crop_energy": self.crop_energy,
                "wavelengths_per_channel": self.wavelengths_per_channel,
                "precision": self.precision}


# Expected errors measured by `python benchmarks/accuracy.py` (MEASURED_BY below; its report is
# docs/accuracy.md, whose "Quality presets" table puts each rerun's numbers beside these). The
# errors are deterministic and reproduce exactly on a rerun; the times vary by ~10 % between
# runs on the shared machine. Rerun and update these constants when the engine changes.
MEASURED_BY = ("benchmarks/accuracy.py, run 2026-12-13 17:08 UTC on an Intel Xeon (2 cores), "
               "vrr 5bbfd0f")

PRESETS: dict[str, Preset] = {
    "draft": Preset(
        "draft", step_d=1 / 4, crop_energy=0.999, wavelengths_per_channel=1,
        precision="single", psnr_db=41.48, worst_psnr_db=36.52, edge_rmse=0.0199,
        delta_e2000=1.01, relative_time=0.06,
        summary="quick look: one wavelength per channel, 1/4 D slices"),
    "standard": Preset(
        "standard", step_d=1 / 4, crop_energy=0.999, wavelengths_per_channel=3,
        precision="single", psnr_db=42.91, worst_psnr_db=38.06, edge_rmse=0.0182,
        delta_e2000=0.75, relative_time=0.16,
        summary="three wavelengths per channel, 1/4 D slices: close to the spectral render"),
    "high": Preset(
        "high", step_d=1 / 16, crop_energy=0.999, wavelengths_per_channel="spectral",
        precision="single", psnr_db=43.13, worst_psnr_db=38.46, edge_rmse=0.0178,
        delta_e2000=0.60, relative_time=1.7,
        summary="full spectrum (31 wavelengths), 1/16 D slices: the most accurate on the front"),
}

#: The error floor of the study: what no setting of the slicing engine went below, and why.
FLOOR_NOTE = ("the remaining error is the method's, not the settings': an RGB-D input lacks "
              "what a blurred occluding edge reveals, and steep surfaces occlude themselves "
              "slightly (occlusion gap); finer settings do not remove it")


def names() -> tuple[str, ...]:
    """The preset names, cheapest first."""
    return tuple(PRESETS)


def preset(name) -> Preset:
    """The preset called ``name``; an unknown name raises :class:`VrrInputError` listing the
    valid ones."""
    if not isinstance(name, str) or name not in PRESETS:
        raise VrrInputError(f"`quality` must be one of {', '.join(PRESETS)}; got {name!r}")
    return PRESETS[name]


def _wavelengths_text(value) -> str:
    if value == "spectral":
        return "the full spectrum (31 wavelengths, 400–700 nm)"
    if value == 1:
        return "1 wavelength per channel (its centroid)"
    return f"{value} wavelengths per channel"


def _step_text(step_d) -> str:
    inverse = 1.0 / step_d
    return f"1/{round(inverse)} D" if abs(inverse - round(inverse)) < 1e-9 else f"{step_d:g} D"


def describe(name) -> str:
    """What ``--explain`` prints for a preset (several lines): its settings, the error the
    accuracy study measured for it and its relative time."""
    p = preset(name)
    return "\n".join([
        f"quality {p.name}: {p.summary}",
        f"  settings: slices {_step_text(p.step_d)} apart, kernels cropped to "
        f"{p.crop_energy:g} of their energy, {_wavelengths_text(p.wavelengths_per_channel)}, "
        f"{p.precision}-precision PSFs",
        f"  expected error against the ground-truth reference (docs/accuracy.md): PSNR "
        f"{p.psnr_db:.1f} dB on average (worst scene {p.worst_psnr_db:.1f} dB), "
        f"{p.edge_rmse:.3f} RMS within 6 px of depth edges, mean ΔE2000 {p.delta_e2000:.2f}",
        f"  time: {p.relative_time:.2g}× that of the default setting (1/8 D, 0.999, spectral) "
        f"on the study's 128² scenes, where PSF kernels dominate",
        f"  floor: {FLOOR_NOTE}",
    ])


__all__ = ["Preset", "PRESETS", "WAVELENGTH_CHOICES", "MEASURED_BY", "names", "preset",
           "describe"]
