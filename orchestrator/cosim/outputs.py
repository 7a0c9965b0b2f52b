"""The run folder: what a run leaves on disk, written so that it can be trusted.

Output folder contents:

``timeseries.csv``  every recorded variable (``component.variable``) at every t_k: numbers as their shortest
                    exact decimal, Booleans ``true``/``false``, Strings quoted (RFC 4180), Binary as ``0x`` hex,
                    an array one column per element (``y[1]``, ``A[1,2]``)
``timeseries.parquet``  only when non-Real columns were recorded: the same table with every column in its
                    own type (int64, uint64, float32, bool, string, binary)
``metrics.json``    the indices of :mod:`orchestrator.results.metrics`, ``complete`` and ``error``, and
                    :mod:`orchestrator.results.summary`'s warnings, heading figures and paper comparison
``manifest.json``   package versions, the exact command, FMUs (with build hashes),
                    parameters, step size, ordering, start and end time of the run, and
                    ``loop``: the stepping loop that ran (``compiled``, or ``python: <why>``)
``overview.png``    every figure panel on one page (:mod:`orchestrator.results.plots`; ``--format`` svg/pdf,
                    ``fig_*`` single panels with ``--panels``, ``animation.gif`` with ``--animate``); a run
                    without a vessel gets its signals over time instead (:mod:`orchestrator.results.signal_plots`)
``INCOMPLETE``      only when the run stopped early: the reason (the files above then
                    hold the rows up to the failure)

An existing, non-empty output folder is never overwritten unless asked.
"""

from __future__ import annotations

import contextlib
import enum
import json
import math
import os
import platform
import sys
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import interrupt
from ..errors import OutputError, ScenarioError
from ..safe_write import NOFOLLOW, link_refused, real_folder

if TYPE_CHECKING:
    from ..results.plots import FigureOptions
    from .outcome import RunOutcome


def compiled_path() -> dict[str, Any]:
    """Whether this process ran the model math compiled (numba, ``IQV_NUMBA=1``) and why not if not."""
    from plant_fmu import compiled

    return {"enabled": compiled.ENABLED, "reason": compiled.REASON or None}


def versions() -> dict[str, str]:
    """Versions of Python, iqv-cosim and of the packages this process has imported (``not used`` otherwise).

    Read from the modules themselves: importing :mod:`importlib.metadata` and asking it for seven
    packages cost a tenth of a short run.  The PythonFMU that built each FMU is in its model
    description (``generationTool``, recorded per FMU in the manifest).
    """
    from ..version import package_version

    out = {"python": platform.python_version(), "iqv-cosim": package_version()}
    for pkg in ("fmpy", "numpy", "scipy", "matplotlib", "libcosimpy", "numba", "dask", "distributed"):
        module = sys.modules.get(pkg)
        out[pkg] = str(getattr(module, "__version__", "?")) if module is not None else "not used"
    return out


def _lock_exclusive(fd: int) -> None:
    """An exclusive, non-blocking lock on an open file that the OS drops when the process dies (OSError if held)."""
    if sys.platform == "win32":  # no fcntl there
        import msvcrt

        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return
    import fcntl

    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


#: the time series are written this many rows at a time (the memory of the text is that of these rows only)
CSV_CHUNK_ROWS = 1024

#: the files a run writes (an --overwrite run removes these first, so that nothing stale stays beside new results)
OUTPUT_PATTERNS = ("timeseries.csv", "timeseries.parquet", "metrics.json", "manifest.json", "INCOMPLETE", "fig_*.*",
                   "overview.*", "animation.*")
LOCK_NAME = ".iqv-run.lock"


