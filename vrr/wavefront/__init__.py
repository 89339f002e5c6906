"""Wavefronts: Zernike polynomials, an eye's measured data, and the fit to coefficients.

- ``zernike``       OSA/ANSI Zernikes: ``j`` ↔ (n, m) ↔ Noll, unit-RMS evaluation (Jacobi
                    recurrence), analytic derivatives, exact pupil rescaling, OD/OS mirroring
- ``coefficients``  coefficient files: bare lists, multi-eye tables (ISETBio, Indiana), vrr's
                    self-describing CSV and JSON, Zemax Zernike listings; the writers
- ``measurements``  wavefront maps and Shack–Hartmann slope / spot files (``Measurement``)
- ``fit``           the nlopt fit of OSA coefficients to a measurement (``fit``, ``FitResult``)

Formats: ``wavefronts/README.md``. Conventions: docs/conventions.md.
"""
