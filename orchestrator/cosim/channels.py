"""The typed part of the master's data path: every value that is not a scalar Real (or FMI 3 Float64).

The Real signals stay on the master's one float64 array (:class:`orchestrator.cosim.master._Bus`).
Everything else -- FMI 2 Integer, Enumeration, Boolean, String; FMI 3 Float32, the eight integer types,
Enumeration, Boolean, String, Binary, and arrays of any of them -- lives here, in one array per storage
kind (:data:`orchestrator.fmu.values.KIND_DTYPES`: float64, float32, int64, uint64, bool, str, bytes).
Each component's typed outputs are read once per step, one FMI call per FMI type, into their kind's
array; each typed connection writes its input from there (or from the Real array when its source is a
Real), and the recorder keeps one preallocated array of rows per kind.

Connections between different FMI types are numeric only and carry a stated conversion
(:func:`orchestrator.model.connections.check_connections` refuses the rest): the value is
``gain * source + offset``, rounded half away from zero for an integer input and refused when it falls
outside the input's range or is not finite.  Integer, Boolean and String signals are piecewise constant:
a value read at t_k holds until the next read; a Model Exchange participant updates them at its events.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import FmuError
from ..fmu.base import FmuParticipant
from ..fmu.values import INT_RANGES, KIND_DTYPES, FmiType, element_names, size_of
from ..model.connections import Connection

__all__ = ["TypedChannels", "convert_value", "on_real_bus"]


def on_real_bus(f: FmuParticipant, var: str) -> bool:
    """Whether ``var`` travels on the master's Real array: a scalar Real / Float64."""
    v = f.variable(var)
    return v.type == "Real" and not f.value_shape(var)


def convert_value(value: Any, dst: FmiType, gain: float, offset: float, where: str) -> Any:
    """``gain * value + offset`` as the input type ``dst`` takes it (see the module docstring); FmuError if not."""
    if isinstance(value, (str, bytes)) or dst.kind in ("str", "bytes"):
        return value
    if dst.kind == "bool":
        return bool(value)
    identity = (gain, offset) == (1.0, 0.0)
    if dst.kind not in ("float64", "float32") and identity and isinstance(value, (int, np.integer)) \
            and not isinstance(value, (bool, np.bool_)):
        n = int(value)  # an integer into an integer: exactly (a 64-bit value does not survive a double)
    else:
        x = float(value) if identity else gain * float(value) + offset
        if dst.kind in ("float64", "float32"):
            return x
        if not math.isfinite(x):
            raise FmuError(f"{where}: {x!r} cannot be an {dst.name}")
        n = int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)
    lo, hi = INT_RANGES[dst.name]
    if not lo <= n < hi:
        raise FmuError(f"{where}: {x:.10g} is outside {dst.name}'s range {lo} .. {hi - 1}")
    return n


class _Slot:
    """Where one variable's values live: its kind, the first index in that kind's array and its size."""

    __slots__ = ("kind", "start", "size")

    def __init__(self, kind: str, start: int, size: int) -> None:
        self.kind, self.start, self.size = kind, start, size


