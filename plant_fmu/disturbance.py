"""The paper's external disturbance (Herman 2025, §5.4), added to tau in eq. (2).

    f_u(t) = 15 + 3 sin(0.05 t)            [N]
    f_v(t) = 5 sin(0.02 t) - 1.5 cos(0.01 t) [N]
    f_r(t) = 5 sin(0.02 t) + cos(0.04 t)     [N m]

Signs per docs/design.md §2.3 and ambiguity A5 (f_u = +15 N pushes forward: solid;
the leading signs of f_v and f_r are weakly supported).  The same f_d acts on both vehicles.
"""

from __future__ import annotations

import math


def paper_disturbance(t: float, scale: float = 1.0) -> tuple[float, float, float]:
    """(f_u, f_v, f_r) at time ``t``, multiplied by ``scale`` (0 switches it off)."""
    return (scale * (15.0 + 3.0 * math.sin(0.05 * t)),
            scale * (5.0 * math.sin(0.02 * t) - 1.5 * math.cos(0.01 * t)),
            scale * (5.0 * math.sin(0.02 * t) + math.cos(0.04 * t)))
