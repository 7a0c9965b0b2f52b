"""The thruster FMU (interop/thruster): first-order lag, rate limit and a dead-band whose switching is a
state event, in C, Model Exchange + Co-Simulation; its events against the analytic switching times, and
our loop with it between controller and plant.

Analytic switching times with the command c held, s(0) = s0, lag T, rate limit R, dead-band d
(``interop/thruster/thruster.c``): while |c - s| > R T the state ramps at R, then
c - s(t) = (c - s(t1)) exp(-(t - t1) / T).  Measured here: FMPy's ME simulation (CVode, rtol 1e-10)
locates the switches within 3e-11 s of these times; the Co-Simulation closed form gives them to
the last bit.  Stated: 1e-8 s (ME), 1e-12 s (CS).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from helpers import REPO, assert_valid_with_units, probe

sys.path.insert(0, str(REPO))


@pytest.fixture(scope="module")
def thruster(tmp_path_factory):
    from interop.thruster.build import build_thruster_fmu

    return build_thruster_fmu(tmp_path_factory.mktemp("thruster"))


def lag(s0: float, c: float, T: float, d_level: float) -> float:
    """Time for s = c - (c - s0) exp(-t/T) to reach d_level (no rate limit)."""
    return T * math.log((c - s0) / (c - d_level))


# case: (start values of both channels, expected switch times of u, expected switch times of r)
CASES = {
    "lag only": ({"tau_u_cmd": 50.0, "T_u": 0.3, "rate_u": 400.0, "deadband_u": 2.0,
                  "tau_r_cmd": -3.0, "T_r": 0.3, "rate_r": 100.0, "deadband_r": 0.5},
                 [lag(0, 50, 0.3, 2.0)], [lag(0, -3, 0.3, -0.5)]),
    "rate limit, switch on the ramp": ({"tau_u_cmd": 100.0, "T_u": 0.3, "rate_u": 100.0, "deadband_u": 2.0,
                                        "tau_r_cmd": 20.0, "T_r": 0.5, "rate_r": 10.0, "deadband_r": 8.0},
                                       [2.0 / 100.0],
                                       # ramp to t1 = (20 - 5)/10 = 1.5 (s = 15 > 8): switch at 8 / 10
                                       [0.8]),
    "rate limit, switch on the exponential": ({"tau_u_cmd": 10.0, "T_u": 0.5, "rate_u": 10.0, "deadband_u": 8.0,
                                               "tau_r_cmd": 0.0, "thrust_r0": 30.0, "T_r": 0.3, "rate_r": 1000.0,
                                               "deadband_r": 2.0},
                                              # ramp to t1 = 0.5 (s = 5 < 8), then 10 - 5 exp(-(t - t1)/T) = 8
                                              [0.5 + 0.5 * math.log(5.0 / 2.0)],
                                              [0.3 * math.log(15.0)]),           # switched off, decaying
    "through the band": ({"tau_u_cmd": 10.0, "thrust_u0": -10.0, "T_u": 0.4, "rate_u": 1000.0, "deadband_u": 2.0,
                          "tau_r_cmd": -1.0, "thrust_r0": 1.0, "T_r": 0.2, "rate_r": 1000.0, "deadband_r": 0.25},
                         [lag(-10, 10, 0.4, -2.0), lag(-10, 10, 0.4, 2.0)],    # off, then on again
                         [lag(1, -1, 0.2, 0.25), lag(1, -1, 0.2, -0.25)]),
}


def test_thruster_fmu_validates_with_both_interfaces_and_event_indicators(thruster):
    root = assert_valid_with_units(thruster)
    assert root.find("ModelExchange") is not None and root.find("CoSimulation") is not None
    assert root.get("numberOfEventIndicators") == "8"
    names = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
    assert {"tau_u_cmd", "tau_r_cmd"} <= {n for n, sv in names.items() if sv.get("causality") == "input"}
    assert {"tau_u", "tau_r"} <= {n for n, sv in names.items() if sv.get("causality") == "output"}


@pytest.mark.parametrize("case", list(CASES))
def test_model_exchange_locates_the_dead_band_switches_at_the_analytic_times(thruster, case):
    start, t_u, t_r = CASES[case]
    res = probe("thruster_probe", "me_events", {"fmu": str(thruster), "start_values": start, "stop_time": 3.0})
    for got, want in ((res["switch_times_u"], t_u), (res["switch_times_r"], t_r)):
        assert len(got) == len(want), (got, want)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)
    assert res["final"]["switches_u"] == len(t_u) and res["final"]["t_switch_u"] == pytest.approx(t_u[-1], abs=1e-8)


@pytest.mark.parametrize("case", list(CASES))
def test_co_simulation_gives_the_switches_in_closed_form(thruster, case):
    start, t_u, t_r = CASES[case]
    res = probe("thruster_probe", "cs_events", {"fmu": str(thruster), "start_values": start, "n_steps": 60})
    np.testing.assert_allclose(res["switch_times_u"], t_u[-1:] if len(t_u) > 1 and
                               int(t_u[0] / 0.05) == int(t_u[1] / 0.05) else t_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["switch_times_r"], t_r[-1:] if len(t_r) > 1 and
                               int(t_r[0] / 0.05) == int(t_r[1] / 0.05) else t_r, rtol=0, atol=1e-12)
    me = probe("thruster_probe", "me_events", {"fmu": str(thruster), "start_values": start, "stop_time": 3.0})
    for k in ("thrust_u", "thrust_r", "tau_u", "tau_r", "on_u", "on_r", "switches_u", "switches_r"):
        assert res["final"][k] == pytest.approx(me["final"][k], abs=1e-6), k   # CS and ME agree at t = 3 s


def test_bad_thruster_parameters_give_one_error_naming_the_parameter(thruster):
    from helpers import crosscheck

    for params, words in (({"T_u": 0.0}, "parameter T_u = 0 must be > 0"),
                          ({"deadband_r": -1.0}, "parameter deadband_r = -1 must be >= 0")):
        res = crosscheck("bad", fmu=str(thruster), params=params)
        assert res["where"] == "initialise" and words in res["message"], res


def test_our_loop_with_the_thruster_approaches_the_loop_without_it_as_the_lag_goes_to_zero(fmus, thruster):
    lags = [0.3, 0.1, 0.03, 0.01, 1e-6]
    res = probe("thruster_probe", "loop_with_thruster", {"thruster": str(thruster), "lags": lags})
    dev = [res["lags"][repr(T)] for T in lags]
    assert all(a > b for a, b in zip(dev, dev[1:])), dev          # monotone in the lag
    assert dev[0] > 0.05 and dev[-1] < 1e-12, dev                 # a real lag matters; T = 1 us is the loop without it
    d = res["default"]                                            # lag 0.3 s, rate limit, dead-band: it still tracks
    assert d["switches_u"] > 0 and d["switches_r"] > 0            # dead-band state events happened in the loop
    assert d["plant_gets_thrust"] == 0.0                          # the plant applies the thruster's output
    assert d["max_dev"] > 0.05 and d["final_error"] < 0.2, d


def test_the_thruster_takes_part_as_model_exchange_with_its_switches_located(fmus, thruster):
    # the same loop with the thruster integrated by our master (CVode, root finding on its dead-band
    # indicators) and with its closed-form co-simulation step: the same trajectory, the same switch times
    res = probe("thruster_probe", "me_loop_vs_cs_loop", {"thruster": str(thruster)})
    assert res["interfaces"] == ["CoSimulation", "ModelExchange"]
    assert res["switch_times_cs"] and len(res["switch_times_me"]) == len(res["switch_times_cs"])
    assert max(abs(a - b) for a, b in zip(res["switch_times_me"], res["switch_times_cs"])) < 1e-6
    for col, diff in res["max_diff"].items():
        assert diff < 1e-5, (col, diff)
