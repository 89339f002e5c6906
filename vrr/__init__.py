"""vrr — vision-realistic rendering: what a particular eye sees.

Map of the package (arrays in, arrays out at the bottom; small objects on top):

- ``zernike``        OSA/ANSI Zernike polynomials, index conversions, derivatives, pupil rescaling
- ``chromatic``      the human eye's longitudinal chromatic aberration (Thibos et al. 1992)
- ``stiles_crawford`` Stiles–Crawford apodisation (Berendschot et al. 2001 ρ(λ))
- ``aberrometer``    readers and writers for coefficient files
- ``eye``            the ``Eye``: coefficients at a pupil and wavelength, refraction, focus
- ``psf``            point-spread functions and PSF banks on a requested grid
- ``color``          colour-science glue: sRGB channel weights, encodings
- ``errors``         ``VrrInputError``: a user's mistake (the CLI exits 2)
- ``cli``            the ``vrr`` command line
"""

__version__ = "0.1.0"
