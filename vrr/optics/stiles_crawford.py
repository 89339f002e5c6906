"""Stiles–Crawford effect of the first kind as a pupil apodisation, with Berendschot et al.'s ρ(λ).

The classical effect is an *intensity* efficiency ``η(r) = 10^(−ρ r²)`` (r in mm from the pupil
centre, ρ in mm⁻²). vrr applies it as the pupil *amplitude* ``10^(−ρ r² / 2)``, so the intensity
through each pupil point follows η. (ISETBio applies ``10^(−ρ r²)`` to the amplitude, which doubles
the effect; that is a known difference.) ρ(λ) is interpolated in Berendschot et al.'s table
(400–750 nm); outside it the end values are held.

References
----------
- Stiles, W. S., Crawford, B. H. (1933). Proc. R. Soc. Lond. B 112, 428–450.
- Berendschot, T. T. J. M., van de Kraats, J., van Norren, D. (2001). Wavelength dependence of the
  Stiles–Crawford effect explained by perception of backscattered light from the choroid.
  JOSA A 18, 1445–1451 (table via ISETBio, ``vrr/optics/data/berendschot2001_sce_rho.tsv``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

_TABLE = Path(__file__).parent / "data" / "berendschot2001_sce_rho.tsv"


@lru_cache(maxsize=1)
def _table():
    """(wavelength_nm, ρ) sorted by wavelength; ``#`` comments and a text header line skipped."""
    rows = []
    for line in _TABLE.read_text(encoding="utf-8").splitlines():
        parts = line.split("#", 1)[0].split()
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except (IndexError, ValueError):
            continue  # blank line or the column-name header
    data = np.array(sorted(rows))
    return data[:, 0], data[:, 1]


def sce_rho(wavelength_nm):
    """Stiles–Crawford peakedness ρ(λ), mm⁻² (Berendschot et al. 2001; end values held).

    Parameters
    ----------
    wavelength_nm : float or array_like
        Wavelength, nm.
    """
    wl, rho = _table()
    out = np.interp(np.asarray(wavelength_nm, dtype=float), wl, rho)
    return float(out) if out.ndim == 0 else out


def sce_amplitude(r_mm, rho_per_mm2):
    """Pupil amplitude 10^(−ρ r²/2) whose square is the Stiles–Crawford efficiency η = 10^(−ρ r²).

    Parameters
    ----------
    r_mm : array_like
        Distance from the pupil centre (the SCE peak, assumed centred), mm.
    rho_per_mm2 : float
        Peakedness ρ, mm⁻².
    """
    r = np.asarray(r_mm, dtype=float)
    return 10.0 ** (-0.5 * rho_per_mm2 * r * r)


def sce_mean(rho_per_mm2, pupil_mm):
    """Mean of the efficiency 10^(−ρr²) over a pupil of diameter ``pupil_mm`` (mm).

    ``(1 − 10^(−ρR²)) / (ρR²·ln 10)``, R the radius; ρ in mm⁻² (any shape). Dividing a ray's
    weight by it keeps each wavelength's energy at 1, as the PSFs do.
    """
    radius = float(pupil_mm) / 2.0
    big = np.asarray(rho_per_mm2, dtype=float) * radius * radius * np.log(10.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(big > 0, -np.expm1(-big) / np.where(big > 0, big, 1.0), 1.0)
