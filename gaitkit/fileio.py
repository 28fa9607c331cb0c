"""Atomic file output: nothing gaitkit writes is ever left half-written."""
from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
import time

try:        # POSIX: a writer holds a lock on its temporary file while it writes
    import fcntl
except ImportError:     # pragma: no cover - Windows: stale temporaries are left alone
    fcntl = None

__all__ = ["atomic_write", "read_text_or_none", "remove_stale_temporaries",
           "NEW_FILE_MODE", "STALE_AFTER"]

#: Mode of a file that did not exist before (an existing file keeps its own).
NEW_FILE_MODE = 0o644

#: Seconds a temporary file must have been left untouched before another
#: writer of the same target may remove it (and only when no process holds
#: its lock): a temporary a live writer has only just created is never
#: taken for a stale one.
STALE_AFTER = 10.0


def _temporary_prefix(path) -> str:
    return "." + os.path.basename(path) + "."


@contextlib.contextmanager
def atomic_write(path, mode="wb", encoding=None, newline=None):
    """Open a temporary file beside `path`; rename it over `path` on success.

    An exception inside the block (or an interrupted run) leaves the
    previous `path` untouched and removes the temporary file.  A run that
    was killed cannot remove its temporary (``.name.XXXX.tmp``); the next
    write of the same `path` does, once no process holds it
    (:func:`remove_stale_temporaries`).

    A file that is replaced keeps its permission bits; a new one gets
    :data:`NEW_FILE_MODE`.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create or replace.
    mode : {"wb", "w"}
        Binary or text output.
    encoding, newline : str, optional
        As for :func:`open`, text mode only.

    Yields
    ------
    file object
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', got {mode!r}")
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    remove_stale_temporaries(path)
    try:
        file_mode = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        file_mode = NEW_FILE_MODE
    fd, tmp = tempfile.mkstemp(prefix=_temporary_prefix(path), suffix=".tmp", dir=folder)
    try:
        if fcntl is not None:
            # held until the file is closed or the process dies: while it is
            # held, no other writer takes this temporary for a stale one
            fcntl.flock(fd, fcntl.LOCK_EX)
        if mode == "w":
            f = os.fdopen(fd, "w", encoding=encoding or "utf-8", newline=newline)
        else:
            f = os.fdopen(fd, "wb")
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        # after closing (Windows cannot rename an open file); the lock is
        # gone now, but the file was just written, so it is not stale
        os.chmod(tmp, file_mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def remove_stale_temporaries(path, *, older_than: float = STALE_AFTER) -> list:
    """Remove the temporary files that killed writers of `path` left behind.

    A temporary of `path` (``.name.XXXXXXXX.tmp`` beside it, as
    :func:`atomic_write` makes them) is stale when it has not been
    modified for `older_than` seconds and no process holds its lock:
    :func:`atomic_write` locks its temporary for as long as it writes, and
    the lock goes with the process, however it ends.  Temporaries of other
    files, and those of writers still at work, are left alone.  Without
    ``fcntl`` (Windows) nothing is removed.

    Parameters
    ----------
    path : str or os.PathLike
        The target file (it need not exist).
    older_than : float, seconds

    Returns
    -------
    list of str
        The paths removed.
    """
    if fcntl is None:       # pragma: no cover - no way to tell a live writer's file
        return []
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    prefix = _temporary_prefix(path)
    removed = []
    now = time.time()
    try:
        # a plain listing and str.startswith: this runs before every write,
        # in folders of thousands of parameter files
        names = [n for n in os.listdir(folder) if n.startswith(prefix)]
    except FileNotFoundError:
        return removed
    for name in names:
        if not _TEMPORARY_TAIL.fullmatch(name, len(prefix)):
            continue
        candidate = os.path.join(folder, name)
        try:
            if now - os.lstat(candidate).st_mtime < older_than:
                continue
            fd = os.open(candidate, os.O_RDONLY)
        except (FileNotFoundError, PermissionError):
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue            # its writer is still at work
            with contextlib.suppress(FileNotFoundError):
                os.unlink(candidate)
                removed.append(candidate)
        finally:
            os.close(fd)
    return removed


#: What :func:`tempfile.mkstemp` puts after the prefix.
_TEMPORARY_TAIL = re.compile(r"[A-Za-z0-9_]+\.tmp")


def read_text_or_none(path):
    """A text file's contents, or None when it does not exist."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read()
    except FileNotFoundError:
        return None
