"""Light fields: a grid of views with its geometry, their files, and the survey's §5–6 methods.

- ``field``      ``LightField`` (views, baseline, pixel pitch, focus distance; view positions,
                 disparities)
- ``resample``   bilinear sampling and sub-pixel translation of views
- ``warp``       compiled loops (numba, loaded when used): the forward warp of disparity, the
                 lumigraph's pass per pixel, the eye's reads of views
- ``formats``    the HCI 4D benchmark's folders, ``.npy`` + JSON side-car, depth maps (EXR, PFM)
- ``aperture``   aperture shapes on the camera plane (disc, square, Gaussian)
- ``synthetic``  light fields of layered scenes, every view re-projected exactly; exact views
                 from any point and the exact thin-lens image (references)
- ``depth``      depth from the light field (plane sweep), disparity maps carried between views
- ``views``      new views: bilinear, Levoy & Hanrahan (1996), the lumigraph (Gortler et al.)
- ``refocus``    Isaksen et al. (2000) with the aperture filled between views, shift-and-add,
                 the fast prepared path (``Refocuser``)

Geometry and file formats: docs/conventions.md, sections 16 and 19.
"""
