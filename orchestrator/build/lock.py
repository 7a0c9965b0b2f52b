"""One build at a time per FMU folder: two processes that find the same FMU missing or stale (two
``iqv-cosim`` runs started together on a fresh clone, the test workers of ``pytest -n``) would both build
it; with the lock the second waits and then finds it up to date.

The lock is ``flock`` on ``<folder>/.iqv-build.lock`` (opened with ``O_NOFOLLOW``: a link planted there is
refused with one line, :func:`orchestrator.safe_write.link_refused`); it is held by the process, re-entered
by the same process (a build that builds what it needs first), and released when the process ends, also
when it is killed.  A folder that cannot hold the file (read-only, not ours) builds without the lock.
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

_HELD: dict[str, int] = {}  # folder -> depth of this process's holds
_GUARD = threading.RLock()


@contextmanager
def build_lock(folder: Path) -> Iterator[None]:
    """Hold the build lock of ``folder`` (created if missing) for the ``with`` block; waits for another
    process's build to end first.

    Parameters
    ----------
    folder : Path
        The FMU folder (:func:`orchestrator.build.paths.fmu_dir` or ``iqv-build --dest``).
    """
    key = os.path.abspath(folder)
    with _GUARD:
        if _HELD.get(key):
            _HELD[key] += 1
            try:
                yield
            finally:
                _HELD[key] -= 1
            return
        fd = _open(Path(folder))
        try:
            if fd is not None and fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            _HELD[key] = 1
            try:
                yield
            finally:
                _HELD.pop(key, None)
        finally:
            if fd is not None:
                os.close(fd)  # closing the descriptor releases the lock


def _open(folder: Path) -> int | None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        return os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT | NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise link_refused(folder / LOCK_NAME) from None
        return None
