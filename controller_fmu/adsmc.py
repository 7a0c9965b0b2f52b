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

Gains (paper §7.1; presets in ``controller_fmu/data/paper_results.json``, "adsmc")
-----------------------------------------------------------------------------------
k1        along-track gain of u_d on x_e [1/s]
k2        lateral gain: q = k2 y_e + v, the approach speed per metre of lateral error [1/s]
k3        heading-error gain of r_d [1/s]
c1, c2    slopes of the dynamic sliding functions of surge and yaw [1/s]
ks1, ks2  proportional reaching-law gains [1/s]
ws1, ws2  adaptation rates of the switching gains w_hat [1/s] (w1_hat in m/s^3, w2_hat in rad/s^3)

Saturation and anti-windup (option ``antiwindup`` = 1, default).  The integrated control is
clamped to the nominal vehicle's +-tau_u_max, +-tau_r_max (so tau never winds up; the command
is that state, so it is continuous and inside the limits), the adaptive gain of a channel is
frozen while its clamp is active, and w1_hat <= tau_u_max/m11, w2_hat <= tau_r_max/m33 in
numbers (a switching authority of one full-scale command per second).  The filter states
follow the measured velocities and stay bounded with them.  ``antiwindup`` = 0 integrates
freely (the command is still saturated).

Sampling: common.py interface -- command from the sample at t_k (the integrated-control
state tau(t_k)), all states advanced by explicit Euler over h, h = 0 leaves them unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .common import body_errors, check_setup, wrap_angle

try:  # inside an FMU the packages are siblings under a private root package
    from ..plant_fmu.model import saturate
except ImportError:  # installed as top-level packages
    from plant_fmu.model import saturate

#: u_r^2 below this is a standstill reference (zero-speed guard) [m^2/s^2]
SPEED2_EPS = 1e-12

#: Names (in order) of the intermediate quantities returned by :meth:`Law.terms`.
TERM_NAMES = (
    "x_e", "y_e", "psi_e", "u_r", "r_r", "x_e_dot", "y_e_dot", "psi_e_dot", "a_u", "a_v", "a_r",
    "F_u", "F_v", "F_r", "alpha", "alpha_dot", "alpha_ddot",
    "u_d", "r_d", "u_d_dot", "r_d_dot", "u_d_ddot", "r_d_ddot", "u_e", "r_e", "u_e_dot", "r_e_dot",
    "sigma1", "sigma2", "F_u_dot", "F_r_dot", "tau_u_dot", "tau_r_dot", "tau_u", "tau_r",
)


