"""A campaign's folder: finished cases as they arrive, the results table and the manifest.

``DIR/cases.jsonl``      one JSON row per finished case, appended (and flushed) as each arrives, so an
                         interrupted or killed campaign keeps every finished case; a re-run skips
                         the keys found here
``DIR/results.parquet``  the tidy table, one row per case of the campaign (pyarrow), and
``DIR/results.csv``      the same as CSV
``DIR/campaign.json``    manifest: versions, the campaign (file text, factors, design), FMU builds,
                         start and end, counts, the Dask cluster used
``DIR/campaign.toml``    the campaign file, when there is one
``DIR/cases/<label>/``   a run folder per case (timeseries.csv, metrics.json, manifest.json) on request
``DIR/plots/``           robustness maps (``iqv-sweep plot``)
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .factors import CampaignError

ROWS_FILE = "cases.jsonl"
TABLE_FILE = "results.parquet"
CSV_FILE = "results.csv"
MANIFEST_FILE = "campaign.json"
FIRST_COLUMNS = ("index", "key", "label", "status", "reason", "error", "plant", "controller", "trajectory",
                 "seed", "draw", "worker", "pid", "compiled", "attempts", "instance_runs", "wall_s", "step_s")


def prepare(out_dir: Path) -> None:
    """Create the folder (one line if it is a file or cannot be made)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise CampaignError(f"--out {out_dir} is a file; choose a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"cannot create {out_dir}: {exc.strerror or exc}") from None


def load_rows(out_dir: Path) -> dict[str, dict[str, Any]]:
    """The rows already in ``cases.jsonl``, by key (the last one of a key wins); a torn last line is skipped.

    Without ``cases.jsonl`` the rows of ``results.parquet`` (a study committed without its resume file).
    """
    path = out_dir / ROWS_FILE
    rows: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        if (out_dir / TABLE_FILE).is_file():  # a committed study keeps only its table: resume from it
            frame = read_table(out_dir)
            for row in frame.to_dict("records"):
                rows[row["key"]] = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a kill while it was written
        if isinstance(row, dict) and "key" in row:
            rows[row["key"]] = row
    return rows


class RowWriter:
    """Appends rows to ``cases.jsonl``, one line each, flushed at once."""

    def __init__(self, out_dir: Path) -> None:
        self.fh = open(out_dir / ROWS_FILE, "a", encoding="utf-8")

    def write(self, row: Mapping[str, Any]) -> None:
        self.fh.write(json.dumps(_plain(row)) + "\n")
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def _plain(row: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in row.items():
        if hasattr(v, "item") and not isinstance(v, (str, bytes)):
            v = v.item()  # numpy scalars
        out[str(k)] = v
    return out


def table(rows: Iterable[Mapping[str, Any]]) -> Any:
    """The tidy table (pandas DataFrame): one row per case, sorted by index, known columns first."""
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    if frame.empty:
        return frame
    frame = frame.sort_values("index", kind="stable").reset_index(drop=True)
    first = [c for c in FIRST_COLUMNS if c in frame.columns]
    return frame[first + [c for c in frame.columns if c not in first]]


def write_table(frame: Any, out_dir: Path) -> tuple[Path, Path]:
    """``results.parquet`` and ``results.csv``; object columns of mixed values are written as text."""
    frame = frame.copy()
    for col in frame.columns:
        if frame[col].dtype == object:
            values = [v for v in frame[col] if v is not None and not (isinstance(v, float) and math.isnan(v))]
            if values and not all(isinstance(v, str) for v in values):
                frame[col] = [None if v is None else str(v) for v in frame[col]]
    pq, csv = out_dir / TABLE_FILE, out_dir / CSV_FILE
    frame.to_parquet(pq, index=False)
    frame.to_csv(csv, index=False)
    return pq, csv


def read_table(out_dir: str | Path) -> Any:
    """A campaign's results table (pandas DataFrame), from ``results.parquet``.

    Parameters
    ----------
    out_dir : str or Path
        The campaign's folder.

    Returns
    -------
    pandas.DataFrame
        One row per case: its factors, status and indices (:class:`~orchestrator.results.metrics.TrackingMetrics`).
    """
    import pandas as pd

    path = Path(out_dir) / TABLE_FILE
    if not path.is_file():
        raise CampaignError(f"{out_dir}: no {TABLE_FILE} (run the campaign into this folder first)")
    return pd.read_parquet(path)


def write_manifest(out_dir: Path, manifest: Mapping[str, Any]) -> Path:
    path = out_dir / MANIFEST_FILE
    path.write_text(json.dumps(_plain(manifest), indent=1, default=str) + "\n")
    return path


def read_manifest(out_dir: str | Path) -> dict[str, Any]:
    path = Path(out_dir) / MANIFEST_FILE
    if not path.is_file():
        return {}
    return json.loads(path.read_text())
