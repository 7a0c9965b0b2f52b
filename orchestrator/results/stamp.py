"""Which plotting code drew a figure: a hash of the drawing modules' sources, stored in the PNG's metadata.

Every figure we commit (``docs/overview.png``, ``docs/paper/figures/``, ``docs/robustness/*/plots/``) is written
through :func:`save_figure`, which stores two text chunks in the PNG: ``iqv-plot-modules`` (the modules that
drew it, comma-separated) and ``iqv-plot-code`` (:func:`code_hash` of their sources).  A test reads them back
and fails when a committed figure was drawn by other code than the current one: regenerate the figures
(``iqv-paper regenerate``) after changing a drawing module.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: the PNG text keys
MODULES_KEY = "iqv-plot-modules"
CODE_KEY = "iqv-plot-code"
#: the modules every figure of ours depends on (style, hull, heading series, the save itself)
BASE_MODULES = ("orchestrator.results.plots", "orchestrator.results.heading", "orchestrator.results.stamp")


def module_source(name: str) -> bytes:
    """The source bytes of module ``name`` (found without running it)."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(name)
    return Path(spec.origin).read_bytes()


def code_hash(modules: Sequence[str]) -> str:
    """SHA-256 (hex, 16 digits) over the sorted modules' names and sources."""
    h = hashlib.sha256()
    for name in sorted(set(modules)):
        h.update(name.encode() + b"\0" + module_source(name) + b"\0")
    return h.hexdigest()[:16]


def stamp(modules: Sequence[str]) -> dict[str, str]:
    """The PNG metadata of a figure drawn by ``modules`` (and :data:`BASE_MODULES`)."""
    names = sorted(set(modules) | set(BASE_MODULES))
    return {MODULES_KEY: ",".join(names), CODE_KEY: code_hash(names)}


def save_figure(fig: Any, path: str | Path, modules: Sequence[str] = (), **kwargs: Any) -> Path:
    """``fig.savefig(path, **kwargs)``; a PNG gets the :func:`stamp` of ``modules`` in its metadata."""
    path = Path(path)
    fmt = kwargs.get("format") or path.suffix.lstrip(".").lower()
    if fmt == "png":
        kwargs["metadata"] = {**kwargs.get("metadata", {}), **stamp(modules)}
    fig.savefig(path, **kwargs)
    return path


def read_stamp(path: str | Path) -> dict[str, str]:
    """The stamp of a PNG file ({} when it has none)."""
    from PIL import Image

    with Image.open(path) as im:
        info = dict(getattr(im, "text", {}) or {})
    return {k: info[k] for k in (MODULES_KEY, CODE_KEY) if k in info}


def is_current(path: str | Path) -> bool:
    """The PNG was drawn by the current sources of the modules it names."""
    s = read_stamp(path)
    return bool(s) and s[CODE_KEY] == code_hash(s[MODULES_KEY].split(","))