def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class Law:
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
        ``switching`` (0 tanh, 1 sgn), ``antiwindup`` (1, 0).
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
        "antiwindup": (1, "1: clamp the integrated control to the thrust limits, freeze w_hat while clamped "
                          "and bound it (default); 0: integrate freely"),
    }
    STATES = ("tau_u", "tau_r", "w1_hat", "w2_hat", "z_u", "z_v", "z_r", "latched")
    MONITORS = ("x_e", "y_e", "psi_e", "u_d", "r_d", "S1", "S2", "w1_hat", "w2_hat")
    MONITOR_UNITS = {
        "x_e": "m", "y_e": "m", "psi_e": "rad", "u_d": "m/s", "r_d": "rad/s", "S1": "m/s2", "S2": "rad/s2",
        "w1_hat": "1", "w2_hat": "1",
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
    }

    def __init__(self, nominal: Any, gains: Mapping[str, float], W: float = 0.2, s23: int = 1,
                 **options: int) -> None:
        g, W, s23, opts = check_setup(self, gains, W, s23, options, positive=("k1", "k2", "k3", "c1", "c2"),
                                      nonnegative=("ks1", "ks2", "ws1", "ws2"),
                                      allowed={"accel_filter_ms": range(0, 1001)})

        self.nominal = nominal
        self.gains = g
        self.W = W
        self.s23 = int(s23)
        self.options = opts
        p = nominal
        m11, m33 = float(p.m11), float(p.m33)
        self.Tf = opts["accel_filter_ms"] / 1000.0
        self.tau_max = (float(p.tau_u_max), float(p.tau_r_max))
        self.w_max = (float(p.tau_u_max) / m11, float(p.tau_r_max) / m33)
        self._c = (
            g["k1"], g["k2"], g["k3"], g["c1"], g["c2"], g["ks1"], g["ks2"],
            m11, float(p.m22), m33,
            float(p.X_u), float(p.X_uu), float(p.X_ru), float(p.Y_v), float(p.Y_vv), float(p.Y_rv),
            float(p.N_r), float(p.N_vr), float(p.N_rr), float(p.N_ur),
            self.Tf, opts["guidance"] == 1, opts["switching"] == 1,
        )

    def initial_state(self) -> tuple[float, ...]:
        """(tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched) at t = 0: all zero (tau(0) = 0)."""
        return (0.0,) * 8

    def _evaluate(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float]) -> tuple[float, ...]:
        """The law on one sample; returns the values of :data:`TERM_NAMES`."""
        (k1, k2, k3, c1, c2, ks1, ks2, m11, m22, m33,
         X_u, X_uu, X_ru, Y_v, Y_vv, Y_rv, N_r, N_vr, N_rr, N_ur,
         Tf, approach, use_sgn) = self._c
        psi, u, v, r = meas[2], meas[3], meas[4], meas[5]
        xd, yd, xdd, ydd = ref[2], ref[3], ref[4], ref[5]
        tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched = state

        # reference speed, heading, yaw rate and derivatives (jerk-free; zero-speed guard)
        U2 = xd * xd + yd * yd
        moving = U2 > SPEED2_EPS
        if moving:
            u_r = math.sqrt(U2)
            psi_r = math.atan2(yd, xd)
            r_r = (xd * ydd - yd * xdd) / U2
            u_r_dot = (xd * xdd + yd * ydd) / u_r
            u_r_ddot = (xdd * xdd + ydd * ydd - u_r_dot * u_r_dot) / u_r
            r_r_dot = -2.0 * r_r * u_r_dot / u_r
            r_r_ddot = -2.0 * ((r_r_dot * u_r_dot + r_r * u_r_ddot) / u_r - r_r * u_r_dot * u_r_dot / U2)
        else:
            u_r = r_r = u_r_dot = u_r_ddot = r_r_dot = r_r_ddot = 0.0
            psi_r = psi
        x_e, y_e = body_errors(meas, ref)
        psi_e = wrap_angle(psi - psi_r)
        ce, se = math.cos(psi_e), math.sin(psi_e)
        pe_d = r - r_r
        xe_d = u - u_r * ce + r * y_e
        ye_d = v + u_r * se - r * x_e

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
        pe_dd = a_r - r_r_dot
        xe_dd = a_u - u_r_dot * ce + u_r * se * pe_d + a_r * y_e + r * ye_d
        ye_dd = a_v + u_r_dot * se + u_r * ce * pe_d - a_r * x_e - r * xe_d

        # virtual surge velocity and its derivatives
        u_d = u_r * ce - k1 * x_e
        u_d_dot = u_r_dot * ce - u_r * se * pe_d - k1 * xe_d
        u_d_ddot = (u_r_ddot * ce - 2.0 * u_r_dot * se * pe_d - u_r * ce * pe_d * pe_d - u_r * se * pe_dd
                    - k1 * xe_dd)

        # virtual yaw rate and its derivatives
        if approach:
            alpha = alpha_dot = alpha_ddot = 0.0
            if moving:
                # alpha = atan2(q, u_r), q = k2 y_e + v; in its derivatives v is frozen (see the docstring)
                q = k2 * y_e + v
                q_dot = k2 * ye_d
                q_ddot = k2 * ye_dd
                D = U2 + q * q
                num = u_r * q_dot - q * u_r_dot
                alpha = math.atan2(q, u_r)
                alpha_dot = num / D
                alpha_ddot = ((u_r * q_ddot - q * u_r_ddot) * D - 2.0 * num * (u_r * u_r_dot + q * q_dot)) / (D * D)
            r_d = r_r - alpha_dot - k3 * wrap_angle(psi_e + alpha)
            r_d_dot = r_r_dot - alpha_ddot - k3 * (pe_d + alpha_dot)
            r_d_ddot = r_r_ddot - k3 * (pe_dd + alpha_ddot)          # third derivative of alpha neglected
        else:
            r_d = r_r - k2 * u_r * y_e - k3 * se
            r_d_dot = r_r_dot - k2 * (u_r_dot * y_e + u_r * ye_d) - k3 * ce * pe_d
            r_d_ddot = (r_r_ddot - k2 * (u_r_ddot * y_e + 2.0 * u_r_dot * ye_d + u_r * ye_dd)
                        - k3 * (ce * pe_dd - se * pe_d * pe_d))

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
        return (x_e, y_e, psi_e, u_r, r_r, xe_d, ye_d, pe_d, a_u, a_v, a_r, F_u, F_v, F_r,
                alpha if approach else 0.0, alpha_dot if approach else 0.0, alpha_ddot if approach else 0.0,
                u_d, r_d, u_d_dot, r_d_dot, u_d_ddot, r_d_ddot, u_e, r_e, u_e_dot, r_e_dot,
                sigma1, sigma2, F_u_dot, F_r_dot, tau_u_dot, tau_r_dot,
                saturate(tau_u, self.tau_max[0]), saturate(tau_r, self.tau_max[1]))

    def step(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float],
             h: float) -> tuple[float, float, tuple[float, ...], tuple[float, ...]]:
        """The command for [t_k, t_k + h] from the sample at t_k, and the state advanced to t_k + h.

        Parameters
        ----------
        meas : (x, y, psi, u, v, r) [m, m, rad, m/s, m/s, rad/s]
        ref : (x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot), earth frame
        state : the 8 values of :attr:`STATES` at t_k
        h : step [s]; 0 returns the state unchanged (initialisation)

        Returns
        -------
        tau_u [N], tau_r [N m] (the integrated control at t_k, saturated), the new state, and the
        :attr:`MONITORS` at t_k.
        """
        t = self._evaluate(meas, ref, state)
        tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched = state
        sigma1, sigma2 = t[27], t[28]
        if h:
            g = self.gains
            tu = tau_u + h * t[31]
            tr = tau_r + h * t[32]
            w1 = w1_hat + h * g["ws1"] * abs(sigma1)
            w2 = w2_hat + h * g["ws2"] * abs(sigma2)
            if self.options["antiwindup"]:
                tu_max, tr_max = self.tau_max
                if tu > tu_max or tu < -tu_max:
                    tu = saturate(tu, tu_max)
                    w1 = w1_hat
                if tr > tr_max or tr < -tr_max:
                    tr = saturate(tr, tr_max)
                    w2 = w2_hat
                w1 = min(w1, self.w_max[0])
                w2 = min(w2, self.w_max[1])
            Tf = self.Tf
            if Tf > 0.0:
                u, v, r = meas[3], meas[4], meas[5]
                if not latched:      # first estimate = the design model's acceleration (t[8:11])
                    z_u, z_v, z_r = u - Tf * t[8], v - Tf * t[9], r - Tf * t[10]
                a = h / Tf if h < Tf else 1.0
                z_u += a * (u - z_u)
                z_v += a * (v - z_v)
                z_r += a * (r - z_r)
            new_state = (tu, tr, w1, w2, z_u, z_v, z_r, 1.0)
        else:
            new_state = tuple(float(s) for s in state)
        monitors = (t[0], t[1], t[2], t[17], t[18], sigma1, sigma2, float(w1_hat), float(w2_hat))
        return t[33], t[34], new_state, monitors

    def terms(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float]) -> dict[str, float]:
        """Every intermediate quantity of one evaluation, by name (:data:`TERM_NAMES`; diagnostics, tests).

        ``tau_u``/``tau_r`` are the (saturated) commands :meth:`step` returns.
        """
        return dict(zip(TERM_NAMES, self._evaluate(meas, ref, state)))
