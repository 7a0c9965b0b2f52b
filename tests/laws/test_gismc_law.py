"""GISMC baseline law (controller_fmu/gismc.py) against hand-derived values, its sliding dynamics and closed loops.

Independent truths used here: plain formulas written out below (body errors, wrap, u_d, r_d, the
equivalent and switching control of docs/design.md §5.2), central finite differences along the
error kinematics (for the analytic u_d_dot, r_d_dot) and along the diagonal design model (for
S_dot = -n sw(S)/m), and closed-loop runs on the plant of plant_fmu (a different code path).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller_fmu import gismc
from controller_fmu.laws import gain_preset
from controller_fmu.reference import reference
from orchestrator.cosim.inprocess import simulate_inprocess
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.model import VesselDynamics
from plant_fmu.vehicles import load_vehicle

CR = load_vehicle("cranger")
GAINS = gain_preset("gismc", "cranger", "linear")
#: BS-IQV's MIAC tau_u on C-Ranger (paper Table 2, linear path) [N]
BSIQV_MIAC_TAU_U = 59.611

MEAS = (1.3, 0.4, 0.9, 0.25, -0.05, 0.03)
REF = (1.0, 0.8, 0.2, 0.1, 0.03, -0.02)
STATE = (0.2, -0.1, 0.05, 0.01, 1.0, 3.0, 0.4)       # int u_e, int r_e, u_e0, r_e0, latched, w1, w2


def diagonal_twin(p):
    """The vehicle without its off-diagonal drag: exactly GISMC's diagonal design model when m13 = m23 = 0."""
    return p.replace(X_r=0.0, X_rr=0.0, X_ur=0.0, Y_r=0.0, Y_vr=0.0, Y_rr=0.0,
                     N_u=0.0, N_uu=0.0, N_vu=0.0, N_ru=0.0, N_v=0.0, N_vv=0.0, N_rv=0.0, N_uv=0.0)


def hand_law(p, g, meas, ref, state, W=0.2):
    """docs/design.md §5.2 written out once more, term by term (tanh switching)."""
    x, y, psi, u, v, r = meas
    x_d, y_d, xd, yd, xdd, ydd = ref
    int_ue, int_re, ue0, re0, _latched, w1, w2 = state
    x_e = math.cos(psi) * (x - x_d) + math.sin(psi) * (y - y_d)
    y_e = -math.sin(psi) * (x - x_d) + math.cos(psi) * (y - y_d)
    u_r = math.hypot(xd, yd)
    psi_r = math.atan2(yd, xd)
    r_r = (xd * ydd - yd * xdd) / (xd ** 2 + yd ** 2)
    psi_e = (psi - psi_r + math.pi) % (2 * math.pi) - math.pi
    u_d = u_r * math.cos(psi_e) - g["kx"] * x_e
    r_d = r_r - u_r * y_e - g["kpsi"] * psi_e
    u_e, r_e = u - u_d, r - r_d
    S1 = u_e + g["lambda1"] * int_ue - ue0
    S2 = r_e + g["lambda2"] * int_re - re0
    d11 = p.X_u + p.X_uu * abs(u) + p.X_ru * abs(r)
    d33 = p.N_r + p.N_vr * abs(v) + p.N_rr * abs(r) + p.N_ur * abs(u)
    return dict(x_e=x_e, y_e=y_e, psi_e=psi_e, u_r=u_r, r_r=r_r, u_d=u_d, r_d=r_d, u_e=u_e, r_e=r_e,
                S1=S1, S2=S2, d11=d11, d33=d33)


def propagate(meas, ref, dt):
    """Sample at t + dt: pose moved along the kinematics (velocities held), reference along its (jerk-free) motion."""
    x, y, psi, u, v, r = meas
    x_d, y_d, xd, yd, xdd, ydd = ref
    m = (x + dt * (u * math.cos(psi) - v * math.sin(psi)), y + dt * (u * math.sin(psi) + v * math.cos(psi)),
         psi + dt * r, u, v, r)
    rf = (x_d + dt * xd + 0.5 * dt * dt * xdd, y_d + dt * yd + 0.5 * dt * dt * ydd, xd + dt * xdd, yd + dt * ydd,
          xdd, ydd)
    return m, rf


