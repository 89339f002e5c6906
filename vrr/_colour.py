"""colour-science, imported once without its import-time warning about matplotlib.

vrr does not plot through colour-science, so the warning it issues when matplotlib is absent is
noise (and an error under ``-W error``).
Import ``colour`` from here: ``from vrr._colour import colour``.
"""

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*Matplotlib.*")
    import colour  # noqa: E402

__all__ = ["colour"]
