"""Input signals from a table: a CSV file as one more participant of the master, feeding an FMU's inputs.

The file follows FMPy's convention (``fmpy simulate --input-file``): a header row, the first column
the time [s] (ascending; a time given twice is a step at that instant), then one column per input,
named as the FMU's input.  :class:`InputTable` looks like an FMU to the master: its outputs mirror the
FMU's inputs it has columns for (same type, shape, unit), so the inputs are connected by name and
every check of the plan applies.  Between the rows

* a continuous Real input is interpolated linearly (at a time given twice, the value after the step);
* every other input (discrete Reals, Integer, Enumeration, Boolean, String, Binary) holds the value of
  the last row at or before t (after the step at a time given twice);

before the first row the first value holds, after the last row the last.  The master sets the inputs
at t_k before the FMU steps from t_k, as FMPy's ``simulate_fmu`` does.  Cells: numbers, ``true``/``false``
(or 1/0) for Booleans, any text for Strings (quoted by the CSV rules), hexadecimal (``0x`` optional) for
Binary; an array input takes one column per element, ``u[1]``, ``u[2]``, ...
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FmuError, ScenarioError
from ..fmu.values import coerce, element_names, fmi_type, shape_of, size_of
from ..user_files import read_user_text

__all__ = ["MAX_INPUT_FILE_BYTES", "InputTable", "read_input_table"]

#: an input file larger than this is refused before it is read [bytes]
MAX_INPUT_FILE_BYTES = 256 * 2**20
_EPS = 1e-12


class _Output:
    """An output of the table: a copy of the FMU input it feeds, as an output."""

    def __init__(self, v: Any) -> None:
        self._v = v
        self.causality = "output"

    def __getattr__(self, name: str) -> Any:
        return getattr(self._v, name)


class _Description:
    """What the master and the run folder read of a participant's description."""

    def __init__(self, fmi_version: str) -> None:
        self.fmi_version = fmi_version
        self.units: dict[str, Any] = {}
        self.md = self
        self.version = None
        self.generationTool = "iqv-cosim input table"
        self.identity = None
        self.interfaces = ("table",)


def read_input_table(path: str | Path, inputs: Mapping[str, Any], fmi_version: str) -> tuple[np.ndarray,
                                                                                            dict[str, list[Any]]]:
    """(time, {input: values per row}) from the CSV ``path`` for the FMU inputs ``inputs`` (name -> variable).

    One line naming the file, the row and the column for anything that cannot be used.
    """
    text = read_user_text(path, "input file", MAX_INPUT_FILE_BYTES)
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise ScenarioError(f"{path}: an input file needs a header row and at least one row of values")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise ScenarioError(f"{path}: a column name appears twice in the header")
    wanted: dict[str, tuple[str, int]] = {}
    for name, v in inputs.items():
        for j, col in enumerate(element_names(name, shape_of(v))):
            wanted[col] = (name, j)
    unknown = [h for h in header[1:] if h not in wanted]
    if unknown:
        raise ScenarioError(f"{path}: column(s) {', '.join(unknown)} are not inputs of the FMU "
                            f"(its inputs: {', '.join(inputs) or 'none'})")
    given = {wanted[h][0] for h in header[1:]}
    for name in given:
        missing = [c for c in element_names(name, shape_of(inputs[name])) if c not in header]
        if missing:
            raise ScenarioError(f"{path}: the array input {name} needs every element's column; missing "
                                f"{', '.join(missing)}")
    time: list[float] = []
    cols: dict[str, list[Any]] = {n: [] for n in given}
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ScenarioError(f"{path}, row {i}: {len(row)} cells, the header has {len(header)}")
        try:
            t = float(row[0])
        except ValueError:
            raise ScenarioError(f"{path}, row {i}: time {row[0]!r} is not a number") from None
        if not math.isfinite(t) or (time and t < time[-1]):
            raise ScenarioError(f"{path}, row {i}: time {row[0]!r} must be finite and not before the row above")
        time.append(t)
        cells: dict[str, list[Any]] = {n: [None] * size_of(shape_of(inputs[n])) for n in given}
        for h, cell in zip(header[1:], row[1:]):
            name, j = wanted[h]
            cells[name][j] = cell
        for name, parts in cells.items():
            v = inputs[name]
            t_ = fmi_type(v, fmi_version)
            raw: Any = [(_hex(c) if t_.kind == "bytes" else c) for c in parts]
            try:
                value = coerce(t_, shape_of(v), raw if shape_of(v) else raw[0])
            except ValueError as exc:
                raise ScenarioError(f"{path}, row {i}, column {name}: {exc}") from None
            cols[name].append(value)
    return np.array(time), cols


