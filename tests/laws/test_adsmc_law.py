"""ADSMC baseline law (controller_fmu/adsmc.py, a documented reconstruction) against independent truths.

Truths used: plain formulas written out below (body errors, wrap, u_d, the approach angle and r_d,
the dynamic sliding functions with design-model accelerations), central finite differences along the
error kinematics (analytic derivatives) and along the diagonal design model (the reaching law
sigma_dot = -ks sigma - w_hat tanh sigma that tau_dot is built to impose), and closed loops on the
plant of plant_fmu.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller_fmu import adsmc
from controller_fmu.laws import gain_preset
from controller_fmu.reference import reference
from orchestrator.cosim.inprocess import simulate_inprocess
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.model import VesselDynamics
from plant_fmu.vehicles import load_vehicle

CR = load_vehicle("cranger")
GAINS = gain_preset("adsmc", "cranger", "linear")
BSIQV_MIAC_TAU_U = 59.611                                   # paper Table 2, C-Ranger linear [N]

MEAS = (1.3, 0.4, 0.9, 0.25, -0.05, 0.03)
REF = (1.0, 0.8, 0.2, 0.1, 0.03, -0.02)
#: tau_u, tau_r, w1_hat, w2_hat, z_u, z_v, z_r, latched (not latched: design-model accelerations)
STATE = (20.0, -1.5, 0.3, 0.2, 0.0, 0.0, 0.0, 0.0)


def diagonal_twin(p):
    """The vehicle without off-diagonal drag: with m13 = m23 = 0 exactly the diagonal design model."""
    return p.replace(X_r=0.0, X_rr=0.0, X_ur=0.0, Y_r=0.0, Y_vr=0.0, Y_rr=0.0,
                     N_u=0.0, N_uu=0.0, N_vu=0.0, N_ru=0.0, N_v=0.0, N_vv=0.0, N_rv=0.0, N_uv=0.0)


def design_model_accel(p, nu, tau_u, tau_r):
    u, v, r = nu
    d11 = p.X_u + p.X_uu * abs(u) + p.X_ru * abs(r)
    d22 = p.Y_v + p.Y_vv * abs(v) + p.Y_rv * abs(r)
    d33 = p.N_r + p.N_vr * abs(v) + p.N_rr * abs(r) + p.N_ur * abs(u)
    return ((p.m22 * v * r - d11 * u + tau_u) / p.m11, (-p.m11 * u * r - d22 * v) / p.m22,
            ((p.m11 - p.m22) * u * v - d33 * r + tau_r) / p.m33)


def propagate(meas, ref, dt, nu_dot=(0.0, 0.0, 0.0)):
    x, y, psi, u, v, r = meas
    x_d, y_d, xd, yd, xdd, ydd = ref
    m = (x + dt * (u * math.cos(psi) - v * math.sin(psi)), y + dt * (u * math.sin(psi) + v * math.cos(psi)),
         psi + dt * r, u + dt * nu_dot[0], v + dt * nu_dot[1], r + dt * nu_dot[2])
    rf = (x_d + dt * xd + 0.5 * dt * dt * xdd, y_d + dt * yd + 0.5 * dt * dt * ydd, xd + dt * xdd, yd + dt * ydd,
          xdd, ydd)
    return m, rf


def test_law_specific_gain_and_option_checks():
    L = adsmc.Law
    with pytest.raises(ValueError, match="k2"):
        L(CR, {**GAINS, "k2": 0.0})
    with pytest.raises(ValueError, match="ws1"):
        L(CR, {**GAINS, "ws1": -1.0})
    with pytest.raises(ValueError, match="guidance"):
        L(CR, GAINS, guidance=3)
    with pytest.raises(ValueError, match="accel_filter_ms"):
        L(CR, GAINS, accel_filter_ms=-5)
    L(CR, GAINS, accel_filter_ms=1000)


#: gains with no two alike (the C-Ranger preset has ks1 = ks2 and ws1 = ws2), so that a swapped pair
#: changes the numbers
DISTINCT = {"k1": 0.4, "k2": 0.7, "k3": 0.15, "c1": 0.25, "c2": 0.6, "ks1": 0.12, "ks2": 0.35, "ws1": 0.8,
            "ws2": 2.5}


@pytest.mark.parametrize("gains", [GAINS, DISTINCT], ids=["preset", "distinct"])
def test_one_sample_against_hand_derived_values(gains):
    p = CR.replace(tau_u_max=1e6, tau_r_max=1e6)
    g = gains
    law = adsmc.Law(p, g)
    t = law.terms(MEAS, REF, STATE)
    x, y, psi, u, v, r = MEAS
    x_d, y_d, xd, yd, xdd, ydd = REF
    x_e = math.cos(psi) * (x - x_d) + math.sin(psi) * (y - y_d)
    y_e = -math.sin(psi) * (x - x_d) + math.cos(psi) * (y - y_d)
    u_r = math.hypot(xd, yd)
    r_r = (xd * ydd - yd * xdd) / u_r ** 2
    psi_e = (psi - math.atan2(yd, xd) + math.pi) % (2 * math.pi) - math.pi
    u_d = u_r * math.cos(psi_e) - g["k1"] * x_e
    q = g["k2"] * y_e + v
    alpha = math.atan2(q, u_r)
    # alpha_dot by hand: v frozen, y_e_dot from the error kinematics, u_r_dot from the reference
    ye_dot = v + u_r * math.sin(psi_e) - r * x_e
    u_r_dot = (xd * xdd + yd * ydd) / u_r
    alpha_dot = (u_r * g["k2"] * ye_dot - q * u_r_dot) / (u_r ** 2 + q ** 2)
    r_d = r_r - alpha_dot - g["k3"] * (psi_e + alpha)
    expect = dict(x_e=x_e, y_e=y_e, psi_e=psi_e, u_r=u_r, r_r=r_r, u_d=u_d, alpha=alpha, alpha_dot=alpha_dot,
                  r_d=r_d, u_e=u - u_d, r_e=r - r_d)
    for k, val in expect.items():
        assert t[k] == pytest.approx(val, rel=1e-12, abs=1e-14), k
    # not latched: design-model accelerations with the integrated control of the state
    a_u, a_v, a_r = design_model_accel(p, (u, v, r), STATE[0], STATE[1])
    assert (t["a_u"], t["a_v"], t["a_r"]) == pytest.approx((a_u, a_v, a_r), rel=1e-12)
    assert t["sigma1"] == pytest.approx(a_u - t["u_d_dot"] + g["c1"] * (u - u_d), rel=1e-12)
    assert t["sigma2"] == pytest.approx(a_r - t["r_d_dot"] + g["c2"] * (r - r_d), rel=1e-12)
    # analytic first derivatives = central differences along the error kinematics (velocities held:
    # u_d and alpha do not contain u, r, and v is frozen in alpha by design)
    dt = 1e-5
    plus, minus = (law.terms(*propagate(MEAS, REF, s * dt), STATE) for s in (1, -1))
    assert t["u_d_dot"] == pytest.approx((plus["u_d"] - minus["u_d"]) / (2 * dt), rel=1e-6)
    assert t["alpha_dot"] == pytest.approx((plus["alpha"] - minus["alpha"]) / (2 * dt), rel=1e-6)
    # step: command = the integrated control; Euler update of tau, w_hat; monitors
    h = 0.05
    tau_u, tau_r, new, mon = law.step(MEAS, REF, STATE, h)
    assert (tau_u, tau_r) == (STATE[0], STATE[1])
    assert new[:4] == pytest.approx((STATE[0] + h * t["tau_u_dot"], STATE[1] + h * t["tau_r_dot"],
                                     STATE[2] + h * g["ws1"] * abs(t["sigma1"]),
                                     STATE[3] + h * g["ws2"] * abs(t["sigma2"])), rel=1e-12)
    assert mon == pytest.approx((x_e, y_e, psi_e, u_d, r_d, t["sigma1"], t["sigma2"], STATE[2], STATE[3],
                                 STATE[0], STATE[1]), rel=1e-12)   # the demand: the integrated control itself
    # first sample latches the derivative filter so that its first estimate is the design model's
    assert new[4:] == pytest.approx((u, v, r, 1.0), rel=1e-12)     # z = nu after one step with h >= T_f
    est = law.terms(MEAS, REF, (*new[:4], u - 0.05 * 0.1, v, r - 0.05 * 0.02, 1.0))
    assert (est["a_u"], est["a_v"], est["a_r"]) == pytest.approx((0.1, 0.0, 0.02), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("gains", [GAINS, DISTINCT], ids=["preset", "distinct"])
@pytest.mark.parametrize("guidance", [1, 0])
def test_tau_dot_imposes_the_reaching_law_on_the_design_model(guidance, gains):
    # One sample, central differences along the design model driven by the law's own tau_dot and w_hat
    # dynamics (accel_filter_ms = 0, so sigma is a function of the state): sigma_dot = -ks sigma - w tanh sigma.
    # Holds exactly for sigma1 (both guidances) and for sigma2 with the Lyapunov placeholder (guidance 0);
    # with the approach angle (guidance 1) the neglected third derivative of alpha remains in sigma2_dot.
    p = CR.replace(tau_u_max=1e6, tau_r_max=1e6)
    g = gains
    law = adsmc.Law(p, g, accel_filter_ms=0, guidance=guidance)
    t = law.terms(MEAS, REF, STATE)
    nu_dot = design_model_accel(p, MEAS[3:], STATE[0], STATE[1])

    def sig(dt):
        m, rf = propagate(MEAS, REF, dt, nu_dot)
        st = (STATE[0] + dt * t["tau_u_dot"], STATE[1] + dt * t["tau_r_dot"],
              STATE[2] + dt * g["ws1"] * abs(t["sigma1"]), STATE[3] + dt * g["ws2"] * abs(t["sigma2"]), *STATE[4:])
        q = law.terms(m, rf, st)
        return q["sigma1"], q["sigma2"]

    dt = 1e-6
    (s1p, s2p), (s1m, s2m) = sig(dt), sig(-dt)
    reach1 = -g["ks1"] * t["sigma1"] - STATE[2] * math.tanh(t["sigma1"])
    reach2 = -g["ks2"] * t["sigma2"] - STATE[3] * math.tanh(t["sigma2"])
    assert (s1p - s1m) / (2 * dt) == pytest.approx(reach1, rel=1e-4)
    if guidance == 0:
        assert (s2p - s2m) / (2 * dt) == pytest.approx(reach2, rel=1e-4)


def test_sliding_function_follows_the_reaching_law_in_closed_loop_on_the_symmetric_vehicle():
    # cranger_sym without its off-diagonal drag (= the diagonal design model), no disturbance, nominal =
    # plant, thrust limits out of the way, design-model accelerations, h = 0.01, linear path for 40 s.
    # sigma1 from the monitors is held to the reaching-law ODE integrated on the same grid with the
    # logged w1_hat.  Measured: max deviation 1.4e-5 m/s^2 for sigma1(0) = -0.091 (O(h) sampling);
    # with cranger_sym's own off-diagonal drag (not in the design model) it is 0.026, and |sigma2| reaches
    # 0.050 rad/s^2 (the drag N_u u, N_v v acts as an unmodelled yaw moment).
    sym = load_vehicle("cranger_sym").replace(tau_u_max=1e6, tau_r_max=1e6)
    h = 0.01
    for plant, tol in ((diagonal_twin(sym), 1e-4), (sym, 0.08)):
        law = adsmc.Law(plant, GAINS, accel_filter_ms=0)
        d = simulate_inprocess(plant, law, "linear", 40.0, h, disturbance_scale=0.0)
        s, w = d["S1"], d["w1_hat"]
        pred = np.empty_like(s)
        pred[0] = s[0]
        for k in range(len(s) - 1):
            pred[k + 1] = pred[k] + h * (-GAINS["ks1"] * pred[k] - w[k] * math.tanh(pred[k]))
        assert abs(s[0]) > 0.05
        assert np.abs(s - pred).max() < tol
        assert np.abs(d["S2"]).max() < tol                  # psi(0) on the path: yaw hardly excited


@pytest.mark.parametrize("disturbance", [0.0, 1.0])
def test_tracks_the_symmetric_twin_it_was_designed_for(disturbance):
    # cranger_sym, paper gains, linear path; final position error measured 0.004 m (no disturbance)
    # and 0.023 m (paper disturbance)
    sym = load_vehicle("cranger_sym")
    law = adsmc.Law(sym, GAINS)
    d = simulate_inprocess(sym, law, "linear", 80.0, 0.05, disturbance_scale=disturbance)
    assert math.hypot(d["x"][-1] - d["x_d"][-1], d["y"][-1] - d["y_d"][-1]) < 0.1


def test_shifted_cranger_uses_less_control_effort_than_bsiqv():
    # C-Ranger (shifted centre of mass), paper disturbance and gains: MIAC tau_u measured 23.7 N (linear)
    # and 12.3 N (complex), against BS-IQV's 59.6 N (paper Table 5, CIV "++"); asserted < 0.6 * 59.6 N.
    for traj, T in (("linear", 80.0), ("complex", 120.0)):
        law = adsmc.Law(CR, gain_preset("adsmc", "cranger", traj))
        d = simulate_inprocess(CR, law, traj, T, 0.05)
        assert np.trapezoid(np.abs(d["tau_u"]), d["time"]) / T < 0.6 * BSIQV_MIAC_TAU_U
        # and the control is continuous: tau is an integrated state, its steps are bounded by h*tau_dot
        assert np.abs(np.diff(d["tau_u"])).max() < 0.1 * CR.tau_u_max


def test_heading_error_wrap_zero_speed_and_purity():
    law = adsmc.Law(CR, GAINS)
    ref = (0.0, 0.0, -0.2 * math.cos(0.0416), -0.2 * math.sin(0.0416), 0.0, 0.0)
    meas = (0.1, -0.2, 3.1, 0.1, 0.0, 0.0)
    mon = law.step(meas, ref, law.reset(), 0.05)[3]
    assert mon[2] == pytest.approx(3.1 - math.atan2(ref[3], ref[2]) - 2 * math.pi, abs=1e-12)
    # zero-velocity reference: finite, and no rotation is commanded
    still = (1.0, 2.0, 0.0, 0.0, 0.0, 0.0)
    out = law.step((0.5, 1.5, 2.0, 0.0, 0.0, 0.0), still, law.reset(), 0.05)
    assert all(math.isfinite(v) for v in (out[0], out[1], *out[2], *out[3]))
    assert out[3][2] == 0.0 and out[3][4] == 0.0
    d = simulate_inprocess(CR, law, t_final=20.0, reference_fn=lambda t: still)
    assert all(np.all(np.isfinite(d[c])) for c in ("x", "y", "tau_u", "tau_r", "S1", "S2"))
    # (h = 0 and purity: tests/laws/test_law_contract.py)


def test_anti_windup_keeps_the_integrated_control_and_gains_bounded_with_tiny_thrust_limits():
    # 2 N / 0.2 N m against the paper's disturbance on the moving linear path (infeasible), 300 s:
    # the integrated control never leaves the limits, w_hat stays below tau_max/m and is frozen while
    # clamped, the filter states stay finite.  Without anti-windup the integrated control runs away.
    tiny = CR.replace(tau_u_max=2.0, tau_r_max=0.2)
    for aw in (1, 0):
        law = adsmc.Law(tiny, GAINS, anti_windup=aw)
        dyn = VesselDynamics(tiny)
        x = (0.7, 0.7, math.pi / 4, 0.0, 0.0, 0.0)
        xc = law.reset()
        states = [xc]
        for k in range(6000):
            t = k * 0.05
            tau_u, tau_r, xc, _ = law.step(x, tuple(reference("linear", t)), xc, 0.05)
            assert abs(tau_u) <= 2.0 and abs(tau_r) <= 0.2
            f = paper_disturbance(t)
            x = dyn.step(x, tau_u + f[0], f[1], tau_r + f[2], 0.05, 2)
            states.append(xc)
        st = np.array(states)
        assert np.all(np.isfinite(st))
        if aw:
            assert np.abs(st[:, 0]).max() <= 2.0 and np.abs(st[:, 1]).max() <= 0.2
            assert st[:, 2].max() <= 2.0 / tiny.m11 + 1e-12 and st[:, 3].max() <= 0.2 / tiny.m33 + 1e-12
        else:
            assert np.abs(st[:, 0]).max() > 50.0
