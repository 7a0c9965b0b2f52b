"""Desired trajectories of the paper (Herman 2025, eqs. 56-57) with their first two derivatives.

``linear``:  p_d(t) = [0.2 t, 0.2 t]                                           (eq. 56, T = 80 s)
``complex``: p_d(t) = [0.2 t, 2 sin(0.02 t) + 0.7 cos(0.03 t) - 0.3 sin(0.1 t)]  (eq. 57, T = 120 s)

The last operator of eq. (57) is a "-" lost in the text extraction (docs/design.md §2.3).
A user offset (x_off, y_off) and a time shift t_start (the path is p_d(t - t_start)) are
applied on top; both are zero in the paper.
"""

from __future__ import annotations

import math

from .common import Reference

TRAJECTORIES = ("linear", "complex")
#: paper's final times [s] (§5.4)
FINAL_TIME = {"linear": 80.0, "complex": 120.0}


def linear(t: float) -> Reference:
    """Eq. (56): straight line at 0.2*sqrt(2) m/s, heading pi/4."""
    return Reference(0.2 * t, 0.2 * t, 0.2, 0.2, 0.0, 0.0)


def complex_path(t: float) -> Reference:
    """Eq. (57): x at 0.2 m/s, y a sum of three sinusoids."""
    y = 2.0 * math.sin(0.02 * t) + 0.7 * math.cos(0.03 * t) - 0.3 * math.sin(0.1 * t)
    yd = 0.04 * math.cos(0.02 * t) - 0.021 * math.sin(0.03 * t) - 0.03 * math.cos(0.1 * t)
    ydd = -0.0008 * math.sin(0.02 * t) - 0.00063 * math.cos(0.03 * t) + 0.003 * math.sin(0.1 * t)
    return Reference(0.2 * t, y, 0.2, yd, 0.0, ydd)


def path_at(trajectory: int, t: float, t_start: float = 0.0, x_off: float = 0.0, y_off: float = 0.0) -> Reference:
    """The path number ``trajectory`` (0 linear, 1 complex; the reference FMU's parameter) at time ``t``."""
    r = linear(t - t_start) if trajectory == 0 else complex_path(t - t_start)
    return Reference(r.x_d + x_off, r.y_d + y_off, *r[2:])


def reference(kind: str, t: float, t_start: float = 0.0, x_off: float = 0.0, y_off: float = 0.0) -> Reference:
    """The desired trajectory ``kind`` ('linear' or 'complex') at time ``t``."""
    if kind not in TRAJECTORIES:
        raise KeyError(kind)
    return path_at(TRAJECTORIES.index(kind), t, t_start, x_off, y_off)
