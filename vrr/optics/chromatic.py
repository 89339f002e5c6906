"""Longitudinal chromatic aberration of the human eye: Thibos et al.'s (1992) chromatic eye.

The refraction at wavelength λ relative to the eye data's wavelength λ0, in the form ISETBio uses
(``wvfLCAFromWavelengthDifference``)::

    R(λ) = 0.63346/(λ0 − 0.2141) − 0.63346/(λ − 0.2141)   [D; λ, λ0 in µm]

R is negative at short wavelengths, where the eye has more power. It enters a wavefront as myopic
defocus ``ΔD = −R(λ)`` (450 nm re 550 nm: R = −0.7994 D, ΔD = +0.7994 D).

References
----------
- Thibos, L. N., Ye, M., Zhang, X., Bradley, A. (1992). The chromatic eye: a new reduced-eye model
  of ocular chromatic aberration in humans. Applied Optics 31, 3594–3600.
"""

from __future__ import annotations

import numpy as np

from vrr.errors import VrrInputError

#: Wavelength domain of the model, nm (it extrapolates smoothly; outside this vrr refuses).
DOMAIN_NM = (300.0, 1100.0)


def _check_wavelength(value, name):
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v < DOMAIN_NM[0]) or np.any(v > DOMAIN_NM[1]):
        raise VrrInputError(
            f"`{name}` must be within {DOMAIN_NM[0]:g}–{DOMAIN_NM[1]:g} nm; got {value}")
    return v


def thibos_lca(wavelength_nm, reference_nm=550.0):
    """Refraction R(λ) re λ0 of the chromatic eye, D (negative below λ0).

    Parameters
    ----------
    wavelength_nm : float or array_like
        Wavelength λ, nm (300–1100).
    reference_nm : float
        The wavelength λ0 the eye's data refer to, nm.

    Returns
    -------
    float or ndarray
        R(λ) in diopters, shape of ``wavelength_nm``.
    """
    lam = _check_wavelength(wavelength_nm, "wavelength_nm") / 1000.0
    lam0 = _check_wavelength(reference_nm, "reference_nm") / 1000.0
    r = 0.63346 / (lam0 - 0.2141) - 0.63346 / (lam - 0.2141)
    return float(r) if r.ndim == 0 else r


def lca_defocus_d(wavelength_nm, reference_nm=550.0):
    """Myopic defocus ΔD = −R(λ) that chromatic aberration adds at λ, D."""
    return -thibos_lca(wavelength_nm, reference_nm)
