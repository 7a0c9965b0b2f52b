"""Signal names and the kinematics the tracking laws share: reference speed and heading, tracking errors.

The contract every law follows is in :mod:`controller_fmu.contract`; this module holds what the
laws compute alike.  :func:`reference_kinematics` and :func:`tracking_errors` are written once here
for the two sliding-mode baselines (GISMC, ADSMC, docs/design.md §5.2 and §6); they are kernels of
the compiled path (:mod:`plant_fmu.compiled`), callable from Python as well.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ._plant import jit

MEAS_NAMES = ("x", "y", "psi", "u", "v", "r")
MEAS_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")
MEAS_DOC = ("measured x position", "measured y position", "measured heading", "measured surge velocity",
            "measured sway velocity", "measured yaw rate")
REF_NAMES = ("x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot")
REF_UNITS = ("m", "m", "m/s", "m/s", "m/s2", "m/s2")
REF_DOC = ("desired x position", "desired y position", "desired x velocity", "desired y velocity",
           "desired x acceleration", "desired y acceleration")

#: u_r^2 below this is a standstill reference (zero-speed guard) [m^2/s^2]
SPEED2_EPS = 1e-12


class Measurement(NamedTuple):
    """The plant's pose (earth frame) and body velocity, as sampled at t_k."""

    x: float
    y: float
    psi: float
    u: float
    v: float
    r: float


class Reference(NamedTuple):
    """Desired position and its first two time derivatives (earth frame)."""

    x_d: float
    y_d: float
    xd_dot: float
    yd_dot: float
    xd_ddot: float
    yd_ddot: float


class ReferenceKinematics(NamedTuple):
    """Speed, heading and yaw rate of the desired point and their derivatives (docs/design.md §5.2)."""

    u_r: float          #: sqrt(xd_dot^2 + yd_dot^2) [m/s]
    psi_r: float        #: atan2(yd_dot, xd_dot) [rad]; the current heading for a standstill reference
    r_r: float          #: (xd_dot yd_ddot - yd_dot xd_ddot) / u_r^2 [rad/s]
    u_r_dot: float      #: (xd_dot xd_ddot + yd_dot yd_ddot) / u_r [m/s^2]
    u_r_ddot: float     #: (xd_ddot^2 + yd_ddot^2 - u_r_dot^2) / u_r [m/s^3] (jerk-free reference)
    r_r_dot: float      #: -2 r_r u_r_dot / u_r [rad/s^2] (jerk-free reference)
    r_r_ddot: float     #: its derivative, -2 ((r_r_dot u_r_dot + r_r u_r_ddot)/u_r - r_r u_r_dot^2/u_r^2)
    moving: bool        #: u_r^2 > SPEED2_EPS; when False every rate above is 0


class TrackingErrors(NamedTuple):
    """Body-frame position errors, the wrapped heading error and their rates (docs/design.md §5.2)."""

    x_e: float          #: [x_e, y_e] = J1^T(psi)([x, y] - [x_d, y_d]) (eq. 27) [m]
    y_e: float
    psi_e: float        #: wrap(psi - psi_r) in (-pi, pi] (A15) [rad]
    cos_psi_e: float
    sin_psi_e: float
    x_e_dot: float      #: u - u_r cos(psi_e) + r y_e [m/s]
    y_e_dot: float      #: v + u_r sin(psi_e) - r x_e [m/s]
    psi_e_dot: float    #: r - r_r [rad/s]


@jit
def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (ambiguity A15)."""
    # Python's float % is C fmod followed by "+ 2 pi" for a negative remainder (and +0.0 for a zero one),
    # in numba as in CPython; the branch below then maps 0 to 2 pi, so the result lies in (-pi, pi]
    a = (a + math.pi) % (2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


@jit
def reference_kinematics(psi: float, xd_dot: float, yd_dot: float, xd_ddot: float,
                         yd_ddot: float) -> ReferenceKinematics:
    """Reference speed, heading and yaw rate with derivatives; ``psi`` is the heading used at a standstill."""
    U2 = xd_dot * xd_dot + yd_dot * yd_dot
    moving = U2 > SPEED2_EPS
    if moving:
        u_r = math.sqrt(U2)
        psi_r = math.atan2(yd_dot, xd_dot)
        r_r = (xd_dot * yd_ddot - yd_dot * xd_ddot) / U2
        u_r_dot = (xd_dot * xd_ddot + yd_dot * yd_ddot) / u_r
        u_r_ddot = (xd_ddot * xd_ddot + yd_ddot * yd_ddot - u_r_dot * u_r_dot) / u_r
        r_r_dot = -2.0 * r_r * u_r_dot / u_r
        r_r_ddot = -2.0 * ((r_r_dot * u_r_dot + r_r * u_r_ddot) / u_r - r_r * u_r_dot * u_r_dot / U2)
    else:
        u_r = r_r = u_r_dot = u_r_ddot = r_r_dot = r_r_ddot = 0.0
        psi_r = psi
    return ReferenceKinematics(u_r, psi_r, r_r, u_r_dot, u_r_ddot, r_r_dot, r_r_ddot, moving)


@jit
def tracking_errors(meas: tuple[float, ...], ref: tuple[float, ...], rk: ReferenceKinematics) -> TrackingErrors:
    """Position and heading errors of the sample (``meas``, ``ref``) and their rates along the kinematics."""
    x, y, psi, u, v, r = meas
    x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
    c, s = math.cos(psi), math.sin(psi)
    ex, ey = x - x_d, y - y_d
    x_e = c * ex + s * ey
    y_e = -s * ex + c * ey
    psi_e = wrap_angle(psi - rk.psi_r)
    cos_psi_e, sin_psi_e = math.cos(psi_e), math.sin(psi_e)
    x_e_dot = u - rk.u_r * cos_psi_e + r * y_e
    y_e_dot = v + rk.u_r * sin_psi_e - r * x_e
    psi_e_dot = r - rk.r_r
    return TrackingErrors(x_e, y_e, psi_e, cos_psi_e, sin_psi_e, x_e_dot, y_e_dot, psi_e_dot)
