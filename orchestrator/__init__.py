"""iqv-cosim's host side: build the FMUs, plan and run co-simulations, measure and report.

``__version__`` is the installed package's version (``pyproject.toml`` is its one source); from a
source tree that is not installed it is read from ``pyproject.toml`` directly.
"""

from __future__ import annotations


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("iqv-cosim")
    except PackageNotFoundError:
        import re
        from pathlib import Path

        text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
        match = re.search(r'^version\s*=\s*"([^"]+)"', text, re.MULTILINE)
        return match.group(1) if match else "0+unknown"


__version__ = _version()
