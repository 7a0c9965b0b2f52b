"""The performance indices on synthetic signals whose answers are known in closed form.

A mean taken as a max, an RMS without its root, a frame rotated the wrong way, a held force
integrated as a sampled one or a settling time read off the wrong end all change these answers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.results.metrics import body_frame_errors, held_mean, settling_time, time_mean, tracking_metrics

T = 80.0


def _signals(n: int = 8001, **over: np.ndarray) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, T, n)
    zero = np.zeros_like(t)
    data = {"time": t, "x": zero.copy(), "y": zero.copy(), "psi": zero.copy(), "x_d": zero.copy(),
            "y_d": zero.copy(), "tau_u_applied": zero.copy(), "tau_r_applied": zero.copy()}
    data.update({k: v(t) if callable(v) else v for k, v in over.items()})
    return data


def test_mean_absolute_errors_and_rms_of_a_sine():
    # x_e = A sin(w t) over whole periods, y_e = c: MIA_xe = 2A/pi, MIA_ye = c, RMS = sqrt(A^2/2 + c^2)
    A, c, w = 0.3, 0.05, 2 * math.pi / 8.0
    m = tracking_metrics(_signals(x=lambda t: A * np.sin(w * t), y=lambda t: np.full_like(t, c)))
    assert m.MIA_xe == pytest.approx(2 * A / math.pi, rel=2e-5)   # trapezoid over the kinks of |sin|
    assert m.MIA_ye == pytest.approx(c, rel=1e-12)
    assert m.RMS_e == pytest.approx(math.sqrt(A * A / 2 + c * c), rel=1e-6)


def test_errors_are_taken_in_the_body_frame():
    # the vehicle 1 m north of the target, heading east (psi = pi/2): x_e = 0, y_e = -1
    x_e, y_e = body_frame_errors(np.array([1.0]), np.array([0.0]), np.array([math.pi / 2]),
                                 np.array([0.0]), np.array([0.0]))
    assert x_e[0] == pytest.approx(0.0, abs=1e-15) and y_e[0] == pytest.approx(-1.0, abs=1e-15)
    m = tracking_metrics(_signals(x=lambda t: np.ones_like(t), psi=lambda t: np.full_like(t, math.pi / 2)))
    assert m.MIA_xe == pytest.approx(0.0, abs=1e-12) and m.MIA_ye == pytest.approx(1.0, rel=1e-12)


def test_the_applied_force_is_integrated_as_held_over_each_step():
    # row k holds the force over [t_(k-1), t_k]; the first row (nothing applied yet) does not count
    t = np.arange(5.0)
    assert held_mean(t, np.array([99.0, 1.0, -2.0, 3.0, 4.0])) == pytest.approx((1 - 2 + 3 + 4) / 4)
    assert time_mean(t, t) == pytest.approx(2.0)                      # trapezoid: exact for a ramp
    m = tracking_metrics(_signals(tau_u_applied=lambda t: np.where(t > 40.0, 120.0, -30.0),
                                  tau_r_applied=lambda t: np.full_like(t, -5.0)), tau_u_max=120.0, tau_r_max=32.0)
    assert m.MIAC_tau_u == pytest.approx((40 * 30 + 40 * 120) / T, rel=1e-3)
    assert m.MIAC_tau_r == pytest.approx(5.0) and m.MIAC_tau == pytest.approx(m.MIAC_tau_u + 5.0)
    assert m.time_in_saturation_u == pytest.approx(40.0, abs=0.02) and m.time_in_saturation_r == 0.0
    assert m.max_abs_tau_u_applied == 120.0


def test_settling_time_is_the_last_exit_from_the_band():
    t = np.linspace(0.0, 10.0, 1001)
    err = np.exp(-t)
    assert settling_time(t, err, 0.1) == pytest.approx(math.log(10.0), abs=0.01)
    bump = err + np.where((t > 5) & (t < 6), 0.5, 0.0)                # leaves the band again at 5..6 s
    assert settling_time(t, bump, 0.1) == pytest.approx(6.0, abs=0.011)
    assert math.isnan(settling_time(t, np.ones_like(t), 0.1))         # never settles
    assert settling_time(t, np.zeros_like(t), 0.1) == 0.0


def test_energies_and_quasi_velocity_errors_are_means_and_maxima():
    m = tracking_metrics(_signals(K=lambda t: t, K1=lambda t: 2 * t, delta_zeta1=lambda t: -np.sin(t)))
    assert m.mean_K == pytest.approx(T / 2) and m.mean_K1 == pytest.approx(T)
    assert m.max_abs_delta_zeta1 == pytest.approx(1.0, abs=1e-6)
    assert m.final_position_error == 0.0
