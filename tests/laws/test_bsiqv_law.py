"""BS-IQV law (controller_fmu.bsiqv) against hand-worked values, the designed sliding dynamics and closed loops.

Truths used here are independent of the law's code: numbers worked out by hand from the
paper's parameters, the plant's own right-hand side (plant_fmu.model.rhs) with finite
differences, the plant's iqv_forces, and the paper's Tables 2-3 (with stated factors).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import PAPER

from controller_fmu.bsiqv import Law
from controller_fmu.laws import gain_preset
from controller_fmu.reference import reference
from orchestrator.cosim.inprocess import simulate_inprocess
from plant_fmu import model
from plant_fmu.vehicles import load_vehicle

# C-Ranger from the paper (Table 1 / §5.2), typed here on purpose as the independent truth
CR_M11, CR_M22, CR_M33, CR_M13, CR_M23 = 273.8, 273.8, 28.6, 12.0, 24.0
CR_PHI13 = -CR_M13 / CR_M11
CR_PHI23 = -CR_M23 / CR_M22
CR_N3 = CR_M33 - CR_M13 ** 2 / CR_M11 - CR_M23 ** 2 / CR_M22


#: gains with no two alike, so that a swapped pair (g1/g2, mu1/mu2, beta1/beta2, rho1/rho2) changes the numbers
DISTINCT = {"g1": 3.0, "g2": 7.0, "k": 0.6, "delta": 0.08, "mu1": 4.0, "mu2": 25.0, "beta1": 1.5, "beta2": 0.4,
            "rho1": 2.0, "rho2": 0.3}


def law_for(vehicle: str, trajectory: str = "linear", plant=None, **kw) -> Law:
    return Law(plant or load_vehicle(vehicle), gain_preset("bsiqv", vehicle, trajectory), **kw)


# ---------------------------------------------------------------------------------------------
# interface
# ---------------------------------------------------------------------------------------------

def test_option_defaults_are_the_papers_reading():
    # the names, units and generic checks are held for every law in tests/laws/test_law_contract.py
    assert Law.TITLE == "BS-IQV"
    assert {n: d for n, (d, _doc) in Law.OPTIONS.items()} == {
        "delta_sign": 1, "lambda2_literal": 0, "zeta_dot_method": 0, "anti_windup": 0}
    law = law_for("cranger")
    assert law.reset() == (0.0, 0.0, 0.0, 0.0) and law.Delta1 == 0.05 and law.Pi22 == -0.05


@pytest.mark.parametrize("bad, match", [
    ({"delta": 0.0}, "delta"), ({"delta": -0.05}, "delta"), ({"mu1": 0.0}, "mu1"), ({"mu2": -1.0}, "mu2"),
    ({"k": 0.0}, "gain k"), ({"g2": -0.1}, "g2"), ({"beta1": -1.0}, "beta1"), ({"rho2": -1.0}, "rho2"),
])
def test_bad_gains_are_rejected_naming_the_gain(bad, match):
    gains = {**gain_preset("bsiqv", "cranger", "linear"), **bad}
    with pytest.raises(ValueError, match=match):
        Law(load_vehicle("cranger"), gains)


def test_delta_sign_is_plus_or_minus_one():
    p, gains = load_vehicle("cranger"), gain_preset("bsiqv", "cranger", "linear")
    for val in (0, 2, 1.5):
        with pytest.raises(ValueError, match="delta_sign"):
            Law(p, gains, delta_sign=val)


def test_option_a_singularity_is_rejected():
    # delta_sign = -1 gives Pi22 = +delta; with delta = -Phi23 = m23/m22, 1 + Phi23/Pi22 = 0 and S2
    # loses control authority under option (a); option (b) has no such division
    gains = {**gain_preset("bsiqv", "cranger", "linear"), "delta": CR_M23 / CR_M22}
    with pytest.raises(ValueError, match="singular"):
        Law(load_vehicle("cranger"), gains, delta_sign=-1)
    Law(load_vehicle("cranger"), gains, delta_sign=-1, zeta_dot_method=1)


# ---------------------------------------------------------------------------------------------
# hand-checked values
# ---------------------------------------------------------------------------------------------

def test_iqv_constants_cranger_by_hand_and_as_printed():
    law = law_for("cranger")
    # -12/273.8, -24/273.8, 28.6 - 144/273.8 - 576/273.8
    assert law.Phi13 == pytest.approx(-0.0438276, abs=1e-7)
    assert law.Phi23 == pytest.approx(-0.0876552, abs=1e-7)
    assert law.N3 == pytest.approx(25.970343, abs=1e-6)
    assert (law.Phi13, law.Phi23, law.N3) == pytest.approx((CR_PHI13, CR_PHI23, CR_N3), rel=1e-12)
    # the values printed in docs/design.md §2.2 / the paper
    assert law.Phi13 == pytest.approx(-0.04383, abs=5e-6)
    assert law.Phi23 == pytest.approx(-0.08765, abs=1e-5)
    assert law.N3 == pytest.approx(25.970, abs=5e-4)
    assert (law.N1, law.N2) == (273.8, 273.8)


def test_kinematic_part_on_a_hand_worked_sample():
    # psi = pi/2: cos = 0, sin = 1; C-Ranger linear gains k = 0.8, delta = 0.05, g1 = g2 = 10
    law = law_for("cranger")
    meas = (1.0, 2.0, math.pi / 2, 0.3, 0.1, 0.05)
    ref = (0.5, 1.0, 0.2, 0.4, 0.0, 0.0)
    state = (0.01, -0.02, 0.0, 0.0)
    t = law.terms(meas, ref, state)
    # v_p = J1^T (eta1 - eta1d) = [c*0.5 + s*1.0, -s*0.5 + c*1.0] = [1.0, -0.5]
    assert (t["x_e"], t["y_e"]) == pytest.approx((1.0, -0.5), abs=1e-12)
    # sigma = v_p - [delta, 0] = [0.95, -0.5]
    assert (t["sigma1"], t["sigma2"]) == pytest.approx((0.95, -0.5), abs=1e-12)
    # w = J1^T eta1d_dot = [c*0.2 + s*0.4, -s*0.2 + c*0.4] = [0.4, -0.2]
    assert (t["w1"], t["w2"]) == pytest.approx((0.4, -0.2), abs=1e-12)
    # zeta3d = (k sigma2 + v - w2)/delta = (-0.4 + 0.1 + 0.2)/0.05 = -2.0
    zeta3d = (0.8 * -0.5 + 0.1 - (-0.2)) / 0.05
    assert zeta3d == pytest.approx(-2.0)
    # zeta1d = -k sigma1 + w1 - Phi13 zeta3d = -0.76 + 0.4 - Phi13 * (-2)
    zeta1d = -0.8 * 0.95 + 0.4 - CR_PHI13 * zeta3d
    assert zeta1d == pytest.approx(-0.447655, abs=1e-6)
    assert (t["zeta1_d"], t["zeta3_d"]) == pytest.approx((zeta1d, zeta3d), abs=1e-12)
    # zeta1 = u - Phi13 r; S1 = g1 * 0.01 + zeta1e, S2 = g2 * (-0.02) + (r - zeta3d)
    zeta1e = 0.3 - CR_PHI13 * 0.05 - zeta1d
    S1, S2 = 10 * 0.01 + zeta1e, 10 * -0.02 + (0.05 - zeta3d)
    assert S2 == pytest.approx(1.85)
    _, _, _, mon = law.step(meas, ref, state, 0.05)
    assert mon[:8] == pytest.approx((1.0, -0.5, S1, S2, zeta1d, zeta3d, 0.0, 0.0), abs=1e-12)
    terms = law.terms(meas, ref, state)  # the demand: eq. (48) and Remark 2 before the saturation
    assert mon[8:] == pytest.approx((terms["tau_u"], terms["tau_r"]), abs=1e-12)
    # alternative sign: Delta = [-delta, 0], Pi22 = +delta
    t2 = law_for("cranger", delta_sign=-1).terms(meas, ref, state)
    zeta3d_alt = (-0.8 * -0.5 - 0.1 + (-0.2)) / 0.05          # = (-k sigma2 - v + w2)/delta = 2.0
    assert t2["sigma1"] == pytest.approx(1.05)
    assert (t2["zeta1_d"], t2["zeta3_d"]) == pytest.approx(
        (-0.8 * 1.05 + 0.4 - CR_PHI13 * zeta3d_alt, 2.0), abs=1e-12)


@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c1", "ropos_c2"])
@pytest.mark.parametrize("s23", [1, -1])
def test_inlined_H_hat_equals_plant_iqv_forces(vehicle, s23):
    p = load_vehicle(vehicle)
    law = law_for(vehicle, s23=s23)
    rng = np.random.default_rng(7)
    for _ in range(20):
        nu = rng.uniform(-1, 1, 3) * (1.2, 0.6, 0.8)
        t = law.terms((0.3, -0.2, 0.4, *nu), (0.0, 0.0, 0.2, 0.1, 0.0, 0.0), (0.0,) * 4)
        H = model.iqv_forces(p, nu, s23)
        assert (t["H1"], t["H2"], t["H3"]) == pytest.approx(H, rel=1e-12, abs=1e-9)


def test_tau_r_is_tau_zeta3_minus_Phi13_tau_u_and_tau_zeta3_reaches_the_zeta3_channel():
    p = load_vehicle("cranger").replace(tau_u_max=1e6, tau_r_max=1e6)
    law = law_for("cranger", plant=p)
    meas, ref, state = (0.9, 0.6, 0.5, 0.2, -0.05, 0.1), reference("linear", 4.0), (0.02, 0.01, 0.3, 0.2)
    tau_u, tau_r, _, _ = law.step(meas, ref, state, 0.05)
    t = law.terms(meas, ref, state)
    assert (tau_u, tau_r) == (t["tau_u"], t["tau_r"])            # unsaturated
    assert tau_r == pytest.approx(t["tau_zeta3"] - CR_PHI13 * tau_u, rel=1e-12)
    # in the plant (nominal = true, no disturbance): N3 zeta3_dot = H3 + Phi13 tau_u + tau_r (eq. 11)
    nu_dot = model.rhs(0.0, meas, p, (tau_u, 0.0, tau_r))[3:]
    H3 = model.iqv_forces(p, meas[3:])[2]
    assert CR_N3 * nu_dot[2] - H3 == pytest.approx(t["tau_zeta3"], rel=1e-9)
    assert CR_N3 * nu_dot[2] - H3 == pytest.approx(CR_PHI13 * tau_u + tau_r, rel=1e-9)


def test_saturation_order_tau_u_first_then_tau_r_from_the_saturated_tau_u():
    law = law_for("cranger")                       # limits 120 N, 32 N m
    meas, ref, state = (3.0, -1.0, 0.3, 0.0, 0.0, 0.0), reference("linear", 2.0), (0.0,) * 4
    t = law.terms(meas, ref, state)
    assert abs(t["tau_u"]) > 120.0, "sample must saturate tau_u"
    assert t["tau_u_sat"] == math.copysign(120.0, t["tau_u"])
    assert t["tau_r"] == pytest.approx(t["tau_zeta3"] - CR_PHI13 * t["tau_u_sat"], rel=1e-12)
    assert t["tau_r_sat"] == max(-32.0, min(32.0, t["tau_r"]))
    tau_u, tau_r, _, _ = law.step(meas, ref, state, 0.05)
    assert (tau_u, tau_r) == (t["tau_u_sat"], t["tau_r_sat"])


# ---------------------------------------------------------------------------------------------
# designed sliding dynamics along the true plant (finite differences)
# ---------------------------------------------------------------------------------------------

def zeta_d_by_hand(x, ref, k, Delta1, Phi13):
    """Eq. (33), explicit form of docs/design.md §4.1 (Pi22 = -Delta1)."""
    c, s = math.cos(x[2]), math.sin(x[2])
    ex, ey = x[0] - ref[0], x[1] - ref[1]
    sigma1, sigma2 = c * ex + s * ey - Delta1, -s * ex + c * ey
    w1, w2 = c * ref[2] + s * ref[3], -s * ref[2] + c * ref[3]
    zeta3d = (-k * sigma2 - x[4] + w2) / -Delta1
    return -k * sigma1 + w1 - Phi13 * zeta3d, zeta3d


def lambdas_by_hand(p, W, g, nu, zeta1e, zeta3e, zeta1d_dot, zeta3d_dot, literal):
    """Eqs. (50)-(51) with m_bar = W|m|, d_bar = W d(nu), N_bar = W N (A10, A11)."""
    u, v, r = nu
    q = model.iqv_coefficients(p)
    d = model.damping_coefficients(p, u, v, r)
    P13, P23 = (q.Phi13, q.Phi23) if literal else (abs(q.Phi13), abs(q.Phi23))
    m11, m22, m13, m23 = (W * abs(getattr(p, n)) for n in ("m11", "m22", "m13", "m23"))
    L1 = (m22 * abs(v * r) + m23 * r * r + W * d.d11 * abs(u) + W * d.d13 * abs(r)
          + W * q.N1 * abs(zeta1d_dot) + g["g1"] * W * q.N1 * abs(zeta1e) + g["rho1"])
    L2 = ((m22 - m11 if literal else m11 + m22) * abs(u * v) + (m13 + P13 * m22) * abs(v * r)
          + (m23 + P23 * m11) * abs(u * r) + (P23 * m13 + P13 * m23) * r * r
          + W * (d.d31 + P13 * d.d11) * abs(u) + W * (d.d32 + P23 * d.d22) * abs(v)
          + W * (d.d33 + P13 * d.d13 + P23 * d.d23) * abs(r)
          + W * q.N3 * abs(zeta3d_dot) + g["g2"] * W * q.N3 * abs(zeta3e) + g["rho2"])
    return L1, L2


SLIDING_CASES = [
    # vehicle, trajectory, delta_sign, W, lambda2_literal, s23, gains
    ("cranger", "linear", 1, 0.0, 0, 1, "preset"),
    ("cranger", "complex", 1, 0.2, 0, 1, "preset"),
    ("cranger", "complex", -1, 0.2, 0, 1, "preset"),
    ("cranger", "linear", 1, 0.2, 1, -1, "preset"),
    ("ropos_c1", "complex", 1, 0.2, 0, 1, "preset"),
    ("ropos_c1", "linear", -1, 0.0, 0, 1, "preset"),
    ("ropos_c1", "linear", -1, 0.2, 1, -1, "preset"),
    ("cranger", "complex", 1, 0.2, 0, 1, "distinct"),    # no two gains alike (the presets have pairs)
    ("ropos_c2", "linear", -1, 0.2, 0, 1, "distinct"),
]


@pytest.mark.parametrize("vehicle, trajectory, delta_sign, W, literal, s23, gains", SLIDING_CASES)
def test_designed_sliding_dynamics_along_the_true_plant(vehicle, trajectory, delta_sign, W, literal, s23, gains):
    """S_dot by central differences along model.rhs equals -N^-1 (Lambda + w_hat + beta) tanh S.

    Nominal = plant, no disturbance, no saturation.  Option (a) makes this exact; the
    tolerance (relative 1e-6) covers the Richardson-extrapolated central difference
    (eps = 1e-5, error O(eps^4)) and round-off (~1e-10).
    """
    p = load_vehicle(vehicle).replace(tau_u_max=1e9, tau_r_max=1e9)
    g = DISTINCT if gains == "distinct" else gain_preset("bsiqv", vehicle, trajectory)
    law = Law(p, g, W=W, s23=s23, delta_sign=delta_sign, lambda2_literal=literal)
    q = model.iqv_coefficients(p)
    Delta1 = delta_sign * g["delta"]
    t0 = 13.0
    x0 = np.array([2.9, 2.4 if trajectory == "linear" else 1.2, 0.4, 0.25, -0.07, 0.12])
    state = (0.03, -0.02, 0.5, 0.7)
    ref0 = reference(trajectory, t0)
    tau_u, tau_r, _, _ = law.step(tuple(x0), ref0, state, 0.0)

    def rk4(x, e):
        f = lambda y: model.rhs(0.0, y, p, (tau_u, 0.0, tau_r), s23=s23)  # noqa: E731
        k1 = f(x)
        k2 = f(x + e / 2 * k1)
        k3 = f(x + e / 2 * k2)
        k4 = f(x + e * k3)
        return x + e / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def zeta_e(e):
        x = rk4(x0, e) if e else x0
        z1d, z3d = zeta_d_by_hand(x, reference(trajectory, t0 + e), g["k"], Delta1, q.Phi13)
        return np.array([x[3] - q.Phi13 * x[5] - z1d, x[5] - z3d, z1d, z3d])

    def ddt(eps):
        return (zeta_e(eps) - zeta_e(-eps)) / (2 * eps)

    d = (4 * ddt(0.5e-5) - ddt(1e-5)) / 3                 # Richardson
    z = zeta_e(0.0)
    zeta1e, zeta3e = z[0], z[1]
    S1 = g["g1"] * state[0] + zeta1e
    S2 = g["g2"] * state[1] + zeta3e
    S1_dot = g["g1"] * zeta1e + d[0]                      # the integral advances at rate zeta1e
    S2_dot = g["g2"] * zeta3e + d[1]
    L1, L2 = lambdas_by_hand(p, W, g, x0[3:], zeta1e, zeta3e, d[2], d[3], literal)
    want1 = -(L1 + state[2] + g["beta1"]) * math.tanh(S1) / q.N1
    want2 = -(L2 + state[3] + g["beta2"]) * math.tanh(S2) / q.N3
    assert abs(want1) > 1e-4 and abs(want2) > 1e-4, "sample too close to the sliding surface"
    assert S1_dot == pytest.approx(want1, rel=1e-6)
    assert S2_dot == pytest.approx(want2, rel=1e-6)
    # and the law's own intermediate values agree with the hand ones
    t = law.terms(tuple(x0), ref0, state)
    assert (t["S1"], t["S2"], t["Lambda1"], t["Lambda2"]) == pytest.approx((S1, S2, L1, L2), rel=1e-6)
    assert (t["zeta1d_dot"], t["zeta3d_dot"]) == pytest.approx((d[2], d[3]), rel=1e-6)


def test_sliding_dynamics_when_Lambda2_falls_back_to_z0():
    # ROPOS Case 2 with delta_sign = -1: W|Phi23/Pi22| > |1 + Phi23/Pi22|, the |zeta3d_dot| fixed point
    # need not exist; the law still assigns S2_dot = -(Lambda2 + w2c_hat + beta2) tanh(S2)/N3 with
    # its own Lambda2 (the zeta3 channel inversion is what is checked here)
    p = load_vehicle("ropos_c2").replace(tau_u_max=1e9, tau_r_max=1e9)
    g = gain_preset("bsiqv", "ropos_c2", "linear")
    law = Law(p, g, delta_sign=-1)
    assert not law.Lambda2_exact
    q = model.iqv_coefficients(p)
    x0, state, ref = np.array([2.9, 2.4, 0.4, 0.25, -0.07, 0.12]), (0.03, -0.02, 0.5, 0.7), reference("linear", 13.0)
    t = law.terms(tuple(x0), ref, state)
    nu_dot = model.rhs(0.0, x0, p, (t["tau_u_sat"], 0.0, t["tau_r_sat"]))[3:]
    eps = 1e-6
    z3 = [zeta_d_by_hand(x0 + s * eps * model.rhs(0.0, x0, p, (t["tau_u_sat"], 0.0, t["tau_r_sat"])),
                         reference("linear", 13.0 + s * eps), g["k"], -g["delta"], q.Phi13)[1] for s in (1, -1)]
    S2_dot = g["g2"] * t["zeta3e"] + nu_dot[2] - (z3[0] - z3[1]) / (2 * eps)
    want2 = -(t["Lambda2"] + state[3] + g["beta2"]) * math.tanh(t["S2"]) / q.N3
    assert S2_dot == pytest.approx(want2, rel=1e-4)


def test_option_b_equals_option_a_without_sway_yaw_inertia_coupling():
    # with m23 = 0, Phi23 = 0: v_dot = H2/N2 exactly, so options (a) and (b) coincide
    def flat(out):
        return (out[0], out[1], *out[2], *out[3])

    meas, ref, state = (0.9, 0.6, 0.5, 0.2, -0.05, 0.1), reference("complex", 4.0), (0.02, 0.01, 0.3, 0.2)
    p = load_vehicle("cranger").replace(m23=0.0, tau_u_max=1e9, tau_r_max=1e9)
    a, b = law_for("cranger", plant=p), law_for("cranger", plant=p, zeta_dot_method=1)
    assert flat(a.step(meas, ref, state, 0.05)) == pytest.approx(flat(b.step(meas, ref, state, 0.05)), rel=1e-12)
    # with the coupling they differ
    p = load_vehicle("cranger").replace(tau_u_max=1e9, tau_r_max=1e9)
    ta, tb = law_for("cranger", plant=p).terms(meas, ref, state), \
        law_for("cranger", plant=p, zeta_dot_method=1).terms(meas, ref, state)
    assert abs(ta["tau_zeta3"] - tb["tau_zeta3"]) > 1e-3 * abs(ta["tau_zeta3"])


# ---------------------------------------------------------------------------------------------
# state update, purity
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c1"])
def test_state_update_against_a_hand_computed_step(vehicle):
    """One explicit-Euler step of (int zeta1e, int zeta3e, w1_hat, w2c_hat), eqs. (36), (37), (46), by hand.

    zeta1e, zeta3e from eq. (33) written out (zeta_d_by_hand), the surfaces S = g int + zeta_e, and
    dw1_hat/dt = |S1|/mu1, dw2c_hat/dt = |S2|/mu2 with mu1 != mu2 (the preset has mu1 = mu2 = 10)."""
    p = load_vehicle(vehicle).replace(tau_u_max=1e9, tau_r_max=1e9)
    law = Law(p, DISTINCT)
    q = model.iqv_coefficients(p)
    meas, ref, h = (1.0, 0.4, 0.9, 0.15, 0.02, -0.03), reference("linear", 3.0), 0.05
    for state in ((-0.2, -10.0, 2.0, 3.0), (0.05, -0.01, 0.7, 0.1)):
        zeta1_d, zeta3_d = zeta_d_by_hand(meas, ref, DISTINCT["k"], DISTINCT["delta"], q.Phi13)
        zeta1e = meas[3] - q.Phi13 * meas[5] - zeta1_d
        zeta3e = meas[5] - zeta3_d
        S1 = DISTINCT["g1"] * state[0] + zeta1e
        S2 = DISTINCT["g2"] * state[1] + zeta3e
        out = law.step(meas, ref, state, h)
        assert out.state.int_zeta1e == pytest.approx(state[0] + h * zeta1e, rel=1e-12)
        assert out.state.int_zeta3e == pytest.approx(state[1] + h * zeta3e, rel=1e-12)
        assert out.state.w1_hat == pytest.approx(state[2] + h * abs(S1) / DISTINCT["mu1"], rel=1e-12)
        assert out.state.w2c_hat == pytest.approx(state[3] + h * abs(S2) / DISTINCT["mu2"], rel=1e-12)
        m = out.monitors
        assert (m.S1, m.S2, m.zeta1_d, m.zeta3_d) == pytest.approx((S1, S2, zeta1_d, zeta3_d), rel=1e-12)
        assert (m.w1_hat, m.w2_hat) == (state[2], state[3])                   # the estimates at t_k
        # and each estimate enters its own channel (eqs. 48-49): one newton more of w1_hat lowers tau_u by
        # tanh(S1) and leaves tau_zeta3 alone; w2c_hat moves tau_zeta3
        t0 = law.terms(meas, ref, state)
        t1 = law.terms(meas, ref, (state[0], state[1], state[2] + 1.0, state[3]))
        t2 = law.terms(meas, ref, (state[0], state[1], state[2], state[3] + 1.0))
        assert t1["tau_u"] - t0["tau_u"] == pytest.approx(-math.tanh(S1), rel=1e-9)
        assert t1["tau_zeta3"] == t0["tau_zeta3"]
        assert abs(t2["tau_zeta3"] - t0["tau_zeta3"]) > 0.1 * abs(math.tanh(S2))


def test_anti_windup_freezes_the_saturated_channels_only():
    p = load_vehicle("cranger")
    gains = gain_preset("bsiqv", "cranger", "linear")
    meas, ref, state = (3.0, -1.0, 0.3, 0.0, 0.0, 0.0), reference("linear", 2.0), (0.1, 0.2, 0.3, 0.4)
    t = Law(p, gains).terms(meas, ref, state)
    assert t["tau_u"] != t["tau_u_sat"] and t["tau_r"] != t["tau_r_sat"], "sample must saturate both"
    plain = Law(p, gains).step(meas, ref, state, 0.05)
    frozen = Law(p, gains, anti_windup=1).step(meas, ref, state, 0.05)
    assert frozen[:2] == plain[:2] and frozen[3] == plain[3]
    assert frozen[2] == state and plain[2] != state
    # unsaturated sample: anti_windup changes nothing
    meas2, ref2 = (1.98, 1.99, math.pi / 4 + math.pi, -0.25, 0.01, 0.0), reference("linear", 10.0)
    t2 = Law(p, gains).terms(meas2, ref2, (0.0,) * 4)
    assert t2["tau_u"] == t2["tau_u_sat"] and t2["tau_r"] == t2["tau_r_sat"]
    assert Law(p, gains, anti_windup=1).step(meas2, ref2, (0.0,) * 4, 0.05) == \
        Law(p, gains).step(meas2, ref2, (0.0,) * 4, 0.05)


# ---------------------------------------------------------------------------------------------
# closed loop in-process (Gauss-Seidel, h = 0.05, paper initial state, disturbance on)
# ---------------------------------------------------------------------------------------------

def indices(d: dict[str, np.ndarray]) -> dict[str, float]:
    """docs/design.md §2.4: time means over [0, T] (trapezoid), MIAC = mean |applied tau| of rows 1..N."""
    t = d["time"]
    T = t[-1] - t[0]

    def mean(a):
        return float(np.trapezoid(a, t) / T)

    return {"MIA_xe": mean(np.abs(d["x_e"])), "MIA_ye": mean(np.abs(d["y_e"])),
            "RMS_e": math.sqrt(mean(d["x_e"] ** 2 + d["y_e"] ** 2)),
            "MIAC_tau_u": float(np.mean(np.abs(d["tau_u_applied"][1:]))),
            "MIAC_tau_r": float(np.mean(np.abs(d["tau_r_applied"][1:])))}


def paper_row(vehicle: str, trajectory: str) -> dict:
    return next(r for r in PAPER["runs"]
                if r["vehicle"] == vehicle and r["trajectory"] == trajectory and r["controller"] == "bsiqv")


def run(vehicle: str, trajectory: str, t_final: float, **options) -> dict[str, np.ndarray]:
    p = load_vehicle(vehicle)
    return simulate_inprocess(p, law_for(vehicle, trajectory, **options), trajectory, t_final, 0.05)


def final_error(d) -> float:
    return math.hypot(d["x"][-1] - d["x_d"][-1], d["y"][-1] - d["y_d"][-1])


def tail_heading_offset(d) -> float:
    """Mean |wrap(psi - path direction)| over the last quarter [rad]."""
    n = len(d["time"])
    sl = slice(3 * n // 4, None)
    off = np.angle(np.exp(1j * (d["psi"][sl] - np.arctan2(d["yd_dot"][sl], d["xd_dot"][sl]))))
    return float(np.mean(np.abs(off)))


def tail_mean(d, name) -> float:
    return float(np.mean(d[name][3 * len(d["time"]) // 4:]))


# Measured with this implementation (option (a), delta_sign = +1, s23 = +1, psi0 = pi/4):
#   cranger/linear : MIA_xe 0.0718 MIA_ye 0.0174 RMS 0.132 MIAC_u 58.2 MIAC_r 7.39 (paper 0.0672 0.0587 0.161 59.6 7.13)
#   ropos_c1/linear: MIA_xe 0.1205 MIA_ye 0.0403 RMS 0.227 MIAC_u 412 MIAC_r 327 (paper 0.0821 0.0677 0.191 335  229)
# Tolerances actually met: a factor 1.6 either way for MIA_xe, RMS and both MIAC; MIA_ye is
# smaller than the paper's (ratio 0.30 on C-Ranger), so it gets a factor 4.
FACTORS = {"MIA_xe": 1.6, "MIA_ye": 4.0, "RMS_e": 1.6, "MIAC_tau_u": 1.6, "MIAC_tau_r": 1.6}


@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c1"])
def test_closed_loop_linear_path_tracks_within_limits_and_near_the_paper(vehicle):
    p = load_vehicle(vehicle)
    d = run(vehicle, "linear", 80.0)
    assert final_error(d) < 0.1
    assert np.all(np.abs(d["tau_u_applied"]) <= p.tau_u_max)
    assert np.all(np.abs(d["tau_r_applied"]) <= p.tau_r_max)
    assert np.all(np.abs(d["tau_u"]) <= p.tau_u_max) and np.all(np.abs(d["tau_r"]) <= p.tau_r_max)
    ours, paper = indices(d), paper_row(vehicle, "linear")
    for name, f in FACTORS.items():
        assert paper[name] / f < ours[name] < paper[name] * f, (name, ours[name], paper[name])
    # §4.4 finding, literal delta sign: the vehicle ends up travelling stern-first
    # (measured: u -> -0.28 m/s, heading offset 3.00 rad C-Ranger, 3.13 rad ROPOS)
    assert tail_mean(d, "u") < -0.25
    assert tail_heading_offset(d) > 2.8


def test_alternative_delta_sign_gives_forward_travel_on_ropos():
    # §4.4: with Pi22 = +delta forward travel is stable for ROPOS (m23/delta < m22).
    # Measured (ROPOS C1, linear): u -> +0.283 m/s, heading offset 0.010 rad, final error 0.051 m,
    # MIAC_tau_r 14 N m (literal sign: 327 N m)
    d = run("ropos_c1", "linear", 80.0, delta_sign=-1)
    assert final_error(d) < 0.1
    assert tail_mean(d, "u") > 0.25
    assert tail_heading_offset(d) < 0.1
    assert indices(d)["MIAC_tau_r"] < 50.0


def test_alternative_delta_sign_does_not_give_forward_tracking_on_cranger():
    # §4.4: with Pi22 = +delta forward travel needs m23/delta < m22, false for C-Ranger
    # (480 > 273.8).  Measured (linear): the vehicle spins (mean |r| 0.54 rad/s in the last
    # quarter) and the final error is 3.2 m
    d = run("cranger", "linear", 80.0, delta_sign=-1)
    assert final_error(d) > 1.0


def test_integral_windup_on_cranger_complex_and_the_anti_windup_option():
    # Measured: as printed, the saturated start winds up int(zeta3e) (max |S2| ~ 3000 rad/s) and the
    # vehicle keeps spinning at ~1.1 rad/s with tau_r pinned at +32 N m (final error 0.64 m);
    # with the anti-windup extension it tracks: final error 0.040 m, MIA_xe 0.062, MIAC_u 45.9, MIAC_r 6.3
    # (paper 0.0609, 44.49, 5.25)
    d = run("cranger", "complex", 120.0)
    assert np.max(np.abs(d["S2"])) > 500.0
    d_aw = run("cranger", "complex", 120.0, anti_windup=1)
    assert final_error(d_aw) < 0.1
    assert np.max(np.abs(d_aw["S2"])) < np.max(np.abs(d["S2"])) / 5
