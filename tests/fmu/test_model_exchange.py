"""Model Exchange FMUs (FMI 2.0 and 3.0) as participants of our master, against analytic answers.

The FMUs are the C models of tests/assets built here with gcc: a bouncing ball (state events) and a
first-order lag with a time event.  Everything FMI runs in a subprocess (tests/helpers.py::probe).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from assets.c_fmus import CS, ME, build_test_fmu
from helpers import probe

from orchestrator.errors import ScenarioError
from orchestrator.fmu.solvers import SolverOptions

G, E, H0, V_MIN = 9.81, 0.7, 1.0, 1.0
T_LAG, T_ON = 0.5, 0.33


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory) -> Path:
    """The folder of native test FMUs (built once per session, shared by the test modules)."""
    out = tmp_path_factory.getbasetemp() / "c_fmus"
    out.mkdir(exist_ok=True)
    for model in ("ball", "lag", "gain"):
        for fmi in (2, 3):
            build_test_fmu(model, fmi, (ME,), out)
            build_test_fmu(model, fmi, (CS,), out)
            build_test_fmu(model, fmi, (ME, CS), out)
    for fmi in (2, 3):
        build_test_fmu("switch", fmi, (ME,), out)
    return out


def me_fmu(c_fmus: Path, model: str, fmi: int) -> str:
    return str(c_fmus / f"{model}_fmi{fmi}_me.fmu")


def bounces(h0: float = H0, g: float = G, e: float = E, v_min: float = V_MIN) -> list[float]:
    """The analytic bounce times of the ball dropped from rest at h0 (it rests after a rebound below v_min)."""
    t = math.sqrt(2 * h0 / g)
    out, v = [t], e * math.sqrt(2 * g * h0)
    while v >= v_min:
        t += 2 * v / g
        out.append(t)
        v *= e
    return out


def ball_height(t: float, times: list[float], g: float = G, e: float = E) -> float:
    """h(t) of the analytic ball (piecewise parabolas between the bounces, 0 after the last)."""
    if t <= times[0]:
        return H0 - 0.5 * g * t * t
    v = e * g * times[0]
    for k, tb in enumerate(times[1:]):
        if t <= tb:
            s = t - times[k]
            return v * s - 0.5 * g * s * s
        v *= e
    return 0.0


def lag_exact(t: np.ndarray, t_on: float = T_ON, T: float = T_LAG) -> np.ndarray:  # noqa: N803
    return np.where(t < t_on, 0.0, 1.0 - np.exp(-(t - t_on) / T))


SOLVERS = {  # solver -> stated tolerance on event times [s] and on the states
    "cvode": ({"method": "cvode", "rtol": 1e-10, "atol": 1e-10}, 1e-7, 1e-7),
    "rk4": ({"method": "rk4"}, 1e-9, 1e-9),  # RK4 integrates the ball's parabolas exactly
}


# -- the bouncing ball: state events ----------------------------------------------------------------
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("solver", ["cvode", "rk4"])
def test_the_ball_bounces_at_the_analytic_times_and_heights(c_fmus, fmi, solver):
    options, tol_t, tol_h = SOLVERS[solver]
    res = probe("me_probe", "loop", {"components": {"ball": me_fmu(c_fmus, "ball", fmi)}, "t_final": 2.5,
                                     "h": 0.05, "solver": options, "runs": 2})
    assert res["complete"], res["error"]
    assert res["runs_equal"]  # a second run of the same CoSimulation (reset in between) repeats the first
    assert res["kinds"]["ball"]["class"] == ("Fmu2ModelExchange" if fmi == 2 else "Fmu3ModelExchange")
    assert res["kinds"]["ball"]["integration"]["solver"] == solver
    t, col = np.array(res["time"]), {k: np.array(v) for k, v in res["columns"].items()}
    exact = bounces()
    assert len(exact) == 5
    # the bounce times the FMU recorded at the located events (every bounce falls inside a step)
    seen = sorted(set(col["ball.t_bounce"]) - {-1.0})
    assert len(seen) == len(exact) and col["ball.bounces"][-1] == len(exact)
    assert np.abs(np.array(seen) - exact).max() < tol_t, np.array(seen) - exact
    h_exact = np.array([ball_height(tk, exact) for tk in t])
    assert np.abs(col["ball.h"] - h_exact).max() < tol_h + 10 * tol_t  # h error from a bounce time error
    assert col["ball.h"].min() >= -1e-9 and np.all(col["ball.h"][t > exact[-1] + 1e-6] == 0.0)


@pytest.mark.parametrize("fmi", [2, 3])
def test_completed_integrator_step_follows_every_integrator_step_and_only_when_asked_for(c_fmus, fmi):
    # rk4: 10 internal steps per communication step, and every bounce splits one of them: 50 * 10 + 5 calls;
    # cvode: one call per stretch integrated (50 communication steps + 5 bounces); the lag says it needs none
    expected = {"rk4": 505, "cvode": 55}
    for method, n in expected.items():
        comps = {"ball": me_fmu(c_fmus, "ball", fmi), "lag": me_fmu(c_fmus, "lag", fmi)}
        record = {"ball": ["completed_steps", "bounces"], "lag": ["completed_steps"]}
        res = probe("me_probe", "loop", {"components": comps, "t_final": 2.5, "h": 0.05,
                                         "solver": {"method": method}, "record": record})
        assert res["complete"], res["error"]
        assert res["columns"]["ball.bounces"][-1] == 5
        assert res["columns"]["ball.completed_steps"][-1] == n, method
        assert res["columns"]["lag.completed_steps"][-1] == 0


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("solver, t_switch", [("rk4", 0.35), ("cvode", 0.4)])
def test_a_step_event_asked_for_by_completed_integrator_step_is_handled_there(c_fmus, fmi, solver, t_switch):
    # x = 1 - exp(-t / T) crosses x_switch = 0.5 at T ln 2 = 0.3466 s; the FMU notices it after the first
    # integrator step that ends later: rk4's grid point 0.35 s (h = 0.1 s, 10 substeps), CVode's 0.4 s
    # (one CVode call per communication step here); then x decays from there with w = 0.
    options, _, tol = SOLVERS[solver]
    res = probe("me_probe", "loop", {"components": {"s": me_fmu(c_fmus, "switch", fmi)}, "t_final": 1.5,
                                     "h": 0.1, "solver": options})
    assert res["complete"], res["error"]
    t, y, ts = (np.array(res["time"]), np.array(res["columns"]["s.y"]), np.array(res["columns"]["s.t_switch"]))
    assert abs(ts[-1] - t_switch) < 1e-12 and np.all(np.array(res["columns"]["s.w"])[t >= t_switch] == 0.0)
    x_s = 1.0 - math.exp(-t_switch / 0.5)
    exact = np.where(t < t_switch, 1.0 - np.exp(-t / 0.5), x_s * np.exp(-(t - t_switch) / 0.5))
    assert np.abs(y - exact).max() < tol


def test_fmpys_own_model_exchange_run_agrees_with_ours(c_fmus):
    from fmpy import simulate_fmu

    ours = probe("me_probe", "loop", {"components": {"ball": me_fmu(c_fmus, "ball", 2)}, "t_final": 2.5,
                                      "h": 0.05, "solver": {"rtol": 1e-9}})
    theirs = simulate_fmu(me_fmu(c_fmus, "ball", 2), fmi_type="ModelExchange", stop_time=2.5, output_interval=0.05,
                          relative_tolerance=1e-9, output=["h", "t_bounce"])
    mine = sorted(set(ours["columns"]["ball.t_bounce"]) - {-1.0})
    fmpy_times = sorted(set(theirs["t_bounce"].tolist()) - {-1.0})
    assert len(mine) == len(fmpy_times) == 5
    assert np.abs(np.array(mine) - fmpy_times).max() < 1e-6


def test_euler_and_rk4_converge_at_their_orders(c_fmus):
    # the lag's error at t = 1 s with 10 and 20 internal steps per communication step: ratios 2 and 16
    err = {}
    for method in ("euler", "rk4"):
        for n in (10, 20):
            res = probe("me_probe", "loop", {"components": {"lag": me_fmu(c_fmus, "lag", 2)}, "t_final": 1.0,
                                             "h": 0.1, "solver": {"method": method, "substeps": n}})
            assert res["complete"], res["error"]
            y = np.array(res["columns"]["lag.y"])
            err[method, n] = float(np.abs(y - lag_exact(np.array(res["time"]))).max())
    assert 1.8 < err["euler", 10] / err["euler", 20] < 2.2, err
    assert 14.0 < err["rk4", 10] / err["rk4", 20] < 18.0, err
    assert err["rk4", 10] < 1e-7 and err["euler", 10] < 1e-2


# -- the lag: a time event ----------------------------------------------------------------------------
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("t_on", [0.33, 0.3])  # inside a communication step, and on a communication point
@pytest.mark.parametrize("solver", ["cvode", "rk4"])
def test_the_lag_follows_its_set_point_step_at_the_time_event(c_fmus, fmi, t_on, solver):
    options, _, tol = SOLVERS[solver]
    res = probe("me_probe", "loop", {"components": {"lag": me_fmu(c_fmus, "lag", fmi)}, "t_final": 2.0, "h": 0.1,
                                     "parameters": {"lag": {"t_on": t_on}}, "solver": options})
    assert res["complete"], res["error"]
    t, y, w = (np.array(res[k] if k == "time" else res["columns"][k]) for k in ("time", "lag.y", "lag.w"))
    assert np.abs(y - lag_exact(t, t_on)).max() < tol
    # w switches at the event: the first communication point at or after t_on already shows 1
    first = int(np.argmax(w > 0.5))
    assert np.all(w[:first] == 0.0) and np.all(w[first:] == 1.0)
    assert t[first] >= t_on - 1e-12 and t[first - 1] < t_on


# -- state, reset, options, errors ----------------------------------------------------------------------
@pytest.mark.parametrize("fmi", [2, 3])
def test_state_save_restore_serialize_and_reset_of_a_model_exchange_participant(c_fmus, fmi):
    res = probe("me_probe", "state_roundtrip", {"fmu": me_fmu(c_fmus, "ball", fmi), "outputs": ["h", "v", "t_bounce"],
                                                "split": 12, "n": 40, "h": 0.05})
    assert res["a"] == res["b"] == res["c"]  # the same run from the same saved state, bit for bit
    times = bounces()
    for k, row in enumerate(res["a"]):
        t = (12 + k + 1) * 0.05
        assert abs(row[0] - ball_height(t, times)) < 1e-5
    assert res["after_reset"][:2] == [H0, 0.0]
    assert abs(res["again"][-1][0] - ball_height(0.6, times)) < 1e-5


def test_solver_options_are_checked_with_one_line_each():
    cases = [({"method": "rk45"}, "solver must be one of cvode, rk4, euler"),
             ({"method": "rk4", "rtol": 1e-6}, "rtol applies to the cvode solver only"),
             ({"method": "cvode", "substeps": 5}, "substeps applies to the rk4 and euler solvers only"),
             ({"rtol": 0.0}, "rtol must be a number between 0 and 1"),
             ({"atol": float("nan")}, "atol must be a number between 0 and 1"),
             ({"method": "euler", "substeps": 0}, "substeps must be an integer from 1 to 100000"),
             ({"method": "euler", "substeps": 2.5}, "substeps must be an integer")]
    for kwargs, words in cases:
        with pytest.raises(ScenarioError, match=words.replace("(", r"\(")) as exc:
            SolverOptions(**kwargs)
        assert len(str(exc.value).splitlines()) == 1
    assert SolverOptions().settings() == {"solver": "cvode", "rtol": 1e-8, "atol": 1e-8}
    assert SolverOptions("rk4").settings() == {"solver": "rk4", "substeps": 10}


def test_bad_values_and_a_wrong_step_give_the_fmus_reason_in_one_line(c_fmus):
    bad_e = probe("me_probe", "failure", {"fmu": me_fmu(c_fmus, "ball", 2), "parameters": {"e": 1.5}})
    assert "fmi2ExitInitializationMode returned error: e must be in [0, 1)" in bad_e["message"]
    bad_t = probe("me_probe", "failure", {"fmu": me_fmu(c_fmus, "lag", 3), "parameters": {"T": -1.0}})
    assert "fmi3ExitInitializationMode returned error: T must be positive" in bad_t["message"]
    wrong = probe("me_probe", "failure", {"fmu": me_fmu(c_fmus, "lag", 2), "wrong_time": True})
    assert "do_step at t = 0.025 s, but the FMU is at t = 0 s" in wrong["message"]
    for m in (bad_e, bad_t, wrong):
        assert len(m["message"].splitlines()) == 1 and not m["fatal"]


# -- which participant, and refusals -------------------------------------------------------------------
def test_an_me_only_fmu_is_accepted_and_a_solver_option_selects_model_exchange(c_fmus):
    me_only = probe("me_probe", "open_kind", {"fmu": me_fmu(c_fmus, "ball", 2)})
    assert me_only["class"] == "Fmu2ModelExchange" and me_only["integration"]["solver"] == "cvode"
    both = str(c_fmus / "lag_fmi2_csme.fmu")
    assert probe("me_probe", "open_kind", {"fmu": both})["class"] == "Fmu"  # its own solver by default
    asked = probe("me_probe", "open_kind", {"fmu": both, "solver": {"method": "rk4", "substeps": 4}})
    assert asked["class"] == "Fmu2ModelExchange"
    assert asked["integration"] == {"interface": "ModelExchange", "solver": "rk4", "substeps": 4}
    forced = probe("me_probe", "open_kind", {"fmu": both, "interface": "ModelExchange"})
    assert forced["class"] == "Fmu2ModelExchange"
    no_me = probe("me_probe", "open_kind", {"fmu": str(c_fmus / "lag_fmi2_cs.fmu"), "interface": "ModelExchange"})
    assert "no ModelExchange interface with a linux64 binary (it has: CoSimulation)" in no_me["error"]


def _rewrite(src: Path, dst: Path, edit_xml=None, drop_binaries: bool = False) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            if drop_binaries and item.filename.startswith("binaries/"):
                zout.writestr(item.filename.replace("linux64", "darwin64"), data)
                continue
            zout.writestr(item, data)
    return dst


def test_fmi1_and_no_binary_for_this_platform_are_refused_with_one_line(c_fmus, tmp_path):
    src = Path(me_fmu(c_fmus, "ball", 2))
    fmi1 = _rewrite(src, tmp_path / "fmi1.fmu", lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    nobin = _rewrite(src, tmp_path / "nobin.fmu", drop_binaries=True)
    for path, words in ((fmi1, "FMI 1.0 FMU; only FMI 2.0 and 3.0 FMUs are supported"),
                        (nobin, "no linux64 binary binaries/linux64/ball2.so (platforms in the FMU: darwin64)")):
        res = probe("me_probe", "loop", {"components": {"x": str(path)}, "t_final": 1.0, "h": 0.1})
        assert words in res["error"] and len(res["error"].splitlines()) == 1, res["error"]


def test_our_native_plant_as_model_exchange_follows_the_cs_plant_in_the_paper_loop(fmus):
    # cranger_me.fmu (native C, FMI 2.0 ME + CS) run through its Model Exchange interface: under our RK4
    # (10 substeps, the co-simulation plant's own scheme) it repeats the PythonFMU plant's run; under
    # CVode at the default rtol (1e-8) it stays within 1e-4 (measured: 1.6e-5 m over the 80 s).
    res = probe("me_probe", "scenario_plants", {"plants": ["cranger.fmu", "cranger_me.fmu", "cranger_me.fmu"],
                                                "solvers": [None, {"method": "rk4"}, {}], "t_final": 80.0})
    cs, rk4, cvode = res["0"], res["1"], res["2"]
    assert [r["class"] for r in (cs, rk4, cvode)] == ["Fmu", "Fmu2ModelExchange", "Fmu2ModelExchange"]
    for r in (cs, rk4, cvode):
        assert r["complete"], r["error"]
    for v, ref in cs["states"].items():
        ref = np.array(ref)
        assert np.abs(np.array(rk4["states"][v]) - ref).max() <= 1e-10 * max(1.0, np.abs(ref).max()), v
        assert np.abs(np.array(cvode["states"][v]) - ref).max() <= 1e-4 * max(1.0, np.abs(ref).max()), v
