"""The campaign journal's cost per row, against the other ways a store could be made tear-proof.

Run: .venv/bin/python benchmarks/bench_journal.py [--rows 5000] [--dir DIR]

Each store writes the same rows (shaped like campaign rows: about 1 kB of JSON each) into a fresh folder
and the time per row is printed (the median of 3 rounds; every store encodes the rows as JSON, which is
most of the journal's time):

journal      ours (:class:`orchestrator.campaign.store.RowWriter`): one ``write`` of a whole line to an
             ``O_APPEND | O_NOFOLLOW`` descriptor, synced at most once a second and at close
fsync        the same with ``os.fsync`` after every row (what surviving a power cut at every row costs)
sqlite-wal   SQLite in WAL mode, one committed transaction per row (``synchronous=NORMAL``)
file-per-row one file per row, written under a temporary name and renamed (then merged at the end)

``--dir`` puts the folders there (default: a temporary folder; tmpfs and a disk give different figures).
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def sample_row(i: int) -> dict[str, Any]:
    """A row shaped like a campaign's (keys, factors, metrics, statistics)."""
    row: dict[str, Any] = {"key": f"{i:016x}", "index": i, "label": f"{i:016x}", "status": "ok", "reason": None,
                           "error": None, "plant": "cranger", "controller": "bsiqv", "trajectory": "linear",
                           "seed": None, "draw": None, "worker": "tcp://127.0.0.1:40000", "pid": 1234,
                           "compiled": True, "attempts": 1, "instance_runs": i, "x0.psi": 0.1 * i}
    row.update({f"metric_{k}": 0.123456789 * (k + 1) * i for k in range(40)})
    return row


def bench_journal(folder: Path, rows: list[dict[str, Any]]) -> float:
    from orchestrator.campaign.store import RowWriter

    w = RowWriter(folder)
    t0 = time.perf_counter()
    for r in rows:
        w.write(r)
    w.close()
    return time.perf_counter() - t0


def bench_fsync(folder: Path, rows: list[dict[str, Any]]) -> float:
    fd = os.open(folder / "cases.jsonl", os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    t0 = time.perf_counter()
    for r in rows:
        os.write(fd, (json.dumps(r) + "\n").encode())
        os.fsync(fd)
    os.close(fd)
    return time.perf_counter() - t0


def bench_sqlite(folder: Path, rows: list[dict[str, Any]]) -> float:
    db = sqlite3.connect(folder / "cases.sqlite", isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    db.execute("CREATE TABLE rows (key TEXT PRIMARY KEY, row TEXT)")
    t0 = time.perf_counter()
    for r in rows:
        db.execute("BEGIN")
        db.execute("INSERT OR REPLACE INTO rows VALUES (?, ?)", (r["key"], json.dumps(r)))
        db.execute("COMMIT")
    db.close()
    return time.perf_counter() - t0


def bench_files(folder: Path, rows: list[dict[str, Any]]) -> float:
    d = folder / "rows"
    d.mkdir()
    t0 = time.perf_counter()
    for r in rows:
        tmp = d / f".{r['key']}.part"
        with open(tmp, "x") as fh:
            fh.write(json.dumps(r))
        os.replace(tmp, d / f"{r['key']}.json")
    return time.perf_counter() - t0


STORES = {"journal": bench_journal, "fsync": bench_fsync, "sqlite-wal": bench_sqlite, "file-per-row": bench_files}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=5000)
    ap.add_argument("--dir", type=Path, default=None)
    args = ap.parse_args()
    import orchestrator.campaign.store  # noqa: F401  (imported before the clock runs)

    rows = [sample_row(i) for i in range(args.rows)]
    print(f"{args.rows} rows of {len(json.dumps(rows[0]))} bytes, in {args.dir or tempfile.gettempdir()}")
    for name, fn in STORES.items():
        n = args.rows if name != "fsync" else min(args.rows, 500)   # fsync is slow: fewer rows suffice
        times = []
        for _ in range(3):
            with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
                times.append(fn(Path(tmp), rows[:n]) / n)
        print(f"{name:13s} {1e6 * statistics.median(times):9.1f} us/row  (rounds: "
              f"{', '.join(f'{1e6 * t:.1f}' for t in times)})")


if __name__ == "__main__":
    main()
