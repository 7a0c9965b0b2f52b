"""The FMI variable types as the host stores, moves and checks them: one table for FMI 2.0 and 3.0.

Every variable has an FMI type (FMI 2.0: ``Real``, ``Integer``, ``Enumeration``, ``Boolean``, ``String``;
FMI 3.0: ``Float32``, ``Float64``, ``Int8`` ... ``UInt64``, ``Enumeration``, ``Boolean``, ``String``,
``Binary``), a shape (``()`` for a scalar; an FMI 3 array's dimensions, fixed by its structural
parameters' start values) and a storage *kind*, the numpy type in which the master keeps its values:

=========  ===============  ==================================================================
kind       numpy type       FMI types
=========  ===============  ==================================================================
float64    float64          Real, Float64 (scalars: the master's one Real array)
float32    float32          Float32
int64      int64            Integer, Enumeration, Int8, Int16, Int32, Int64
uint64     uint64           UInt8, UInt16, UInt32, UInt64
bool       bool             Boolean
str        object (str)     String
bytes      object (bytes)   Binary
=========  ===============  ==================================================================

FMI 3 Clocks are refused: they need Event Mode and Scheduled Execution, which this master does not run.

:func:`coerce` turns a value given by a user (``--set``, a system file, an input table) into what the
variable takes, or says in one phrase why it cannot; :func:`unit_of` and :func:`unit_conversion` read
the unit definitions (FMI 2.0 section 2.2.2, FMI 3.0 section 2.4.3) for the connection checks.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["FMI2_TYPES", "FMI3_TYPES", "KIND_DTYPES", "FmiType", "UnitDef", "coerce", "element_names",
           "enumeration_value", "fmi_type", "is_numeric", "same_type", "shape_of", "size_of", "unit_conversion",
           "unit_definitions", "unit_of"]


class FmiType(NamedTuple):
    """One FMI variable type: its name, the kind the master stores it as, and the C type of its FMI calls."""

    name: str       #: the FMI type name ("Real", "Int8", ...)
    kind: str       #: storage kind (see the module docstring)
    ctype: Any      #: ctypes type of one value in the FMI get/set call
    call: str       #: the FMI function suffix (fmi2Get<call>, fmi3Get<call>): Enumeration goes through Integer/Int64


FMI2_TYPES = {
    "Real": FmiType("Real", "float64", ctypes.c_double, "Real"),
    "Integer": FmiType("Integer", "int64", ctypes.c_int, "Integer"),
    "Enumeration": FmiType("Enumeration", "int64", ctypes.c_int, "Integer"),
    "Boolean": FmiType("Boolean", "bool", ctypes.c_int, "Boolean"),
    "String": FmiType("String", "str", ctypes.c_char_p, "String"),
}
FMI3_TYPES = {
    "Float64": FmiType("Float64", "float64", ctypes.c_double, "Float64"),
    "Float32": FmiType("Float32", "float32", ctypes.c_float, "Float32"),
    "Int8": FmiType("Int8", "int64", ctypes.c_int8, "Int8"),
    "Int16": FmiType("Int16", "int64", ctypes.c_int16, "Int16"),
    "Int32": FmiType("Int32", "int64", ctypes.c_int32, "Int32"),
    "Int64": FmiType("Int64", "int64", ctypes.c_int64, "Int64"),
    "UInt8": FmiType("UInt8", "uint64", ctypes.c_uint8, "UInt8"),
    "UInt16": FmiType("UInt16", "uint64", ctypes.c_uint16, "UInt16"),
    "UInt32": FmiType("UInt32", "uint64", ctypes.c_uint32, "UInt32"),
    "UInt64": FmiType("UInt64", "uint64", ctypes.c_uint64, "UInt64"),
    "Enumeration": FmiType("Enumeration", "int64", ctypes.c_int64, "Int64"),
    "Boolean": FmiType("Boolean", "bool", ctypes.c_bool, "Boolean"),
    "String": FmiType("String", "str", ctypes.c_char_p, "String"),
    "Binary": FmiType("Binary", "bytes", ctypes.POINTER(ctypes.c_uint8), "Binary"),
}
#: the numpy type of each storage kind
KIND_DTYPES: dict[str, Any] = {"float64": np.float64, "float32": np.float32, "int64": np.int64, "uint64": np.uint64,
                               "bool": np.bool_, "str": object, "bytes": object}
#: the range of each integer type [lo, hi)
INT_RANGES = {"Integer": (-2**31, 2**31), "Enumeration": (-2**63, 2**63), "Int8": (-2**7, 2**7),
              "Int16": (-2**15, 2**15), "Int32": (-2**31, 2**31), "Int64": (-2**63, 2**63), "UInt8": (0, 2**8),
              "UInt16": (0, 2**16), "UInt32": (0, 2**32), "UInt64": (0, 2**64)}
#: FMI 2 names of the FMI 3 types that are the same thing (a Real output feeds a Float64 input)
_SAME = {"Real": "Float64", "Integer": "Int32"}
_NUMERIC = ("float64", "float32", "int64", "uint64")
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def fmi_type(v: Any, fmi_version: str | None = None) -> FmiType:
    """The :class:`FmiType` of FMPy's variable ``v``; ``ValueError`` for a type the master cannot move (Clock).

    Without ``fmi_version`` a variable of :func:`orchestrator.fmu.describe_fmu` tells (its ``fmi3_type``).
    """
    name = getattr(v, "fmi3_type", v.type)
    fmi3 = fmi_version.startswith("3") if fmi_version is not None else hasattr(v, "fmi3_type")
    table = FMI3_TYPES if fmi3 else FMI2_TYPES
    if name in table:
        return table[name]
    if name == "Clock":
        raise ValueError(f"{v.name} is an FMI 3 Clock; clocks (Event Mode, Scheduled Execution) are not supported")
    raise ValueError(f"{v.name} has the type {name}, which this master does not know")


def same_type(a: str, b: str) -> bool:
    """Whether FMI types ``a`` and ``b`` are the same (an FMI 2 ``Real`` is an FMI 3 ``Float64``)."""
    return _SAME.get(a, a) == _SAME.get(b, b)


def is_numeric(t: FmiType) -> bool:
    """Floats and integers (and enumerations): the types a stated conversion may join."""
    return t.kind in _NUMERIC


def shape_of(v: Any) -> tuple[int, ...]:
    """The dimensions of an FMI 3 array variable (FMPy resolves them from the structural parameters), ``()`` else."""
    return tuple(int(n) for n in (getattr(v, "shape", None) or ()))


def size_of(shape: tuple[int, ...]) -> int:
    """Number of values of a variable of ``shape``."""
    return int(math.prod(shape)) if shape else 1


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """The recorded columns of a variable: ``y`` for a scalar, ``y[1]`` ... ``y[n]`` (``A[1,2]``, row-major) else."""
    if not shape:
        return [name]
    return [f"{name}[{','.join(str(i + 1) for i in idx)}]" for idx in np.ndindex(*shape)]


def _parse_bool(text: str) -> bool:
    word = text.strip().lower()
    if word in ("true", "1"):
        return True
    if word in ("false", "0"):
        return False
    raise ValueError(f"{text!r} is not one of true, false, 1, 0")


def _one(t: FmiType, value: Any) -> Any:
    """One scalar value of type ``t`` (see :func:`coerce`)."""
    if t.kind == "str":
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool):
            return "true" if value else "false"
        return value if isinstance(value, str) else str(value)
    if t.kind == "bytes":
        if isinstance(value, (bytes, bytearray)):
            return bytes(value)
        text = str(int(value)) if isinstance(value, float) and value.is_integer() else str(value)
        try:
            return bytes.fromhex(text.strip())
        except ValueError:
            raise ValueError(f"{text!r} is not hexadecimal bytes (e.g. 666f6f)") from None
    if t.kind == "bool":
        if isinstance(value, str):
            return _parse_bool(value)
        if isinstance(value, (bool, np.bool_)) or value in (0, 1):
            return bool(value)
        raise ValueError(f"{value!r} is not a Boolean (true, false, 1, 0)")
    if isinstance(value, str):
        text = value.strip()
        try:  # an integer's text exactly (a 64-bit value does not survive a double)
            value = int(text) if t.kind in ("int64", "uint64") and text.lstrip("+-").isdigit() else float(text)
        except ValueError:
            raise ValueError(f"{value!r} is not a number") from None
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"the value given is a Boolean ({value!r})")
    if t.kind in ("float64", "float32"):
        if not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{value!r} is not a number")
        return float(value)
    lo, hi = INT_RANGES[t.name]
    if isinstance(value, (float, np.floating)):
        if not (math.isfinite(value) and float(value).is_integer()):
            raise ValueError(f"{value!r} is not an integer")
        value = int(value)
    if not isinstance(value, (int, np.integer)) or not lo <= int(value) < hi:
        raise ValueError(f"{value!r} is outside {t.name}'s range {lo} .. {hi - 1}")
    return int(value)


def coerce(t: FmiType, shape: tuple[int, ...], value: Any) -> Any:
    """``value`` as variable of type ``t`` and ``shape`` takes it; ``ValueError`` with the reason otherwise.

    Numbers for Real and integer types (an integer type takes only integral values in its range),
    ``true``/``false``/1/0 for Boolean, any text for String (a number as its shortest text), hexadecimal
    text for Binary.  An array takes a sequence, or a text of values separated by commas or blanks
    (as FMI writes array start values), of exactly its size (row-major).
    """
    if not shape:
        if isinstance(value, (list, tuple, np.ndarray)):
            raise ValueError(f"a scalar takes one value, not {len(value)}")
        return _one(t, value)
    n = size_of(shape)
    if isinstance(value, str):
        items: Sequence[Any] = value.replace(",", " ").split()
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = list(np.asarray(value, dtype=object).ravel())
    else:
        items = [value]
    if len(items) != n:
        raise ValueError(f"an array of shape {'x'.join(map(str, shape))} takes {n} values, not {len(items)}")
    return [_one(t, x) for x in items]


def enumeration_value(v: Any, value: Any) -> Any:
    """An Enumeration item given by its name (``"Option 2"``, as SSP writes it) as its number; else ``value``."""
    if not isinstance(value, str) or getattr(v, "type", None) != "Enumeration":
        return value
    items = getattr(getattr(v, "declaredType", None), "items", None) or ()
    for item in items:
        if item.name == value.strip():
            return int(item.value)
    return value


class UnitDef(NamedTuple):
    """A unit of an FMU's ``UnitDefinitions``: base-unit exponents and ``base = factor * value + offset``."""

    exponents: tuple[int, ...]   #: kg, m, s, A, K, mol, cd, rad
    factor: float = 1.0
    offset: float = 0.0

    def describe(self) -> str:
        """``kg.m2.s-2`` (``1`` for a dimensionless unit), with the factor if it is not 1."""
        parts = [f"{b}{'' if e == 1 else e}" for b, e in zip(_BASE, self.exponents) if e]
        text = ".".join(parts) or "1"
        if self.factor != 1.0:
            text = f"{self.factor:.6g} {text}"
        if self.offset:
            text += f" {self.offset:+g}"
        return text


def unit_definitions(md: Any) -> dict[str, UnitDef]:
    """The units of FMPy's model description that have a ``BaseUnit`` (the others cannot be compared)."""
    out = {}
    for u in getattr(md, "unitDefinitions", None) or ():
        b = getattr(u, "baseUnit", None)
        if b is not None:
            out[u.name] = UnitDef(tuple(int(getattr(b, k, 0) or 0) for k in _BASE), float(b.factor or 1.0),
                                  float(b.offset or 0.0))
    return out


def unit_of(v: Any) -> str | None:
    """A variable's unit: its own ``unit`` or that of its declared type (None if neither has one)."""
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def unit_conversion(src: UnitDef, dst: UnitDef) -> tuple[float, float] | None:
    """(k, c) with dst_value = k * src_value + c for the same quantity, or None if the dimensions differ.

    From base = factor * value + offset on both sides (FMI 2.0 section 2.2.2).
    """
    if src.exponents != dst.exponents:
        return None
    return src.factor / dst.factor, (src.offset - dst.offset) / dst.factor


