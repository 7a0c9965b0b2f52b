"""The compiled stepping loop's shared library: ``loop.c`` built with the system C compiler at first use.

The library is built once per user and source version into a cache folder (``$IQV_LOOP_CACHE_DIR``, else
``$XDG_CACHE_HOME/iqv-cosim/loop``, else ``~/.cache/iqv-cosim/loop``), one sub-folder per hash of the
source, the compiler flags and the machine, and loaded from there by every later process without running
the compiler again (a load costs well under a millisecond; the build about 0.1-0.3 s).  Several processes
building at once each write their own file and move it into place atomically.  Where the cache cannot be
written, the library is built into a temporary folder of this process.

No compiler (``$CC``, ``cc``, ``gcc``, ``clang``: :func:`orchestrator.build.native.find_compiler`), a
failing build or a library that does not load make :func:`loop_library` return None and
:func:`unavailable_reason` say why in one line; the master then steps in Python (the same results, slower).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

__all__ = ["CFLAGS", "SOURCE", "cache_dir", "loop_library", "unavailable_reason"]

#: the C source of the loop (package data)
SOURCE = Path(__file__).with_name("loop.c")
#: -ffp-contract=off: no fused multiply-add, so that the loop rounds as the Python loop does
CFLAGS = ("-O2", "-shared", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden", "-ffp-contract=off")
_LIB_NAME = "libiqvloop.so"
_STATE: dict[str, object] = {}
_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Where the built library is kept: ``$IQV_LOOP_CACHE_DIR``, ``$XDG_CACHE_HOME/iqv-cosim/loop`` or
    ``~/.cache/iqv-cosim/loop``.

    Returns
    -------
    Path
        The folder (created when the library is first built).
    """
    env = os.environ.get("IQV_LOOP_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "iqv-cosim" / "loop"


def _key(source: bytes) -> str:
    h = hashlib.sha256(source)
    h.update(repr((CFLAGS, sys.platform, platform.machine())).encode())
    return h.hexdigest()[:16]


def _build(source: Path, target: Path) -> None:
    """Compile ``source`` into ``target`` (atomically: a private file first, then renamed)."""
    from ..build.native import NativeBuildError, find_compiler  # (only on a build: the package is slow to import)

    compiler = find_compiler()
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=".build-", suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        cmd = [*compiler.command, *CFLAGS, str(source), "-o", partial, "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            first = next((ln for ln in res.stderr.splitlines() if "error" in ln), res.stderr.strip()[:300])
            raise NativeBuildError(f"compiling {source.name} failed ({' '.join(compiler.command)}, rc "
                                   f"{res.returncode}): {first}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def _load(path: Path) -> ctypes.PyDLL:
    lib = ctypes.PyDLL(str(path))  # PyDLL: the GIL stays held during the loop (PythonFMU FMUs run Python)
    lib.iqv_run.restype = ctypes.c_int
    lib.iqv_run.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64]
    lib.iqv_sizes.restype = ctypes.c_int64
    lib.iqv_sizes.argtypes = [ctypes.c_int64]
    return lib


def loop_library() -> ctypes.PyDLL | None:
    """The loaded library (built first if needed), or None when it cannot be had (:func:`unavailable_reason`).

    Returns
    -------
    ctypes.PyDLL or None
        The library, loaded once per process.
    """
    if "lib" in _STATE:
        return _STATE["lib"]  # type: ignore[return-value]
    with _LOCK:
        if "lib" not in _STATE:
            _STATE["lib"], _STATE["reason"] = _find()
    return _STATE["lib"]  # type: ignore[return-value]


def unavailable_reason() -> str | None:
    """Why :func:`loop_library` is None (one line), or None when the library is there."""
    loop_library()
    return _STATE.get("reason")  # type: ignore[return-value]


def _find() -> tuple[ctypes.PyDLL | None, str | None]:
    from ..errors import FmuError

    try:
        source = SOURCE.read_bytes()
    except OSError as exc:
        return None, f"the loop's source {SOURCE.name} cannot be read ({exc.strerror})"
    key = _key(source)
    target = cache_dir() / key / _LIB_NAME
    try:
        if not target.is_file():
            try:
                _build(SOURCE, target)
            except OSError:  # the cache cannot be written: this process's own temporary folder
                target = Path(tempfile.mkdtemp(prefix="iqv-loop-")) / _LIB_NAME
                _build(SOURCE, target)
        return _load(target), None
    except FmuError as exc:  # no compiler, or the build failed (NativeBuildError)
        return None, str(exc)
    except (OSError, AttributeError) as exc:  # the library does not load, or lacks a function
        return None, f"the compiled loop's library {target} does not load: {exc}"
