"""The hosts table: every FMU of ``fmus/`` in every third-party host, against our master (README: "Which FMU for
which host").

``python -m interop.hosts.table`` runs each FMU's :mod:`~interop.hosts.exercise` in FMPy's command line,
libcosim, ``ecos simulate`` and our C host (one process per FMU and host, two at a time), and our master
once per FMU; writes :data:`RESULTS` and prints the table.  ``--readme README.md`` also replaces the table
between the README's markers; ``--render`` only prints the table of the last results file (what
``tests/interop/test_hosts.py`` compares with the README).  Rows are the FMU files found (``fmus/**/*.fmu``):
a new FMU, e.g. a native build of a law, is a new row with no code.  ``--controls DIR`` (or
``$IQV_REFERENCE_FMUS``) adds the FMI Reference FMUs' ``Dahlquist.fmu`` (FMI 2.0 and 3.0) as control rows,
read from there: a host that fails on them too lacks the feature (e.g. FMI 3.0), our FMU is not to blame.

A cell is ``ok`` when the host exited 0, gave every step's outputs, left nothing in its ``TMPDIR``, and
its outputs equal our master's within :data:`TOLERANCE` (deviation = max |host − master| / max(1, |master|)
over every output and step both have); ``ecos`` writes its CSV with 6 decimals, hence its tolerance.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .exercise import STEPS, Exercise, exercise
from .runners import HOSTS, REPO, TITLES, HostRun, run, run_master

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"
README = REPO / "README.md"
START, END = "<!-- hosts-table:start -->", "<!-- hosts-table:end -->"
#: largest deviation from our master that counts as equal, per host (ecos's CSV has 6 decimals)
TOLERANCE = {"fmpy": 1e-12, "libcosim": 1e-12, "ecos": 1e-6, "chost": 1e-12}
CONTROLS = ("fmi2/Dahlquist.fmu", "fmi3/Dahlquist.fmu")


@dataclasses.dataclass
class Cell:
    """One FMU in one host, as the table reports it."""

    fmu: str                  #: relative to the repository (or ``control:fmi3/Dahlquist.fmu``)
    host: str
    returncode: int | None
    signal: str
    deviation: float | None   #: None when nothing could be compared
    steps: int                #: rows compared with the master
    leftovers: list[str]
    message: str
    seconds: float

    @property
    def status(self) -> str:
        """ok, deviates, incomplete, left-files or fails."""
        if self.returncode != 0:
            return "fails"
        if self.deviation is None or self.steps < STEPS:
            return "incomplete"
        if self.deviation > TOLERANCE[self.host]:
            return "deviates"
        return "left-files" if self.leftovers else "ok"


@dataclasses.dataclass
class Row:
    """One FMU: what it is and its cells."""

    fmu: str
    interface: str
    needs: str
    cells: dict[str, Cell]


def deviation(master: HostRun, other: HostRun) -> tuple[float | None, int]:
    """Max |other − master| / max(1, |master|) over the rows of equal time, and how many rows that was."""
    ref = {round(t, 9): r for t, r in zip(master.time, master.rows)}
    worst, n = None, 0
    for t, row in zip(other.time, other.rows):
        m = ref.get(round(t, 9))
        if m is None or len(m) != len(row):
            continue
        n += 1
        d = max((abs(a - b) / max(1.0, abs(b)) for a, b in zip(row, m)), default=0.0)
        worst = d if worst is None else max(worst, d)
    return worst, n


def describe(ex: Exercise) -> tuple[str, str]:
    """(interface, what its host needs) of an FMU, for the table."""
    fmi = f"FMI {ex.fmi}.0"
    if ex.pythonfmu:
        maker = "pythonfmu3" if ex.fmi == 3 else "PythonFMU"
        needs = ("the build's Python, found by the FMU itself" if ex.shimmed else
                 "a Python host, or `LD_PRELOAD` libpython (built without the loader shim)")
        return f"{fmi} CS, {maker}", needs
    return f"{fmi}, native C" if ex.kind != "foreign" else f"{fmi}, third party", "nothing"


def _cell(fmu: str, host: str, master: HostRun, res: HostRun) -> Cell:
    dev, n = deviation(master, res) if res.returncode == 0 and master.returncode == 0 else (None, 0)
    return Cell(fmu, host, res.returncode, res.signal_name, dev, n, res.leftovers, res.message,
                round(res.seconds, 2))


def _name(path: Path, controls: Path | None) -> str:
    if controls is not None and path.is_relative_to(controls):
        return f"control:{path.relative_to(controls)}"
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def fmu_files(folder: Path) -> list[Path]:
    """Every FMU under ``folder`` (``fmus/``), FMI 2.0 first, by name."""
    return sorted(Path(folder).rglob("*.fmu"), key=lambda p: (len(p.relative_to(folder).parts), str(p)))


def run_table(fmus: Sequence[Path], hosts: Sequence[str] = HOSTS, jobs: int = 2,
              controls: Path | None = None, scratch: Path | None = None) -> list[Row]:
    """Run every FMU in every host (``jobs`` processes at a time) and our master; the table's rows."""
    paths = [Path(f).resolve() for f in fmus]
    if controls is not None:
        paths += [controls / c for c in CONTROLS if (controls / c).is_file()]
    exercises = [exercise(p) for p in paths]
    own = scratch is None
    scratch = Path(tempfile.mkdtemp(prefix="iqv_hosts_")) if scratch is None else Path(scratch)
    try:
        masters = run_master(exercises, scratch / "master")
        with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {(e.fmu, h): pool.submit(run, h, e, scratch) for e in exercises for h in hosts}
            results = {k: f.result() for k, f in futures.items()}
    finally:
        if own:
            shutil.rmtree(scratch, ignore_errors=True)
    rows = []
    for e in exercises:
        name = _name(e.fmu, controls)
        interface, needs = describe(e)
        rows.append(Row(name, interface, needs, {h: _cell(name, h, masters[e.fmu], results[e.fmu, h]) for h in hosts}))
    return rows