def _hex(cell: str) -> str:
    c = cell.strip()
    return c[2:] if c.lower().startswith("0x") else c


class InputTable:
    """Input signals from a CSV file, as a participant of :class:`~orchestrator.cosim.master.CoSimulation`.

    Parameters
    ----------
    path : str or Path
        The CSV file (see the module docstring).
    inputs : mapping name -> variable
        The FMU's input variables (``FmuDescription.variables``), those the file has columns for are fed.
    fmi_version : str
        The FMU's FMI version (the types of its variables).
    name : str
        The participant's name in the run (its columns are recorded as ``name.input``).
    """

    interface = "table"
    integration = None
    fatal = False

    def __init__(self, path: str | Path, inputs: Mapping[str, Any], fmi_version: str, name: str = "input") -> None:
        self.path, self.name = Path(path), name
        self.time, self.table = read_input_table(path, inputs, fmi_version)
        self.description = _Description(fmi_version)
        self.md = self.description.md
        self.variables = {n: _Output(inputs[n]) for n in inputs if n in self.table}
        self.log: list[Any] = []
        self.instantiated = self.initialised = False
        self._t = 0.0

    # -- what the master asks of a participant ------------------------------------------------------
    def names(self, causality: str | None = None) -> list[str]:
        return [n for n in self.variables if causality in (None, "output")]

    def variable(self, name: str) -> Any:
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.name} ({self.path.name}): no column named '{name}'") from None

    def value_type(self, name: str) -> Any:
        return fmi_type(self.variable(name), self.description.fmi_version)

    def value_shape(self, name: str) -> tuple[int, ...]:
        return shape_of(self.variable(name))

    def last_error(self) -> str:
        return ""

    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        self.instantiated, self._t, self._t0 = True, start_time, start_time

    def enter_initialization(self) -> None:
        pass

    def exit_initialization(self) -> None:
        self.initialised = True

    def set(self, values: Mapping[str, Any]) -> None:
        if values:
            raise FmuError(f"{self.name} ({self.path.name}): an input table has no parameters")

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        self._t = self._t0 = start_time if start_time is not None else 0.0

    def do_step(self, t: float, h: float) -> None:
        """To t + h, on the grid t_k = t0 + k h exactly (t + h can differ from t0 + (k + 1) h in its last bit)."""
        end = t + h
        k = round((end - self._t0) / h)
        grid = self._t0 + k * h
        self._t = grid if abs(grid - end) <= 1e-9 * max(1.0, abs(end)) else end

    def close(self) -> None:
        self.instantiated = False

    # -- values at the current time -----------------------------------------------------------------
    def value_at(self, name: str, t: float) -> Any:
        """The value of column ``name`` at ``t`` (see the module docstring)."""
        times, values = self.time, self.table[name]
        tol = _EPS * max(1.0, abs(t))
        i = int(np.searchsorted(times, t + tol, side="right")) - 1  # the last row at or before t
        if i < 0:
            return values[0]
        v = self.variables[name]
        continuous = v.variability == "continuous" and self.value_type(name).kind in ("float64", "float32")
        if not continuous or i == len(times) - 1 or abs(times[i] - t) <= tol:
            return values[i]
        t0, t1 = times[i], times[i + 1]
        w0 = (t1 - t) / (t1 - t0)  # as FMPy weighs the two rows: the same double for the same table
        a, b = np.asarray(values[i], dtype=float), np.asarray(values[i + 1], dtype=float)
        out = w0 * a + (1 - w0) * b
        return out.tolist() if out.ndim else float(out)

    def get(self, names: Sequence[str]) -> list[float]:
        return [float(self.value_at(n, self._t)) for n in names]

    def get_values(self, names: Sequence[str]) -> list[Any]:
        return [self.value_at(n, self._t) for n in names]

    def real_getter(self, names: Sequence[str]) -> Callable[[], Any]:
        import ctypes

        buf = (ctypes.c_double * len(names))()

        def get() -> Any:
            for i, n in enumerate(names):
                buf[i] = self.value_at(n, self._t)
            return buf
        return get

    def typed_getter(self, names: Sequence[str]) -> Callable[[], Any]:
        kind = self.value_type(names[0]).kind

        def get() -> Any:
            out: list[Any] = []
            for n in names:
                value = self.value_at(n, self._t)
                out.extend(value if isinstance(value, list) else [value])
            return out if kind in ("str", "bytes") else np.array(out)
        return get