def lock_folder(folder: Path) -> int:
    """Lock ``folder`` for one run or campaign (``folder/.iqv-run.lock``, created if missing); the descriptor.

    Non-blocking: a folder another process holds is one :class:`ScenarioError` line.  The lock is retried
    when the holder before us removed the file between our open and our lock.
    """
    lock = Path(folder) / LOCK_NAME
    while True:
        try:  # never through a link planted under the lock's name (it would create a file elsewhere)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | NOFOLLOW, 0o644)
        except OSError as exc:
            if os.path.islink(lock):
                raise link_refused(lock) from None
            raise ScenarioError(f"cannot create output folder {lock.parent}: {exc.strerror or exc}") from None
        try:
            _lock_exclusive(fd)
        except OSError:
            os.close(fd)
            raise ScenarioError(f"output folder {lock.parent} is being written by another run; "
                                "choose another --out") from None
        try:
            if os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino:
                return fd          # the file we locked is still the folder's lock file
        except FileNotFoundError:
            pass
        os.close(fd)               # we locked a file its holder had just removed: take the new one


def unlock_folder(folder: Path, fd: int) -> None:
    """Remove the lock file and drop the lock of :func:`lock_folder` (nothing of ours stays in the folder)."""
    with contextlib.suppress(OSError):  # Windows cannot remove an open file: it stays, empty
        (Path(folder) / LOCK_NAME).unlink()
    os.close(fd)


class RunFolder:
    """An output folder claimed by one run.

    * claiming is atomic: the folder is locked (``flock`` on a lock file, released by the kernel if
      the process dies), then checked to be empty; a second run on the same folder fails with one
      line before it starts;
    * ``INCOMPLETE`` is written first and removed only when the run completed and every file was
      written, so a killed run or a full disk leaves a marked folder, never a folder that looks done;
    * each file is written to a temporary name and renamed when complete; a write that fails raises
      :class:`~orchestrator.errors.OutputError` naming the file and the reason.
    """

    def __init__(self, path: Path, overwrite: bool = False, inside: Path | None = None) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.inside = Path(inside) if inside is not None else None
        self.created = False
        self._lock: int | None = None

    def claim(self) -> RunFolder:
        """Create (if needed), lock and check the folder; mark it INCOMPLETE (run in progress).

        With ``inside`` (a campaign's folder holding this one, e.g. ``cases/<key>``), every folder from
        there down to this one must be a real folder, made here if missing: a link planted on the way is
        refused in one line and nothing is written through it.
        """
        out = self.path
        if self.inside is not None:
            self.created = not os.path.lexists(out)
            cur = self.inside
            for part in out.relative_to(self.inside).parts:
                cur = real_folder(cur, part)
        elif out.exists() and not out.is_dir():
            raise ScenarioError(f"output folder {out} is a file; choose another --out")
        else:
            self.created = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ScenarioError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
        self._lock = lock_folder(out)
        others = [p for p in out.iterdir() if p.name != LOCK_NAME]
        if others and not self.overwrite:
            self.release()
            raise ScenarioError(f"output folder {out} exists and is not empty; "
                                "choose another --out or pass --overwrite")
        for pattern in OUTPUT_PATTERNS:
            for old in out.glob(pattern):
                old.unlink(missing_ok=True)
        self.write_text("INCOMPLETE", "run in progress (or killed before it could say why)\n")
        return self

    def _write(self, name: str, write: Any) -> Path:
        final = self.path / name
        tmp = self.path / f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
        try:  # "x": a new file (O_EXCL), never one a link planted under that name points to
            with open(tmp, "x", encoding="utf-8", newline="") as fh:
                write(fh)
            os.replace(tmp, final)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
        except BaseException:  # Ctrl-C while writing: no half file under a temporary name either
            tmp.unlink(missing_ok=True)
            raise
        return final

    def write_text(self, name: str, text: str) -> Path:
        """Write ``name`` atomically (temporary name, then rename)."""
        return self._write(name, lambda fh: fh.write(text))

    def write_rows(self, name: str, header: list[str], rows: np.ndarray, first: np.ndarray | None = None) -> Path:
        """A CSV of float rows, every value as its shortest exact decimal (``repr``), :data:`CSV_CHUNK_ROWS` rows
        at a time (only that many rows are ever Python floats); ``first`` is an extra first column (the time)."""
        def write(fh: Any) -> None:
            fh.write(",".join(header) + "\n")
            for a in range(0, len(rows), CSV_CHUNK_ROWS):
                block = rows[a:a + CSV_CHUNK_ROWS]
                if first is not None:
                    block = np.column_stack([first[a:a + CSV_CHUNK_ROWS], block])
                fh.write("".join(",".join(map(repr, row)) + "\n" for row in block.tolist()))
        return self._write(name, write)

    def write_table(self, name: str, time: np.ndarray, columns: list[tuple[str, np.ndarray]]) -> Path:
        """A CSV of typed columns (:func:`format_column`): ``time`` first, then ``columns`` (name, values),
        formatted :data:`CSV_CHUNK_ROWS` rows at a time."""
        def write(fh: Any) -> None:
            fh.write(",".join(["time", *(_csv_field(n) for n, _ in columns)]) + "\n")
            for a in range(0, len(time), CSV_CHUNK_ROWS):
                b = a + CSV_CHUNK_ROWS
                cells = [format_column(time[a:b]), *(format_column(v[a:b]) for _, v in columns)]
                fh.write("".join(",".join(row) + "\n" for row in zip(*cells)))
        return self._write(name, write)

    def write_parquet(self, name: str, time: np.ndarray, columns: list[tuple[str, np.ndarray]]) -> Path:
        """The same table as Parquet, every column in its own type (strings as string, bytes as binary)."""
        import pyarrow as pa  # type: ignore[import-untyped]
        import pyarrow.parquet as pq  # type: ignore[import-untyped]

        table = pa.table({"time": pa.array(time), **{n: _arrow(v) for n, v in columns}})
        final = self.path / name
        tmp = self.path / f".{name}.{os.getpid()}.part"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, final)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        return final

    def finish(self, complete: bool, reason: str | None) -> None:
        """Mark the folder: remove INCOMPLETE when everything is there, else write the reason."""
        if complete:
            (self.path / "INCOMPLETE").unlink(missing_ok=True)
        else:
            self.write_text("INCOMPLETE", f"{reason}\n")
        self.release()

    def abandon(self) -> None:
        """The run failed before it started: leave the folder as it was (remove it if this run created it)."""
        (self.path / "INCOMPLETE").unlink(missing_ok=True)
        self.release()
        if self.created:
            with contextlib.suppress(OSError):
                self.path.rmdir()

    def release(self) -> None:
        """Remove the lock file and drop the lock (nothing of ours is left in the folder)."""
        if self._lock is not None:
            unlock_folder(self.path, self._lock)
            self._lock = None


