"""The time series is written in chunks: the same bytes as one row at a time, in a bounded amount of memory.

Before, the writer turned the whole table into Python lists first: writing a run of 36 columns held about
2.1-2.3 KB per row, seven times the recorder's 0.3 KB; now only one chunk of rows is ever Python floats.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from orchestrator.cosim.outputs import CSV_CHUNK_ROWS, RunFolder, format_column

REPO = Path(__file__).resolve().parents[2]


def _expected(header: list[str], time: np.ndarray, values: np.ndarray) -> str:
    """The file as the writer must give it: every value its shortest exact decimal, row by row."""
    lines = [",".join(header)] + [",".join(map(repr, [float(t), *map(float, row)])) for t, row in zip(time, values)]
    return "\n".join(lines) + "\n"


def test_the_csv_is_written_in_chunks_with_the_same_bytes(tmp_path):
    rng = np.random.default_rng(1)
    n = 2 * CSV_CHUNK_ROWS + 17                      # two whole chunks and a part
    time = 0.05 * np.arange(n)
    values = rng.normal(size=(n, 5)) * 10.0 ** rng.integers(-300, 300, size=(n, 5))
    values[3, 2], values[4, 1] = -0.0, 5e-324
    folder = RunFolder(tmp_path / "run").claim()
    header = ["time", *(f"c.v{i}" for i in range(5))]
    path = folder.write_rows("timeseries.csv", header, values, first=time)
    assert path.read_text() == _expected(header, time, values)
    empty = folder.write_rows("empty.csv", header, values[:0], first=time[:0])
    assert empty.read_text() == ",".join(header) + "\n"
    typed = [("c.i", np.arange(n, dtype=np.int64) - 7), ("c.b", np.arange(n) % 3 == 0),
             ("c.s", np.array([f'a,"{i}"' for i in range(n)], dtype=object))]
    table = folder.write_table("typed.csv", time, typed).read_text().splitlines()
    cells = [format_column(time), *(format_column(v) for _, v in typed)]
    assert table == ["time,c.i,c.b,c.s", *(",".join(r) for r in zip(*cells))]
    folder.finish(True, None)


_PEAK = """
import sys, tracemalloc
from pathlib import Path
import numpy as np
from orchestrator.cosim.outputs import RunFolder
n, cols, out = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
folder = RunFolder(out).claim()
time = 0.05 * np.arange(n)
values = np.random.default_rng(2).normal(size=(n, cols))
tracemalloc.start()
folder.write_rows("timeseries.csv", ["time", *(f"c.v{i}" for i in range(cols))], values, first=time)
print(tracemalloc.get_traced_memory()[1])
"""


def _peak(tmp_path: Path, n: int, cols: int) -> int:
    """The writer's peak of traced memory for ``n`` rows, in a fresh interpreter: no other thread of this
    process (a Dask client of another test, under ``pytest -n``) allocates while it is measured."""
    res = subprocess.run([sys.executable, "-c", _PEAK, str(n), str(cols), str(tmp_path / f"run{n}")],
                         capture_output=True, text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert res.returncode == 0, res.stderr
    return int(res.stdout.split()[-1])


def test_writing_a_longer_run_needs_no_more_memory(tmp_path):
    n1, n2, cols = 4 * CSV_CHUNK_ROWS, 12 * CSV_CHUNK_ROWS, 8
    growth = (_peak(tmp_path, n2, cols) - _peak(tmp_path, n1, cols)) / (n2 - n1)
    # the whole table as Python lists first (the old writer) grew by 650 B per row here, 2.3 KB with 36 columns
    assert growth < 20, growth
