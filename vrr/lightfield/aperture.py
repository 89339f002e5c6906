"""Aperture shapes on the camera plane: the weight of each point of a lens of diameter A mm."""

from __future__ import annotations

import numpy as np

#: Aperture shapes: a disc of diameter A, a square of side A, a Gaussian of σ = A/4 (the disc of
#: diameter A holds 86 % of its weight), cut at 3σ.
APERTURES = ("disc", "square", "gaussian")

#: Rim tolerance: a view on the aperture's rim belongs to it.
_RIM = 1e-9


def aperture_weight(x_mm, y_mm, *, aperture_mm: float, aperture: str = "disc"):
    """The aperture's weight at camera-plane points (x, y) mm from its centre (arrays)."""
    x, y = np.asarray(x_mm, np.float64), np.asarray(y_mm, np.float64)
    half = aperture_mm / 2.0
    if aperture == "disc":
        return (x * x + y * y <= half * half * (1 + _RIM) + 1e-12).astype(np.float64)
    if aperture == "square":
        lim = half * (1 + _RIM) + 1e-12
        return ((np.abs(x) <= lim) & (np.abs(y) <= lim)).astype(np.float64)
    sigma = aperture_mm / 4.0
    r2 = x * x + y * y
    return np.where(r2 <= (3 * sigma) ** 2, np.exp(-r2 / (2 * sigma * sigma)), 0.0)


__all__ = ["aperture_weight", "APERTURES"]
