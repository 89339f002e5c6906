"""The ``vrr`` command line: a thin layer over the API (``main``).

- ``main``  the parser, ``vrr psf``, ``vrr eye``, ``vrr simulate``, ``vrr compare`` and the
            error handling (one line, exit 2 for a user's mistake)
- ``fit``   ``vrr fit``
"""

from vrr.cli.main import main

__all__ = ["main"]
