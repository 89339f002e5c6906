"""The depth-slice engine: arrays in, arrays out — an image, its defocus map and a kernel per slice.

- ``slicing``    the slice plan: slices ``step_d`` apart in defocus, each pixel's interpolation
                 weights, each slice's bounding box
- ``blur``       FFT convolution with cropped kernels and cached spectra
- ``strips``     the strip scheduler: a slice's strips of rows blurred on all cores, in order
- ``composite``  occlusion-aware compositing of the blurred slices (``render_slices``; its design
                 and measured trade-offs: docs/compositing.md)
- ``tiles``      the same render over tiles whose overlap covers its reach (bounded memory)
"""
