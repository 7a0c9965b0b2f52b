"""What the three tracking controllers (BS-IQV, GISMC, ADSMC) share.

Every control law is a class with the same shape, so that a reader who knows
one can read the others and the FMU wrapper (:mod:`controller_fmu.controller_slave`)
serves all three:

``GAINS``     gain names (FMU parameters, paper symbols), with ``GAIN_UNITS``/``GAIN_DOC``
``OPTIONS``   ``{name: (default, description)}`` integer switches (e.g. ``delta_sign``)
``STATES``    names of the internal states (integrals, adaptive estimates)
``MONITORS``  names of extra outputs a user looks at (``x_e``, ``y_e``, ``S1``, ...), with ``MONITOR_UNITS``
``__init__(nominal, gains, W=0.2, s23=1, **options)``  precompute everything constant
``initial_state()``  the state at t = 0
``step(meas, ref, state, h) -> (tau_u, tau_r, new_state, monitors)``
    the command for the interval [t_k, t_k + h] from the sample at t_k, the
    state advanced to t_k + h (explicit Euler of the controller's own ODEs,
    the zero-order-hold discretisation of a sampled controller), and the
    monitor values at t_k.  ``meas = (x, y, psi, u, v, r)``,
    ``ref = (x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot)``.

Laws are pure: ``step`` reads nothing but its arguments and the constants
fixed at construction, so the FMU and an in-process loop give identical
numbers.  The hot path uses floats, not numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

MEAS_NAMES = ("x", "y", "psi", "u", "v", "r")
MEAS_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")
REF_NAMES = ("x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot")
REF_UNITS = ("m", "m", "m/s", "m/s", "m/s2", "m/s2")
REF_DOC = ("desired x position", "desired y position", "desired x velocity", "desired y velocity",
           "desired x acceleration", "desired y acceleration")


class Reference(NamedTuple):
    """Desired position and its first two time derivatives (earth frame)."""

    x_d: float
    y_d: float
    xd_dot: float
    yd_dot: float
    xd_ddot: float
    yd_ddot: float


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (ambiguity A15)."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def body_errors(meas: Any, ref: Any) -> tuple[float, float]:
    """Body-frame position errors [x_e, y_e] = J1^T(psi)(eta1 - eta1d) (paper §5.4, eq. 27) [m]."""
    c, s = math.cos(meas[2]), math.sin(meas[2])
    ex, ey = meas[0] - ref[0], meas[1] - ref[1]
    return c * ex + s * ey, -s * ex + c * ey


def check_gains(names: tuple[str, ...], gains: Mapping[str, float], law: str) -> dict[str, float]:
    """All ``names`` present and finite; returns them as floats (``ValueError`` names the culprit)."""
    out = {}
    for n in names:
        if n not in gains:
            raise ValueError(f"{law}: gain {n} missing")
        val = float(gains[n])
        if not math.isfinite(val):
            raise ValueError(f"{law}: gain {n} = {val!r} is not finite")
        out[n] = val
    return out


def check_setup(law: Any, gains: Mapping[str, float], W: float, s23: int, options: Mapping[str, int],
                positive: tuple[str, ...], nonnegative: tuple[str, ...],
                allowed: Mapping[str, Any] | None = None) -> tuple[dict[str, float], float, int, dict[str, int]]:
    """Validate what every law's ``__init__`` receives; ``ValueError`` names the culprit.

    ``positive``/``nonnegative`` list gains that must be > 0 / >= 0.  ``allowed`` maps an
    option to its admissible integers (a tuple, or a ``range``); options not listed take 0 or 1.
    Returns (gains as floats, W, s23, options with defaults filled in).
    """
    title = law.TITLE
    g = check_gains(law.GAINS, gains, title)
    for name in positive:
        if not g[name] > 0.0:
            raise ValueError(f"{title}: gain {name} = {g[name]!r} must be > 0")
    for name in nonnegative:
        if not g[name] >= 0.0:
            raise ValueError(f"{title}: gain {name} = {g[name]!r} must be >= 0")
    W = float(W)
    if not (math.isfinite(W) and W >= 0.0):
        raise ValueError(f"{title}: W = {W!r} must be a finite number >= 0")
    if s23 not in (1, -1):
        raise ValueError(f"{title}: s23 = {s23!r} must be +1 or -1")
    opts = {name: default for name, (default, _doc) in law.OPTIONS.items()}
    for name, val in options.items():
        if name not in law.OPTIONS:
            raise ValueError(f"{title}: unknown option {name!r} (have {', '.join(law.OPTIONS)})")
        opts[name] = val
    for name, val in opts.items():
        vals = (allowed or {}).get(name, (0, 1))
        ok = not isinstance(val, bool) and isinstance(val, (int, float)) and int(val) == val and int(val) in vals
        if not ok:
            what = (f"an integer in {vals.start}..{vals.stop - 1}" if isinstance(vals, range)
                    else f"one of {', '.join(map(str, vals))}")
            raise ValueError(f"{title}: option {name} = {val!r} must be {what}")
        opts[name] = int(val)
    return g, W, int(s23), opts
