"""The version of iqv-cosim, read once from the installed package's metadata.

``__version__`` is the installed package's version, read from its metadata (``pyproject.toml`` is
the one source): the ``METADATA`` file of the ``iqv_cosim-*.dist-info`` folder on ``sys.path``, read
directly because importing :mod:`importlib.metadata` costs a tenth of a short run; then
:func:`importlib.metadata.version`; from a source tree that is not installed, ``pyproject.toml``.
"""

from __future__ import annotations

import functools


@functools.cache
def package_version() -> str:
    """The version of the installed iqv-cosim distribution (see the module docstring).

    Returns
    -------
    str
        The version string (``0.1.0``); ``0+unknown`` if no metadata and no ``pyproject.toml`` say it.
    """
    import sys
    from pathlib import Path

    for entry in sys.path:
        try:
            infos = sorted(Path(entry or ".").glob("iqv_cosim-*.dist-info"))
        except OSError:
            continue
        for info in infos:
            try:
                for line in (info / "METADATA").read_text(encoding="utf-8").splitlines():
                    if line.startswith("Version:"):
                        return line.split(":", 1)[1].strip()
            except OSError:
                pass
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("iqv-cosim")
    except PackageNotFoundError:
        import re

        text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
        match = re.search(r'^version\s*=\s*"([^"]+)"', text, re.MULTILINE)
        return match.group(1) if match else "0+unknown"


def __getattr__(name: str) -> str:
    if name == "__version__":
        return package_version()
    raise AttributeError(f"module 'orchestrator.version' has no attribute {name!r}")
