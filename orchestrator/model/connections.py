"""The wiring of a co-simulation: connections, matched by signal name and checked before anything runs.

A :class:`Connection` feeds one input from one output, ``dst.dst_var := gain * src.src_var + offset``.
:func:`match_by_name` wires every input to the single output of the same name (our names, aliases
applied) in another component; :func:`check_connections` refuses impossible plans with one line and
returns the inputs left open.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..errors import PlanError
from ..suggest import near_names
from .mapping import ComponentView


@dataclasses.dataclass(frozen=True)
class Connection:
    """``dst.dst_var := gain * src.src_var + offset`` at every exchange (the FMUs' own variable names)."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0

    def __str__(self) -> str:
        lin = "" if (self.gain, self.offset) == (1.0, 0.0) else f" (x{self.gain:g} {self.offset:+g})"
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}{lin}"


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def match_by_name(views: Mapping[str, ComponentView]) -> list[Connection]:
    """Every input fed by the single output of the same name (our names) in another component.

    The connection carries the combined transformation: dst_real = (our - o_d) / f_d with
    our = f_s * src_real + o_s.
    """
    outputs: dict[str, list[tuple[str, str]]] = {}
    for name, view in views.items():
        for ours, real in view.names("output").items():
            outputs.setdefault(ours, []).append((name, real))
    conns = []
    for name, view in views.items():
        for ours, real in view.names("input").items():
            src = [s for s in outputs.get(ours, []) if s[0] != name]
            if len(src) > 1:
                raise PlanError(f"input {name}.{ours} matches outputs of several components "
                                f"({', '.join(s for s, _ in src)}); declare the connection explicitly")
            if src:
                (sc, sv), (fd, od) = src[0], view.transform(real)
                fs, os_ = views[sc].transform(sv)
                conns.append(Connection(sc, sv, name, real, fs / fd, (os_ - od) / fd))
    return conns


def _check_units(views: Mapping[str, ComponentView], c: Connection, sv: object, dv: object) -> None:
    """Refuse a connection between different units unless a conversion is stated (a mapping, a gain/offset)."""
    su, du = getattr(sv, "unit", None), getattr(dv, "unit", None)
    stated = (c.gain, c.offset) != (1.0, 0.0) or views[c.src].ours(c.src_var) != c.src_var \
        or views[c.dst].ours(c.dst_var) != c.dst_var
    if su and du and su != du and not stated:
        raise PlanError(f"connection {c.src}.{c.src_var} [{su}] -> {c.dst}.{c.dst_var} [{du}]: the units differ; "
                        "state the conversion in a mapping (--map, --alias) or as an SSD LinearTransformation")


def check_connections(views: Mapping[str, ComponentView], connections: Sequence[Connection]) -> list[str]:
    """Raise :class:`PlanError` with one line for the first impossible connection; return the open inputs."""
    fed: dict[tuple[str, str], Connection] = {}
    for c in connections:
        for comp in (c.src, c.dst):
            if comp not in views:
                raise PlanError(f"connection {c}: no component named '{comp}' (components: {', '.join(views)})")
        if c.src == c.dst:
            raise PlanError(f"connection {c}: a component cannot feed itself")
        # FMPy ModelVariables (untyped), or None: the loop below raises for a None
        sv: Any = views[c.src].real_variables.get(c.src_var)
        dv: Any = views[c.dst].real_variables.get(c.dst_var)
        for v, comp, var in ((sv, c.src, c.src_var), (dv, c.dst, c.dst_var)):
            if v is None:
                near = near_names(var, views[comp].real_variables)
                hint = f"; did you mean {', '.join(near)}?" if near else ""
                raise PlanError(f"connection {c}: {comp} has no variable named '{var}'{hint}")
        if sv.causality != "output":
            raise PlanError(f"connection {c}: {c.src}.{c.src_var} is {_a(sv.causality)}, not an output")
        if dv.causality != "input":
            raise PlanError(f"connection {c}: {c.dst}.{c.dst_var} is {_a(dv.causality)}, not an input")
        if sv.type != "Real" or dv.type != "Real":
            raise PlanError(f"connection {c}: only Real-to-Real connections are supported ({sv.type} -> {dv.type})")
        if not (math.isfinite(c.gain) and math.isfinite(c.offset)):
            raise PlanError(f"connection {c}: gain and offset must be finite")
        _check_units(views, c, sv, dv)
        key = (c.dst, c.dst_var)
        if key in fed:
            raise PlanError(f"input {c.dst}.{c.dst_var} is connected twice ({fed[key]} and {c})")
        fed[key] = c
    return [f"{n}.{v}" for n, view in views.items() for v in view.names("input").values() if (n, v) not in fed]
