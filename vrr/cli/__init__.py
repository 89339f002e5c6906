"""The ``vrr`` command line: a thin layer over the API (``main``).

- ``main``    the parser, ``vrr psf``, ``vrr eye``, ``--version``, and the error handling (one
              line naming the flag, exit 2 for a user's mistake; SIGTERM leaves no partial file)
- ``render``  ``vrr simulate`` and ``vrr compare``
- ``fit``     ``vrr fit``
- ``common``  value parsers with units and bounds, the eye and scene options, messages
"""

from vrr.cli.main import main

__all__ = ["main"]
