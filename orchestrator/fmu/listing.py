"""What an FMU declares, as a table a user can read: ``iqv-cosim --list-params FMU``.

Every parameter with its type, unit, start value and description (then the inputs and the
outputs), read from the FMU's ``modelDescription.xml`` through FMPy; nothing is loaded or run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from . import describe_fmu, inspect_fmu
from .values import shape_of, unit_of

#: the sections of the listing, by causality
SECTIONS = (("parameter", "parameters (--set COMPONENT.NAME=VALUE)"), ("input", "inputs"), ("output", "outputs"))


class VariableRow(NamedTuple):
    """One variable of an FMU as the listing shows it."""

    name: str
    causality: str
    type: str
    unit: str          # "" when the variable has none (Integer, Boolean, dimensionless without a unit)
    start: str         # "" when the variable has no start value
    description: str


def _unit(v: Any) -> str:
    return unit_of(v) or ""


def _type(v: Any) -> str:
    """``Real``, ``Int8``, ``Float64[3,3]`` (an FMI 3 array with its dimensions)."""
    shape = shape_of(v)
    return v.type + (f"[{','.join(map(str, shape))}]" if shape else "")


def variable_rows(path: str | Path) -> list[VariableRow]:
    """Every variable of the FMU at ``path``, in model-description order."""
    md = inspect_fmu(path)
    return [VariableRow(v.name, v.causality, _type(v), _unit(v), "" if v.start is None else str(v.start),
                        v.description or "") for v in md.modelVariables]


def listing(path: str | Path, run_values: Mapping[str, float] | None = None,
            causalities: Sequence[str] = ("parameter", "input", "output")) -> str:
    """The text ``--list-params`` prints for the FMU at ``path``.

    ``run_values`` (name -> value) adds a column with what a scenario sets instead of the start value.
    """
    desc = describe_fmu(path)
    md = desc.md
    rows = variable_rows(path)
    kinds = ", ".join("CS" if k == "CoSimulation" else "ME" for k in desc.interfaces)
    ident = next(iter(desc.identifiers.values()))
    lines = [f"{path}: {md.modelName} ({ident}, FMI {md.fmiVersion}, {kinds})"]
    if md.description:
        lines.append(f"  {md.description}")
    if run_values:
        lines.append("  'this run': the value the scenario sets (gain preset, nominal model, initial state, --set)")
    for causality, heading in SECTIONS:
        if causality not in causalities:
            continue
        part = [r for r in rows if r.causality == causality]
        if not part:
            continue
        w_name = max(len("name"), *(len(r.name) for r in part))
        w_unit = max(len("unit"), *(len(r.unit) for r in part))
        w_start = max(len("start"), *(len(r.start) for r in part))
        w_type = max(7, *(len(r.type) for r in part))
        runs = {r.name: _shown(run_values[r.name]) for r in part if run_values and r.name in run_values}
        w_run = max(len("this run"), *(len(v) for v in runs.values())) if runs else 0
        run_head = f"{'this run':>{w_run}}  " if runs else ""
        head = f"  {'name':<{w_name}}  {'type':<{w_type}}  {'unit':<{w_unit}}  {'start':>{w_start}}  "
        lines += ["", f"{heading}:", f"{head}{run_head}description"]
        for r in part:
            run_col = f"{runs.get(r.name, ''):>{w_run}}  " if runs else ""
            lines.append(f"  {r.name:<{w_name}}  {r.type:<{w_type}}  {r.unit or '-':<{w_unit}}  {r.start:>{w_start}}  "
                         f"{run_col}{r.description}")
    return "\n".join(lines)


def _shown(value: Any) -> str:
    """A value a run sets, as the listing shows it (``1.2``, ``true``, ``hello``, ``1 2 3``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return f"{value:g}"
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, (list, tuple)):
        return " ".join(_shown(v) for v in value)
    return str(value)