def write_outputs(o: RunOutcome, folder: RunFolder, plots: bool | FigureOptions, command: list[str] | None) -> None:
    """Write a run's files into its claimed folder; INCOMPLETE stays unless the run and every write completed."""
    try:
        _write_outputs(o, folder, plots, command)
    except interrupt.Interrupted as exc:
        folder.finish(False, f"{exc} while the results were written: some files may be missing")
        raise


def _write_outputs(o: RunOutcome, folder: RunFolder, plots: bool | FigureOptions, command: list[str] | None) -> None:
    r = o.result
    if r.typed:  # other types than Real: one formatter per column, and a typed Parquet copy
        table = [(c, r[c]) for c in r.all_columns]
        folder.write_table("timeseries.csv", r.time, table)
        folder.write_parquet("timeseries.parquet", r.time, table)
    else:
        folder.write_rows("timeseries.csv", ["time", *r.columns], r.values, first=r.time)
    folder.write_text("metrics.json", json.dumps(jsonable(o.metrics), indent=1) + "\n")
    manifest = {
        "command": command if command is not None else sys.argv,
        "scenario": jsonable(o.info.get("scenario")),
        "fmus": {k: {"path": v, **o.info.get("builds", {}).get(k, {}), **o.info.get("participants", {}).get(k, {})}
                 for k, v in o.info["paths"].items()},
        "connections": [str(c) for c in r.connections],
        "unconnected_inputs": r.unconnected,
        "settings": jsonable(r.settings),
        "derived": jsonable({k: v for k, v in o.info.items() if k not in ("paths", "scenario", "participants")}),
        "versions": versions(),
        "compiled_path": compiled_path(),
        "loop": r.loop,
        "complete": r.complete,
        "error": r.error,
        "stop": {"reason": r.stop_reason.value, **(r.ended or {})},
    }
    folder.write_text("manifest.json", json.dumps(manifest, indent=1) + "\n")
    vessel = all(k in o.data for k in ("x", "x_d", "tau_u_applied", "u"))
    if plots and len(r.time) >= 2 and not vessel:
        from ..results.plots import FigureOptions
        from ..results.signal_plots import write_signal_figure

        options = plots if isinstance(plots, FigureOptions) else FigureOptions()
        try:
            write_signal_figure(r.time, {c: r[c] for c in r.all_columns}, folder.path / f"overview.{options.fmt}",
                                _signal_title(o), options.dpi)
        except OSError as exc:
            raise OutputError(f"cannot write the figures into {folder.path}: {exc.strerror or exc}") from None
    if plots and len(r.time) >= 2 and vessel:
        from ..results.plots import FigureOptions, figure_annotation, write_figures

        try:
            options = plots if isinstance(plots, FigureOptions) else FigureOptions()
            note = figure_annotation(o)
            write_figures(o.data, folder.path, note, options)
            if options.animation and all(k in o.data for k in ("x", "y", "psi", "x_d", "y_d")):
                from ..results.animate import write_animation

                write_animation(o.data, folder.path / f"animation.{options.animation}", note)
        except OSError as exc:
            raise OutputError(f"cannot write the figures into {folder.path}: {exc.strerror or exc}") from None
    folder.finish(r.complete, None if r.complete else f"run stopped at t = {o.metrics['t_end']:.10g} s: {r.error}")