class TypedChannels:
    """Typed outputs read once per step, typed connections written, typed columns recorded (module docstring).

    Parameters
    ----------
    fmus : mapping name -> participant
    connections : the connections that are not Real -> Real (any other connection of the run)
    record : mapping component -> variables (the typed ones to record)
    real_values : the master's Real array (a Real source of a typed connection is read from it)
    real_index : (component, variable) -> index in ``real_values``
    """

    def __init__(self, fmus: Mapping[str, FmuParticipant], connections: Sequence[Connection],
                 record: Mapping[str, Sequence[str]], real_values: np.ndarray,
                 real_index: Mapping[tuple[str, str], int]) -> None:
        self.fmus = fmus
        self.real_values, self.real_index = real_values, real_index
        needed: dict[str, list[str]] = {n: list(record.get(n, ())) for n in fmus}
        for c in connections:
            if not on_real_bus(fmus[c.src], c.src_var) and c.src_var not in needed[c.src]:
                needed[c.src].append(c.src_var)
        self.slots: dict[tuple[str, str], _Slot] = {}
        counts = dict.fromkeys(KIND_DTYPES, 0)
        groups: dict[str, list[tuple[FmiType, list[str]]]] = {}
        for comp, names in needed.items():
            by_type: dict[str, tuple[FmiType, list[str]]] = {}
            for var in names:
                t = fmus[comp].value_type(var)
                by_type.setdefault(t.name, (t, []))[1].append(var)
            groups[comp] = list(by_type.values())
            for t, vars_ in groups[comp]:
                for var in vars_:
                    size = size_of(fmus[comp].value_shape(var))
                    self.slots[(comp, var)] = _Slot(t.kind, counts[t.kind], size)
                    counts[t.kind] += size
        self.values = {k: np.zeros(n, dtype=KIND_DTYPES[k]) if KIND_DTYPES[k] is not object
                       else np.full(n, "" if k == "str" else b"", dtype=object) for k, n in counts.items() if n}
        self.read = {n: self._reader(n, groups[n]) for n in fmus}
        self.write = {n: self._writer(n, [c for c in connections if c.dst == n]) for n in fmus}
        self.columns: list[str] = []
        self._kind_of_column: list[tuple[str, int]] = []
        for comp, recorded in record.items():
            for var in recorded:
                slot = self.slots[(comp, var)]
                for j, col in enumerate(element_names(var, fmus[comp].value_shape(var))):
                    self.columns.append(f"{comp}.{col}")
                    self._kind_of_column.append((slot.kind, slot.start + j))
        self.record_index = {k: np.array([i for kk, i in self._kind_of_column if kk == k], dtype=np.intp)
                             for k in {kk for kk, _ in self._kind_of_column}}
        self.rows: dict[str, np.ndarray] = {}

    # -- reading and writing -------------------------------------------------------------
    def _reader(self, comp: str, groups: list[tuple[FmiType, list[str]]]) -> Callable[[], None] | None:
        if not groups:
            return None
        parts = []
        for t, names in groups:
            get = self.fmus[comp].typed_getter(names)
            first = self.slots[(comp, names[0])]
            n = sum(self.slots[(comp, v)].size for v in names)
            parts.append((get, self.values[t.kind][first.start:first.start + n]))

        def read() -> None:
            for get, dst in parts:
                dst[:] = get()
        return read

    def _source(self, c: Connection) -> Callable[[], list[Any]]:
        """The current value(s) of a connection's source, as a list (one per element)."""
        if on_real_bus(self.fmus[c.src], c.src_var):
            i, bus = self.real_index[(c.src, c.src_var)], self.real_values
            return lambda: [bus[i]]
        slot = self.slots[(c.src, c.src_var)]
        arr, a, b = self.values[slot.kind], slot.start, slot.start + slot.size
        return lambda: arr[a:b].tolist()

    def _writer(self, comp: str, conns: list[Connection]) -> Callable[[], None] | None:
        if not conns:
            return None
        f = self.fmus[comp]
        by_type: dict[str, tuple[FmiType, list[Connection]]] = {}
        for c in conns:
            t = f.value_type(c.dst_var)
            by_type.setdefault(t.name, (t, []))[1].append(c)
        parts = []
        for t, cs in by_type.values():
            put = f.typed_setter([c.dst_var for c in cs])
            sources = [(self._source(c), c.gain, c.offset, f"{c}") for c in cs]
            parts.append((put, t, sources))

        def write() -> None:
            for put, t, sources in parts:
                values: list[Any] = []
                for src, gain, offset, where in sources:
                    values.extend(convert_value(x, t, gain, offset, where) for x in src())
                put(values)
        return write

    # -- recording ---------------------------------------------------------------------------
    def allocate(self, n_rows: int) -> None:
        """Preallocate the recorder: ``n_rows`` rows per kind."""
        self.rows = {k: np.empty((n_rows, len(idx)), dtype=KIND_DTYPES[k]) for k, idx in self.record_index.items()}

    def record(self, k: int) -> None:
        """Row ``k``: the current values of every recorded typed column."""
        for kind, idx in self.record_index.items():
            self.rows[kind][k] = self.values[kind][idx]

    def result(self, n_rows: int) -> dict[str, np.ndarray]:
        """The recorded columns (the first ``n_rows`` rows) by name."""
        pos = {k: 0 for k in self.record_index}
        out = {}
        for col, (kind, _) in zip(self.columns, self._kind_of_column):
            out[col] = self.rows[kind][:n_rows, pos[kind]]
            pos[kind] += 1
        return out