def environment() -> dict[str, str]:
    """The versions that the results depend on."""
    from importlib.metadata import version

    out = {"python": platform.python_version(), "machine": f"{platform.system()} {platform.machine()}"}
    for dist in ("fmpy", "libcosimpy", "ecospy", "pythonfmu", "pythonfmu3", "numpy"):
        try:
            out[dist] = version(dist)
        except Exception:  # noqa: BLE001  (not installed)
            out[dist] = "-"
    return out


def save(rows: list[Row], path: Path = RESULTS) -> Path:
    data = {"environment": environment(), "tolerance": TOLERANCE,
            "rows": [{**dataclasses.asdict(r), "cells": [dataclasses.asdict(c) for c in r.cells.values()]}
                     for r in rows]}
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


def load(path: Path = RESULTS) -> list[Row]:
    data = json.loads(Path(path).read_text())
    return [Row(r["fmu"], r["interface"], r["needs"], {c["host"]: Cell(**c) for c in r["cells"]})
            for r in data["rows"]]


def cell_text(cell: Cell) -> str:
    """``ok, Δ 0, rc 0`` ... as the README shows a cell."""
    rc = "?" if cell.returncode is None else (f"rc {128 - cell.returncode} ({cell.signal})" if cell.signal
                                               else f"rc {cell.returncode}")
    dev = "" if cell.deviation is None else "Δ 0" if cell.deviation == 0 else f"Δ {cell.deviation:.0e}"
    status = cell.status
    parts = {"ok": ["ok", dev, rc], "deviates": ["**deviates**", dev, rc], "incomplete": ["**incomplete**", rc],
             "left-files": [f"**left {len(cell.leftovers)} file(s) in TMPDIR**", dev, rc],
             "fails": ["**fails**", rc]}[status]
    return ", ".join(p for p in parts if p)


def render(rows: list[Row], hosts: Sequence[str] = HOSTS) -> str:
    """The markdown table: one row per FMU, one column per host."""
    lines = ["| FMU | interface | its host needs | " + " | ".join(TITLES[h] for h in hosts) + " |",
             "|---|---|---|" + "---|" * len(hosts)]
    for r in rows:
        name = r.fmu.removeprefix("fmus/")
        if name.startswith("control:"):
            name = f"control: Reference FMU {name.removeprefix('control:')}"
        lines.append(f"| `{name}` | {r.interface} | {r.needs} | "
                     + " | ".join(cell_text(r.cells[h]) if h in r.cells else "–" for h in hosts) + " |")
    return "\n".join(lines)


def readme_table(text: str) -> str:
    """The table between the README's markers."""
    if START not in text or END not in text:
        raise ValueError(f"the README has no {START} ... {END} section")
    return text.split(START, 1)[1].split(END, 1)[0].strip()


def update_readme(table: str, path: Path = README) -> None:
    text = path.read_text(encoding="utf-8")
    head, rest = text.split(START, 1)
    tail = rest.split(END, 1)[1]
    path.write_text(f"{head}{START}\n{table}\n{END}{tail}", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.hosts.table", description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, default=REPO / "fmus", help="folder of the FMUs (default fmus/)")
    ap.add_argument("--results", type=Path, default=RESULTS, help="results file (default interop/hosts/results.json)")
    ap.add_argument("--jobs", type=int, default=2, help="host processes at a time (default 2)")
    ap.add_argument("--controls", type=Path, default=os.environ.get("IQV_REFERENCE_FMUS") or None,
                    help="folder of the FMI Reference FMUs (fmi2/, fmi3/) for the control rows")
    ap.add_argument("--render", action="store_true", help="only print the table of the results file")
    ap.add_argument("--readme", type=Path, default=None, help="also replace the table in this README")
    args = ap.parse_args(argv)
    if args.render:
        rows = load(args.results)
    else:
        rows = run_table(fmu_files(args.fmus), jobs=args.jobs,
                         controls=args.controls.resolve() if args.controls else None)
        save(rows, args.results)
    table = render(rows)
    if args.readme:
        update_readme(table, args.readme)
    print(table)
    bad = [c for r in rows if not r.fmu.startswith("control:") for c in r.cells.values() if c.status != "ok"]
    for c in bad:
        print(f"# {c.fmu} in {c.host}: {c.status} (rc {c.returncode}) {c.message}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
