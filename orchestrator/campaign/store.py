"""A campaign's folder: finished cases as they arrive, the results table and the manifest.

``DIR/cases.jsonl``      the journal: one JSON row per finished case, appended as each arrives, so an
                         interrupted or killed campaign keeps every finished case; a re-run skips
                         the keys found here (:class:`RowWriter`, :func:`load_rows`)
``DIR/results.parquet``  the tidy table, one row per case of the campaign (pyarrow), and
``DIR/results.csv``      the same as CSV
``DIR/campaign.json``    manifest: versions, the campaign (file text, factors, design), FMU builds,
                         start and end, counts, the Dask cluster used
``DIR/campaign.toml``    the campaign file, when there is one
``DIR/cases/<label>/``   a run folder per case (timeseries.csv, metrics.json, manifest.json) on request
``DIR/plots/``           robustness maps (``iqv-sweep plot``)

The journal cannot tear: each row is one ``write`` of one whole line to a descriptor opened with
``O_APPEND | O_NOFOLLOW``; a write that fails part-way (a full disk) is cut back to the last whole row
before the error is raised, and a writer that opens a journal whose last line has no newline (a process
killed in the middle of a line, a disk that filled up under another program) first truncates that
fragment, so the next row never lands glued to it.  A row counts as finished only if it is complete
(:func:`valid_row`: a key, an index, a status ``ok`` or ``failed`` and, when failed, a reason).  The
journal is synced to the disk at most every :data:`SYNC_EVERY_S` seconds and when it closes (each row is
in the kernel at once, so a killed process loses nothing; ``benchmarks/bench_journal.py`` measures it).
Every other file is written whole under a temporary name and renamed (:mod:`orchestrator.safe_write`);
none of them is written through a symbolic link.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..errors import IqvError, OutputError
from ..safe_write import check_no_link, open_append, read_bounded, write_atomic
from .factors import CampaignError

ROWS_FILE = "cases.jsonl"
TABLE_FILE = "results.parquet"
CSV_FILE = "results.csv"
MANIFEST_FILE = "campaign.json"
FIRST_COLUMNS = ("index", "key", "label", "status", "reason", "error", "plant", "controller", "trajectory",
                 "seed", "draw", "worker", "pid", "compiled", "loop", "attempts", "instance_runs", "wall_s", "step_s")


#: how often the journal is synced to the disk at most [s] (and when it closes)
SYNC_EVERY_S = 1.0
#: the largest campaign.json read back [bytes] (ours are a few kB plus the campaign file, itself at most 4 MiB)
MAX_MANIFEST_BYTES = 16 * 2**20
#: the largest journal read back [bytes] (a row is about 1 kB)
MAX_JOURNAL_BYTES = 2**40
#: the reason of a row whose case ran but whose run folder could not be written (a full disk): never
#: journaled; the campaign stops and the case runs again when it is resumed
OUTPUT_ERROR = "output-error"
#: the statuses of a finished row
FINISHED = ("ok", "failed")


def prepare(out_dir: Path) -> None:
    """Create the folder (one line if it is a file or cannot be made)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise CampaignError(f"--out {out_dir} is a file; choose a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"cannot create {out_dir}: {exc.strerror or exc}") from None


def valid_row(row: Any) -> bool:
    """A complete row: a dict with a key, an index, a status ``ok`` or ``failed`` and, when failed, a reason."""
    return (isinstance(row, dict) and isinstance(row.get("key"), str) and isinstance(row.get("index"), int)
            and not isinstance(row.get("index"), bool) and row.get("status") in FINISHED
            and (row["status"] == "ok" or isinstance(row.get("reason"), str)))


def load_rows(out_dir: Path) -> dict[str, dict[str, Any]]:
    """The finished rows of ``cases.jsonl``, by key (the last one of a key wins).

    A last line without its newline (torn) and a line that is not a complete row (:func:`valid_row`) do
    not count: their cases run again.  Without ``cases.jsonl`` the rows of ``results.parquet`` (a study
    committed without its journal).
    """
    out_dir = Path(out_dir)
    rows: dict[str, dict[str, Any]] = {}
    check_no_link(out_dir, ROWS_FILE, TABLE_FILE)
    data = read_bounded(out_dir, ROWS_FILE, MAX_JOURNAL_BYTES) if out_dir.is_dir() else None
    if data is None:
        if (out_dir / TABLE_FILE).is_file():  # a committed study keeps only its table: resume from it
            frame = read_table(out_dir)
            for row in frame.to_dict("records"):
                row = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
                if valid_row(row):
                    rows[row["key"]] = row
        return rows
    for line in data[:data.rfind(b"\n") + 1].splitlines():   # a torn last line (no newline) is not a row
        try:
            row = json.loads(line)
        except (ValueError, RecursionError):
            continue  # not a row (written by something else)
        if valid_row(row):
            rows[row["key"]] = row
    return rows


def _whole_length(fd: int) -> int:
    """The length of the file up to and including its last newline (0 if it has none)."""
    size = os.fstat(fd).st_size
    pos = size
    while pos > 0:
        n = min(65536, pos)
        pos -= n
        chunk = os.pread(fd, n, pos)
        i = chunk.rfind(b"\n")
        if i >= 0:
            return pos + i + 1
    return 0


class RowWriter:
    """Appends rows to ``cases.jsonl``, each whole or not at all (see the module docstring).

    A write that fails raises :class:`~orchestrator.errors.OutputError` naming the file, after the file
    was cut back to its last whole row.
    """

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / ROWS_FILE
        self.fd: int | None = open_append(Path(out_dir), ROWS_FILE)
        self.synced = time.monotonic()
        try:
            self.size = _whole_length(self.fd)
            if self.size != os.fstat(self.fd).st_size:  # a torn last line: the next row must not be glued to it
                os.ftruncate(self.fd, self.size)
        except OSError as exc:
            self.close()
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row (one line), whole or not at all."""
        if self.fd is None:
            raise OutputError(f"cannot write {self.path}: the journal is closed")
        data = (json.dumps(_plain(row)) + "\n").encode("utf-8")
        done = 0
        try:
            while done < len(data):
                done += os.write(self.fd, data[done:])
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, self.size)  # no fragment of this row stays in the journal
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.size += len(data)
        now = time.monotonic()
        if now - self.synced >= SYNC_EVERY_S:
            self.synced = now
            with contextlib.suppress(OSError):
                os.fsync(self.fd)

    def close(self) -> None:
        """Sync and close (never raises: every row written is already in the kernel)."""
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        with contextlib.suppress(OSError):
            os.fsync(fd)
        with contextlib.suppress(OSError):
            os.close(fd)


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
    """``results.parquet`` and ``results.csv``, each written whole (temporary name, then rename); object
    columns of mixed values are written as text."""
    frame = frame.copy()
    for col in frame.columns:
        if frame[col].dtype == object:
            values = [v for v in frame[col] if v is not None and not (isinstance(v, float) and math.isnan(v))]
            if values and not all(isinstance(v, str) for v in values):
                frame[col] = [None if v is None else str(v) for v in frame[col]]
    pq = write_atomic(out_dir, TABLE_FILE, lambda fh: frame.to_parquet(fh, index=False))
    csv = write_atomic(out_dir, CSV_FILE, frame.to_csv(index=False).encode("utf-8"))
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
    check_no_link(Path(out_dir), TABLE_FILE)
    if not path.is_file():
        raise CampaignError(f"{out_dir}: no {TABLE_FILE} (run the campaign into this folder first)")
    return pd.read_parquet(path)


def write_manifest(out_dir: Path, manifest: Mapping[str, Any]) -> Path:
    """``campaign.json``, written whole (temporary name, then rename)."""
    return write_atomic(Path(out_dir), MANIFEST_FILE,
                        (json.dumps(_plain(manifest), indent=1, default=str) + "\n").encode("utf-8"))


def read_manifest(out_dir: str | Path) -> dict[str, Any]:
    """``campaign.json`` ({} if there is none), read bounded; one line if it is not a JSON object."""
    from ..user_files import parse_user_json

    out_dir = Path(out_dir)
    path = out_dir / MANIFEST_FILE
    data = read_bounded(out_dir, MANIFEST_FILE, MAX_MANIFEST_BYTES) if out_dir.is_dir() else None
    if data is None:
        return {}
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise CampaignError(f"{path}: not UTF-8 text") from None
    try:
        manifest = parse_user_json(text, str(path))
    except IqvError as exc:
        raise CampaignError(str(exc)) from None
    if not isinstance(manifest, dict):
        raise CampaignError(f"{path}: not a campaign manifest (a JSON {type(manifest).__name__}, not an object)")
    return manifest
