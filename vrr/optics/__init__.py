"""Optics: what an eye (or a camera) does to light, from coefficients to kernels and rays.

Lower modules first (each imports only those above it):

- ``chromatic``        the eye's longitudinal chromatic aberration (Thibos et al. 1992)
- ``stiles_crawford``  Stiles–Crawford apodisation, Berendschot et al.'s ρ(λ)
- ``psf``              PSFs on a requested pixel grid (``psf``, the one function to ask for a
                       PSF), ``PsfBank`` (defocus × wavelength) and ``KernelBank`` (rendering
                       kernels per slice and channel)
- ``focus``            Strehl ratio, best focus, accommodation, refraction, depth → defocus
- ``eye``              the ``Eye``: coefficients at a pupil and wavelength, side, correction
- ``pupil``            the pupil sampler and the eye's ray bundle (``Rays``)
- ``camera``           the ``Optics`` interface every method uses, the ``ThinLens``
- ``eye_optics``       ``EyeOptics``: a measured eye as optics (accommodation, light, kernels)

Conventions: docs/conventions.md.
"""
