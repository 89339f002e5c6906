"""vrr — vision-realistic rendering: what a particular eye sees.

``import vrr`` is cheap: the names below are loaded on first use (PEP 562), as scikit-image does.

>>> import vrr
>>> eye = vrr.Eye.from_file("wavefronts/case_myope_-3D.csv")
>>> scene = vrr.load_scene("demo:motorcycle")
>>> seen = vrr.simulate(scene, eye, pupil_mm=4.0, focus_m=3.0)      # doctest: +SKIP
>>> vrr.write_image("myope_sees.png", seen, force=True)               # doctest: +SKIP

The packages, lower layers first (each imports only from those before it):

- ``vrr.errors``, ``vrr.checks``, ``vrr.files``, ``vrr.color``  the base: errors, argument
  checks, atomic output files, colour-science glue
- ``vrr.wavefront``  Zernike polynomials, coefficient files, wavefront maps and Shack–Hartmann
  data, the nlopt fit
- ``vrr.optics``     chromatic aberration, Stiles–Crawford, the pupil sampler, the Eye, focus,
  PSFs and kernel banks, cameras (thin lens, eye)
- ``vrr.scenes``     scenes and image I/O, layered scenes
- ``vrr.engine``     the depth-slice engine: slice plan, FFT blur, strip scheduler, compositing,
  tiles
- ``vrr.methods``    the rendering methods, one signature: slices (``simulate``), Potmesil,
  Rokita, Shinya, the reference; comparisons and quality presets
- ``vrr.cli``        the ``vrr`` command line

Conventions (units, Zernike indexing, pupil axes, PSF orientation, defocus sign):
docs/conventions.md.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Public name → the module that defines it.
_API = {
    # eyes and their data
    "Eye": "vrr.optics.eye",
    "read_coefficients": "vrr.wavefront.coefficients",
    "write_eye": "vrr.wavefront.coefficients",
    "read_measurement": "vrr.wavefront.measurements",
    "fit": "vrr.wavefront.fit",
    "PopulationModel": "vrr.wavefront.population",
    "write_virtual_eyes": "vrr.wavefront.population",
    # optics
    "psf": "vrr.optics.psf",
    "PsfBank": "vrr.optics.psf",
    "KernelBank": "vrr.optics.psf",
    "ThinLens": "vrr.optics.camera",
    "EyeOptics": "vrr.optics.eye_optics",
    "Lens": "vrr.optics.lens",
    "read_lens": "vrr.optics.lens",
    "trace_lens": "vrr.optics.raytrace",
    # scenes and images
    "Scene": "vrr.scenes.scene",
    "load_scene": "vrr.scenes.scene",
    "scene_from_arrays": "vrr.scenes.scene",
    "LayeredScene": "vrr.scenes.layers",
    "layered_scene": "vrr.scenes.layers",
    "read_image": "vrr.scenes.io",
    "write_image": "vrr.scenes.io",
    # light fields
    "LightField": "vrr.lightfield.field",
    "load_lightfield": "vrr.lightfield.formats",
    "read_hci": "vrr.lightfield.formats",
    "read_npy_lightfield": "vrr.lightfield.formats",
    "write_npy_lightfield": "vrr.lightfield.formats",
    "lightfield_from_layers": "vrr.lightfield.synthetic",
    "refocus": "vrr.lightfield.refocus",
    "shift_and_add": "vrr.lightfield.refocus",
    "Refocuser": "vrr.lightfield.refocus",
    "levoy_view": "vrr.lightfield.views",
    "lumigraph_view": "vrr.lightfield.views",
    "LumigraphViewer": "vrr.lightfield.views",
    "bilinear_view": "vrr.lightfield.views",
    "estimate_depth": "vrr.lightfield.depth",
    "see_through": "vrr.lightfield.eye",
    "heidrich_image": "vrr.lightfield.heidrich",
    "exact_lens_image": "vrr.lightfield.heidrich",
    # rendering
    "simulate": "vrr.methods.slices",
    "render": "vrr.methods",
    "METHODS": "vrr.methods",
    "compare": "vrr.methods.compare",
    # populations and reports
    "run_cohort": "vrr.population.cohort",
    "eye_tasks": "vrr.population.cohort",
    "clinical_figures": "vrr.report.clinic",
    "write_report": "vrr.report.page",
    # errors
    "VrrInputError": "vrr.errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'vrr' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return __all__
