"""Pure model functions against closed-form truths, the paper's printed numbers and each other."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import PAPER
from scipy.integrate import solve_ivp

from plant_fmu import model
from plant_fmu.vehicles import ParameterError, load_vehicle, vehicle_names

VEHICLES = ["cranger", "ropos_c1", "ropos_c2"]
rng = np.random.default_rng(2025)


def random_nu(p, n=50):
    scale = np.array([1.5, 0.7, 0.6])
    return rng.uniform(-1, 1, size=(n, 3)) * scale


@pytest.mark.parametrize("name", VEHICLES)
def test_N_hat_and_chi_reproduce_the_paper_to_printed_digits(name):
    p = load_vehicle(name)
    q = model.iqv_coefficients(p)
    n_paper = PAPER["N_hat"][name]
    # printed with 4-5 significant digits: compare after rounding to the printed precision
    for ours, theirs in zip((q.N1, q.N2, q.N3), n_paper):
        decimals = len(str(theirs).split(".")[1]) if "." in str(theirs) else 0
        assert round(ours, decimals) == pytest.approx(theirs, abs=1e-9), (name, ours, theirs)
    assert round(model.coupling_index(p), 4) == pytest.approx(PAPER["chi"][name], abs=1e-12)


def test_chi_uses_the_spectral_norm_not_the_1_norm():
    # Appendix B leaves the norm open; the 1-norm would give a different chi for ROPOS C1
    p = load_vehicle("ropos_c1")
    Phi, _ = model.iqv_decomposition(p)
    m13max, m23max = math.sqrt(0.5 * p.m33 * p.m11), math.sqrt(0.5 * p.m33 * p.m22)
    Phimax = np.array([[1, 0, -m13max / p.m11], [0, 1, -m23max / p.m22], [0, 0, 1.0]])
    chi1 = (np.linalg.norm(Phi, 1) - 1) / (np.linalg.norm(Phimax, 1) - 1)
    assert round(chi1, 4) != PAPER["chi"]["ropos_c1"]
    assert round(model.coupling_index(p), 4) == PAPER["chi"]["ropos_c1"]


@pytest.mark.parametrize("name", vehicle_names())
def test_iqv_decomposition_diagonalises_M(name):
    p = load_vehicle(name)
    Phi, N = model.iqv_decomposition(p)
    M = model.inertia_matrix(p)
    np.testing.assert_allclose(Phi.T @ M @ Phi, N, rtol=0, atol=1e-9 * np.abs(M).max())
    assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.parametrize("name", vehicle_names())
def test_kinetic_energy_splits_into_quasi_velocity_parts(name):
    p = load_vehicle(name)
    M = model.inertia_matrix(p)
    for nu in random_nu(p):
        K, K1, K2, K3 = model.kinetic_energies(p, nu)
        assert K == pytest.approx(0.5 * nu @ M @ nu, rel=1e-12)
        assert K == pytest.approx(K1 + K2 + K3, rel=1e-14)
        zeta = model.quasi_velocities(p, nu)
        Phi, _ = model.iqv_decomposition(p)
        np.testing.assert_allclose(Phi @ zeta, nu, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["cranger_sym", "ropos_c1_sym", "ropos_c2_sym"])
def test_symmetric_twin_has_zeta_equal_nu_exactly(name):
    p = load_vehicle(name)
    assert model.coupling_index(p) == 0.0
    for nu in random_nu(p):
        assert list(model.quasi_velocities(p, nu)) == list(nu)
        assert not np.any(model.delta_zeta(p, nu))


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("s23", [1, -1])
def test_coriolis_is_skew_and_iqv_forces_equal_the_matrix_form(name, s23):
    p = load_vehicle(name)
    Phi, _ = model.iqv_decomposition(p)
    for nu in random_nu(p):
        C = model.coriolis_matrix(p, nu, s23)
        np.testing.assert_allclose(C, -C.T, atol=0)
        H = Phi.T @ (-C @ nu - model.damping_matrix(p, nu) @ nu)
        np.testing.assert_allclose(model.iqv_forces(p, nu, s23), H, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", VEHICLES)
def test_power_balance_kinetic_energy_only_decreases_without_forces(name):
    # d/dt (nu^T M nu / 2) = nu^T (tau + f) - nu^T D nu, because C is skew (eq. 2)
    p = load_vehicle(name)
    M = model.inertia_matrix(p)
    for nu in random_nu(p):
        tau = rng.normal(size=3) * [50, 0, 5]
        state = np.concatenate([[0.3, -0.2, 0.4], nu])
        nu_dot = model.rhs(0.0, state, p, tau)[3:]
        D = model.damping_matrix(p, nu)
        assert nu @ M @ nu_dot == pytest.approx(nu @ tau - nu @ D @ nu, rel=1e-9, abs=1e-9)
        assert nu @ D @ nu > 0


@pytest.mark.parametrize("name", vehicle_names())
def test_scalar_dynamics_equal_the_matrix_reference(name):
    p = load_vehicle(name)
    dyn = model.VesselDynamics(p, s23=1)
    for nu in random_nu(p):
        psi = rng.uniform(-math.pi, math.pi)
        tau = (rng.normal() * 80, 0.0, rng.normal() * 20)
        f = tuple(rng.normal(size=3) * [15, 5, 5])
        ref = model.rhs(0.0, [1.0, 2.0, psi, *nu], p, tau, f)
        fast = dyn.derivatives(psi, *nu, tau[0] + f[0], f[1], tau[2] + f[2])
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", vehicle_names())
@pytest.mark.parametrize("s23", [1, -1])
def test_scalar_rk4_step_equals_rk4_on_the_matrix_reference(name, s23):
    # one RK4 substep of the scalar kernel against the same RK4 step written on model.rhs (numpy
    # matrices): the four derivative evaluations of the kernel agree with the matrix form to 1e-12
    p = load_vehicle(name)
    dyn = model.VesselDynamics(p, s23=s23)
    h = 0.05
    for nu in random_nu(p):
        x0 = np.array([1.0, 2.0, rng.uniform(-math.pi, math.pi), *nu])
        tau = (rng.normal() * 80, 0.0, rng.normal() * 20)
        f = tuple(rng.normal(size=3) * [15, 5, 5])

        def g(x, tau=tau, f=f):
            return model.rhs(0.0, x, p, tau, f, s23=s23)
        k1 = g(x0)
        k2 = g(x0 + h / 2 * k1)
        k3 = g(x0 + h / 2 * k2)
        k4 = g(x0 + h * k3)
        ref = x0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        fast = dyn.step(tuple(x0), tau[0] + f[0], f[1], tau[2] + f[2], h, n_sub=1)
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-13)


def test_rk4_is_fourth_order_against_solve_ivp():
    p = load_vehicle("cranger")
    dyn = model.VesselDynamics(p)
    x0 = (0.7, 0.7, 0.8, 0.5, -0.1, 0.2)
    forces = (80.0, 3.0, 6.0)
    ref = solve_ivp(model.rhs, (0, 1.0), x0, args=(p, (80.0, 0.0, 6.0), (0.0, 3.0, 0.0)),
                    method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errs = [np.abs(np.array(dyn.step(x0, *forces, h=1.0, n_sub=n)) - ref).max() for n in (5, 10, 20)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12 < q < 20 for q in ratios), (errs, ratios)  # 2^4 = 16


def test_saturation():
    assert model.saturate(1000.0, 120.0) == 120.0
    assert model.saturate(-1000.0, 120.0) == -120.0
    assert model.saturate(42.0, 120.0) == 42.0


@pytest.mark.parametrize("changes, words", [
    ({"m33": 1.0}, "not positive definite"),
    ({"m11": -5.0}, "m11"),
    ({"m13": 90.0}, "N3"),
    ({"X_u": -1.0}, "X_u"),
    ({"N_rr": float("nan")}, "N_rr"),
    ({"tau_u_max": 0.0}, "tau_u_max"),
])
def test_invalid_parameters_are_refused_with_the_parameter_named(changes, words):
    p = load_vehicle("cranger")
    with pytest.raises(ParameterError, match=words):
        p.replace(**changes)


def test_unknown_or_missing_fields_in_a_data_file(tmp_path):
    import json

    data = load_vehicle("cranger").as_dict()
    data["X_uuu"] = 1.0
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    with pytest.raises(ParameterError, match="unknown parameter.*X_uuu"):
        load_vehicle(f)
    del data["X_uuu"], data["m13"]
    f.write_text(json.dumps(data))
    with pytest.raises(ParameterError, match="missing parameter.*m13"):
        load_vehicle(f)
    with pytest.raises(ParameterError, match="no vehicle data file"):
        load_vehicle("titanic")


def test_a_vehicle_file_rewritten_with_the_same_size_and_time_is_read_again(tmp_path):
    # the parsed file is kept per content: a rewrite that keeps size and mtime (tar, cp -p, rsync -t, coarse
    # clocks) is not served from the old parse, nor is a file of another folder under the same name
    import json
    import os

    data = json.loads((Path(model.__file__).parent / "data" / "cranger.json").read_text())
    path = tmp_path / "v.json"
    path.write_text(json.dumps({**data, "m11": 100.0}))
    st = path.stat()
    assert load_vehicle(path).m11 == 100.0
    path.write_text(json.dumps({**data, "m11": 200.0}))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_size == st.st_size and load_vehicle(path).m11 == 200.0
