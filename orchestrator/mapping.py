"""Variable mappings for third-party FMUs: their names and units presented under ours.

A mapping file has one line per variable::

    # component.our_name = their_name [factor [offset]]      with  our = factor * their + offset
    plant.x     = position[1]
    plant.psi   = position[3]   pi/180        # their heading is in degrees
    plant.r     = velocity[3]   pi/180
    plant.tau_u = force[1]
    plant.psi0  = initialPosition[3] pi/180

Factors and offsets are numbers or simple expressions in ``pi`` (no ``eval``).  The master
(:class:`orchestrator.master.CoSimulation`, argument ``aliases``) then matches connections,
sets parameters and records columns under our names, and puts the combined linear
transformation on each connection (an N/E swap is two lines, a sign flip a factor of -1).
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

from .errors import ScenarioError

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
            parts = rhs.split()
            theirs = parts[0]
            factor = number(parts[1]) if len(parts) > 1 else 1.0
            offset = number(parts[2]) if len(parts) > 2 else 0.0
            if len(parts) > 3:
                raise ValueError
        except (ValueError, IndexError, SyntaxError):
            raise ScenarioError(f"{where}, line {no}: cannot read {raw.strip()!r} "
                           "(expected 'component.our_name = their_name [factor [offset]]')") from None
        if ours in out.get(comp, {}):
            raise ScenarioError(f"{where}, line {no}: {comp}.{ours} is mapped twice")
        out.setdefault(comp, {})[ours] = (theirs, factor, offset)
    return out


def load_mapping(path: str | Path) -> Aliases:
    """Read a mapping file."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"mapping file {p}: no such file")
    return parse_mapping(p.read_text(), str(p))
