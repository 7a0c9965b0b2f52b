"""Parameter overrides (``--set [COMP.]NAME=VALUE``), parsed once where they enter.

A run's overrides are a mapping ``name -> value`` (:attr:`orchestrator.model.scenario.Scenario.overrides`):
``name`` is ``comp.var`` or a bare ``var`` (which the plan resolves to the one component that has a
parameter or input of that name), ``value`` a float, or the text itself when it is not a number (only
a String variable takes that; the plan says so otherwise).  The command line, scenario files
(``"sets": ["controller.k=1.2"]`` or ``"overrides": {"controller.k": 1.2}``), campaign files and
factors all produce this mapping; nothing downstream splits ``"comp.var=value"`` strings again.

:func:`format_override` writes an entry back as ``--set`` text that reads back to the same double.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from ..errors import ScenarioError

#: an override's value: a number, or the text for a String variable
OverrideValue = float | str


class OverrideError(ScenarioError):
    """A ``--set`` that cannot be applied: ``str(exc)`` is ``--set 'TEXT': REASON``.

    ``name`` is the entry's name as written (``comp.var`` or ``var``) and ``reason`` the part after the
    colon, so that a campaign can name the factor that wrote the entry instead of the entry.
    """

    def __init__(self, name: str, text: str, reason: str, where: str = "--set") -> None:
        super().__init__(f"{where} {text!r}: {reason}")
        self.name, self.text, self.reason = name, text, reason


def parse_value(text: str) -> OverrideValue:
    """``1.2`` -> 1.2; a text that is not a number stays text (a String variable may take it), and so does an
    integer beyond 2**53 in magnitude (a 64-bit integer variable takes it exactly; a double would round it)."""
    try:
        value = float(text)
    except ValueError:
        return text
    digits = text.strip().lstrip("+-")
    if digits.isdigit() and abs(value) > 2.0 ** 53:
        return text.strip()
    return value


def parse_override(text: str, where: str = "--set") -> tuple[str, OverrideValue]:
    """``"controller.k=1.2"`` -> ``("controller.k", 1.2)``; one line naming the entry if malformed."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"{where} {text!r}: expected name=value")
    name, value = text.split("=", 1)
    name = name.strip()
    if not name:
        raise ScenarioError(f"{where} {text!r}: expected name=value (the name is empty)")
    return name, parse_value(value.strip())


def parse_overrides(items: Iterable[str], where: str = "--set") -> dict[str, OverrideValue]:
    """Several ``name=value`` texts as one mapping; a name given twice with two values is refused."""
    out: dict[str, OverrideValue] = {}
    for text in items:
        name, value = parse_override(text, where)
        if name in out and not same_value(out[name], value):
            raise OverrideError(name, text, f"{name} is set twice (to {format_value(out[name])} and "
                                f"{format_value(value)}); give it once", where)
        out[name] = value
    return out


def same_value(a: OverrideValue, b: OverrideValue) -> bool:
    """Equal values (NaN equals NaN: two NaNs are one entry, not a conflict)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def format_value(value: OverrideValue) -> str:
    """A value as ``--set`` text that reads back to the same double: ``20`` for 20.0, else ``repr`` (``1.2``)."""
    if isinstance(value, str):
        return value
    if value.is_integer() and abs(value) < 2.0 ** 53 and not (value == 0.0 and math.copysign(1.0, value) < 0):
        return str(int(value))
    return repr(value)


def format_override(name: str, value: OverrideValue) -> str:
    """``("controller.k", 1.2)`` -> ``"controller.k=1.2"``."""
    return f"{name}={format_value(value)}"


def overrides_from_data(data: object, where: str) -> dict[str, OverrideValue]:
    """The ``overrides`` of a scenario file: a mapping ``name -> number or text`` (checked), one line if not."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: overrides must be a mapping like {{\"controller.k\": 1.2}}, not {data!r}")
    out: dict[str, OverrideValue] = {}
    for name, value in data.items():
        if not isinstance(name, str) or not name.strip():
            raise ScenarioError(f"{where}: overrides: {name!r} is not a variable name")
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ScenarioError(f"{where}: overrides: {name} = {value!r} must be a number or a text")
        out[name.strip()] = float(value) if isinstance(value, (int, float)) else value
    return out
