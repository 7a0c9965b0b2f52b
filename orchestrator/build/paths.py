"""Where the build reads its sources and writes its FMUs."""

from __future__ import annotations

import os
from pathlib import Path

#: the source tree (the folder that holds ``pyproject.toml`` in a checkout)
REPO_ROOT = Path(__file__).resolve().parents[2]
#: this package's folder (the build scripts hash their own sources from here)
BUILD_DIR = Path(__file__).resolve().parent


def fmu_dir() -> Path:
    """Where built FMUs go: ``$IQV_FMU_DIR``, else ``fmus/`` of the source tree, else ``./fmus``.

    Returns
    -------
    Path
        The folder (not created here).
    """
    env = os.environ.get("IQV_FMU_DIR")
    if env:
        return Path(env)
    if (REPO_ROOT / "pyproject.toml").is_file():
        return REPO_ROOT / "fmus"
    return Path.cwd() / "fmus"
