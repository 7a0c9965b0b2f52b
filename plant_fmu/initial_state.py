"""Scenario constants of the paper that are not vehicle parameters (Herman 2025, §5.4).

The paper gives the start only as "p_d0 = [0.7, 0.7]"; docs/design.md A14 reads it as the
vehicle's initial position, with nu(0) = 0, and psi0 = pi/4 (the heading of the linear path), which
fits the paper best for BS-IQV (docs/paper/report.md, difference 2; the baselines fit better from
psi0 = 0).  This is the one place that says so.
"""

import math

#: [x0, y0, psi0, u0, v0, r0] in [m, m, rad, m/s, m/s, rad/s] (ambiguity A14).
PAPER_INITIAL_STATE = (0.7, 0.7, math.pi / 4, 0.0, 0.0, 0.0)
