"""FMI 3.0 FMUs in our master, and loops that mix FMI 2.0 and FMI 3.0 participants, against exact answers.

The native FMUs are built by the ``c_fmus`` fixture of tests/fmu/test_model_exchange.py (gcc, FMPy's FMI
headers); everything FMI runs in a subprocess (tests/helpers.py::probe).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import probe
from test_model_exchange import c_fmus, lag_exact  # noqa: F401  (c_fmus is a fixture)

H = 0.05


def test_an_fmi3_cosimulation_fmu_runs_in_our_master(c_fmus):  # noqa: F811
    res = probe("me_probe", "loop", {"components": {"lag": str(c_fmus / "lag_fmi3_cs.fmu")}, "t_final": 2.0,
                                     "h": 0.1})
    assert res["complete"], res["error"]
    assert res["kinds"]["lag"] == {"class": "Fmu3CoSimulation", "integration": None}
    t, y = np.array(res["time"]), np.array(res["columns"]["lag.y"])
    # the FMU's own RK4 (10 substeps) with the time event at 0.33 s hit exactly
    assert np.abs(y - lag_exact(t)).max() < 1e-9


def _loop_exact(n: int, ordering: str, kp: float = 2.0, r: float = 1.0, T: float = 0.5,  # noqa: N803
                T2: float = 0.2) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
    """Plant x and filter f of the sampled loop u = kp (r - x), T x' = u - x, T2 f' = x_held - f (ZOH).

    Gauss-Seidel (controller, plant, filter): u_k = kp (r - x_k) and the filter holds x_(k+1).  Jacobi:
    every input is the output read after the previous step, so u_k = kp (r - x_(k-1)) (u_0 from x_0)
    and the filter holds x_k.
    """
    a, a2 = math.exp(-H / T), math.exp(-H / T2)
    x, f = np.zeros(n + 1), np.zeros(n + 1)
    gs = ordering == "gauss-seidel"
    for k in range(n):
        u = kp * (r - (x[k] if gs else x[max(k - 1, 0)]))
        x[k + 1] = a * x[k] + (1 - a) * u
        f[k + 1] = a2 * f[k] + (1 - a2) * (x[k + 1] if gs else x[k])
    return x, f


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_a_loop_of_fmi3_cs_fmi2_me_and_fmi3_me_participants_gives_the_exact_sampled_response(c_fmus,  # noqa: F811
                                                                                               ordering):
    comps = {"controller": str(c_fmus / "gain_fmi3_cs.fmu"), "plant": str(c_fmus / "lag_fmi2_me.fmu"),
             "filter": str(c_fmus / "lag_fmi3_me.fmu")}
    conns = [["plant", "y", "controller", "y"], ["controller", "u", "plant", "u"], ["plant", "y", "filter", "u"]]
    params = {"plant": {"t_on": 100.0}, "filter": {"t_on": 100.0, "T": 0.2}}
    res = probe("me_probe", "loop", {"components": comps, "connections": conns, "parameters": params,
                                     "t_final": 3.0, "h": H, "ordering": ordering,
                                     "solver": {"rtol": 1e-10, "atol": 1e-10}})
    assert res["complete"], res["error"]
    assert [res["kinds"][n]["class"] for n in comps] == ["Fmu3CoSimulation", "Fmu2ModelExchange", "Fmu3ModelExchange"]
    x, f = _loop_exact(60, ordering)
    assert np.abs(np.array(res["columns"]["plant.y"]) - x).max() < 1e-8
    assert np.abs(np.array(res["columns"]["filter.y"]) - f).max() < 1e-8
    assert abs(x[-1] - 2.0 / 3.0) < 1e-5  # the proportional loop's steady state kp r / (1 + kp)


def test_our_pythonfmu_fmi2_fmu_feeds_an_fmi3_fmu_in_one_loop(fmus, c_fmus):  # noqa: F811
    comps = {"reference": str(fmus / "reference.fmu"), "controller": str(c_fmus / "gain_fmi3_cs.fmu")}
    res = probe("me_probe", "loop", {"components": comps, "connections": [["reference", "x_d", "controller", "y"]],
                                     "t_final": 2.0, "h": H, "record": {"reference": ["x_d"], "controller": ["u"]}})
    assert res["complete"], res["error"]
    x_d, u = np.array(res["columns"]["reference.x_d"]), np.array(res["columns"]["controller.u"])
    assert np.ptp(x_d) > 0.05  # the reference moves
    # Gauss-Seidel order reference, controller: the controller reads x_d(t_k) after the reference stepped to t_k
    assert np.abs(u - 2.0 * (1.0 - x_d)).max() < 1e-12


def test_fmi3_variables_look_like_fmi2_ones_and_an_fmi3_error_carries_the_fmus_message(c_fmus):  # noqa: F811
    kind = probe("me_probe", "open_kind", {"fmu": str(c_fmus / "gain_fmi3_cs.fmu")})
    assert kind["class"] == "Fmu3CoSimulation"
    assert kind["types"] == dict.fromkeys(["time", "y", "u", "Kp", "r", "completed_steps"], "Real")  # all Float64
    bad = probe("me_probe", "mixed_values", {"fmu": str(c_fmus / "gain_fmi3_cs.fmu"), "values": {"Kp": math.inf}})
    assert bad["message"] == "gain_fmi3_cs (gain_fmi3_cs.fmu): fmi3SetFloat64(Kp) returned error: value is not finite"
    good = probe("me_probe", "mixed_values", {"fmu": str(c_fmus / "gain_fmi3_cs.fmu"), "values": {"Kp": 3.5}})
    assert good == {"message": "", "read": {"Kp": 3.5}}


def test_fmi3_cosimulation_state_save_restore_and_reset(c_fmus):  # noqa: F811
    res = probe("me_probe", "state_roundtrip", {"fmu": str(c_fmus / "lag_fmi3_cs.fmu"), "outputs": ["y", "w"],
                                                "split": 4, "n": 20, "h": 0.1})
    assert res["a"] == res["b"] == res["c"]
    t = np.arange(5, 21) * 0.1
    assert np.abs(np.array(res["a"])[:, 0] - lag_exact(t)).max() < 1e-9
    assert res["after_reset"] == [0.0, 0.0]


def test_our_fmi3_plant_as_model_exchange_under_our_rk4_equals_the_fmi2_plant_in_the_paper_loop(fmus):
    # The FMI 2.0 plant integrates each step with 10 RK4 substeps of its own; the FMI 3.0 plant's Model
    # Exchange interface under our RK4 with 10 substeps and the inputs held must give the same run.
    res = probe("me_probe", "scenario_plants", {"plants": ["cranger.fmu", "fmi3/cranger.fmu", "fmi3/cranger.fmu"],
                                                "solvers": [None, None, {"method": "rk4", "substeps": 10}],
                                                "t_final": 20.0})
    cs2, cs3, me3 = res["0"], res["1"], res["2"]
    assert [r["class"] for r in (cs2, cs3, me3)] == ["Fmu", "Fmu3CoSimulation", "Fmu3ModelExchange"]
    for r in (cs2, cs3, me3):
        assert r["complete"], r["error"]
    for v, ref in cs2["states"].items():
        ref = np.array(ref)
        assert np.abs(np.array(cs3["states"][v]) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), v
        assert np.abs(np.array(me3["states"][v]) - ref).max() <= 1e-10 * max(1.0, np.abs(ref).max()), v
