"""Building our FMUs: the targets (:mod:`.targets`), PythonFMU (FMI 2.0 CS), pythonfmu3 (:mod:`.fmi3`), native C.

:func:`ensure_fmu` returns an FMU of ``fmus/``, built first if it is missing or stale; :func:`build_fmus`
builds several; :func:`fmu_dir` says where they go.
"""

from .paths import REPO_ROOT, fmu_dir
from .targets import TARGETS, Target, build_fmus, ensure_fmu

__all__ = ["REPO_ROOT", "TARGETS", "Target", "build_fmus", "ensure_fmu", "fmu_dir"]