def test_bad_gains_and_options_are_rejected():
    with pytest.raises(ValueError, match="kx"):
        gismc.Law(CR, {**GAINS, "kx": 0.0})
    with pytest.raises(ValueError, match="beta2"):
        gismc.Law(CR, {**GAINS, "beta2": -1.0})
    with pytest.raises(ValueError, match="lambda1"):
        gismc.Law(CR, {k: v for k, v in GAINS.items() if k != "lambda1"})
    with pytest.raises(ValueError, match="switching"):
        gismc.Law(CR, GAINS, switching=2)
    with pytest.raises(ValueError, match="unknown option"):
        gismc.Law(CR, GAINS, tanh=1)
    with pytest.raises(ValueError, match="W"):
        gismc.Law(CR, GAINS, W=-0.1)


#: gains with no two alike (the C-Ranger preset has lambda1 = lambda2 and beta1 = beta2), so that a swapped
#: pair changes the numbers
DISTINCT = {"kx": 2.0, "kpsi": 0.3, "lambda1": 0.15, "lambda2": 0.4, "Gamma1": 1.2, "Gamma2": 0.5,
            "beta1": 0.2, "beta2": 0.05}


@pytest.mark.parametrize("gains", [GAINS, DISTINCT], ids=["preset", "distinct"])
def test_one_sample_against_hand_derived_values(gains):
    p = CR.replace(tau_u_max=1e6, tau_r_max=1e6)              # compare the unsaturated law
    law = gismc.Law(p, gains, W=0.2)
    t = law.terms(MEAS, REF, STATE)
    hnd = hand_law(p, gains, MEAS, REF, STATE)
    for k, val in hnd.items():
        assert t[k] == pytest.approx(val, rel=1e-12, abs=1e-14), k

    # analytic u_d_dot, r_d_dot = central differences of u_d, r_d along the error kinematics
    dt = 1e-5
    plus, minus = (law.terms(*propagate(MEAS, REF, s * dt), STATE) for s in (1, -1))
    assert t["u_d_dot"] == pytest.approx((plus["u_d"] - minus["u_d"]) / (2 * dt), rel=1e-6)
    assert t["r_d_dot"] == pytest.approx((plus["r_d"] - minus["r_d"]) / (2 * dt), rel=1e-6)

    # equivalent control and tanh switching part, written out
    g, W = gains, 0.2
    x, y, psi, u, v, r = MEAS
    n1 = (W * (p.m22 * abs(v * r) + hnd["d11"] * abs(u) + p.m11 * abs(t["u_d_dot"])
               + g["lambda1"] * p.m11 * abs(hnd["u_e"])) + p.m11 * g["Gamma1"] + STATE[5])
    n2 = (W * (abs(p.m11 - p.m22) * abs(u * v) + hnd["d33"] * abs(r) + p.m33 * abs(t["r_d_dot"])
               + g["lambda2"] * p.m33 * abs(hnd["r_e"])) + p.m33 * g["Gamma2"] + STATE[6])
    tau_u = (p.m11 * (t["u_d_dot"] - g["lambda1"] * hnd["u_e"]) - p.m22 * v * r + hnd["d11"] * u
             - n1 * math.tanh(hnd["S1"]))
    tau_r = (p.m33 * (t["r_d_dot"] - g["lambda2"] * hnd["r_e"]) - (p.m11 - p.m22) * u * v + hnd["d33"] * r
             - n2 * math.tanh(hnd["S2"]))
    out = law.step(MEAS, REF, STATE, 0.05)
    assert out[0] == pytest.approx(tau_u, rel=1e-12)
    assert out[1] == pytest.approx(tau_r, rel=1e-12)
    assert out[3][:9] == pytest.approx((hnd["x_e"], hnd["y_e"], hnd["psi_e"], hnd["u_d"], hnd["r_d"],
                                        hnd["S1"], hnd["S2"], STATE[5], STATE[6]), rel=1e-12)
    terms = law.terms(MEAS, REF, STATE)  # the demand: the law's tau before its saturation
    assert out[3][9:] == pytest.approx((terms["tau_u"], terms["tau_r"]), rel=1e-12)
    # explicit Euler of the states
    h = 0.05
    assert out[2] == pytest.approx((STATE[0] + h * hnd["u_e"], STATE[1] + h * hnd["r_e"], STATE[2], STATE[3], 1.0,
                                    STATE[5] + h * g["beta1"] * abs(hnd["S1"]),
                                    STATE[6] + h * g["beta2"] * abs(hnd["S2"])), rel=1e-12)
    # sgn option: the same law with sign(S)
    out_sgn = gismc.Law(p, gains, switching=1).step(MEAS, REF, STATE, 0.05)
    assert out_sgn[0] == pytest.approx(tau_u + n1 * math.tanh(hnd["S1"]) - n1 * math.copysign(1, hnd["S1"]))


