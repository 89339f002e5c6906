"""Build the labelled clinical cases in wavefronts/ from bundled measured Indiana eyes.

Usage (from the repository root)::

    python wavefronts/make_cases.py [--force]

Each case is a measured eye (6.0 mm, 550 nm assumed) with one property set on purpose, so the
rest of its aberrations stay real. Defocus is set so the *best focus* (maximum Strehl at 6 mm)
lands on the stated value: adding ΔD to c₂⁰ moves the best focus by exactly −ΔD, so one
correction step is exact.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError
from vrr.optics.eye import Eye
from vrr.optics.focus import defocus_coefficient_um
from vrr.wavefront.coefficients import CoefficientRecord, read_coefficients, write_eye_csv

OUT = Path(__file__).resolve().parent
PUPIL = 6.0


def _with_best_focus(c, target_d):
    eye = Eye(c, PUPIL, 550.0)
    bf = eye.best_focus_d(PUPIL)
    c = np.array(c)
    c[4] += defocus_coefficient_um(bf - target_d, PUPIL)
    return c


def _set_cylinder(c, cyl_d, axis_deg, sphere_eq_d):
    """Second-order terms for sphere-equivalent M and a minus cylinder at ``axis_deg``."""
    r2 = (PUPIL / 2) ** 2
    j0 = -(cyl_d / 2) * math.cos(2 * math.radians(axis_deg))
    j45 = -(cyl_d / 2) * math.sin(2 * math.radians(axis_deg))
    c = np.array(c)
    c[5] = -j0 * r2 / (2 * math.sqrt(6))
    c[3] = -j45 * r2 / (2 * math.sqrt(6))
    c[4] = -sphere_eq_d * r2 / (4 * math.sqrt(3))
    return c


def build(force=False):
    base = {k: read_coefficients(OUT / f"indiana_60_OD_r0{k}.csv") for k in range(4)}
    note = ("built by wavefronts/make_cases.py on {src} (Indiana Aberration Study, research use "
            "only; see LICENSE-IAS.txt): {what}")
    cases = []

    c = _with_best_focus(base[0].coefficients_um, -3.0)
    cases.append(("case_myope_-3D.csv", 0, c, None,
                  "uncorrected myope: defocus set so the best focus at 6 mm is -3.00 D"))

    c = _set_cylinder(base[1].coefficients_um, -2.0, 180.0, -1.0)
    cases.append(("case_astigmat.csv", 1, c, None,
                  "astigmat: second order set to plano -2.00 DC x 180 (M = -1.00 D)"))

    c = np.array(base[2].coefficients_um)
    c[7] = -2.0  # vertical coma (n = 3, m = -1): inferior steepening of a keratoconic cornea
    c[6] = -0.4  # some vertical trefoil, as keratoconic eyes have
    c = _with_best_focus(c, 0.0)
    cases.append(("case_keratoconus_like.csv", 2, c, None,
                  "keratoconus-like: vertical coma c(3,-1) = -2.0 um and trefoil c(3,-3) = -0.4 um "
                  "at 6 mm (moderate keratoconus: 1-3 um of coma), refocused to best focus 0 D"))

    c = _with_best_focus(base[3].coefficients_um, 0.0)
    cases.append(("case_presbyope_60y.csv", 3, c, 60.0,
                  "presbyope of 60 years (amplitude 18.5 - 0.3*60 = 0.5 D, Hofstetter), "
                  "emmetropic: best focus set to 0 D"))

    for name, k, coeffs, age, what in cases:
        src = base[k].source
        rec = CoefficientRecord(
            coefficients_um=coeffs, pupil_mm=PUPIL, wavelength_nm=550.0, side="OD",
            age_years=age, source="",
            meta={"provenance": note.format(src=Path(src).name if src else "an Indiana eye",
                                            what=what),
                  "wavelength_note": "550 nm assumed, as for the Indiana eyes it is built on"})
        write_eye_csv(OUT / name, rec, force=force)
        print(f"wrote {name}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--force", action="store_true", help="replace existing files")
    args = p.parse_args(argv)
    try:
        build(force=args.force)
    except VrrInputError as exc:
        print(f"make_cases: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
