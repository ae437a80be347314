"""Files the tool writes and reads: atomic writes, atomic folder swaps, regular files only.

Every file is written under a unique temporary name in its target directory (``tempfile``)
and renamed over the target with ``os.replace``, so an error or an interrupt leaves either
the old file or the new one, never half of one, and never touches another file (a fixed
``name.part`` would delete a user's own ``name.part``). Signals that end a run (SIGTERM,
SIGHUP) become :class:`Interrupted`, so the same cleanup runs as for Ctrl-C.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time

try:
    import fcntl
except ImportError:  # not POSIX: no locks, stale scratch folders are judged by age alone
    fcntl = None

from rdht._validate import InputError


class Interrupted(KeyboardInterrupt):
    """A run ended by a signal (SIGINT, SIGTERM, SIGHUP); ``signum`` says which."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _target_dir(path: str) -> str:
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise FileNotFoundError(errno.ENOENT, f"no such directory to write {os.path.basename(path)} in", directory)
    return directory


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a unique temporary path beside ``path`` (same extension, so writers that go by the
    extension still work); on success it replaces ``path``, on any error or interrupt it is removed."""
    path = os.fspath(path)
    directory = _target_dir(path)
    base = os.path.basename(path)
    ext = os.path.splitext(base)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".tmp{ext}", dir=directory)
    except OSError as exc:  # name the file the user asked for, not the temporary one
        raise type(exc)(exc.errno, exc.strerror, path) from None
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # what a plain open() would have given
        yield tmp
        try:
            os.replace(tmp, path)
        except OSError as exc:  # name the file the user asked for, not the temporary one
            raise type(exc)(exc.errno, exc.strerror, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs):
    """``open(path, mode)`` for writing, atomically (see :func:`atomic_path`)."""
    if not any(c in mode for c in "wx"):
        raise ValueError(f"atomic_write needs a write mode, got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode.replace("x", "w"), **open_kwargs) as fh:
        yield fh


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically: the old file or the new one, never half."""
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text)


_SCRATCH_LOCKS: dict[str, int] = {}  # scratch folder -> the open file descriptor of its lock
_STALE_UNLOCKED_S = 60.0  # a scratch folder without a lock file is taken for stale after this long