def test_equivalent_control_gives_the_designed_surface_dynamics_on_the_design_model():
    # S_dot along the diagonal design model driven by the law's own (unsaturated) tau = -n sw(S)/m
    p = CR.replace(tau_u_max=1e6, tau_r_max=1e6)
    law = gismc.Law(p, GAINS)
    tau_u, tau_r, _, _ = law.step(MEAS, REF, STATE, 0.0)
    t = law.terms(MEAS, REF, STATE)
    x, y, psi, u, v, r = MEAS
    d11, d22, d33 = t["d11"], p.Y_v + p.Y_vv * abs(v) + p.Y_rv * abs(r), t["d33"]
    nu_dot = ((p.m22 * v * r - d11 * u + tau_u) / p.m11, (-p.m11 * u * r - d22 * v) / p.m22,
              ((p.m11 - p.m22) * u * v - d33 * r + tau_r) / p.m33)

    def S_at(dt):
        m, rf = propagate(MEAS, REF, dt)
        m = (*m[:3], u + dt * nu_dot[0], v + dt * nu_dot[1], r + dt * nu_dot[2])
        st = (STATE[0] + dt * t["u_e"], STATE[1] + dt * t["r_e"], *STATE[2:])
        q = law.terms(m, rf, st)
        return q["S1"], q["S2"]

    dt = 1e-6
    (S1p, S2p), (S1m, S2m) = S_at(dt), S_at(-dt)
    assert (S1p - S1m) / (2 * dt) == pytest.approx(-t["n1"] * math.tanh(t["S1"]) / p.m11, rel=1e-4)
    assert (S2p - S2m) / (2 * dt) == pytest.approx(-t["n2"] * math.tanh(t["S2"]) / p.m33, rel=1e-4)


def test_heading_error_is_wrapped_and_first_sample_latches_the_global_surfaces():
    law = gismc.Law(CR, GAINS)
    # heading 3.1 rad, reference heading -3.1 rad: the error is -(2 pi - 6.2), not 6.2
    ref = (0.0, 0.0, -0.2 * math.cos(0.0416), -0.2 * math.sin(0.0416), 0.0, 0.0)
    psi_r = math.atan2(ref[3], ref[2])
    meas = (0.1, -0.2, 3.1, 0.1, 0.0, 0.0)
    _, _, state, mon = law.step(meas, ref, law.reset(), 0.05)
    expected = 3.1 - psi_r - 2 * math.pi
    assert -math.pi < expected <= math.pi
    assert mon[2] == pytest.approx(expected, abs=1e-12)
    # S(0) = 0 and u_e(0), r_e(0) latched
    assert mon[5] == 0.0 and mon[6] == 0.0
    t = law.terms(meas, ref, law.reset())
    assert state[2:5] == (t["u_e"], t["r_e"], 1.0)
    # (h = 0 and purity: tests/laws/test_law_contract.py)


def test_zero_speed_reference_gives_finite_commands():
    law = gismc.Law(CR, GAINS)
    ref = (1.0, 2.0, 0.0, 0.0, 0.0, 0.0)
    out = law.step((0.5, 1.5, 2.0, 0.0, 0.0, 0.0), ref, law.reset(), 0.05)
    assert all(math.isfinite(v) for v in (out[0], out[1], *out[2], *out[3]))
    assert out[3][2] == 0.0                                  # psi_r := psi at a standstill reference
    d = simulate_inprocess(CR, law, t_final=20.0, reference_fn=lambda t: ref)
    assert all(np.all(np.isfinite(d[c])) for c in ("x", "y", "tau_u", "tau_r", "S1", "S2"))
    assert abs(d["x_e"][-1]) < 0.5 * abs(d["x_e"][0])        # it closes in along track (y is unactuated)


