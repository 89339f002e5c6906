"""Light fields: a grid of views with its geometry, their files, and the survey's §5–6 methods.

- ``field``      ``LightField`` (views, baseline, pixel pitch, focus distance; view positions,
                 disparities)
- ``resample``   bilinear sampling and sub-pixel translation of views
- ``formats``    the HCI 4D benchmark's folders, ``.npy`` + JSON side-car, depth maps (EXR, PFM)
- ``synthetic``  light fields of layered scenes, every view re-projected exactly

Geometry and file formats: docs/conventions.md, sections 16 and 19.
"""
