"""A stop the user asks for: ``--stop-on 'COMP.VAR>VALUE'`` ends a run cleanly when an output meets a condition.

``COMP.VAR`` alone stops when the output is true (a Boolean, or a number other than 0); with a comparison
(``<``, ``<=``, ``>``, ``>=``, ``==``, ``!=``) and a number it stops when the comparison holds.  The master
checks it after every communication step; the run ends there like a run an FMU ends itself: that row
kept, complete, exit 0 (:attr:`orchestrator.cosim.master.StopReason.STOP_CONDITION`).
"""

from __future__ import annotations

import dataclasses
import math
import operator
import re
from collections.abc import Callable
from typing import Any

from ..errors import ScenarioError

__all__ = ["StopCondition", "parse_stop_condition"]

_OPS: dict[str, Callable[[Any, Any], bool]] = {"<=": operator.le, ">=": operator.ge, "==": operator.eq,
                                               "!=": operator.ne, "<": operator.lt, ">": operator.gt}
_PATTERN = re.compile(r"^\s*([A-Za-z_][\w]*)\.(\S+?)\s*(?:(<=|>=|==|!=|<|>)\s*(\S+))?\s*$")


@dataclasses.dataclass(frozen=True)
class StopCondition:
    """``component.variable [op value]``: true when the output is true, or when ``output op value`` holds."""

    component: str
    variable: str
    op: str | None = None
    value: float | None = None

    def holds(self, x: Any) -> bool:
        """Whether the condition holds for the output's current value ``x``."""
        if self.op is None:
            return bool(x)
        return bool(_OPS[self.op](float(x), self.value))

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}" + (f" {self.op} {self.value:g}" if self.op else "")


def parse_stop_condition(text: str, where: str = "--stop-on") -> StopCondition:
    """``"plant.x>10"`` -> ``StopCondition("plant", "x", ">", 10.0)``; one line if it cannot be read."""
    m = _PATTERN.match(text or "")
    if m is None:
        raise ScenarioError(f"{where} {text!r}: expected COMP.VAR (stops when it is true) or COMP.VAR<OP>NUMBER "
                            f"with OP one of {', '.join(_OPS)}")
    comp, var, op, value = m.groups()
    number = None
    if op is not None:
        try:
            number = float(value)
        except ValueError:
            raise ScenarioError(f"{where} {text!r}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ScenarioError(f"{where} {text!r}: the value must be finite")
    return StopCondition(comp, var, op, number)
