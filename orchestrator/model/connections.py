"""The wiring of a co-simulation: connections, matched by signal name and checked before anything runs.

A :class:`Connection` feeds one input from one output, ``dst.dst_var := gain * src.src_var + offset``.
:func:`match_by_name` wires every input to the single output of the same name (our names, aliases
applied) in another component; :func:`check_connections` refuses impossible plans with one line and
returns the inputs left open.

Types: an output feeds an input of the same FMI type and shape (an FMI 2 Real is an FMI 3 Float64);
numbers of different types (Integer -> Real, Real -> Integer, Float32 -> Float64, ...) only with a stated
conversion (a gain or offset, an SSD LinearTransformation, ``Connection(..., convert=True)``); Boolean,
String and Binary only to their own type.

Units (FMI 2.0 section 2.2.2, FMI 3.0 section 2.4.3): where both ends declare a unit and the units
differ, the FMUs' ``UnitDefinitions`` decide.  Units of different base-unit exponents never connect;
otherwise the conversion dst = k * src + c follows from the two definitions, and the connection's
transformation (its gain, from a mapping or a LinearTransformation) must state it: its gain must be
k or -k (a sign flip is an axis convention), and its offset c where the units have one.  A plain
renaming between different units (``plant.psi = position[3]`` with degrees into radians) is refused
with one line naming both units and the factor; so is a wrong factor.  Units that have no ``BaseUnit``
cannot be compared: a connection between two such units of different names needs a stated conversion.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..errors import PlanError
from ..fmu.values import fmi_type, is_numeric, same_type, shape_of, unit_conversion, unit_of
from ..suggest import near_names
from .mapping import ComponentView

#: relative tolerance of a stated unit factor against the one the unit definitions give
UNIT_FACTOR_RTOL = 1e-9


@dataclasses.dataclass(frozen=True)
class Connection:
    """``dst.dst_var := gain * src.src_var + offset`` at every exchange (the FMUs' own variable names).

    ``convert`` states a conversion between numeric types even where gain and offset are 1 and 0 (an
    Integer output into a Real input; an SSD LinearTransformation sets it).
    """

    src: str
    src_var: str
    dst: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0
    convert: bool = False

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


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=UNIT_FACTOR_RTOL, abs_tol=1e-300)


def _check_units(views: Mapping[str, ComponentView], c: Connection, sv: object, dv: object) -> None:
    """Refuse a connection whose transformation does not convert the source's unit into the input's (module doc)."""
    su, du = unit_of(sv), unit_of(dv)
    if not su or not du:
        return
    ds, dd = views[c.src].units.get(su), views[c.dst].units.get(du)
    if su == du and (ds is None or dd is None or ds == dd):
        return
    head = f"connection {c.src}.{c.src_var} [{su}] -> {c.dst}.{c.dst_var} [{du}]"
    stated = (c.gain, c.offset) != (1.0, 0.0)
    if ds is None or dd is None:
        if stated:
            return  # nothing to check it against: the stated conversion stands
        which = " and ".join(f"[{u}]" for u, d in ((su, ds), (du, dd)) if d is None)
        raise PlanError(f"{head}: the units differ and {which} has no BaseUnit definition, so the conversion "
                        "cannot be checked; state it in a mapping (--map, --alias) or as an SSD LinearTransformation")
    conv = unit_conversion(ds, dd)
    if conv is None:
        raise PlanError(f"{head}: the units differ ({su} is {ds.describe()}, {du} is {dd.describe()}); no factor "
                        "converts one into the other")
    k, off = conv
    if _close(k, 1.0) and off == 0.0:
        return  # the same unit under another name (N.m and J): any gain is a convention, as between equal units
    if off == 0.0:
        ok = _close(abs(c.gain), abs(k))
    else:
        ok = _close(c.gain, k) and math.isclose(c.offset, off, rel_tol=UNIT_FACTOR_RTOL, abs_tol=1e-12)
    if ok:
        return
    need = f"factor {k:.10g}" + (f" and offset {off:.10g}" if off else "")
    if not stated:
        raise PlanError(f"{head}: the units differ; [{su}] -> [{du}] needs {need}, and the connection states "
                        "none (a plain renaming); give it in the mapping (--map, --alias: our = factor * their) or "
                        "as an SSD LinearTransformation")
    raise PlanError(f"{head}: the stated factor {c.gain:.10g}" + (f" and offset {c.offset:.10g}" if c.offset else "")
                    + f" does not convert [{su}] into [{du}], which needs {need} (or -{k:.10g}: a sign flip)")


def _check_types(c: Connection, sv: object, dv: object) -> None:
    """Same FMI type and shape, or numbers with a stated conversion (module docstring)."""
    try:
        st, dt = fmi_type(sv), fmi_type(dv)
    except ValueError as exc:
        raise PlanError(f"connection {c}: {exc}") from None
    ss, ds = shape_of(sv), shape_of(dv)
    if ss != ds:
        shown = lambda s: "x".join(map(str, s)) or "scalar"  # noqa: E731
        raise PlanError(f"connection {c}: the shapes differ ({shown(ss)} -> {shown(ds)})")
    stated = c.convert or (c.gain, c.offset) != (1.0, 0.0)
    if same_type(st.name, dt.name):
        if stated and not is_numeric(st):
            raise PlanError(f"connection {c}: a {st.name} takes no gain or offset")
        return
    if not (is_numeric(st) and is_numeric(dt)):
        raise PlanError(f"connection {c}: {st.name} -> {dt.name}: the types differ, and only numbers convert")
    if not stated:
        raise PlanError(f"connection {c}: {st.name} -> {dt.name}: the types differ; state the conversion (a gain, an "
                        "SSD LinearTransformation, or Connection(..., convert=True))")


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
        _check_types(c, sv, dv)
        if not (math.isfinite(c.gain) and math.isfinite(c.offset)):
            raise PlanError(f"connection {c}: gain and offset must be finite")
        _check_units(views, c, sv, dv)
        key = (c.dst, c.dst_var)
        if key in fed:
            raise PlanError(f"input {c.dst}.{c.dst_var} is connected twice ({fed[key]} and {c})")
        fed[key] = c
    return [f"{n}.{v}" for n, view in views.items() for v in view.names("input").values() if (n, v) not in fed]
