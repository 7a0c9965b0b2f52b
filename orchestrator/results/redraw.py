"""Redraw a run folder's figures from its files (``timeseries.csv``, ``metrics.json``, ``manifest.json``).

The figures then come from the current plotting code without running anything again (``iqv-paper regenerate
--report-only`` redraws the paper suite's main runs this way).
"""

from __future__ import annotations

from pathlib import Path

from .compare import read_run
from .plots import Annotation, FigureOptions, annotation_of, write_figures


def folder_annotation(folder: str | Path) -> Annotation:
    """The :class:`Annotation` of a run folder, as :func:`orchestrator.results.plots.figure_annotation` makes it."""
    import json

    folder = Path(folder)
    metrics = json.loads((folder / "metrics.json").read_text())
    manifest = json.loads((folder / "manifest.json").read_text())
    derived = manifest.get("derived", {})
    return annotation_of(derived.get("title", ""), manifest.get("settings"), bool(manifest.get("complete", True)),
                         metrics, derived.get("limits", {}))


def redraw_folder(folder: str | Path, options: FigureOptions | None = None) -> list[Path]:
    """Write the folder's ``overview.png`` (and, with ``options.panels``, the panels) again; the files written."""
    data, _ = read_run(folder)
    return write_figures(data, folder, folder_annotation(folder), options)
