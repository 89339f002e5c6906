"""Safe output files: written atomically, never over an input, replaced only when forced.

A file is written to a temporary file beside it, named ``.NAME.vrr-tmp-XXXXXXXX.EXT``, then
renamed over it. The temporary file is removed on any error or interruption (Ctrl-C, and SIGTERM
on the command line, which raises in the same way); one left by a run that was killed outright
(SIGKILL, a crash) is removed by the next write into that folder, when it is older than this
process.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from vrr.errors import VrrInputError

#: What marks vrr's temporary files: ``.NAME`` + this + random letters + ``.EXT``.
TEMP_MARK = ".vrr-tmp-"

#: When this process started using vrr's files (temporary files older than it are stale).
_STARTED = time.time()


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
        When the output is one of the inputs, exists without ``force`` (a dangling symbolic link
        exists too), or its folder is missing, not a folder or not writable.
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
    if os.path.lexists(out) and not force:
        what = "already exists" if out.exists() else "already exists (a broken symbolic link)"
        raise VrrInputError(f"{out}: {what}; pass --force to replace it")
    folder = out.parent
    if not folder.exists():
        raise VrrInputError(f"{out}: folder {folder} does not exist; create it first")
    if not folder.is_dir():
        raise VrrInputError(f"{out}: {folder} is not a folder; give an output inside a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise VrrInputError(f"{out}: cannot write in folder {folder} (permission denied); "
                            "choose a folder you can write to")
    return out


def _remove_stale_temporaries(folder: Path) -> None:
    """Remove vrr's temporary files in ``folder`` that are older than this process (left by a
    killed run); never fails."""
    try:
        entries = list(folder.glob(f".*{TEMP_MARK}*"))
    except OSError:
        return
    for entry in entries:
        try:
            if entry.is_file() and not entry.is_symlink() and entry.stat().st_mtime < _STARTED:
                entry.unlink()
        except OSError:
            pass


def atomic_write(path, write: Callable[[Path], None], *, force: bool = False,
                 inputs: Iterable = ()) -> Path:
    """Write a file atomically: ``write(tmp)`` fills a temporary file that is then renamed.

    The temporary file sits beside ``path`` (same file system, so the rename is atomic), is
    named ``.NAME.vrr-tmp-XXXXXXXX.EXT`` and keeps ``path``'s suffix, so writers that choose the
    format from the extension (OpenImageIO, numpy) still work. On any error or interruption the
    temporary file is removed and ``path`` is left as it was; stale temporary files of killed
    runs in that folder are removed first. A folder that cannot be written (permissions, a full
    disk) raises :class:`~vrr.errors.VrrInputError`.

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
    _remove_stale_temporaries(out.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}{TEMP_MARK}", suffix=out.suffix,
                                   dir=out.parent)
    except OSError as exc:
        raise VrrInputError(f"{out}: cannot create a file in {out.parent} "
                            f"({exc.strerror or exc}); choose a folder you can write to") from exc
    tmp = Path(tmp)
    try:
        os.close(fd)
        # mkstemp creates 0600; give the output the permissions an ordinary new file would get.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        write(tmp)
        os.replace(tmp, out)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError):
            raise VrrInputError(f"{out}: writing failed ({exc.strerror or exc}); check that the "
                                "folder is writable and the disk has room") from exc
        raise
    return out
