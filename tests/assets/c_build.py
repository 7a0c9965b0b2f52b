"""Compile the C test assets of tests/assets with the system's C compiler (gcc), for the test fixtures."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

ASSETS = Path(__file__).resolve().parent


def compiler() -> str:
    """The C compiler (``$CC`` is not consulted: the tests need gcc or cc on PATH)."""
    for name in ("gcc", "cc"):
        found = shutil.which(name)
        if found:
            return found
    raise RuntimeError("no C compiler (gcc or cc) on PATH; the tests build native FMUs with it")


def compile_shared(sources: Sequence[str | Path], out: Path, include: Sequence[Path] = (),
                   defines: Sequence[str] = ()) -> Path:
    """Compile ``sources`` (relative names are in tests/assets) into the shared library ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
           "-fvisibility=default", "-o", str(out)]
    cmd += [f"-I{p}" for p in include] + [f"-D{d}" for d in defines]
    cmd += [str(ASSETS / s) for s in sources] + ["-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr}")
    return out
