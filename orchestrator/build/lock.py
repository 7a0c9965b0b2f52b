"""One build at a time per FMU folder: two processes that find the same FMU missing or stale (two
``iqv-cosim`` runs started together on a fresh clone, the test workers of ``pytest -n``) would both build
it; with the lock the second waits and then finds it up to date.

The lock is ``flock`` on ``<folder>/.iqv-build.lock`` (opened with ``O_NOFOLLOW``: a link planted there is
refused with one line, :func:`orchestrator.safe_write.link_refused`); it is held by the process, re-entered
by the same thread (a build that builds what it needs first), and released when the process ends, also
when it is killed.  A file another user made is locked through a read-only descriptor; a folder where the file
cannot be made or opened builds without the lock.
"""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..safe_write import NOFOLLOW, link_refused

try:
    import fcntl
except ImportError:  # not POSIX: builds are not serialised there
    fcntl = None  # type: ignore[assignment]

#: the lock file's name in the FMU folder
LOCK_NAME = ".iqv-build.lock"

#: per folder (its device and inode: one folder under two spellings is one lock): this process's lock of it
#: (re-entrant for the thread that holds it; other threads wait) and how deep that thread holds it
_LOCKS: dict[tuple[int, int], threading.RLock] = {}
_DEPTH: dict[tuple[int, int], int] = {}
_GUARD = threading.Lock()  # guards _LOCKS only (never held while waiting)


@contextmanager
def build_lock(folder: Path) -> Iterator[None]:
    """Hold the build lock of ``folder`` (created if missing) for the ``with`` block; waits for another
    process's (or thread's) build into it to end first.

    Parameters
    ----------
    folder : Path
        The FMU folder (:func:`orchestrator.build.paths.fmu_dir` or ``iqv-build --dest``).
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        st = folder.stat()
    except OSError:  # the build itself will say what is wrong with the folder
        yield
        return
    key = (st.st_dev, st.st_ino)
    with _GUARD:
        lock = _LOCKS.setdefault(key, threading.RLock())
    with lock:
        if _DEPTH.get(key):  # this thread holds it: a build that builds what it needs first
            _DEPTH[key] += 1
            try:
                yield
            finally:
                _DEPTH[key] -= 1
            return
        fd = _open(folder)
        try:
            if fd is not None and fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            _DEPTH[key] = 1
            try:
                yield
            finally:
                _DEPTH.pop(key, None)
        finally:
            if fd is not None:
                os.close(fd)  # closing the descriptor releases the lock


def _open(folder: Path) -> int | None:
    """The lock file's descriptor: read-write (created for everyone the umask lets in), else read-only (flock
    needs no write access: a folder shared with another user whose file it is); None if neither opens."""
    flags = NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    for mode in (os.O_RDWR | os.O_CREAT, os.O_RDONLY):
        try:
            return os.open(folder / LOCK_NAME, mode | flags, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise link_refused(folder / LOCK_NAME) from None
    return None
