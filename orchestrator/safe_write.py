"""Writing into a folder without following a link planted there.

A campaign folder may be shared or downloaded, and the names of what we write into it are known in
advance (``cases.jsonl``, ``results.csv``, ``cases/<key>/``, ...): a symbolic link placed under one of them
would make a plain ``open(path, "a")`` or ``mkdir(parents=True)`` write outside the folder.  Every helper
here works on one folder the caller has chosen (the user's ``--out``: it may itself be a link, since the
user named it) and on plain names inside it, through a descriptor of that folder, so nothing below it
is resolved through a link:

* :func:`check_no_link` -- a link under one of our names is refused with one line naming it;
* :func:`real_folder` -- a subfolder made with ``mkdir`` (which never follows) or found as a real folder;
* :func:`write_atomic` -- a file written under a temporary name created with ``O_CREAT | O_EXCL |
  O_NOFOLLOW``, then renamed over the name (a rename replaces a link, it never writes through one): readers
  see the old file or the new one, never half of one;
* :func:`open_append` -- an append descriptor opened with ``O_NOFOLLOW`` (a link there: one line);
* :func:`remove` -- a file, a link (the link itself) or a real folder (``rmtree`` by descriptor);
* :func:`read_bounded` -- a file's bytes, at most a limit, refusing a link, a FIFO or a device.

Every refusal is an :class:`~orchestrator.errors.OutputError` whose line names the path.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

from .errors import OutputError

#: flags of a descriptor that must not follow a link (0 where the platform has no such flag)
NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_BINARY = getattr(os, "O_BINARY", 0)  # Windows: no newline translation
#: whether the calls take a folder's descriptor (POSIX); elsewhere (Windows) the helpers use plain paths
_AT = all(f in os.supports_dir_fd for f in (os.open, os.stat, os.mkdir, os.unlink, os.rename))


def link_refused(path: Path) -> OutputError:
    """The one line for a link found where we write."""
    try:
        target = os.readlink(path)
    except OSError:
        target = "?"
    return OutputError(f"{path} is a symbolic link (to {target}); nothing is written through a link: remove it "
                       "or choose another folder")


def _at(folder: Path, name: str, fd: int | None) -> str:
    """What a call takes for ``folder/name``: the plain name with the folder's descriptor, else the path."""
    return name if fd is not None else str(folder / name)


def _is_link(folder: Path, name: str, fd: int | None = None) -> bool:
    try:
        st = os.stat(_at(folder, name, fd), dir_fd=fd, follow_symlinks=False)
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise OutputError(f"cannot read {folder / name}: {exc.strerror or exc}") from None
    return stat.S_ISLNK(st.st_mode)


@contextlib.contextmanager
def folder_fd(folder: Path) -> Iterator[int | None]:
    """A descriptor of ``folder`` (the folder itself may be a link the user chose), closed afterwards; None
    where the platform's calls take no folder descriptor."""
    if not _AT:
        yield None
        return
    try:
        fd = os.open(folder, os.O_RDONLY | _DIRECTORY)
    except OSError as exc:
        raise OutputError(f"cannot open the folder {folder}: {exc.strerror or exc}") from None
    try:
        yield fd
    finally:
        os.close(fd)


def check_no_link(folder: Path, *names: str) -> None:
    """Refuse (one line naming it) a symbolic link at any of ``names`` inside ``folder``."""
    for name in names:
        if _is_link(folder, name):
            raise link_refused(folder / name)


def real_folder(folder: Path, name: str, create: bool = True) -> Path:
    """``folder/name`` as a real folder (made if missing and ``create``); a link or a file there: one line."""
    path = folder / name
    with folder_fd(folder) as fd:
        if create:
            try:
                os.mkdir(_at(folder, name, fd), 0o777, dir_fd=fd)
            except FileExistsError:
                pass
            except OSError as exc:
                raise OutputError(f"cannot create {path}: {exc.strerror or exc}") from None
        try:
            st = os.stat(_at(folder, name, fd), dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            return path
        except OSError as exc:
            raise OutputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        raise link_refused(path)
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path} is a file, not a folder; remove it or choose another folder")
    return path


def write_atomic(folder: Path, name: str, data: bytes | Callable[[BinaryIO], None]) -> Path:
    """Write ``folder/name`` whole or not at all: a new temporary file, then a rename over ``name``.

    ``data``: the bytes, or a function that writes into the open binary file.  A link at ``name`` is
    refused (one line); the temporary name is created exclusively, so a link there is never followed.
    """
    path = folder / name
    tmp = f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
    with folder_fd(folder) as fd:
        if _is_link(folder, name, fd):
            raise link_refused(path)
        try:
            out = os.open(_at(folder, tmp, fd), os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | _BINARY, 0o644,
                          dir_fd=fd)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        try:
            with os.fdopen(out, "wb") as fh:
                if callable(data):
                    data(fh)
                else:
                    fh.write(data)
            os.replace(_at(folder, tmp, fd), _at(folder, name, fd), src_dir_fd=fd, dst_dir_fd=fd)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.unlink(_at(folder, tmp, fd), dir_fd=fd)
            if isinstance(exc, OSError):
                raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
            raise
    return path


def open_append(folder: Path, name: str) -> int:
    """A descriptor appending to ``folder/name`` (created if missing; readable too); a link there: one line."""
    path = folder / name
    with folder_fd(folder) as fd:
        try:
            return os.open(_at(folder, name, fd), os.O_RDWR | os.O_APPEND | os.O_CREAT | NOFOLLOW | _BINARY, 0o644,
                           dir_fd=fd)
        except OSError as exc:
            if exc.errno == errno.ELOOP or _is_link(folder, name, fd):
                raise link_refused(path) from None
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None


def remove(folder: Path, name: str) -> None:
    """Remove ``folder/name`` if it is there: a file or a link (the link, not what it names) or a real folder."""
    with folder_fd(folder) as fd:
        try:
            st = os.stat(_at(folder, name, fd), dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            return
        try:
            if stat.S_ISDIR(st.st_mode):  # rmtree never follows a link inside (it avoids symlink attacks)
                shutil.rmtree(folder / name)
            else:
                os.unlink(_at(folder, name, fd), dir_fd=fd)
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise OutputError(f"cannot remove {folder / name}: {exc.strerror or exc}") from None


def read_bounded(folder: Path, name: str, max_bytes: int) -> bytes | None:
    """The bytes of ``folder/name`` (None if there is none), at most ``max_bytes``; one line for a link,
    a file that is not a regular one (a FIFO would block), or a larger one."""
    path = folder / name
    with folder_fd(folder) as fd:
        try:
            f = os.open(_at(folder, name, fd), os.O_RDONLY | NOFOLLOW | _NONBLOCK | _BINARY,
                        dir_fd=fd)
        except FileNotFoundError:
            return None
        except OSError as exc:
            if exc.errno == errno.ELOOP or _is_link(folder, name, fd):
                raise link_refused(path) from None
            raise OutputError(f"cannot read {path}: {exc.strerror or exc}") from None
    with os.fdopen(f, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise OutputError(f"{path} is not a regular file (a FIFO, device or socket is not read)")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = fh.read(min(2**24, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        data = b"".join(chunks)
    if len(data) > max_bytes:
        raise OutputError(f"{path} is larger than the {max_bytes / 2**20:g} MiB such a file may have")
    return data
