"""Variable mappings for third-party FMUs: their names and units presented under ours.

A mapping file has one line per variable::

    # component.our_name = their_name [factor [offset]]      with  our = factor * their + offset
    plant.x     = position[1]
    plant.psi   = position[3]   pi/180        # their heading is in degrees
    plant.r     = velocity[3]   pi/180
    plant.tau_u = force[1]
    plant.psi0  = initialPosition[3] pi/180

Factors and offsets are numbers or simple expressions in ``pi`` (no ``eval``).  A
:class:`ComponentView` presents one FMU's variables under our names; the scenario layer and the
master (:class:`orchestrator.cosim.master.CoSimulation`, argument ``aliases``) both use it, so that
connections are matched, parameters set and columns recorded under our names, with the combined
linear transformation on each connection (an N/E swap is two lines, a sign flip a factor of -1).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..fmu.values import UnitDef
from ..suggest import near_names
from ..user_files import read_user_text

#: component -> {our name: (their name, factor, offset)} with our = factor * their + offset
Aliases = dict[str, dict[str, tuple[str, float, float]]]


def number(text: str) -> float:
    """A number or a simple arithmetic expression in ``pi`` (``pi/4``, ``-3*pi/4``), without eval."""
    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            return -ev(node.operand) if isinstance(node.op, ast.USub) else ev(node.operand)
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            a, b = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Div):
                return a / b if b else math.nan
            return {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}[type(node.op)]
        raise ValueError(text)
    return ev(ast.parse(text.strip(), mode="eval"))


def parse_mapping(text: str, where: str = "<mapping>") -> Aliases:
    """Parse mapping lines (see the module docstring)."""
    out: Aliases = {}
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            lhs, rhs = (part.strip() for part in line.split("=", 1))
            comp, ours = lhs.split(".", 1)
            if not (comp.isidentifier() and ours and not any(c.isspace() for c in ours)):
                raise ValueError   # e.g. a JSON file given as the mapping
            parts = rhs.split()
            theirs = parts[0]
            factor = number(parts[1]) if len(parts) > 1 else 1.0
            offset = number(parts[2]) if len(parts) > 2 else 0.0
            if len(parts) > 3:
                raise ValueError
        except (ValueError, IndexError, SyntaxError):
            shown = raw.strip() if len(raw.strip()) <= 60 else raw.strip()[:57] + "..."
            raise ScenarioError(f"{where}, line {no}: cannot read {shown!r} "
                           "(expected 'component.our_name = their_name [factor [offset]]')") from None
        if ours in out.get(comp, {}):
            raise ScenarioError(f"{where}, line {no}: {comp}.{ours} is mapped twice")
        out.setdefault(comp, {})[ours] = (theirs, factor, offset)
    return out


def load_mapping(path: str | Path) -> Aliases:
    """Read a mapping file."""
    return parse_mapping(read_user_text(path, "mapping file"), str(path))


def merge_aliases(*tables: Aliases) -> Aliases:
    """Later tables win per (component, our name)."""
    out: Aliases = {}
    for table in tables:
        for comp, entries in table.items():
            out.setdefault(comp, {}).update(entries)
    return out


class ComponentView:
    """One FMU's variables under our names: the aliases of one component applied to its description.

    Parameters
    ----------
    variables : mapping their name -> FMPy ModelVariable
        The FMU's variables (``FmuDescription.variables``).
    aliases : mapping our name -> (their name, factor, offset), optional
        With our = factor * their + offset.
    where : str
        Names the component in error messages.
    source : str
        Names the FMU file in error messages.
    units : mapping unit name -> UnitDef, optional
        The FMU's unit definitions (:attr:`orchestrator.fmu.FmuDescription.units`), for the unit checks of
        :func:`orchestrator.model.connections.check_connections`.
    """

    def __init__(self, variables: Mapping[str, Any], aliases: Mapping[str, tuple[str, float, float]] | None = None,
                 where: str = "component", source: str = "the FMU", units: Mapping[str, UnitDef] | None = None) -> None:
        self.units: dict[str, UnitDef] = dict(units or {})
        self.real_variables = dict(variables)
        self.aliases = dict(aliases or {})
        for ours, (theirs, factor, offset) in self.aliases.items():
            if theirs not in self.real_variables:
                near = near_names(theirs, self.real_variables)
                hint = f"; did you mean {', '.join(near)}?" if near else ""
                raise ScenarioError(f"mapping {where}.{ours} = {theirs}: {source} has no variable '{theirs}'{hint}")
            if not (math.isfinite(factor) and math.isfinite(offset)) or factor == 0.0:
                raise ScenarioError(f"mapping {where}.{ours} = {theirs}: factor must be finite and non-zero, "
                                    "offset finite")
        self._ours_of = {theirs: ours for ours, (theirs, _, _) in self.aliases.items()}
        #: our name -> variable (aliased names and the FMU's own names that carry no alias)
        self.variables = {self._ours_of.get(n, n): v for n, v in self.real_variables.items()}

    def renamed(self, real: str) -> bool:
        """Whether the FMU's variable ``real`` is presented under another (our) name."""
        return real in self._ours_of and self._ours_of[real] != real

    def real(self, ours: str) -> str:
        """The FMU's name of our variable ``ours``."""
        return self.aliases[ours][0] if ours in self.aliases else ours

    def ours(self, real: str) -> str:
        """Our name of the FMU's variable ``real``."""
        return self._ours_of.get(real, real)

    def transform(self, real: str) -> tuple[float, float]:
        """(factor, offset) with our = factor * real + offset for the FMU's variable ``real``."""
        ours = self._ours_of.get(real)
        if ours is None:
            return 1.0, 0.0
        _, factor, offset = self.aliases[ours]
        return factor, offset

    def names(self, causality: str) -> dict[str, str]:
        """{our name: the FMU's name} of the variables of one causality."""
        return {self.ours(n): n for n, v in self.real_variables.items() if v.causality == causality}

    def has(self, names: Iterable[str], causality: str) -> bool:
        """All ``names`` (ours) exist with that causality."""
        return all(n in self.variables and self.variables[n].causality == causality for n in names)

    def starts(self, names: Iterable[str]) -> dict[str, float]:
        """Start values of our variables ``names`` that have one, in our units."""
        out = {}
        for n in names:
            v = self.variables.get(n)
            if v is not None and v.start is not None and v.type in ("Real", "Integer", "Enumeration"):
                factor, offset = self.transform(v.name)
                out[n] = factor * float(v.start) + offset
        return out

    def to_real(self, values: Mapping[str, float]) -> dict[str, float]:
        """Values given under our names and units -> the FMU's names and units (their = (our - o) / f)."""
        out = {}
        for ours, value in values.items():
            if ours in self.aliases:
                theirs, factor, offset = self.aliases[ours]
                out[theirs] = (value - offset) / factor
            else:
                out[ours] = value
        return out
