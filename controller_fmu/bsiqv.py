"""BS-IQV: backstepping + adaptive integral sliding mode tracking control in inertial quasi-velocities.

The law of P. Herman, "Tracking Control for Asymmetric Underactuated Sea Vehicles
in Slow Horizontal Movement", *Sensors* 2025, 25, 4205, §4 (eqs. 24-51, Remark 2),
with the signs recovered in ``docs/design.md`` (§§1-4) and the
ambiguity resolutions of its §7 (A-numbers below).

Structure
---------
*IQV form* (eqs. 4-14).  Phi_hat = [[1, 0, Phi13], [0, 1, Phi23], [0, 0, 1]] with
Phi13 = -m13/m11, Phi23 = -m23/m22 of the *nominal* model, zeta = Phi_hat^-1 nu
(zeta1 = u - Phi13 r, zeta3 = r), N_hat = diag(m11, m22, m33 - m13^2/m11 - m23^2/m22)
and H_hat1..3 of eqs. (12)-(14) with nominal parameters.

*Kinematic part* (eqs. 24-34).  Body-frame error v_p = J1^T(psi)(eta1 - eta1d),
sigma = v_p - Delta, Delta = [Delta1, 0], and w = J1^T eta1d_dot.  Then
sigma_dot = -S(r) sigma + Pi [u; r] + [0; v] - w with
Pi = [[1, Phi13], [0, Pi22]] (in quasi-velocities), Pi22 = -Delta1, and the
desired quasi-velocities of eq. (33), explicitly::

    zeta3_d = (-k sigma2 - v + w2) / Pi22          (= (k sigma2 + v - w2)/delta, literal sign)
    zeta1_d = -k sigma1 + w1 - Phi13 zeta3_d        (so u_d = -k sigma1 + w1)

which gives sigma_dot = -(S(r) + K) sigma + Pi [zeta1e; zeta3e] (eq. 34).

*Dynamic part* (eqs. 36-51).  S1 = g1 int(zeta1e) + zeta1e, S2 = g2 int(zeta3e) + zeta3e
(eqs. 36-37) and::

    tau_u    = -H1_hat + N1_hat zeta1d_dot - N1_hat g1 zeta1e - (Lambda1 + w1_hat + beta1) tanh S1   (48)
    tau_zeta3 = -H3_hat + N3_hat zeta3d_dot - N3_hat g2 zeta3e - (Lambda2 + w2c_hat + beta2) tanh S2  (49)
    tau_r    = tau_zeta3 - Phi13 tau_u                                                            (Remark 2)

with the gain functions Lambda1, Lambda2 of eqs. (50)-(51) and the adaptive
estimates dw1_hat/dt = |S1|/mu1, dw2c_hat/dt = |S2|/mu2 (eq. 46).

Sampled implementation (the contract of :mod:`controller_fmu.contract`): :func:`evaluate`
computes the command from the sample at t_k (algorithm of docs/design.md §4.3, steps 1-6) and
:func:`step_kernel` advances the controller state [int zeta1e, int zeta3e, w1_hat, w2c_hat] by
explicit Euler over h (step 7); both are compiled-path kernels (:mod:`plant_fmu.compiled`).

Ambiguity resolutions (docs/design.md §7)
------------------------------------------
A1  All lost minus signs as recovered in docs/design.md §§3-4.
A2  Standard rotation J1 = [[cos, -sin], [sin, cos]]; J1_dot = J1 S(r), S(r) = [[0, -r], [r, 0]].
A3  c23 = m11 u + s23 m13 r in H_hat1..3 with the constructor's ``s23`` (default +1, Fossen);
    the same value must be used in the plant.
A4  Drag coefficients are positive magnitudes; the nominal d_hat_ij are the additive sums of
    Appendix A at the measured |u|, |v|, |r| (inlined; identical to plant_fmu.model.iqv_forces).
A7  Option ``delta_sign``: +1 (default, literal reading) Delta = [delta, 0], Pi22 = -delta;
    -1 (alternative) Delta = [-delta, 0], Pi22 = +delta.  With +1 the vehicle is expected to
    end up travelling stern-first (docs/design.md §4.4); this is reported, not "fixed".
A8  The printed "J1_dot^-1 eta1d" is read as J1^T eta1d_dot (w above): -w in sigma_dot, +w in (33).
A9  Typos of (41)/(49): zeta3e (not zeta1e), tau_S3 (second "tau_S1"), w2c_hat (not "w2_hat").
A10 Option ``lambda2_literal``: 0 (default) uses (m_bar11 + m_bar22)|uv| and |Phi13|, |Phi23| in every
    term of Lambda2 (a valid bound, since Phi13, Phi23 < 0); 1 uses the print literally:
    (m_bar22 - m_bar11)|uv| and the signed Phi13, Phi23.  The literal Lambda2 is not clipped at 0.
A11 Bounds m_bar_ij = W |m_hat_ij|, d_bar_ij = W d_hat_ij(nu) (state dependent), N_bar_i = W N_hat_i,
    with W the constructor argument (paper: 0.2).  The nominal model is whatever VehicleParams is
    passed in; the plant may differ.
A12 zeta_dot_d (option ``zeta_dot_method``).  Analytically
    zeta_dot_d = Pi^-1(-K sigma_dot - [0; v_dot] + w_dot), with the exact
    sigma_dot = -S(r) v_p + nu1 - w and w_dot = -S(r) w + J1^T eta1d_ddot from the measured velocities.
    The sway acceleration v_dot = zeta2_dot + Phi23 zeta3_dot is taken from the nominal model:

    0 = option (a), default: zeta2_dot = H2_hat/N2_hat and zeta3_dot = (H3_hat + tau_zeta3)/N3_hat.
        tau_zeta3 then appears on both sides of (49); it is solved in closed form with
        kappa = Phi23/Pi22, q = 1 + kappa:
        N3_hat zeta3_dot = [N3_hat B3 - N3_hat g2 zeta3e - (Lambda2 + w2c_hat + beta2) tanh S2] / q,
        zeta3d_dot = B3 - kappa zeta3_dot and zeta1d_dot = B1 + Phi13 kappa zeta3_dot, where B1, B3
        are zeta1d_dot, zeta3d_dot evaluated with v_dot := H2_hat/N2_hat.  For the nominal model
        this gives exactly S2_dot = -(Lambda2 + w2c_hat + beta2) tanh(S2) / N3_hat and
        S1_dot = -(Lambda1 + w1_hat + beta1) tanh(S1) / N1_hat (when nothing saturates).
        *Clarification (not in the spec):* Lambda2 contains N_bar3 |zeta3d_dot|, and zeta3d_dot itself
        depends on tau_zeta3: zeta3d_dot = z0 + c |zeta3d_dot|, with z0 the value obtained without that
        term and c = W kappa tanh(S2) / q.  If W |kappa| < |q| (fixed at construction, attribute
        ``Lambda2_exact``; true for the paper's literal-sign cases) the equation has the unique solution
        z0/(1 - c) (z0 >= 0) or z0/(1 + c) (z0 < 0), and Lambda2 holds the exact |zeta3d_dot|.  Otherwise
        a solution need not exist (e.g. ROPOS Case 2 with delta_sign = -1) and Lambda2 uses |z0|.
        Lambda1 uses the final |zeta1d_dot|.  The constructor rejects the singular case
        q = 1 + Phi23/Pi22 = 0 (S2 then has no control authority).
    1 = option (b): v_dot := H2_hat/N2_hat (the Phi23 r_dot part dropped); zeta_dot_d = (B1, B3).
    Option (c) (filtered numerical derivative) is not implemented: it would need filter states
    beyond the four fixed STATES.  The previous-sample tau is never used for v_dot (A12).
A13 tau_u is saturated first (|tau_u| <= nominal.tau_u_max); then tau_r = tau_zeta3 - Phi13 tau_u,sat,
    saturated to nominal.tau_r_max.  So the zeta3 channel receives the designed tau_zeta3 whenever
    tau_r is not saturated.
A14 Controller states start at 0 (reset()).  Option ``anti_windup`` (default 0 = as printed)
    is an *extension, not in the paper*: with 1, int(zeta1e) and w1_hat are frozen over a step whose
    tau_u is saturated, int(zeta3e) and w2c_hat over a step whose tau_r is saturated (conditional
    integration).  As printed, the integrals and w_hat wind up during the saturated start, which on
    C-Ranger's complex path ends in a persistent spin at ~1.1 rad/s (measured; see
    tests/laws/test_bsiqv_law.py::test_integral_windup_on_cranger_complex_and_the_anti_windup_option).
A15 No angle error is used, so no wrapping is needed.
A18 The paper's Simulink evaluated the law continuously (ode14x); here it is a sampled,
    zero-order-hold controller (the common interface), i.e. evaluated once per communication step.

A5, A6, A16, A17 concern the plant, its data and the metrics, not the law.

Gain checks: k > 0 (Theorem 1 of [42]), delta > 0, mu1, mu2 > 0; g1, g2, beta1, beta2, rho1, rho2 >= 0
(g = 0 simply removes the integral action).  W >= 0, s23 in {+1, -1}.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from ._plant import DRAG_NAMES, field_index, iqv_coefficients, jit, saturate
from .contract import LawBase


class Constants(NamedTuple):
    """Everything the kernels need that is fixed at construction (gains, nominal model, bounds)."""

    g1: float               #: gains (eqs. 33, 36-37, 48-51)
    g2: float
    k: float
    beta1: float
    beta2: float
    rho1: float
    rho2: float
    Delta1: float           #: Delta = [Delta1, 0] (eq. 27, A7)
    inv_Pi22: float         #: 1 / Pi22, Pi22 = -Delta1
    Phi13: float            #: IQV of the nominal model (eqs. 5-8)
    Phi23: float
    N1: float
    inv_N2: float
    N3: float
    m11: float              #: nominal inertia for H_hat (A3)
    m22: float
    m23: float
    s23m13: float
    X_u: float              #: nominal drag (A4)
    X_uu: float
    X_ru: float
    X_r: float
    X_rr: float
    X_ur: float
    Y_v: float
    Y_vv: float
    Y_rv: float
    Y_r: float
    Y_vr: float
    Y_rr: float
    N_u: float
    N_uu: float
    N_vu: float
    N_ru: float
    N_v: float
    N_vv: float
    N_rv: float
    N_uv: float
    N_r: float
    N_vr: float
    N_rr: float
    N_ur: float
    W: float                #: bounds (A11): m_bar = W |m_hat|, N_bar = W N_hat
    mb22: float
    mb23: float
    N_bar1: float
    N_bar3: float
    cL_uv: float            #: coefficients of Lambda2 (eq. 51, A10)
    cL_vr: float
    cL_ur: float
    cL_rr: float
    P13: float
    P23: float
    method_a: bool          #: zeta_dot_method = 0 (option (a), A12)
    Lambda2_exact: bool     #: the |zeta3d_dot| fixed point of option (a) is unique
    kappa: float            #: Phi23 / Pi22
    inv_q: float            #: 1 / (1 + kappa)
    tau_u_max: float        #: nominal thrust limits (step 6, A13)
    tau_r_max: float
    inv_mu1: float          #: 1 / mu1, 1 / mu2 (eq. 46)
    inv_mu2: float
    anti_windup: bool       #: the anti_windup option (A14, extension)


#: the position of each constant in ``c``: kernels read ``c[CI.<field>]`` (:func:`plant_fmu.compiled.field_index`)
CI = field_index(Constants)


class Terms(NamedTuple):
    """The intermediate quantities of one evaluation (:func:`evaluate`), named as in the paper."""

    x_e: float              #: v_p = J1^T (eta1 - eta1d) = [x_e, y_e] (eq. 27) [m]
    y_e: float
    sigma1: float           #: sigma = v_p - Delta [m]
    sigma2: float
    w1: float               #: w = J1^T eta1d_dot [m/s] (A8)
    w2: float
    zeta1: float            #: quasi-velocities (eq. 5)
    zeta3: float
    zeta1_d: float          #: desired quasi-velocities (eq. 33)
    zeta3_d: float
    zeta1e: float           #: zeta - zeta_d (eq. 30)
    zeta3e: float
    S1: float               #: sliding surfaces (eqs. 36-37)
    S2: float
    H1: float               #: nominal H_hat (eqs. 12-14)
    H2: float
    H3: float
    sigma1_dot: float
    sigma2_dot: float
    zeta1d_dot: float       #: desired quasi-accelerations (A12)
    zeta3d_dot: float
    Lambda1: float          #: gain functions (eqs. 50-51)
    Lambda2: float
    tau_u: float            #: eq. (48), before saturation [N]
    tau_zeta3: float        #: eq. (49) [N m]
    tau_u_sat: float        #: the command (A13) [N]
    tau_r: float            #: Remark 2, before saturation [N m]
    tau_r_sat: float        #: the command [N m]


#: Names (in order) of the intermediate quantities returned by :meth:`Law.terms`.
TERM_NAMES = Terms._fields


@jit
def evaluate(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...]) -> Terms:
    """Steps 1-6 of docs/design.md §4.3 on one sample (``c``: the numbers of :class:`Constants`)."""
    g1, g2, k, beta1, beta2, rho1 = c[CI.g1], c[CI.g2], c[CI.k], c[CI.beta1], c[CI.beta2], c[CI.rho1]
    rho2 = c[CI.rho2]
    Delta1, inv_Pi22 = c[CI.Delta1], c[CI.inv_Pi22]
    Phi13, Phi23, N1, inv_N2, N3 = c[CI.Phi13], c[CI.Phi23], c[CI.N1], c[CI.inv_N2], c[CI.N3]
    m11, m22, m23, s23m13 = c[CI.m11], c[CI.m22], c[CI.m23], c[CI.s23m13]
    X_u, X_uu, X_ru, X_r, X_rr, X_ur = c[CI.X_u], c[CI.X_uu], c[CI.X_ru], c[CI.X_r], c[CI.X_rr], c[CI.X_ur]
    Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr = c[CI.Y_v], c[CI.Y_vv], c[CI.Y_rv], c[CI.Y_r], c[CI.Y_vr], c[CI.Y_rr]
    N_u, N_uu, N_vu, N_ru, N_v, N_vv = c[CI.N_u], c[CI.N_uu], c[CI.N_vu], c[CI.N_ru], c[CI.N_v], c[CI.N_vv]
    N_rv, N_uv, N_r, N_vr, N_rr, N_ur = c[CI.N_rv], c[CI.N_uv], c[CI.N_r], c[CI.N_vr], c[CI.N_rr], c[CI.N_ur]
    W, mb22, mb23, N_bar1, N_bar3, cL_uv = c[CI.W], c[CI.mb22], c[CI.mb23], c[CI.N_bar1], c[CI.N_bar3], c[CI.cL_uv]
    cL_vr, cL_ur, cL_rr, P13, P23 = c[CI.cL_vr], c[CI.cL_ur], c[CI.cL_rr], c[CI.P13], c[CI.P23]
    method_a, Lambda2_exact, kappa, inv_q = c[CI.method_a], c[CI.Lambda2_exact], c[CI.kappa], c[CI.inv_q]
    tau_u_max, tau_r_max = c[CI.tau_u_max], c[CI.tau_r_max]
    x, y, psi, u, v, r = meas
    x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
    int_zeta1e, int_zeta3e, w1_hat, w2c_hat = state

    # step 1: quasi-velocities (eq. 5)
    zeta1 = u - Phi13 * r
    zeta3 = r
    # step 2: v_p = J1^T (eta1 - eta1d), sigma = v_p - Delta, w = J1^T eta1d_dot (eq. 27, A8)
    cs, sn = math.cos(psi), math.sin(psi)
    e_x, e_y = x - x_d, y - y_d
    x_e = cs * e_x + sn * e_y
    y_e = -sn * e_x + cs * e_y
    sigma1 = x_e - Delta1
    sigma2 = y_e
    w1 = cs * xd_dot + sn * yd_dot
    w2 = -sn * xd_dot + cs * yd_dot
    # step 3: desired quasi-velocities (eq. 33, explicit form of §4.1)
    zeta3_d = (-k * sigma2 - v + w2) * inv_Pi22
    zeta1_d = -k * sigma1 + w1 - Phi13 * zeta3_d
    zeta1e = zeta1 - zeta1_d                      # eq. (30)
    zeta3e = zeta3 - zeta3_d
    S1 = g1 * int_zeta1e + zeta1e                 # eq. (36)
    S2 = g2 * int_zeta3e + zeta3e                 # eq. (37)

    # nominal drag coefficients (Appendix A, A4) and H_hat (eqs. 12-14, A3)
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = X_u + X_uu * au + X_ru * ar
    d13 = X_r + X_rr * ar + X_ur * au
    d22 = Y_v + Y_vv * av + Y_rv * ar
    d23 = Y_r + Y_vr * av + Y_rr * ar
    d31 = N_u + N_uu * au + N_vu * av + N_ru * ar
    d32 = N_v + N_vv * av + N_rv * ar + N_uv * au
    d33 = N_r + N_vr * av + N_rr * ar + N_ur * au
    a = m22 * v + m23 * r                         # = -c13
    b = m11 * u + s23m13 * r                      # = c23
    H1 = a * r - d11 * u - d13 * r
    H2 = -b * r - d22 * v - d23 * r
    H3 = (-a * u + b * v + Phi13 * a * r - Phi23 * b * r
          - (Phi13 * d11 + d31) * u - (Phi23 * d22 + d32) * v
          - (Phi13 * d13 + Phi23 * d23 + d33) * r)

    # step 4: zeta_dot_d = Pi^-1 (-K sigma_dot - [0; v_dot] + w_dot) (A12)
    sigma1_dot = r * y_e + u - w1                 # sigma_dot = -S(r) v_p + nu1 - w
    sigma2_dot = -r * x_e + v - w2
    w1_dot = r * w2 + cs * xd_ddot + sn * yd_ddot  # w_dot = -S(r) w + J1^T eta1d_ddot
    w2_dot = -r * w1 - sn * xd_ddot + cs * yd_ddot
    zeta2_dot = H2 * inv_N2                       # nominal, disturbance unknown (eq. 10)
    B3 = (-k * sigma2_dot - zeta2_dot + w2_dot) * inv_Pi22
    B1 = -k * sigma1_dot + w1_dot - Phi13 * B3

    # step 5: gain functions (eqs. 50-51, A10, A11) and step 6: controls (eqs. 48-49)
    tanh_S1 = math.tanh(S1)
    tanh_S2 = math.tanh(S2)
    Lambda2_0 = (cL_uv * abs(u * v) + cL_vr * abs(v * r) + cL_ur * abs(u * r) + cL_rr * r * r
                 + W * ((d31 + P13 * d11) * au + (d32 + P23 * d22) * av + (d33 + P13 * d13 + P23 * d23) * ar)
                 + g2 * N_bar3 * abs(zeta3e) + rho2)
    G2_0 = Lambda2_0 + w2c_hat + beta2
    if method_a:
        # N3 zeta3_dot = [N3 B3 - N3 g2 zeta3e - (Lambda2 + w2c_hat + beta2) tanh S2] / q and
        # zeta3d_dot = B3 - kappa zeta3_dot (A12), where Lambda2 holds N_bar3 |zeta3d_dot|:
        # zeta3d_dot = z0 + c_fp |zeta3d_dot|, solved exactly when unique (|c_fp| <= W |kappa/q| < 1)
        R = N3 * B3 - N3 * g2 * zeta3e - G2_0 * tanh_S2
        z0 = B3 - kappa * R * inv_q / N3
        if Lambda2_exact:
            c_fp = kappa * W * tanh_S2 * inv_q                     # N_bar3 / N3 = W
            abs_zeta3d_dot = abs(z0 / (1.0 - c_fp) if z0 >= 0.0 else z0 / (1.0 + c_fp))
        else:
            abs_zeta3d_dot = abs(z0)
        Lambda2 = Lambda2_0 + N_bar3 * abs_zeta3d_dot               # (51)
        N3_zeta3_dot = (R - N_bar3 * abs_zeta3d_dot * tanh_S2) * inv_q   # = H3_hat + tau_zeta3 (49)
        tau_zeta3 = N3_zeta3_dot - H3
        zeta3d_dot = B3 - kappa * N3_zeta3_dot / N3
        zeta1d_dot = B1 + Phi13 * kappa * N3_zeta3_dot / N3
    else:
        zeta3d_dot = B3
        zeta1d_dot = B1
        Lambda2 = Lambda2_0 + N_bar3 * abs(zeta3d_dot)
        tau_zeta3 = -H3 + N3 * zeta3d_dot - N3 * g2 * zeta3e - (Lambda2 + w2c_hat + beta2) * tanh_S2  # (49)
    Lambda1 = (mb22 * abs(v * r) + mb23 * r * r + W * (d11 * au + d13 * ar)
               + N_bar1 * abs(zeta1d_dot) + g1 * N_bar1 * abs(zeta1e) + rho1)                      # (50)
    tau_u = -H1 + N1 * zeta1d_dot - N1 * g1 * zeta1e - (Lambda1 + w1_hat + beta1) * tanh_S1          # (48)
    tau_u_sat = saturate(tau_u, tau_u_max)        # A13: saturate tau_u first
    tau_r = tau_zeta3 - Phi13 * tau_u_sat         # Remark 2
    tau_r_sat = saturate(tau_r, tau_r_max)
    return Terms(x_e, y_e, sigma1, sigma2, w1, w2, zeta1, zeta3, zeta1_d, zeta3_d,
                 zeta1e, zeta3e, S1, S2, H1, H2, H3, sigma1_dot, sigma2_dot,
                 zeta1d_dot, zeta3d_dot, Lambda1, Lambda2, tau_u, tau_zeta3, tau_u_sat, tau_r, tau_r_sat)


@jit
def step_kernel(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...],
                h: float) -> tuple[float, float, tuple[float, float, float, float], tuple[float, ...]]:
    """The command for [t_k, t_k + h], the state at t_k + h and the monitors at t_k (contract kernel).

    The state advances by explicit Euler of d/dt(int zeta1e, int zeta3e, w1_hat, w2c_hat) =
    (zeta1e, zeta3e, |S1|/mu1, |S2|/mu2) (eqs. 36, 37, 46); with ``anti_windup`` a channel whose
    command saturates keeps its integral and estimate (A14).
    """
    inv_mu1, inv_mu2, anti_windup = c[CI.inv_mu1], c[CI.inv_mu2], c[CI.anti_windup]
    t = evaluate(c, meas, ref, state)
    int_zeta1e, int_zeta3e, w1_hat, w2c_hat = state
    monitors = (t.x_e, t.y_e, t.S1, t.S2, t.zeta1_d, t.zeta3_d, w1_hat, w2c_hat, t.tau_u, t.tau_r)
    if h:
        if not (anti_windup and t.tau_u != t.tau_u_sat):     # tau_u saturated: freeze the surge channel
            int_zeta1e = int_zeta1e + h * t.zeta1e
            w1_hat = w1_hat + h * abs(t.S1) * inv_mu1
        if not (anti_windup and t.tau_r != t.tau_r_sat):     # tau_r saturated: freeze the zeta3 channel
            int_zeta3e = int_zeta3e + h * t.zeta3e
            w2c_hat = w2c_hat + h * abs(t.S2) * inv_mu2
    return t.tau_u_sat, t.tau_r_sat, (int_zeta1e, int_zeta3e, w1_hat, w2c_hat), monitors


class Law(LawBase):
    """BS-IQV tracking controller (Herman 2025, §4), sampled with explicit-Euler controller states.

    Parameters
    ----------
    nominal : VehicleParams
        The model the controller believes: Phi_hat, N_hat, H_hat and the bounds use it; its
        ``tau_u_max``/``tau_r_max`` are the saturation limits of step 6.
    gains : mapping
        The ten gains of :attr:`GAINS` (paper symbols).
    W : float
        Relative model-inaccuracy bound of the nominal parameters (A11; paper 0.2).
    s23 : {1, -1}
        Sign of m13 in c23 = m11 u + s23 m13 r (A3); use the plant's value.
    **options : int
        ``delta_sign`` (+1/-1, A7), ``lambda2_literal`` (0/1, A10), ``zeta_dot_method`` (0/1, A12),
        ``anti_windup`` (0/1, extension; A14 in the module docstring).

    Raises
    ------
    ValueError
        A missing, non-finite or out-of-range gain, a bad W/s23, an unknown option or option
        value, or gains for which option (a) is singular (1 + Phi23/Pi22 = 0; module docstring, A12).
    """

    TITLE = "BS-IQV"
    GAINS = ("g1", "g2", "k", "delta", "mu1", "mu2", "beta1", "beta2", "rho1", "rho2")
    GAIN_UNITS = {
        "g1": "1/s", "g2": "1/s", "k": "1/s", "delta": "m", "mu1": "m/N", "mu2": "rad/(N.m)",
        "beta1": "N", "beta2": "N.m", "rho1": "N", "rho2": "N.m",
    }
    GAIN_DOC = {
        "g1": "integral gain of the surge sliding surface S1 = g1*int(zeta1e) + zeta1e (eq. 36)",
        "g2": "integral gain of the yaw sliding surface S2 = g2*int(zeta3e) + zeta3e (eq. 37)",
        "k": "kinematic convergence rate of sigma, K = k*I (eq. 33)",
        "delta": "error margin Delta = [delta, 0]: offset of the controlled point along body x (eq. 27)",
        "mu1": "inverse adaptation rate, dw1_hat/dt = |S1|/mu1 (eq. 46)",
        "mu2": "inverse adaptation rate, dw2c_hat/dt = |S2|/mu2 (eq. 46)",
        "beta1": "constant switching gain of the surge channel (eqs. 40, 48)",
        "beta2": "constant switching gain of the yaw (zeta3) channel (eqs. 41, 49)",
        "rho1": "margin in the gain function Lambda1 (eq. 50)",
        "rho2": "margin in the gain function Lambda2 (eq. 51)",
    }
    OPTIONS = {
        "delta_sign": (1, "sign of Delta (A7): +1 literal Delta=[delta,0], Pi22=-delta (reproduces the paper); "
                          "-1 alternative Delta=[-delta,0], Pi22=+delta"),
        "lambda2_literal": (0, "Lambda2 of eq. 51 (A10): 0 valid bound (m_bar11+m_bar22, |Phi_hat|); "
                               "1 paper-literal (m_bar22-m_bar11, signed Phi_hat)"),
        "zeta_dot_method": (0, "desired quasi-acceleration (A12): 0 option (a), v_dot from the nominal model "
                               "with the tau_zeta3 loop solved exactly; 1 option (b), v_dot = H2_hat/N2_hat"),
        "anti_windup": (0, "0 integrate the controller states as printed (paper); 1 extension, not in the paper: "
                           "freeze int(zeta1e), w1_hat while tau_u saturates and int(zeta3e), w2c_hat while "
                           "tau_r saturates"),
    }
    STATES = ("int_zeta1e", "int_zeta3e", "w1_hat", "w2c_hat")
    MONITORS = ("x_e", "y_e", "S1", "S2", "zeta1_d", "zeta3_d", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")
    MONITOR_UNITS = {
        "x_e": "m", "y_e": "m", "S1": "m/s", "S2": "rad/s", "zeta1_d": "m/s", "zeta3_d": "rad/s",
        "w1_hat": "N", "w2_hat": "N.m", "tau_u_demand": "N", "tau_r_demand": "N.m",
    }
    MONITOR_DOC = {
        "x_e": "body-frame position error along x, [x_e, y_e] = J1^T(psi)(eta1 - eta1d) (eq. 27)",
        "y_e": "body-frame position error along y (eq. 27)",
        "S1": "surge sliding surface S1 = g1*int(zeta1e) + zeta1e (eq. 36)",
        "S2": "yaw sliding surface S2 = g2*int(zeta3e) + zeta3e (eq. 37)",
        "zeta1_d": "desired quasi-velocity zeta1_d (eq. 33)",
        "zeta3_d": "desired quasi-velocity zeta3_d = r_d (eq. 33)",
        "w1_hat": "adaptive estimate w1_hat of the surge channel (eq. 46)",
        "w2_hat": "adaptive estimate w2c_hat of the zeta3 channel (eq. 46)",
        "tau_u_demand": "the law's surge force before its saturation (eq. 48); tau_u is it clipped to tau_u_max",
        "tau_r_demand": "the law's yaw moment before its saturation (Remark 2, with the saturated tau_u)",
    }

    POSITIVE = ("k", "delta", "mu1", "mu2")
    NONNEGATIVE = ("g1", "g2", "beta1", "beta2", "rho1", "rho2")
    ALLOWED = {"delta_sign": (1, -1)}
    kernel = staticmethod(step_kernel)
    evaluate = staticmethod(evaluate)

    def setup(self) -> Constants:
        g, W, opts, p = self.gains, self.W, self.options, self.nominal
        # IQV quantities of the nominal model (eqs. 5-8)
        q = iqv_coefficients(p)
        self.Phi13, self.Phi23 = q.Phi13, q.Phi23
        self.N1, self.N2, self.N3 = q.N1, q.N2, q.N3
        # Delta and Pi (eqs. 27, 32; A7)
        self.Delta1 = opts["delta_sign"] * g["delta"]
        self.Pi22 = -self.Delta1
        # option (a): tau_zeta3 loop (A12)
        self.kappa = self.Phi23 / self.Pi22
        self.q = 1.0 + self.kappa
        if opts["zeta_dot_method"] == 0 and abs(self.q) < 1e-9:
            raise ValueError(
                f"{self.TITLE}: zeta_dot_method=0 (option (a)) is singular for these gains: "
                f"1 + Phi23/Pi22 = {self.q:.3g} (Pi22 = {self.Pi22!r} = -Phi23; delta = {g['delta']!r}, "
                f"delta_sign = {opts['delta_sign']}): S2 has no control authority; choose another delta")
        #: True: Lambda2 holds the exact |zeta3d_dot| (fixed point unique, W |kappa| < |q|); False: |z0|
        self.Lambda2_exact = W * abs(self.kappa) < abs(self.q)
        # bounds (A11)
        self.m_bar = {n: W * abs(getattr(p, n)) for n in ("m11", "m22", "m13", "m23")}
        self.N_bar1, self.N_bar3 = W * self.N1, W * self.N3
        mb11, mb22, mb13, mb23 = (self.m_bar[n] for n in ("m11", "m22", "m13", "m23"))
        # coefficients of Lambda2 (eq. 51; A10)
        if opts["lambda2_literal"]:
            P13, P23 = self.Phi13, self.Phi23
            c_uv = mb22 - mb11
        else:
            P13, P23 = abs(self.Phi13), abs(self.Phi23)
            c_uv = mb11 + mb22
        self.Lambda2_coeffs = (c_uv, mb13 + P13 * mb22, mb23 + P23 * mb11, P23 * mb13 + P13 * mb23, P13, P23)
        cL_uv, cL_vr, cL_ur, cL_rr, _, _ = self.Lambda2_coeffs
        drag = {n: getattr(p, n) for n in DRAG_NAMES}
        return Constants(
            g1=g["g1"], g2=g["g2"], k=g["k"], beta1=g["beta1"], beta2=g["beta2"], rho1=g["rho1"], rho2=g["rho2"],
            Delta1=self.Delta1, inv_Pi22=1.0 / self.Pi22,
            Phi13=self.Phi13, Phi23=self.Phi23, N1=self.N1, inv_N2=1.0 / self.N2, N3=self.N3,
            m11=p.m11, m22=p.m22, m23=p.m23, s23m13=self.s23 * p.m13, **drag,
            W=W, mb22=mb22, mb23=mb23, N_bar1=self.N_bar1, N_bar3=self.N_bar3,
            cL_uv=cL_uv, cL_vr=cL_vr, cL_ur=cL_ur, cL_rr=cL_rr, P13=P13, P23=P23,
            method_a=opts["zeta_dot_method"] == 0, Lambda2_exact=self.Lambda2_exact, kappa=self.kappa,
            inv_q=1.0 / self.q if self.q else 0.0,
            tau_u_max=float(p.tau_u_max), tau_r_max=float(p.tau_r_max),
            inv_mu1=1.0 / g["mu1"], inv_mu2=1.0 / g["mu2"], anti_windup=bool(opts["anti_windup"]))
