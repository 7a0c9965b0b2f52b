"""ADSMC: adaptive dynamical sliding mode tracking control (baseline) -- a DOCUMENTED RECONSTRUCTION.

What the paper says.  P. Herman, "Tracking Control for Asymmetric Underactuated Sea
Vehicles in Slow Horizontal Movement", *Sensors* 2025, 25, 4205, §7.1 compares BS-IQV with
the "adaptive dynamical sliding mode control" of J. Xu, M. Wang, L. Qiao, "Dynamical sliding
mode control for the trajectory tracking of underactuated unmanned underwater vehicles",
*Ocean Eng.* 2015, 105, 54-63 (paper ref. [4], "combination of backstepping and SMC"), run
with software from an MSc thesis (ref. [50]).  It names the gains k1, k2, k3, c1, c2, k_s1,
k_s2, w_s1, w_s2, says the design assumes a diagonal inertia matrix and that "k1, k2, k3 and
c1, c2 had the greatest impact", and that C-Ranger on the complex path needed ode3 "for
numerical reasons".  Nothing else.

**This module is not the law of ref. [4].**  Neither [4] nor Herman's descriptions of it
(Electronics 2024, 13, 1820; Appl. Sci. 2020, 10, 8292) nor the thesis could be obtained
(docs/design.md §6, A20); the public description of the same family that was found --
Y. Liao, M. Zhang, L. Wan, Y. Li, "Trajectory tracking control for underactuated unmanned
surface vehicles with dynamic uncertainties", J. Cent. South Univ. 2016, 23, 370-378 -- was
readable only as far as its abstract ("backstepping adaptive sliding mode controller ...
based on backstepping technology and method of dynamic slide model control", ultimate
boundedness).  What follows is a reconstruction of the *dynamical sliding-mode family*
(backstepping virtual velocities; dynamic sliding functions on the velocity errors; a reaching
law imposed through the control *derivative*, so that tau is continuous; adaptive switching
gains; diagonal design model), with every choice below made here and measured against the
paper's Tables 2-4 (see the project report).  The paper's gains are used unchanged.

Design model (diagonal, as the paper says of [4]; nominal m11, m22, m33 and the diagonal
drag entries of Appendix A, positive magnitudes, A4; m13, m23 and off-diagonal drag unused)::

    m11 u_dot = F_u + tau_u,   F_u = m22 v r - d11 u,      d11 = X_u + X_uu|u| + X_ru|r|
    m22 v_dot = F_v,           F_v = -m11 u r - d22 v,     d22 = Y_v + Y_vv|v| + Y_rv|r|
    m33 r_dot = F_r + tau_r,   F_r = (m11 - m22) u v - d33 r,
                                                          d33 = N_r + N_vr|v| + N_rr|r| + N_ur|u|

Kinematics.  As in GISMC (:mod:`controller_fmu.gismc`): u_r, psi_r, r_r of the reference,
body-frame errors [x_e, y_e] = J1^T(psi)(eta1 - eta1d), psi_e = wrap(psi - psi_r) (A15) and::

    x_e_dot = u - u_r cos psi_e + r y_e,   y_e_dot = v + u_r sin psi_e - r x_e,   psi_e_dot = r - r_r

Backstepping virtual velocities (option ``guidance``).

* ``guidance = 1`` (default, the reconstruction): a sway-compensated approach angle.  The
  lateral error is steered by the heading: with q = k2 y_e + v and
  alpha = atan2(q, u_r), the heading error is driven to -alpha, which gives
  u_r sin(psi_e) + v ~ -k2 y_e (exact when |q| << u_r), i.e. y_e_dot ~ -k2 y_e.  The heading
  part is a backstepping step with feed-forward of alpha_dot::

      u_d = u_r cos psi_e - k1 x_e
      r_d = r_r - alpha_dot - k3 wrap(psi_e + alpha)

  alpha_dot, alpha_ddot are analytic in y_e (and u_r) with the sway velocity v inside q
  *frozen* (its derivative dropped); the third derivative of alpha is neglected in
  r_d_ddot.  Why frozen: with v_dot in alpha_dot, r_d contains ~ +u r/u_r * r (turning
  makes the vehicle side-slip, v_dot = -m11 u r/m22), so r_e = r - r_d nearly loses its
  dependence on r and the yaw loop limit-cycles (seen on the symmetric twin); taking
  v_dot from the design model instead biases the loop by the unmodelled sway force f_dv
  (a 0.65 m steady lateral error on the twin).  Frozen v works on both.  At a standstill
  reference (u_r = 0) alpha = alpha_dot = alpha_ddot = 0 (no rotation commanded).
* ``guidance = 0``: the placeholder of docs/design.md §6, the Lyapunov design with
  V = (x_e^2 + y_e^2)/2 + (1 - cos psi_e)/k2, r_d = r_r - k2 u_r y_e - k3 sin psi_e (k2 then
  in 1/m^2), kept for comparison; it leaves the lateral error weakly controlled.

Both use body-frame errors and the same u_d; u_d_dot, u_d_ddot, r_d_dot, r_d_ddot are
analytic along the error kinematics (reference jerk taken as 0: u_r_ddot =
(xd_ddot^2 + yd_ddot^2 - u_r_dot^2)/u_r, r_r_dot = -2 r_r u_r_dot/u_r, ...; exact on the
linear path, the complex path's neglected jerk terms are < 1e-3 in SI units).

Dynamical sliding functions and reaching law.  With u_e = u - u_d, r_e = r - r_d::

    sigma1 = u_e_dot + c1 u_e,          sigma2 = r_e_dot + c2 r_e             (S1, S2 monitors)
    sigma_dot_i = -ks_i sigma_i - w_i_hat sw(sigma_i),   dw_i_hat/dt = ws_i |sigma_i|,  w_hat(0) = 0

imposed on the design model through the control derivative::

    tau_u_dot = m11 (u_d_ddot - c1 u_e_dot - ks1 sigma1 - w1_hat sw(sigma1)) - F_u_dot
    tau_r_dot = m33 (r_d_ddot - c2 r_e_dot - ks2 sigma2 - w2_hat sw(sigma2)) - F_r_dot

tau_u, tau_r are controller states (integrated control, tau(0) = 0); sw = tanh (A19,
option ``switching`` = 1: sgn).  On sigma = 0: u_e_dot = -c1 u_e, r_e_dot = -c2 r_e.

Accelerations (option ``accel_filter_ms``).  sigma and the derivatives need u_dot, v_dot,
r_dot.  Default (50): estimated from the measured velocities by a first-order "dirty
derivative" with time constant T_f = 50 ms -- state z, dz/dt = (nu - z)/T_f, estimate
(nu - z)/T_f, explicit Euler with gain min(h/T_f, 1), which at h = T_f = 0.05 s is the
backward difference over the last step (what a Simulink Derivative block gives; z is
latched at the first sample so that the first estimate is the model's).  Because the
estimate contains the real accelerations, the integrated control acts like integral action
on the velocity errors and rejects the constant part of the disturbance.  0: the design
model's accelerations (F + tau)/m with the current tau -- the placeholder's reading; it
cannot see f_d (15 N forward) and leaves a steady velocity error ~ f/(m c) (C-Ranger linear
RMS ~ 1.6-2 m instead of the paper's 0.20 m).  With 0 and a plant equal to the design model
the reaching law holds exactly (up to the sampling).

Gains (paper §7.1; presets in ``controller_fmu/data/gains.json``, "adsmc")
---------------------------------------------------------------------------
k1        along-track gain of u_d on x_e [1/s]
k2        lateral gain: q = k2 y_e + v, the approach speed per metre of lateral error [1/s]
k3        heading-error gain of r_d [1/s]
c1, c2    slopes of the dynamic sliding functions of surge and yaw [1/s]
ks1, ks2  proportional reaching-law gains [1/s]
ws1, ws2  adaptation rates of the switching gains w_hat [1/s] (w1_hat in m/s^3, w2_hat in rad/s^3)

Saturation and anti-windup (option ``anti_windup`` = 1, default).  The integrated control is
clamped to the nominal vehicle's +-tau_u_max, +-tau_r_max (so tau never winds up; the command
is that state, so it is continuous and inside the limits), the adaptive gain of a channel is
frozen while its clamp is active, and w1_hat <= tau_u_max/m11, w2_hat <= tau_r_max/m33 in
numbers (a switching authority of one full-scale command per second).  The filter states
follow the measured velocities and stay bounded with them.  ``anti_windup`` = 0 integrates
freely (the command is still saturated).

Sampling: the contract of controller_fmu/contract.py -- command from the sample at t_k (the integrated-control
state tau(t_k)), all states advanced by explicit Euler over h, h = 0 leaves them unchanged.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from ._plant import field_index, jit, saturate
from .common import reference_kinematics, tracking_errors, wrap_angle
from .contract import LawBase


class Constants(NamedTuple):
    """Everything the kernels need that is fixed at construction."""

    k1: float               #: gains (module docstring)
    k2: float
    k3: float
    c1: float
    c2: float
    ks1: float
    ks2: float
    ws1: float
    ws2: float
    m11: float              #: diagonal design model of the nominal vehicle
    m22: float
    m33: float
    X_u: float
    X_uu: float
    X_ru: float
    Y_v: float
    Y_vv: float
    Y_rv: float
    N_r: float
    N_vr: float
    N_rr: float
    N_ur: float
    Tf: float               #: dirty-derivative time constant [s] (0: design-model accelerations)
    approach: bool          #: guidance = 1
    use_sgn: bool           #: switching = 1
    anti_windup: bool        #: anti_windup = 1
    tau_u_max: float        #: nominal thrust limits
    tau_r_max: float
    w1_max: float           #: bounds of w_hat with anti-windup: tau_u_max/m11, tau_r_max/m33
    w2_max: float


#: the position of each constant in ``c``: kernels read ``c[CI.<field>]`` (:func:`plant_fmu.compiled.field_index`)
CI = field_index(Constants)


class Terms(NamedTuple):
    """The intermediate quantities of one evaluation (:func:`evaluate`)."""

    x_e: float
    y_e: float
    psi_e: float
    u_r: float
    r_r: float
    x_e_dot: float
    y_e_dot: float
    psi_e_dot: float
    a_u: float              #: accelerations used (filtered measurement or design model)
    a_v: float
    a_r: float
    F_u: float              #: design-model forces
    F_v: float
    F_r: float
    alpha: float            #: approach angle and derivatives (0 with guidance = 0)
    alpha_dot: float
    alpha_ddot: float
    u_d: float              #: virtual velocities and derivatives
    r_d: float
    u_d_dot: float
    r_d_dot: float
    u_d_ddot: float
    r_d_ddot: float
    u_e: float
    r_e: float
    u_e_dot: float
    r_e_dot: float
    sigma1: float           #: dynamic sliding functions (monitors S1, S2)
    sigma2: float
    F_u_dot: float
    F_r_dot: float
    tau_u_dot: float        #: the control derivative (reaching law)
    tau_r_dot: float
    tau_u: float            #: the commands: the integrated control at t_k, saturated
    tau_r: float


#: Names (in order) of the intermediate quantities returned by :meth:`Law.terms`.
TERM_NAMES = Terms._fields


@jit
def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@jit
def evaluate(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...]) -> Terms:
    """The law on one sample (``c``: the numbers of :class:`Constants`)."""
    k1, k2, k3, c1, c2, ks1, ks2 = c[CI.k1], c[CI.k2], c[CI.k3], c[CI.c1], c[CI.c2], c[CI.ks1], c[CI.ks2]
    m11, m22, m33 = c[CI.m11], c[CI.m22], c[CI.m33]
    X_u, X_uu, X_ru, Y_v, Y_vv, Y_rv = c[CI.X_u], c[CI.X_uu], c[CI.X_ru], c[CI.Y_v], c[CI.Y_vv], c[CI.Y_rv]
    N_r, N_vr, N_rr, N_ur = c[CI.N_r], c[CI.N_vr], c[CI.N_rr], c[CI.N_ur]
    Tf, approach, use_sgn, tau_u_max = c[CI.Tf], c[CI.approach], c[CI.use_sgn], c[CI.tau_u_max]
    tau_r_max = c[CI.tau_r_max]
    x, y, psi, u, v, r = meas
    x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
    tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched = state

    # reference speed, heading, yaw rate and derivatives (jerk-free; zero-speed guard), tracking errors
    rk = reference_kinematics(psi, xd_dot, yd_dot, xd_ddot, yd_ddot)
    moving = rk.moving
    u_r, r_r, u_r_dot, u_r_ddot, r_r_dot, r_r_ddot = rk.u_r, rk.r_r, rk.u_r_dot, rk.u_r_ddot, rk.r_r_dot, rk.r_r_ddot
    U2 = xd_dot * xd_dot + yd_dot * yd_dot
    te = tracking_errors(meas, ref, rk)
    x_e, y_e, psi_e, ce, se = te.x_e, te.y_e, te.psi_e, te.cos_psi_e, te.sin_psi_e
    x_e_dot, y_e_dot, psi_e_dot = te.x_e_dot, te.y_e_dot, te.psi_e_dot

    # diagonal design model
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = X_u + X_uu * au + X_ru * ar
    d22 = Y_v + Y_vv * av + Y_rv * ar
    d33 = N_r + N_vr * av + N_rr * ar + N_ur * au
    F_u = m22 * v * r - d11 * u
    F_v = -m11 * u * r - d22 * v
    F_r = (m11 - m22) * u * v - d33 * r

    # accelerations: dirty derivative of the measurements, or the design model with the current tau
    if Tf > 0.0 and latched:
        a_u, a_v, a_r = (u - z_u) / Tf, (v - z_v) / Tf, (r - z_r) / Tf
    else:
        a_u, a_v, a_r = (F_u + tau_u) / m11, F_v / m22, (F_r + tau_r) / m33
    psi_e_ddot = a_r - r_r_dot
    x_e_ddot = a_u - u_r_dot * ce + u_r * se * psi_e_dot + a_r * y_e + r * y_e_dot
    y_e_ddot = a_v + u_r_dot * se + u_r * ce * psi_e_dot - a_r * x_e - r * x_e_dot

    # virtual surge velocity and its derivatives
    u_d = u_r * ce - k1 * x_e
    u_d_dot = u_r_dot * ce - u_r * se * psi_e_dot - k1 * x_e_dot
    u_d_ddot = (u_r_ddot * ce - 2.0 * u_r_dot * se * psi_e_dot - u_r * ce * psi_e_dot * psi_e_dot
                - u_r * se * psi_e_ddot - k1 * x_e_ddot)

    # virtual yaw rate and its derivatives
    alpha = alpha_dot = alpha_ddot = 0.0
    if approach:
        if moving:
            # alpha = atan2(q, u_r), q = k2 y_e + v; in its derivatives v is frozen (see the docstring)
            q = k2 * y_e + v
            q_dot = k2 * y_e_dot
            q_ddot = k2 * y_e_ddot
            D = U2 + q * q
            num = u_r * q_dot - q * u_r_dot
            alpha = math.atan2(q, u_r)
            alpha_dot = num / D
            alpha_ddot = ((u_r * q_ddot - q * u_r_ddot) * D - 2.0 * num * (u_r * u_r_dot + q * q_dot)) / (D * D)
        r_d = r_r - alpha_dot - k3 * wrap_angle(psi_e + alpha)
        r_d_dot = r_r_dot - alpha_ddot - k3 * (psi_e_dot + alpha_dot)
        r_d_ddot = r_r_ddot - k3 * (psi_e_ddot + alpha_ddot)          # third derivative of alpha neglected
    else:
        r_d = r_r - k2 * u_r * y_e - k3 * se
        r_d_dot = r_r_dot - k2 * (u_r_dot * y_e + u_r * y_e_dot) - k3 * ce * psi_e_dot
        r_d_ddot = (r_r_ddot - k2 * (u_r_ddot * y_e + 2.0 * u_r_dot * y_e_dot + u_r * y_e_ddot)
                    - k3 * (ce * psi_e_ddot - se * psi_e_dot * psi_e_dot))

    # dynamic sliding functions
    u_e = u - u_d
    r_e = r - r_d
    u_e_dot = a_u - u_d_dot
    r_e_dot = a_r - r_d_dot
    sigma1 = u_e_dot + c1 * u_e
    sigma2 = r_e_dot + c2 * r_e

    # time derivatives of the design-model forces, and the reaching law through tau_dot
    F_u_dot = (m22 * (a_v * r + v * a_r) - (X_u + 2.0 * X_uu * au + X_ru * ar) * a_u
               - X_ru * _sgn(r) * a_r * u)
    F_r_dot = ((m11 - m22) * (a_u * v + u * a_v) - (N_r + N_vr * av + 2.0 * N_rr * ar + N_ur * au) * a_r
               - (N_vr * _sgn(v) * a_v + N_ur * _sgn(u) * a_u) * r)
    if use_sgn:
        sw1, sw2 = _sgn(sigma1), _sgn(sigma2)
    else:
        sw1, sw2 = math.tanh(sigma1), math.tanh(sigma2)
    tau_u_dot = m11 * (u_d_ddot - c1 * u_e_dot - ks1 * sigma1 - w1_hat * sw1) - F_u_dot
    tau_r_dot = m33 * (r_d_ddot - c2 * r_e_dot - ks2 * sigma2 - w2_hat * sw2) - F_r_dot
    # the commands: the integrated control at t_k, saturated
    tau_u = saturate(tau_u, tau_u_max)
    tau_r = saturate(tau_r, tau_r_max)
    return Terms(x_e, y_e, psi_e, u_r, r_r, x_e_dot, y_e_dot, psi_e_dot, a_u, a_v, a_r, F_u, F_v, F_r,
                 alpha, alpha_dot, alpha_ddot, u_d, r_d, u_d_dot, r_d_dot, u_d_ddot, r_d_ddot, u_e, r_e,
                 u_e_dot, r_e_dot, sigma1, sigma2, F_u_dot, F_r_dot, tau_u_dot, tau_r_dot, tau_u, tau_r)


@jit
def step_kernel(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...],
                h: float) -> tuple[float, float, tuple[float, ...], tuple[float, ...]]:
    """The command for [t_k, t_k + h], the state at t_k + h and the monitors at t_k (contract kernel).

    Explicit Euler of the integrated control (d tau/dt = tau_dot), of dw_hat/dt = ws |sigma| and of
    the acceleration filter; with ``anti_windup`` the integrated control is clamped to the limits,
    w_hat frozen while its channel is clamped and bounded by w1_max, w2_max.
    """
    ws1, ws2 = c[CI.ws1], c[CI.ws2]
    Tf, anti_windup, tau_u_max, tau_r_max = c[CI.Tf], c[CI.anti_windup], c[CI.tau_u_max], c[CI.tau_r_max]
    w1_max, w2_max = c[CI.w1_max], c[CI.w2_max]
    x, y, psi, u, v, r = meas
    t = evaluate(c, meas, ref, state)
    tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched = state
    monitors = (t.x_e, t.y_e, t.psi_e, t.u_d, t.r_d, t.sigma1, t.sigma2, w1_hat, w2_hat, tau_u, tau_r)
    if h:
        tu = tau_u + h * t.tau_u_dot
        tr = tau_r + h * t.tau_r_dot
        w1 = w1_hat + h * ws1 * abs(t.sigma1)
        w2 = w2_hat + h * ws2 * abs(t.sigma2)
        if anti_windup:
            if tu > tau_u_max or tu < -tau_u_max:
                tu = saturate(tu, tau_u_max)
                w1 = w1_hat
            if tr > tau_r_max or tr < -tau_r_max:
                tr = saturate(tr, tau_r_max)
                w2 = w2_hat
            w1 = min(w1, w1_max)
            w2 = min(w2, w2_max)
        if Tf > 0.0:
            if not latched:      # first estimate = the design model's acceleration
                z_u, z_v, z_r = u - Tf * t.a_u, v - Tf * t.a_v, r - Tf * t.a_r
            a = h / Tf if h < Tf else 1.0
            z_u += a * (u - z_u)
            z_v += a * (v - z_v)
            z_r += a * (r - z_r)
        tau_u, tau_r, w1_hat, w2_hat, latched = tu, tr, w1, w2, 1.0
    return t.tau_u, t.tau_r, (tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched), monitors


class Law(LawBase):
    """ADSMC baseline (reconstructed dynamical sliding mode control, see the module docstring), sampled.

    Parameters
    ----------
    nominal : VehicleParams
        The controller's model; only m11, m22, m33, the diagonal drag and the thrust limits are used.
    gains : mapping
        The nine gains of :attr:`GAINS`.
    W : float
        Accepted for interface compatibility (this law has no W-scaled bound).
    s23 : {1, -1}
        Accepted for interface compatibility (the diagonal model has no m13 term).
    **options : int
        ``guidance`` (1 reconstruction, 0 placeholder), ``accel_filter_ms`` (0..1000),
        ``switching`` (0 tanh, 1 sgn), ``anti_windup`` (1, 0).
    """

    TITLE = "ADSMC"
    GAINS = ("k1", "k2", "k3", "c1", "c2", "ks1", "ks2", "ws1", "ws2")
    GAIN_UNITS = {
        "k1": "1/s", "k2": "1/s", "k3": "1/s", "c1": "1/s", "c2": "1/s",
        "ks1": "1/s", "ks2": "1/s", "ws1": "1/s", "ws2": "1/s",
    }
    GAIN_DOC = {
        "k1": "along-track gain of the virtual surge velocity u_d = u_r cos(psi_e) - k1 x_e",
        "k2": "lateral gain of the approach angle alpha = atan2(k2 y_e + v, u_r) (guidance=0: r_d gain on "
              "u_r y_e, 1/m2)",
        "k3": "heading-error gain of r_d = r_r - alpha_dot - k3 wrap(psi_e + alpha)",
        "c1": "slope of the surge dynamic sliding function sigma1 = u_e_dot + c1 u_e",
        "c2": "slope of the yaw dynamic sliding function sigma2 = r_e_dot + c2 r_e",
        "ks1": "proportional reaching gain, sigma1_dot = -ks1 sigma1 - w1_hat sw(sigma1)",
        "ks2": "proportional reaching gain, sigma2_dot = -ks2 sigma2 - w2_hat sw(sigma2)",
        "ws1": "adaptation rate of the surge switching gain, dw1_hat/dt = ws1 |sigma1|",
        "ws2": "adaptation rate of the yaw switching gain, dw2_hat/dt = ws2 |sigma2|",
    }
    OPTIONS = {
        "guidance": (1, "virtual yaw rate: 1 sway-compensated approach angle (reconstruction, default); "
                        "0 Lyapunov placeholder r_d = r_r - k2 u_r y_e - k3 sin(psi_e) (docs/design.md section 6)"),
        "accel_filter_ms": (50, "accelerations in sigma: >0 dirty derivative of the measured velocities with "
                                "this time constant in ms (default 50 = backward difference at h = 0.05 s); "
                                "0 design-model accelerations"),
        "switching": (0, "switching function of the reaching law: 0 tanh (A19, default), 1 sgn"),
        "anti_windup": (1, "1: clamp the integrated control to the thrust limits, freeze w_hat while clamped "
                          "and bound it (default); 0: integrate freely"),
    }
    STATES = ("tau_u", "tau_r", "w1_hat", "w2_hat", "z_u", "z_v", "z_r", "latched")
    MONITORS = ("x_e", "y_e", "psi_e", "u_d", "r_d", "S1", "S2", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")
    MONITOR_UNITS = {
        "x_e": "m", "y_e": "m", "psi_e": "rad", "u_d": "m/s", "r_d": "rad/s", "S1": "m/s2", "S2": "rad/s2",
        "w1_hat": "1", "w2_hat": "1", "tau_u_demand": "N", "tau_r_demand": "N.m",
    }
    MONITOR_DOC = {
        "x_e": "body-frame position error along x, [x_e, y_e] = J1^T(psi)(eta1 - eta1d)",
        "y_e": "body-frame (lateral) position error along y",
        "psi_e": "heading error psi - psi_r wrapped to (-pi, pi]",
        "u_d": "virtual surge velocity u_d = u_r cos(psi_e) - k1 x_e",
        "r_d": "virtual yaw rate (see the guidance option)",
        "S1": "dynamic sliding function of surge, sigma1 = u_e_dot + c1 u_e",
        "S2": "dynamic sliding function of yaw, sigma2 = r_e_dot + c2 r_e",
        "w1_hat": "adaptive switching gain of the surge reaching law [m/s3]",
        "w2_hat": "adaptive switching gain of the yaw reaching law [rad/s3]",
        "tau_u_demand": "the integrated surge force before the command's saturation (clamped itself with anti_windup)",
        "tau_r_demand": "the integrated yaw moment before the command's saturation (clamped itself with anti_windup)",
    }

    POSITIVE = ("k1", "k2", "k3", "c1", "c2")
    NONNEGATIVE = ("ks1", "ks2", "ws1", "ws2")
    ALLOWED = {"accel_filter_ms": range(0, 1001)}
    kernel = staticmethod(step_kernel)
    evaluate = staticmethod(evaluate)

    def setup(self) -> Constants:
        g, p, opts = self.gains, self.nominal, self.options
        m11, m33 = float(p.m11), float(p.m33)
        #: dirty-derivative time constant [s]
        self.Tf = opts["accel_filter_ms"] / 1000.0
        self.tau_max = (float(p.tau_u_max), float(p.tau_r_max))
        self.w_max = (float(p.tau_u_max) / m11, float(p.tau_r_max) / m33)
        return Constants(
            k1=g["k1"], k2=g["k2"], k3=g["k3"], c1=g["c1"], c2=g["c2"], ks1=g["ks1"], ks2=g["ks2"],
            ws1=g["ws1"], ws2=g["ws2"], m11=m11, m22=p.m22, m33=m33, X_u=p.X_u, X_uu=p.X_uu, X_ru=p.X_ru,
            Y_v=p.Y_v, Y_vv=p.Y_vv, Y_rv=p.Y_rv, N_r=p.N_r, N_vr=p.N_vr, N_rr=p.N_rr, N_ur=p.N_ur,
            Tf=self.Tf, approach=opts["guidance"] == 1, use_sgn=opts["switching"] == 1,
            anti_windup=bool(opts["anti_windup"]), tau_u_max=self.tau_max[0], tau_r_max=self.tau_max[1],
            w1_max=self.w_max[0], w2_max=self.w_max[1])
