"""Safe output files: written atomically, never over an input, replaced only when forced."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from vrr.errors import VrrInputError


def check_output(path, *, force: bool = False, inputs: Iterable = ()) -> Path:
    """Check that ``path`` may be written, before any work is done.

    Parameters
    ----------
    path : path-like
        The output file.
    force : bool
        Replace an existing file (never one of ``inputs``).
    inputs : iterable of path-like
        Files the command reads; the output must not be any of them.

    Returns
    -------
    Path
        ``path`` as a ``Path``.

    Raises
    ------
    VrrInputError
        When the output is one of the inputs, exists without ``force``, or its folder is missing.
    """
    out = Path(path)
    for src in inputs:
        if src is None:
            continue
        src = Path(src)
        if src.exists() and out.exists() and os.path.samefile(src, out):
            raise VrrInputError(
                f"{out}: refusing to write over the input file; choose another output")
        if not out.exists() and src.resolve() == out.resolve():
            raise VrrInputError(
                f"{out}: refusing to write over the input file; choose another output")
    if out.is_dir():
        raise VrrInputError(f"{out}: is a folder; give a file name for the output")
    if out.exists() and not force:
        raise VrrInputError(f"{out}: already exists; pass --force to replace it")
    if not out.parent.exists():
        raise VrrInputError(f"{out}: folder {out.parent} does not exist; create it first")
    return out


def atomic_write(path, write: Callable[[Path], None], *, force: bool = False,
                 inputs: Iterable = ()) -> Path:
    """Write a file atomically: ``write(tmp)`` fills a temporary file that is then renamed.

    The temporary file sits beside ``path`` (same file system, so the rename is atomic) and keeps
    ``path``'s suffix, so writers that choose the format from the extension (OpenImageIO, numpy)
    still work. On any error the temporary file is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : path-like
        Final file name.
    write : callable
        ``write(tmp_path)`` writes the whole content to ``tmp_path``.
    force, inputs
        As for :func:`check_output`.
    """
    out = check_output(path, force=force, inputs=inputs)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
    os.close(fd)
    tmp = Path(tmp)
    # mkstemp creates 0600; give the output the permissions an ordinary new file would get.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        write(tmp)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
