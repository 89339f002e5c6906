"""Rendering machinery: scenes in, images out, and the depth-slice engine between them.

- ``scene``      ``Scene`` (linear RGB, depth in metres, pixel pitch) and ``load_scene``
- ``io``         image files through OpenImageIO, display encodings, atomic writes
- ``layers``     layered (RGBA stack) scenes: exact answers for tests and the reference
- ``slicing``    the slice plan: 1/8 D slices and each pixel's interpolation weights
- ``blur``       FFT convolution with cropped kernels and cached spectra
- ``composite``  occlusion-aware compositing of the blurred slices (``render_slices``;
                 docs/compositing.md)
- ``strips``     the strip scheduler: a slice's strips of rows blurred on all cores, in order
- ``tiles``      a render over tiles whose overlap covers its reach (bounded memory)
"""