def _signal_title(o: RunOutcome) -> str:
    r, title = o.result, o.info.get("title", "")
    s = r.settings or {}
    text = f"{title}: {s.get('t_final', 0) - s.get('t0', 0):g} s, h = {s.get('h', 0):g} s" if s else title
    if r.ended:
        text += f" (ended by {r.ended['by']} at t = {r.ended['t']:.10g} s)"
    elif not r.complete:
        text += f" (INCOMPLETE, stopped at t = {o.metrics.get('t_end') or 0:.10g} s)"
    return text


def _csv_field(text: str) -> str:
    """A CSV field: quoted (RFC 4180) when it holds a comma, a quote or a line break."""
    if any(ch in text for ch in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def format_column(values: np.ndarray) -> list[str]:
    """One column's CSV cells: floats as ``repr`` (float32 as its own shortest decimal), integers exactly,
    Booleans ``true``/``false``, strings always quoted (``"`` doubled), bytes as ``0x`` hex."""
    kind = values.dtype.kind
    if kind == "f":
        return list(map(repr, values.tolist())) if values.dtype == np.float64 else [str(x) for x in values]
    if kind in "iu":
        return list(map(str, values.tolist()))
    if kind == "b":
        return ["true" if x else "false" for x in values.tolist()]
    out = []
    for x in values.tolist():
        if isinstance(x, bytes):
            out.append("0x" + x.hex())
        else:
            out.append('"' + str(x).replace('"', '""') + '"')
    return out


def _arrow(values: np.ndarray) -> Any:
    import pyarrow as pa

    if values.dtype == object:
        sample = next((x for x in values.tolist() if x is not None), "")
        return pa.array(values.tolist(), type=pa.binary() if isinstance(sample, bytes) else pa.string())
    return pa.array(values)


def jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (bytes, bytearray)):
        return "0x" + bytes(obj).hex()
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj
