"""vrr — vision-realistic rendering: what a particular eye sees.

Map of the package (arrays in, arrays out at the bottom; small objects on top):

- ``zernike``         OSA/ANSI Zernike polynomials, index conversions, derivatives, pupil rescaling
- ``chromatic``       the human eye's longitudinal chromatic aberration (Thibos et al. 1992)
- ``stiles_crawford`` Stiles–Crawford apodisation (Berendschot et al. 2001 ρ(λ))
- ``aberrometer``     readers and writers for coefficient files
- ``measurements``    readers for wavefront maps and Shack–Hartmann slope / spot files
- ``fit``             the nlopt fit of Zernike coefficients to measurements
- ``eye``             the ``Eye``: coefficients at a pupil and wavelength, refraction, focus
- ``psf``             point-spread functions and PSF banks on a requested grid
- ``color``           colour-science glue: sRGB channel weights, encodings
- ``scene``, ``io``   RGB-D scenes and their loaders; OpenImageIO glue
- ``slicing``         the slice plan: 1/8 D slices, interpolation weights
- ``blur``            FFT convolution with cropped kernels and cached spectra
- ``composite``       occlusion-aware compositing of the blurred slices (``render_slices``)
- ``simulate``        patient simulation: eye state, per-slice PSF kernels, the render
- ``optics``          thin-lens camera and eye behind one interface (kernels, rays)
- ``methods``         the survey's methods: slices, Potmesil, Rokita, Shinya, reference
- ``compare``         methods side by side with their errors; figures
- ``layers``          layered (RGBA stack) scenes for ground truth
- ``reference``       the ground-truth renderer: accumulation over the pupil
- ``errors``          ``VrrInputError``: a user's mistake (the CLI exits 2)
- ``cli``, ``cli_fit`` the ``vrr`` command line
"""

__version__ = "0.1.0"
