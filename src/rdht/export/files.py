"""Writing a set of generated files: all of them or none of them, each atomically."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile

from rdht import _files


def check_target(final: str) -> None:
    """Refuse a path a generated file may not take: it may replace a regular file, or take a
    free name; nothing else (a directory, a device, a FIFO) is touched.

    Raises
    ------
    IsADirectoryError, FileExistsError
        With ``final`` as the error's ``filename``.
    """
    try:
        st = os.lstat(final)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file it may replace", final)
    if not stat.S_ISREG(st.st_mode):
        raise FileExistsError(errno.EEXIST, "exists and is not a regular file it may replace", final)


def _keep(final: str) -> str:
    """A second name for the existing ``final`` (a hard link, or a copy where links are not
    supported), so it can be put back if a later file of the set cannot be written."""
    fd, keep = tempfile.mkstemp(dir=os.path.dirname(final), prefix=f".{os.path.basename(final)}.", suffix=".old")
    os.close(fd)
    os.unlink(keep)
    try:
        os.link(final, keep)
    except OSError:
        shutil.copy2(final, keep)
    return keep


def write_all(out_dir, files: dict[str, str | bytes]) -> list[str]:
    """Write ``{name: text or bytes}`` into ``out_dir``, all or nothing.

    Every file goes to a uniquely named temporary file in that directory first; every target
    is checked to be a regular file or a free name before any is replaced; the files it
    replaces are kept under a second name until the last rename has succeeded, and an error
    or an interrupt at any point puts every old file back and removes every new one. Ending
    signals are held during the renames.

    Returns
    -------
    list of str
        The paths written, in the order of ``files``.
    """
    out_dir = os.fspath(out_dir)
    tmps: list[tuple[str, str]] = []
    kept: dict[str, str | None] = {}  # final -> its old content's second name (None: it was new)
    done: list[str] = []  # finals renamed into place
    try:
        for name, text in files.items():
            final = os.path.join(out_dir, name)
            check_target(final)
            fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{name}.", suffix=".tmp")
            tmps.append((tmp, final))
            os.chmod(tmp, 0o666 & ~_files._umask())  # what a plain open() would give, not mkstemp's 0600
            binary = isinstance(text, bytes)  # an archive (the FMU) is written as its bytes
            with os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        with _files._signals_blocked():
            for _, final in tmps:
                check_target(final)  # again: the folder may have changed while writing
            for tmp, final in tmps:
                kept[final] = _keep(final) if os.path.lexists(final) else None
                os.replace(tmp, final)
                done.append(final)
    except BaseException:
        for final in done:  # put the old set back
            with contextlib.suppress(OSError):
                if kept[final] is None:
                    os.unlink(final)
                else:
                    os.replace(kept[final], final)
        for tmp, _ in tmps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for keep in kept.values():
            if keep is not None:
                with contextlib.suppress(OSError):
                    os.unlink(keep)
        raise
    for keep in kept.values():
        if keep is not None:
            with contextlib.suppress(OSError):
                os.unlink(keep)
    return [final for _, final in tmps]