def test_global_surfaces_stay_near_zero_from_t0_on_the_symmetric_vehicle():
    # cranger_sym, no disturbance, nominal = plant, thrust limits out of the way; h = 0.01
    # Measured (h = 0.01): max|S1| = 0.0144 m/s (u_e(0) = 19.5 m/s here: kx x_e(0) = 20 * 0.99), i.e. the
    # O(h) sampling error of a sampled law with kx = 20; max|S2| = 0.105 rad/s: cranger_sym keeps the
    # off-diagonal drag (N_u u ~ 1.4 N m), which the diagonal design model does not have.  On the exact
    # diagonal twin S2 is zero to rounding.
    sym = load_vehicle("cranger_sym").replace(tau_u_max=1e6, tau_r_max=1e6)
    for plant, tol1, tol2 in ((sym, 0.03, 0.15), (diagonal_twin(sym), 0.03, 1e-9)):
        law = gismc.Law(plant, GAINS)
        d = simulate_inprocess(plant, law, "linear", 40.0, 0.01, disturbance_scale=0.0)
        ue0 = d["u"][0] - d["u_d"][0]
        assert abs(ue0) > 19.0                               # a large initial velocity error ...
        assert d["S1"][0] == 0.0 and d["S2"][0] == 0.0       # ... yet S starts at 0 (no reaching phase)
        assert np.abs(d["S1"]).max() < tol1
        assert np.abs(d["S2"]).max() < tol2
    # the same run at h = 0.05 is 6x further from S = 0 in surge (the error is the sampling's)
    law = gismc.Law(sym, GAINS)
    d = simulate_inprocess(sym, law, "linear", 40.0, 0.05, disturbance_scale=0.0)
    assert 0.05 < np.abs(d["S1"]).max() < 0.12


def test_tracks_the_symmetric_twin_it_was_designed_for():
    # cranger_sym, paper gains, linear path, no disturbance: final position error measured 0.020 m.
    # (With the paper's disturbance the final error is 0.17 m: GISMC has no term for the sway force.)
    sym = load_vehicle("cranger_sym")
    law = gismc.Law(sym, GAINS)
    d = simulate_inprocess(sym, law, "linear", 80.0, 0.05, disturbance_scale=0.0)
    assert math.hypot(d["x"][-1] - d["x_d"][-1], d["y"][-1] - d["y_d"][-1]) < 0.1


def test_shifted_cranger_has_a_large_lateral_error_that_does_not_settle_and_little_effort():
    # C-Ranger (m13 = 12, m23 = 24 kg m), paper disturbance, paper gains, paper start (0.7, 0.7, pi/4).
    # Criteria (measured: linear mean|y_e| 0.198 m over [40, 60) s and 0.170 m over [60, 80] s; complex
    # 0.18 m over the last 40 s; MIAC tau_u 23.7 N and 12.9 N):
    #  * mean |y_e| over the last 20 s > 0.12 m (the paper's "large", Table 2: MIA y_e = 0.30 m);
    #  * not settling: it is at least 60 % of the mean over the 20 s before (a settling error at the
    #    design rates would have decayed by orders of magnitude in 20 s);
    #  * MIAC tau_u well below BS-IQV's 59.6 N (paper Table 5: CIV "++"), here < 0.6 * 59.6 N.
    for traj, T in (("linear", 80.0), ("complex", 120.0)):
        law = gismc.Law(CR, gain_preset("gismc", "cranger", traj))
        d = simulate_inprocess(CR, law, traj, T, 0.05)
        t, ye = d["time"], np.abs(d["y_e"])
        last, before = ye[t >= T - 20].mean(), ye[(t >= T - 40) & (t < T - 20)].mean()
        if traj == "linear":
            assert last > 0.12
            assert last > 0.6 * before
        else:
            assert ye[t >= T - 40].mean() > 0.1
        miac_tau_u = np.trapezoid(np.abs(d["tau_u"]), t) / T
        assert miac_tau_u < 0.6 * BSIQV_MIAC_TAU_U


