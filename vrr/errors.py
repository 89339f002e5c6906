"""Exceptions vrr raises for a user's mistake, so the CLI can tell them from bugs."""


class VrrInputError(ValueError):
    """Bad input from the user: a malformed file, an impossible value, a request that cannot be met.

    The message is one line that names the file or parameter, the problem and the fix. The command
    line prints it and exits with status 2; any other exception is an internal failure (status 1).
    """


class SamplingError(VrrInputError):
    """A PSF request that cannot be sampled correctly (aliasing, memory, field too small)."""