def scratch_dir(target: str | os.PathLike) -> str:
    """A new empty folder beside ``target`` (same file system, so it can be renamed onto it).

    Its mode follows the umask, as a plain ``mkdir`` would (``mkdtemp`` gives 0700), since it
    becomes ``target``. While this process lives it holds an exclusive lock on the file
    ``<folder>.lock`` beside it, so :func:`clean_stale_scratch` can tell a live run's folder from
    one left by a process that was killed; :func:`drop_scratch` removes both.
    """
    target = os.path.abspath(os.fspath(target))
    path = tempfile.mkdtemp(prefix=f".{os.path.basename(target)}.new-", dir=_target_dir(target))
    os.chmod(path, 0o777 & ~_umask())
    if fcntl is not None:
        fd = os.open(path + ".lock", os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # new file: nobody else holds it
        _SCRATCH_LOCKS[path] = fd
    return path


def _release_scratch_lock(path: str) -> None:
    fd = _SCRATCH_LOCKS.pop(path, None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.unlink(path + ".lock")
        os.close(fd)


def drop_scratch(path: str | os.PathLike) -> None:
    """Remove a folder from :func:`scratch_dir` (if it is still there) and release its lock."""
    path = os.path.abspath(os.fspath(path))
    shutil.rmtree(path, ignore_errors=True)
    _release_scratch_lock(path)


def clean_stale_scratch(target: str | os.PathLike) -> list[str]:
    """Remove the scratch folders of ``target`` (:func:`scratch_dir`) that no live process holds:
    those left by a run that was killed (SIGKILL, a power cut) before it could clean up.

    A folder is stale when its lock file can be locked (its owner is gone), or, without a lock
    file (an older rdht, or a kill between creating the folder and its lock), when it is older
    than a minute. Returns the folders removed.
    """
    target = os.path.abspath(os.fspath(target))
    parent, prefix = os.path.dirname(target), f".{os.path.basename(target)}.new-"
    try:
        names = os.listdir(parent)
    except OSError:
        return []
    removed = []
    for name in sorted(names):
        if not name.startswith(prefix) or name.endswith(".lock"):
            continue
        path = os.path.join(parent, name)
        if not os.path.isdir(path) or os.path.islink(path) or path in _SCRATCH_LOCKS:
            continue
        lock = path + ".lock"
        if os.path.exists(lock):
            if fcntl is None:
                continue
            try:
                fd = os.open(lock, os.O_RDWR)
            except OSError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # held: a run in progress
                os.close(fd)
                continue
            shutil.rmtree(path, ignore_errors=True)
            with contextlib.suppress(OSError):
                os.unlink(lock)
            os.close(fd)
        else:
            try:
                age = time.time() - os.stat(path).st_mtime
            except OSError:
                continue
            if age < _STALE_UNLOCKED_S:
                continue
            shutil.rmtree(path, ignore_errors=True)
        if not os.path.exists(path):
            removed.append(path)
    return removed


_END_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def _signals_blocked():
    """Hold SIGINT/SIGTERM/SIGHUP until the block ends (they are delivered after it)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _END_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def swap_folder(new: str | os.PathLike, target: str | os.PathLike) -> None:
    """Put the folder ``new`` at ``target`` by renames: entries of the old ``target`` that ``new``
    does not have (the user's own files) move into ``new``, then old ``target`` -> backup,
    ``new`` -> ``target``, and the backup (only the old run's files) is removed. Ending signals
    are held during the swap, and a failed rename puts everything back, so ``target`` holds
    the old run's files or the new run's, never a mix."""
    new, target = os.path.abspath(os.fspath(new)), os.path.abspath(os.fspath(target))
    with _signals_blocked():
        if not os.path.lexists(target):
            os.rename(new, target)
            _release_scratch_lock(new)
            return
        if not os.path.isdir(target) or os.path.islink(target):
            raise FileExistsError(errno.EEXIST, "exists and is not a folder", target)
        fresh = set(os.listdir(new))
        moved = []
        backup = None
        try:
            for name in sorted(set(os.listdir(target)) - fresh):
                os.rename(os.path.join(target, name), os.path.join(new, name))
                moved.append(name)
            backup = tempfile.mkdtemp(prefix=f".{os.path.basename(target)}.old-", dir=os.path.dirname(target))
            os.rmdir(backup)  # a unique name; the rename creates it
            os.rename(target, backup)
            try:
                os.rename(new, target)
            except BaseException:
                os.rename(backup, target)
                backup = None
                raise
        except BaseException:
            for name in moved:  # the user's files go back where they were
                with contextlib.suppress(OSError):
                    os.rename(os.path.join(new, name), os.path.join(target, name))
            raise
        _release_scratch_lock(new)
        shutil.rmtree(backup, ignore_errors=True)


#: the ending signals caught since :func:`end_signals_raise` installed its handlers, in order
_caught: list[int] = []


def end_signals_raise(signums=("SIGTERM", "SIGHUP")):
    """From now on SIGTERM and SIGHUP raise :class:`Interrupted` (as SIGINT raises
    KeyboardInterrupt), so ``finally`` clauses clean up; returns the function that restores the
    previous handlers. Does nothing outside the main thread.

    Each caught signal is also remembered: a signal that arrives while Python runs a callback of
    a C library (ctypes, numba's compiler) raises there, and that exception is swallowed by the
    callback's caller. :func:`raise_if_interrupted` raises it again at the caller's next
    checkpoint, and the swallowed exception is not printed (``sys.unraisablehook``), so the
    run still ends with its one line.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum, frame):
        _caught.append(int(signum))
        raise Interrupted(signum)

    previous_hook = sys.unraisablehook

    def quiet_hook(unraisable):
        if not isinstance(unraisable.exc_value, Interrupted):
            previous_hook(unraisable)

    old = {}
    for name in signums:
        num = getattr(signal, name, None)
        if num is not None:
            old[num] = signal.signal(num, handler)
    sys.unraisablehook = quiet_hook
    _caught.clear()

    def restore():
        for num, h in old.items():
            signal.signal(num, h)
        sys.unraisablehook = previous_hook
        _caught.clear()

    return restore


def raise_if_interrupted() -> None:
    """Raise :class:`Interrupted` for the first ending signal caught since
    :func:`end_signals_raise` whose exception did not end the run (it was swallowed by a C
    library's callback); do nothing if none was caught."""
    if _caught:
        raise Interrupted(_caught[0])


@contextlib.contextmanager
def signals_interrupt(signums=("SIGTERM", "SIGHUP")):
    """:func:`end_signals_raise` for the duration of a block."""
    restore = end_signals_raise(signums)
    try:
        yield
    finally:
        restore()


def check_output_folder(target: str | os.PathLike, marker: str) -> str:
    """A folder a run may replace whole (:func:`swap_folder`): absent, empty, or holding
    ``marker`` (a file an earlier run wrote), and not the working folder or above it."""
    target = os.path.abspath(os.fspath(target))
    if not os.path.lexists(target):
        return target
    if not os.path.isdir(target) or os.path.islink(target):
        raise InputError(f"{target}: exists and is not a folder")
    cwd = os.path.abspath(os.getcwd())
    if os.path.commonpath([cwd, target]) == target:
        raise InputError(
            f"{target}: is the working folder or holds it; the output folder is replaced whole, give a folder beside it"
        )
    entries = os.listdir(target)
    if entries and marker not in entries:
        raise InputError(f"{target}: holds files but no {marker} of an earlier run; give a new or empty folder")
    return target


def check_regular_file(path: str | os.PathLike, what: str = "file") -> str:
    """Refuse anything but an existing regular file (after symlinks): a device such as
    /dev/zero never ends, a FIFO blocks the reader."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a character device"
            if stat.S_ISCHR(st.st_mode)
            else "a block device"
            if stat.S_ISBLK(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "not a regular file"
        )
        raise InputError(f"{path}: is {kind}, not a regular {what}")
    return path


_FLOAT_MAX = sys.float_info.max


def json_number(x, where: str) -> float:
    """A value read from a JSON file that must be a finite number (``where`` names it in the
    message): a bool, a string or null is refused, as is an integer beyond float range."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise InputError(f"{where} must be a number, got {x!r}")
    try:
        x = float(x)
    except OverflowError:
        raise InputError(f"{where} is an integer beyond the range of a float") from None
    if not math.isfinite(x):
        raise InputError(f"{where} must be finite, got {x!r}")
    return x


def read_json(path: str | os.PathLike, what: str, max_chars: int, typical: str):
    """Parse a small JSON file the user names (``what``: "plant file", ...), refusing a missing,
    special, unreadable, oversized (beyond ``max_chars``; ``typical`` says what size is normal)
    or malformed file, or a NaN/Infinity literal, with one InputError sentence naming it."""
    import json

    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"{what} {path} does not exist")
    check_regular_file(path, what)
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read(max_chars + 1)
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path} cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    if len(text) > max_chars:
        raise InputError(f"{what} {path} is larger than {max_chars} characters; {typical}")

    def reject(name):
        raise InputError(f"{name} is not a finite number")

    def integer(digits: str) -> int:
        # an integer beyond float range would overflow wherever it is used as a number
        value = int(digits)
        if abs(value) > _FLOAT_MAX:
            shown = digits if len(digits) <= 20 else f"{digits[:12]}... ({len(digits)} digits)"
            raise InputError(f"the integer {shown} is beyond the range of a float, about 1.8e308")
        return value

    try:
        return json.loads(text, parse_constant=reject, parse_int=integer)
    except RecursionError:  # nesting deeper than the parser's stack: no file of ours is like that
        raise InputError(f"{what} {path} is not valid JSON (nested too deeply)") from None
    except ValueError as exc:
        raise InputError(f"{what} {path} is not valid JSON ({exc})") from None


def read_json_as(path: str | os.PathLike, what: str, max_chars: int, typical: str, parse):
    """``parse`` of the JSON file ``path`` (read by :func:`read_json`): a ValueError or
    TypeError of ``parse`` (a missing or wrong field) becomes one InputError sentence naming
    ``what`` and the file."""
    path = os.fspath(path)
    d = read_json(path, what, max_chars, typical)
    try:
        return parse(d)
    except (ValueError, TypeError) as exc:
        raise InputError(f"{what} {path}: {exc}") from None