def _run_states(law, plant, T, h=0.05, ref_fn=None, disturbance=1.0):
    """Closed loop like simulate_inprocess, recording the law's states and whether each command saturated."""
    dyn = VesselDynamics(plant)
    x = (0.7, 0.7, math.pi / 4, 0.0, 0.0, 0.0)
    xc = law.reset()
    ref_fn = ref_fn or (lambda t: tuple(reference("linear", t)))
    states, sat = [xc], []
    for k in range(int(round(T / h))):
        t = k * h
        terms = law.terms(x, ref_fn(t), xc)
        tau_u, tau_r, xc, _ = law.step(x, ref_fn(t), xc, h)
        sat.append((terms["tau_u"] != terms["tau_u_sat"], terms["tau_r"] != terms["tau_r_sat"]))
        f = paper_disturbance(t, disturbance)
        x = dyn.step(x, tau_u + f[0], f[1], tau_r + f[2], h, 2)
        states.append(xc)
    return np.array(states), np.array(sat)


def test_anti_windup_freezes_the_states_while_saturated():
    # thrust limits of 2 N / 0.2 N m against the paper's disturbance (15 N) and the moving linear path: the
    # task is infeasible and the errors grow for ever.  Whenever a channel saturates, its integral and
    # w_hat must not move, and w_hat never exceeds the thrust limit.  Without anti-windup they do move.
    tiny = CR.replace(tau_u_max=2.0, tau_r_max=0.2)
    st, sat = _run_states(gismc.Law(tiny, GAINS), tiny, 200.0)
    d = np.diff(st, axis=0)
    assert sat[:, 0].mean() > 0.9 and sat[:, 1].any()
    assert np.all(d[sat[:, 0], 0] == 0.0) and np.all(d[sat[:, 0], 5] == 0.0)   # int u_e, w1_hat
    assert np.all(d[sat[:, 1], 1] == 0.0) and np.all(d[sat[:, 1], 6] == 0.0)   # int r_e, w2_hat
    assert st[:, 5].max() <= 2.0 and st[:, 6].max() <= 0.2
    st_free, sat_free = _run_states(gismc.Law(tiny, GAINS, anti_windup=0), tiny, 200.0)
    assert np.abs(np.diff(st_free, axis=0)[sat_free[:, 0], 0]).max() > 0.0
    assert np.abs(st_free[:, 0]).max() > 10 * max(np.abs(st[:, 0]).max(), 1e-3)


def test_anti_windup_keeps_the_states_bounded_on_a_long_saturated_approach():
    # tiny limits (3 N / 0.3 N m), no disturbance, the reference parked 13 m ahead: the vehicle crawls
    # there at ~2.5 cm/s, saturated for most of the 900 s.  The global surface must still absorb the latched
    # u_e(0) (= -u_d(0) = kx * 13.2 m = 264 m/s), so int u_e ends near u_e(0)/lambda1 = 2640 m once the
    # vehicle has arrived; the bound asserted is 1.5 u_e(0)/lambda1.  Without anti-windup int u_e integrates
    # the whole saturated approach (measured 70,500 m after 600 s) and w1_hat grows far past the thrust limit.
    tiny = CR.replace(tau_u_max=3.0, tau_r_max=0.3)
    ref = (10.0, 10.0, 0.0, 0.0, 0.0, 0.0)
    for aw in (1, 0):
        st, sat = _run_states(gismc.Law(tiny, GAINS, anti_windup=aw), tiny, 900.0, ref_fn=lambda t: ref,
                              disturbance=0.0)
        assert sat[:, 0].mean() > 0.5 and np.all(np.isfinite(st))
        bound = 1.5 * abs(st[-1, 2]) / GAINS["lambda1"]
        assert abs(st[-1, 2]) > 200.0
        if aw:
            assert np.abs(st[:, 0]).max() < bound and np.abs(st[:, 1]).max() < 1.0
            assert st[:, 5].max() <= 3.0 and st[:, 6].max() <= 0.3
        else:
            assert np.abs(st[:, 0]).max() > 5 * bound and st[:, 5].max() > 100.0
