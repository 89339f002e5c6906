"""Scenes: what is rendered, read from files or built in code, and the images written out.

- ``io``      image files through OpenImageIO, display encodings, atomic writes
- ``scene``   ``Scene`` (linear RGB, depth in metres, pixel pitch) and ``load_scene``
- ``layers``  layered (RGBA stack) scenes: exact answers for tests and the reference
"""
