"""GISMC: global integral sliding mode tracking control on the diagonal design model (baseline).

The baseline "GISMC" of P. Herman, "Tracking Control for Asymmetric Underactuated Sea
Vehicles in Slow Horizontal Movement", *Sensors* 2025, 25, 4205, §7.2: the design of
Y. Jiang, C. Guo, H. Yu (CCDC 2018, paper ref. [5]; extended in Int. J. Adv. Robot. Syst.
2018, ref. [36]) as described in ``docs/design.md`` §5.  Sources behind that
description: the public MATLAB/Simulink code ``MaciPaci/Simulation-of-Underactuated-AUV-
Control-Algorithms`` (folder "Control algorithm - Jiang", very probably the software of the
paper's ref. [51]; read as a reference, not copied), the abstract of [36], and an
independent re-simulation (docs/design.md §5.4).  The law deliberately uses the
*diagonal* design model -- m11, m22, m33 and the diagonal drag d11, d33 of the nominal
vehicle; m13, m23 and the off-diagonal drag are ignored -- which is the point of the
paper's comparison: GISMC has no term for the shifted centre of mass.

Design model (docs/design.md §5.1, drag as positive magnitudes, A4)::

    m11 u_dot = m22 v r - d11(nu) u + tau_u,    d11 = X_u + X_uu |u| + X_ru |r|
    m22 v_dot = -m11 u r - d22(nu) v
    m33 r_dot = (m11 - m22) u v - d33(nu) r + tau_r,
                                                d33 = N_r + N_vr |v| + N_rr |r| + N_ur |u|

Kinematics (§5.2).  Reference speed, heading and yaw rate of the desired point::

    u_r = sqrt(xd_dot^2 + yd_dot^2),  psi_r = atan2(yd_dot, xd_dot),
    r_r = (xd_dot yd_ddot - yd_dot xd_ddot) / u_r^2
    [x_e, y_e] = J1^T(psi) ([x, y] - [x_d, y_d]),   psi_e = wrap(psi - psi_r)   (A15)
    x_e_dot = u - u_r cos(psi_e) + r y_e,  y_e_dot = v + u_r sin(psi_e) - r x_e,  psi_e_dot = r - r_r

Virtual (desired) velocities, from ``kinematic_control.m``::

    u_d = u_r cos(psi_e) - kx x_e
    r_d = r_r - u_r y_e - kpsi psi_e

and their time derivatives analytically along the error kinematics above (§5.2 last
row), with u_r_dot = (xd_dot xd_ddot + yd_dot yd_ddot)/u_r and, since the reference
interface carries no jerk, r_r_dot = -2 r_r u_r_dot / u_r (exact for a jerk-free
reference such as the linear path; the complex path's neglected jerk term is below
1e-3 rad/s^2)::

    u_d_dot = u_r_dot cos(psi_e) - u_r sin(psi_e) psi_e_dot - kx x_e_dot
    r_d_dot = r_r_dot - u_r_dot y_e - u_r y_e_dot - kpsi psi_e_dot

Global integral sliding surfaces (``velocity_error.m``, ``dynamic_control.m``) with the
velocity errors u_e = u - u_d, r_e = r - r_d and their values u_e(0), r_e(0) *latched
at the first sample*, so that S(0) = 0 and there is no reaching phase::

    S1 = u_e + lambda1 int_0^t u_e - u_e(0),     S2 = r_e + lambda2 int_0^t r_e - r_e(0)

Control = equivalent control on the design model + switching part::

    tau_u = m11 (u_d_dot - lambda1 u_e) - m22 v r + d11 u - n1 sw(S1)
    tau_r = m33 (r_d_dot - lambda2 r_e) - (m11 - m22) u v + d33 r - n2 sw(S2)

so that, for the design model, S1_dot = -n1 sw(S1)/m11 and S2_dot = -n2 sw(S2)/m33, and
on S = 0: u_e_dot = -lambda1 u_e, r_e_dot = -lambda2 r_e.  Switching gains, "Herman's
extended version" of docs/design.md §5.2 (an inference from the gain list and [36]):
the terms of the code's n1, n2 scaled by the relative model inaccuracy W, plus a
reaching margin per unit inertia, plus an adaptive estimate of the disturbance bound::

    n1 = W (m22 |v r| + d11 |u| + m11 |u_d_dot| + lambda1 m11 |u_e|) + m11 Gamma1 + w1_hat
    n2 = W (|m11 - m22| |u v| + d33 |r| + m33 |r_d_dot| + lambda2 m33 |r_e|) + m33 Gamma2 + w2_hat
    dw1_hat/dt = beta1 |S1|,   dw2_hat/dt = beta2 |S2|,   w_hat(0) = 0

with sw = tanh (A19, as BS-IQV; option ``switching`` = 1 gives sgn).

Gains (paper §7.2; presets in ``controller_fmu/data/paper_results.json``)
------------------------------------------------------------------------
kx       along-track (surge) gain of u_d on x_e [1/s]
kpsi     heading-error gain of r_d [1/s]
lambda1  integral gain of the surge surface S1 [1/s]; sliding dynamics u_e_dot = -lambda1 u_e
lambda2  integral gain of the yaw surface S2 [1/s]
Gamma1   surge reaching margin per unit inertia: contributes m11 Gamma1 to n1 [m/s^2]
Gamma2   yaw reaching margin per unit inertia: contributes m33 Gamma2 to n2 [rad/s^2]
beta1    adaptation rate of w1_hat [N per (m/s) per s = kg/s^2]
beta2    adaptation rate of w2_hat [N m per (rad/s) per s = kg m^2/s^2]
W        not a gain here: the ``W`` constructor keyword (relative model inaccuracy, paper 0.2)

Choices where the sources are silent (each an inference, documented here)
-------------------------------------------------------------------------
* Body-frame errors (the active MATLAB code uses earth-frame errors; its commented-out
  body-frame form is what the backstepping derivation needs), and the textbook u_r, r_r
  (the code's ``sqrt(x_r_dot + y_r_dot)`` and ``atan2`` for r_r are bugs, not copied).
* d11, d33 are the full diagonal entries of D(nu) of the nominal vehicle (Appendix A);
  the code's ``X_uu*u`` (no |u|) is a bug.  Off-diagonal drag and m13, m23 are not used.
* Zero-speed guard: where u_r^2 <= 1e-12 (a standstill reference) the reference heading
  is taken as the current heading (psi_e = 0), and r_r = u_r_dot = r_r_dot = 0; no
  division by u_r occurs.
* Sampled, zero-order-hold controller (controller_fmu/contract.py): command from the sample
  at t_k, states advanced by explicit Euler over h.  The first sample with h > 0 latches u_e(0), r_e(0).
* Saturation and anti-windup (option ``anti_windup`` = 1, default): tau is clipped to the
  nominal vehicle's tau_u_max / tau_r_max inside the law.  While a channel is saturated
  its integral (int u_e or int r_e) and its adaptive estimate are frozen (conditional
  integration).  Freezing in both directions is deliberate: when the task is infeasible
  (e.g. a disturbance larger than the thrust limit) the errors themselves grow without
  bound, and an integral allowed to run in the "desaturating" direction would follow
  them for ever.  In
  addition w1_hat <= tau_u_max and w2_hat <= tau_r_max always (a switching gain beyond
  the actuator's range has no effect but could only grow).  Option ``anti_windup`` = 0 is
  the plain law (states integrate regardless; w_hat unbounded) for comparison.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from ._plant import field_index, jit, saturate
from .common import reference_kinematics, tracking_errors
from .contract import LawBase


class Constants(NamedTuple):
    """Everything the kernels need that is fixed at construction."""

    kx: float               #: gains (module docstring)
    kpsi: float
    lambda1: float
    lambda2: float
    Gamma1: float
    Gamma2: float
    beta1: float
    beta2: float
    W: float                #: relative model inaccuracy scaling the switching gains
    m11: float              #: diagonal design model of the nominal vehicle
    m22: float
    m33: float
    X_u: float
    X_uu: float
    X_ru: float
    N_r: float
    N_vr: float
    N_rr: float
    N_ur: float
    use_sgn: bool           #: option switching = 1
    anti_windup: bool        #: option anti_windup = 1
    tau_u_max: float        #: nominal thrust limits
    tau_r_max: float


#: the position of each constant in ``c``: kernels read ``c[CI.<field>]`` (:func:`plant_fmu.compiled.field_index`)
CI = field_index(Constants)


class Terms(NamedTuple):
    """The intermediate quantities of one evaluation (:func:`evaluate`)."""

    x_e: float
    y_e: float
    psi_e: float
    u_r: float
    psi_r: float
    r_r: float
    u_r_dot: float
    r_r_dot: float
    x_e_dot: float
    y_e_dot: float
    psi_e_dot: float
    u_d: float              #: virtual velocities and their analytic derivatives
    r_d: float
    u_d_dot: float
    r_d_dot: float
    u_e: float              #: velocity errors
    r_e: float
    u_e0: float             #: their values latched at the first sample
    r_e0: float
    S1: float               #: global integral sliding surfaces
    S2: float
    d11: float              #: diagonal drag at the sample
    d33: float
    tau_u_eq: float         #: equivalent control on the design model
    tau_r_eq: float
    n1: float               #: switching gains
    n2: float
    tau_u: float            #: before saturation [N]
    tau_r: float            #: [N m]
    tau_u_sat: float        #: the commands
    tau_r_sat: float


#: Names (in order) of the intermediate quantities returned by :meth:`Law.terms`.
TERM_NAMES = Terms._fields


@jit
def evaluate(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...]) -> Terms:
    """The law on one sample (``c``: the numbers of :class:`Constants`)."""
    kx, kpsi, lambda1, lambda2, Gamma1 = c[CI.kx], c[CI.kpsi], c[CI.lambda1], c[CI.lambda2], c[CI.Gamma1]
    Gamma2, W = c[CI.Gamma2], c[CI.W]
    m11, m22, m33, X_u, X_uu, X_ru = c[CI.m11], c[CI.m22], c[CI.m33], c[CI.X_u], c[CI.X_uu], c[CI.X_ru]
    N_r, N_vr, N_rr, N_ur = c[CI.N_r], c[CI.N_vr], c[CI.N_rr], c[CI.N_ur]
    use_sgn, tau_u_max, tau_r_max = c[CI.use_sgn], c[CI.tau_u_max], c[CI.tau_r_max]
    x, y, psi, u, v, r = meas
    x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
    int_ue, int_re, u_e0, r_e0, latched, w1_hat, w2_hat = state

    # reference speed, heading, yaw rate and their derivatives (zero-speed guard), tracking errors
    rk = reference_kinematics(psi, xd_dot, yd_dot, xd_ddot, yd_ddot)
    u_r, psi_r, r_r, u_r_dot, r_r_dot = rk.u_r, rk.psi_r, rk.r_r, rk.u_r_dot, rk.r_r_dot
    te = tracking_errors(meas, ref, rk)
    x_e, y_e, psi_e, x_e_dot, y_e_dot, psi_e_dot = te.x_e, te.y_e, te.psi_e, te.x_e_dot, te.y_e_dot, te.psi_e_dot
    ce, se = te.cos_psi_e, te.sin_psi_e

    # virtual velocities and their analytic derivatives
    u_d = u_r * ce - kx * x_e
    r_d = r_r - u_r * y_e - kpsi * psi_e
    u_d_dot = u_r_dot * ce - u_r * se * psi_e_dot - kx * x_e_dot
    r_d_dot = r_r_dot - u_r_dot * y_e - u_r * y_e_dot - kpsi * psi_e_dot

    # velocity errors and global integral sliding surfaces (S(0) = 0 by the latch)
    u_e = u - u_d
    r_e = r - r_d
    if not latched:
        u_e0, r_e0 = u_e, r_e
    S1 = u_e + lambda1 * int_ue - u_e0
    S2 = r_e + lambda2 * int_re - r_e0

    # equivalent control on the diagonal design model + switching part
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = X_u + X_uu * au + X_ru * ar
    d33 = N_r + N_vr * av + N_rr * ar + N_ur * au
    tau_u_eq = m11 * (u_d_dot - lambda1 * u_e) - m22 * v * r + d11 * u
    tau_r_eq = m33 * (r_d_dot - lambda2 * r_e) - (m11 - m22) * u * v + d33 * r
    n1 = W * (m22 * abs(v * r) + d11 * au + m11 * abs(u_d_dot) + lambda1 * m11 * abs(u_e)) + m11 * Gamma1 + w1_hat
    n2 = (W * (abs(m11 - m22) * abs(u * v) + d33 * ar + m33 * abs(r_d_dot) + lambda2 * m33 * abs(r_e))
          + m33 * Gamma2 + w2_hat)
    if use_sgn:
        sw1 = float((S1 > 0.0) - (S1 < 0.0))
        sw2 = float((S2 > 0.0) - (S2 < 0.0))
    else:
        sw1 = math.tanh(S1)
        sw2 = math.tanh(S2)
    tau_u = tau_u_eq - n1 * sw1
    tau_r = tau_r_eq - n2 * sw2
    tau_u_sat = saturate(tau_u, tau_u_max)
    tau_r_sat = saturate(tau_r, tau_r_max)
    return Terms(x_e, y_e, psi_e, u_r, psi_r, r_r, u_r_dot, r_r_dot, x_e_dot, y_e_dot, psi_e_dot,
                 u_d, r_d, u_d_dot, r_d_dot, u_e, r_e, u_e0, r_e0, S1, S2, d11, d33,
                 tau_u_eq, tau_r_eq, n1, n2, tau_u, tau_r, tau_u_sat, tau_r_sat)


@jit
def step_kernel(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...],
                h: float) -> tuple[float, float, tuple[float, ...], tuple[float, ...]]:
    """The command for [t_k, t_k + h], the state at t_k + h and the monitors at t_k (contract kernel).

    Explicit Euler of d/dt(int u_e, int r_e, w1_hat, w2_hat) = (u_e, r_e, beta1 |S1|, beta2 |S2|);
    the first sample latches u_e(0), r_e(0).  With ``anti_windup`` a saturated channel keeps its
    integral and estimate, and w_hat never exceeds the channel's thrust limit.
    """
    beta1, beta2 = c[CI.beta1], c[CI.beta2]
    anti_windup, tau_u_max, tau_r_max = c[CI.anti_windup], c[CI.tau_u_max], c[CI.tau_r_max]
    t = evaluate(c, meas, ref, state)
    int_ue, int_re, u_e0, r_e0, latched, w1_hat, w2_hat = state
    monitors = (t.x_e, t.y_e, t.psi_e, t.u_d, t.r_d, t.S1, t.S2, w1_hat, w2_hat, t.tau_u, t.tau_r)
    if h:
        w1_new = w1_hat + h * beta1 * abs(t.S1)
        w2_new = w2_hat + h * beta2 * abs(t.S2)
        d_iu, d_ir = h * t.u_e, h * t.r_e
        if anti_windup:
            if t.tau_u != t.tau_u_sat:
                w1_new, d_iu = w1_hat, 0.0
            if t.tau_r != t.tau_r_sat:
                w2_new, d_ir = w2_hat, 0.0
            w1_new = min(w1_new, tau_u_max)
            w2_new = min(w2_new, tau_r_max)
        int_ue = int_ue + d_iu
        int_re = int_re + d_ir
        u_e0, r_e0, latched = t.u_e0, t.r_e0, 1.0
        w1_hat, w2_hat = w1_new, w2_new
    return t.tau_u_sat, t.tau_r_sat, (int_ue, int_re, u_e0, r_e0, latched, w1_hat, w2_hat), monitors


class Law(LawBase):
    """GISMC baseline tracking controller (Jiang-Guo-Yu design, docs/design.md §5), sampled.

    Parameters
    ----------
    nominal : VehicleParams
        The model the controller believes; only m11, m22, m33, the diagonal drag (d11, d33)
        and the thrust limits ``tau_u_max``/``tau_r_max`` are used.
    gains : mapping
        The eight gains of :attr:`GAINS` (extra keys, e.g. the presets' ``W``, are ignored).
    W : float
        Relative model-inaccuracy bound (paper 0.2) scaling the switching gains.
    s23 : {1, -1}
        Accepted for interface compatibility; the diagonal design model has no m13 term.
    **options : int
        ``switching`` (0 tanh, 1 sgn), ``anti_windup`` (1 on, 0 off).
    """

    TITLE = "GISMC"
    GAINS = ("kx", "kpsi", "lambda1", "lambda2", "Gamma1", "Gamma2", "beta1", "beta2")
    GAIN_UNITS = {
        "kx": "1/s", "kpsi": "1/s", "lambda1": "1/s", "lambda2": "1/s",
        "Gamma1": "m/s2", "Gamma2": "rad/s2", "beta1": "1", "beta2": "1",
    }
    GAIN_DOC = {
        "kx": "surge gain of the virtual velocity u_d = u_r cos(psi_e) - kx x_e",
        "kpsi": "heading-error gain of the virtual yaw rate r_d = r_r - u_r y_e - kpsi psi_e",
        "lambda1": "integral gain of the global surge surface S1 = u_e + lambda1 int(u_e) - u_e(0)",
        "lambda2": "integral gain of the global yaw surface S2 = r_e + lambda2 int(r_e) - r_e(0)",
        "Gamma1": "surge reaching margin per unit inertia (m11 Gamma1 in the switching gain n1)",
        "Gamma2": "yaw reaching margin per unit inertia (m33 Gamma2 in the switching gain n2)",
        "beta1": "adaptation rate dw1_hat/dt = beta1 |S1| [kg/s2: N per (m/s) per s]",
        "beta2": "adaptation rate dw2_hat/dt = beta2 |S2| [kg.m2/s2: N.m per (rad/s) per s]",
    }
    OPTIONS = {
        "switching": (0, "switching function of the sliding terms: 0 tanh(S) (A19, default), 1 sgn(S)"),
        "anti_windup": (1, "1: freeze integrals/adaptive estimates in saturation and bound w_hat by the "
                          "thrust limit (default); 0: plain law"),
    }
    STATES = ("int_ue", "int_re", "u_e0", "r_e0", "latched", "w1_hat", "w2_hat")
    MONITORS = ("x_e", "y_e", "psi_e", "u_d", "r_d", "S1", "S2", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")
    MONITOR_UNITS = {
        "x_e": "m", "y_e": "m", "psi_e": "rad", "u_d": "m/s", "r_d": "rad/s", "S1": "m/s", "S2": "rad/s",
        "w1_hat": "N", "w2_hat": "N.m", "tau_u_demand": "N", "tau_r_demand": "N.m",
    }
    MONITOR_DOC = {
        "x_e": "body-frame position error along x, [x_e, y_e] = J1^T(psi)(eta1 - eta1d)",
        "y_e": "body-frame (lateral) position error along y",
        "psi_e": "heading error psi - psi_r wrapped to (-pi, pi]",
        "u_d": "virtual surge velocity u_d = u_r cos(psi_e) - kx x_e",
        "r_d": "virtual yaw rate r_d = r_r - u_r y_e - kpsi psi_e",
        "S1": "global integral sliding surface of surge, S1 = u_e + lambda1 int(u_e) - u_e(0)",
        "S2": "global integral sliding surface of yaw, S2 = r_e + lambda2 int(r_e) - r_e(0)",
        "w1_hat": "adaptive disturbance-bound estimate of the surge channel",
        "w2_hat": "adaptive disturbance-bound estimate of the yaw channel",
        "tau_u_demand": "the law's surge force before its saturation; tau_u is it clipped to tau_u_max",
        "tau_r_demand": "the law's yaw moment before its saturation; tau_r is it clipped to tau_r_max",
    }

    POSITIVE = ("kx", "kpsi", "lambda1", "lambda2")
    NONNEGATIVE = ("Gamma1", "Gamma2", "beta1", "beta2")
    kernel = staticmethod(step_kernel)
    evaluate = staticmethod(evaluate)

    def setup(self) -> Constants:
        g, p = self.gains, self.nominal
        return Constants(
            kx=g["kx"], kpsi=g["kpsi"], lambda1=g["lambda1"], lambda2=g["lambda2"], Gamma1=g["Gamma1"],
            Gamma2=g["Gamma2"], beta1=g["beta1"], beta2=g["beta2"], W=self.W,
            m11=p.m11, m22=p.m22, m33=p.m33, X_u=p.X_u, X_uu=p.X_uu, X_ru=p.X_ru,
            N_r=p.N_r, N_vr=p.N_vr, N_rr=p.N_rr, N_ur=p.N_ur,
            use_sgn=self.options["switching"] == 1, anti_windup=bool(self.options["anti_windup"]),
            tau_u_max=p.tau_u_max, tau_r_max=p.tau_r_max)
