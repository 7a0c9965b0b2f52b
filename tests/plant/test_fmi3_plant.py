"""The FMI 3.0 plant FMUs (Model Exchange + Co-Simulation, pythonfmu3), built for real and run through FMPy.

Held against the FMI 2.0 plant (same variables; CS step by step to 1e-12, in one process), against
scipy's solve_ivp of the matrix-form model (ME under CVode, 1e-6 over 80 s), against the model's
functions at the recorded states (derivatives, quasi-velocities, energies), and ``fmpy validate``.
"""

from __future__ import annotations

import math
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from helpers import probe, run_cli
from scipy.integrate import solve_ivp

from orchestrator.build.fmi3 import FMI3_TARGETS, build_one_fmi3, expected_version, source_hash
from orchestrator.build.fmi3_worker import finish_description
from plant_fmu import model
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.plant_slave_fmi3 import DERIVATIVE_NAMES
from plant_fmu.slave_base import UNITS
from plant_fmu.vehicles import load_vehicle, vehicle_names

H = 0.05
STATES = ["x", "y", "psi", "u", "v", "r"]
OUT = STATES + ["tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3", "delta_zeta1", "delta_zeta2",
                "K", "K1", "K2", "K3"]
INPUTS = ["tau_u", "tau_r", "f_u", "f_v", "f_r"]


def saturating_inputs(n: int, scale_u: float, scale_r: float) -> list[list[float]]:
    """One row [tau_u, tau_r, f_u, f_v, f_r] per step; tau_u and tau_r swing past both limits."""
    rows = []
    for k in range(n):
        t = k * H
        rows.append([scale_u * 1.8 * math.sin(0.3 * t), scale_r * 1.6 * math.cos(0.21 * t) + 0.1 * scale_r,
                     3.0 * math.sin(0.05 * t), 2.0 * math.cos(0.07 * t) - 1.0, 1.5 * math.sin(0.11 * t)])
    return rows


def fmi3(fmus, vehicle: str) -> str:
    return str(fmus / "fmi3" / f"{vehicle}.fmu")


# -- the model description ------------------------------------------------------------
@pytest.mark.parametrize("vehicle", vehicle_names())
def test_fmpy_validate_and_the_fmi2_plants_interface(fmus, vehicle):
    path = fmi3(fmus, vehicle)
    assert validate_fmu(path) == []
    md3 = read_model_description(path)
    md2 = read_model_description(str(fmus / f"{vehicle}.fmu"))
    assert md3.fmiVersion == "3.0" and md3.modelExchange is not None and md3.coSimulation is not None
    v3 = {v.name: v for v in md3.modelVariables}
    # every FMI 2.0 variable, with the same value reference, causality, variability, description,
    # unit and start value (Real -> Float64, Integer -> Int32)
    for v in md2.modelVariables:
        w = v3[v.name]
        assert (w.valueReference, w.causality, w.variability, w.description, w.initial) == \
               (v.valueReference, v.causality, v.variability, v.description, v.initial), v.name
        assert w.type == {"Real": "Float64", "Integer": "Int32"}[v.type], v.name
        assert w.unit == v.unit, v.name
        if v.start is not None:
            assert float(w.start) == float(v.start), v.name
    extra = set(v3) - {v.name for v in md2.modelVariables}
    assert extra == set(DERIVATIVE_NAMES) | {"time"}
    # the ME states are x .. r, each with its derivative and the derivative's unit
    ders = [v for v in md3.modelVariables if v.derivative is not None]
    assert [d.derivative.name for d in ders] == STATES
    assert [d.name for d in ders] == list(DERIVATIVE_NAMES)
    assert [d.unit for d in ders] == ["m/s", "m/s", "rad/s", "m/s2", "m/s2", "rad/s2"]
    assert [u.variable.name for u in md3.derivatives] == list(DERIVATIVE_NAMES)
    assert md3.numberOfContinuousStates == 6 and md3.numberOfEventIndicators == 0
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    # unit definitions: FMI 3.0 BaseUnit exponents of our unit table
    for u in root.iter("Unit"):
        base = {k: int(val) for k, val in u.find("BaseUnit").attrib.items()}
        assert base == UNITS[u.get("name")], u.get("name")
    me, cs = root.find("ModelExchange"), root.find("CoSimulation")
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert me.get("needsCompletedIntegratorStep") == "false"
    for node in (me, cs):
        assert node.get("canGetAndSetFMUState") == node.get("canSerializeFMUState") == "true"
    ident = root.find("Annotations/Annotation[@type='iqv-cosim']/Identity")
    assert (ident.get("kind"), ident.get("name")) == ("plant", vehicle)
    assert root.get("version") == expected_version(FMI3_TARGETS[f"fmi3/{vehicle}"])
    assert root.get("version").endswith("+" + ident.get("build"))
    assert root.find("DefaultExperiment").get("stepSize") == "0.05"


def test_finishing_the_description_refuses_a_variable_without_unit_or_description():
    good = (b'<fmiModelDescription fmiVersion="3.0"><ModelExchange/><CoSimulation/><UnitDefinitions>'
            b'<Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions><ModelVariables>'
            b'<Float64 name="x" valueReference="0" description="d" unit="m"/></ModelVariables>'
            b'<ModelStructure/></fmiModelDescription>')
    ident = {"kind": "plant", "name": "cranger", "build": "abc", "version": "0.1.0"}
    root = ElementTree.fromstring(finish_description(good, "0.1.0+abc", ident))
    # pythonfmu3's stale-flag bug cannot leak: the flags are written explicitly
    assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "true"
    for bad, what in ((good.replace(b' unit="m"', b""), "no defined unit"),
                      (good.replace(b' description="d"', b""), "no description"),
                      (good.replace(b"<ModelExchange/>", b""), "no ModelExchange")):
        with pytest.raises(ValueError, match=what):
            finish_description(bad, "0.1.0+abc", ident)


# -- Co-Simulation: the FMI 2.0 plant's step -----------------------------------------------
@pytest.mark.parametrize("vehicle, params", [
    ("cranger", {}),
    ("ropos_c1", {"n_substeps": 3, "s23": -1, "tau_u_max": 500.0, "m33": 1.1 * load_vehicle("ropos_c1").m33}),
])
def test_cs_equals_the_fmi2_plant_step_by_step(fmus, vehicle, params):
    p = load_vehicle(vehicle)
    umax = params.get("tau_u_max", p.tau_u_max)
    inputs = saturating_inputs(400, umax, p.tau_r_max)
    res = probe("fmi3_probe", "cs_vs_fmi2", {"fmi3": fmi3(fmus, vehicle), "fmi2": str(fmus / f"{vehicle}.fmu"),
                                             "inputs": inputs, "params": params})
    a, b = np.array(res["fmi3"]), np.array(res["fmi2"])
    assert a.shape == b.shape == (401, len(OUT))
    assert np.max(np.abs(a - b)) <= 1e-12
    assert res["ints3"] == res["ints2"] == [params.get("n_substeps", 10), params.get("s23", 1)]
    assert res["errors"] == []
    # the inputs did saturate (both signs), and the vehicle moved
    tu = a[:, OUT.index("tau_u_applied")]
    assert tu.max() == umax and tu.min() == -umax
    assert np.ptp(a[:, 0]) > 0.5


# -- Model Exchange: CVode against solve_ivp ---------------------------------------------
SEGMENTS = [(0.0, 20.0, [300.0, 10.0, 2.0, -1.0, 0.5]), (20.0, 40.0, [50.0, 100.0, 0.0, 3.0, -1.0]),
            (40.0, 60.0, [-400.0, -50.0, 1.0, 0.0, 0.0]), (60.0, 80.0, [90.0, -20.0, -2.0, 1.0, 2.0])]


@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c2"])
def test_me_under_cvode_equals_solve_ivp_over_80_s(fmus, vehicle):
    p = load_vehicle(vehicle)
    scale = 1.0 if vehicle == "cranger" else 10.0  # ROPOS's limits are larger
    segs = [(a, b, [v[0] * scale, v[1] * scale] + v[2:]) for a, b, v in SEGMENTS]
    signal = [[t] + v for a, b, v in segs for t in (a, b)]  # piecewise constant: steps at 20, 40, 60 s
    res = probe("fmi3_probe", "me_simulate", {"fmu": fmi3(fmus, vehicle), "signal": signal, "stop_time": 80.0,
                                              "rtol": 1e-10})
    col = {n: i for i, n in enumerate(res["names"])}
    rows = np.array(res["rows"])
    assert rows[-1, 0] == 80.0 and len(rows) > 1600
    # reference: scipy DOP853 of the matrix form (model.rhs), one solve per input segment
    state = np.array(PAPER_INITIAL_STATE, dtype=float)
    refs = []
    for a, b, v in segs:
        tau = (model.saturate(v[0], p.tau_u_max), 0.0, model.saturate(v[1], p.tau_r_max))
        sol = solve_ivp(model.rhs, (a, b), state, args=(p, tau, v[2:]), method="DOP853", rtol=1e-12, atol=1e-12,
                        dense_output=True)
        state = sol.y[:, -1]
        refs.append((a, b, sol.sol))
    x = rows[:, [col[n] for n in STATES]]
    ref = np.array([next(s for a, b, s in refs if a <= t <= b)(t) for t in rows[:, 0]])
    assert np.max(np.abs(x - ref)) <= 1e-6
    assert np.ptp(x[:, 0]) > 1.0  # it went somewhere
    # every recorded row: derivatives, applied forces, quasi-velocities and energies at that state and input
    for row in rows[::40]:
        s = row[[col[n] for n in STATES]]
        tu, tr = model.saturate(row[col["tau_u"]], p.tau_u_max), model.saturate(row[col["tau_r"]], p.tau_r_max)
        assert (row[col["tau_u_applied"]], row[col["tau_r_applied"]]) == (tu, tr)
        d = model.rhs(row[0], s, p, (tu, 0.0, tr), row[[col["f_u"], col["f_v"], col["f_r"]]])
        np.testing.assert_allclose(row[[col[n] for n in DERIVATIVE_NAMES]], d, rtol=1e-9, atol=1e-12)
        nu = s[3:]
        np.testing.assert_allclose(row[[col["zeta1"], col["zeta2"], col["zeta3"]]], model.quasi_velocities(p, nu),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(row[[col["K"], col["K1"], col["K2"], col["K3"]]], model.kinetic_energies(p, nu),
                                   rtol=1e-12, atol=1e-15)


# -- FMU state -------------------------------------------------------------------------------
def test_cs_state_get_set_serialize_and_reset(fmus):
    p = load_vehicle("cranger")
    res = probe("fmi3_probe", "cs_state", {"fmu": fmi3(fmus, "cranger"),
                                           "inputs": saturating_inputs(120, p.tau_u_max, p.tau_r_max), "split": 50})
    assert len(res["first"]) == 70
    assert res["first"] == res["second"] == res["third"]  # bit for bit
    assert res["after_reset"] == res["initial"]
    assert res["initial"][:6] == list(PAPER_INITIAL_STATE)
    # a corrupt serialized state: fmi3Discard on the next step, with the reason in the log
    assert res["corrupt_status"] == 2
    assert any("cannot deserialize an FMU state" in m for m in res["errors"])


def test_me_state_restores_states_time_and_derivatives(fmus):
    res = probe("fmi3_probe", "me_state", {"fmu": fmi3(fmus, "cranger")})
    assert res["moved"] == [0.0] * 6
    assert res["after"] == res["before"]
    assert res["before"][2] == 1.5
    p = load_vehicle("cranger")
    d = model.rhs(0.0, res["before"][0], p, (80.0, 0.0, 10.0))
    np.testing.assert_allclose(res["before"][1], d, rtol=1e-12, atol=1e-15)
    assert res["errors"] == []


# -- errors: latched, logged, never an exception ---------------------------------------------
def test_cs_bad_input_and_bad_parameter_discard_with_the_reason(fmus):
    nan = float("nan")
    res = probe("fmi3_probe", "cs_bad", {"fmu": fmi3(fmus, "cranger"), "params": {},
                                         "inputs": [[10.0, 1.0, 0, 0, 0], [nan, 0, 0, 0, 0], [0, 0, 0, 0, 0]]})
    assert res["statuses"] == [0, 2, 2]  # latched: the good input after the NaN is refused too
    assert res["errors"][0] == "CrangerPlantFmi3: input tau_u = nan is not finite"
    assert all(math.isfinite(v) for v in res["states"])
    res = probe("fmi3_probe", "cs_bad", {"fmu": fmi3(fmus, "cranger"), "params": {"m11": -1.0},
                                         "inputs": [[10.0, 1.0, 0, 0, 0]]})
    assert res["statuses"] == [2]
    assert "m11 = -1.0 must be > 0" in res["errors"][0]
    assert res["states"] == [0.7, 0.7, math.pi / 4, 0.0, 0.0, 0.0]


def test_me_bad_input_gives_nan_derivatives_terminate_and_the_reason(fmus):
    res = probe("fmi3_probe", "me_bad", {"fmu": fmi3(fmus, "cranger"), "params": {}, "inputs": {"tau_r": math.inf}})
    assert res["ders"] == [None] * 6 and res["terminate"] is True
    assert res["errors"] == ["CrangerPlantFmi3: input tau_r = inf is not finite"]
    res = probe("fmi3_probe", "me_bad", {"fmu": fmi3(fmus, "cranger"), "params": {"N_r": -2.0}, "inputs": {}})
    assert res["ders"] == [None] * 6 and res["terminate"] is True
    assert "N_r = -2.0 must be >= 0" in res["errors"][0]


def test_setting_an_output_is_refused_not_fatal(fmus):
    res = probe("fmi3_probe", "me_set_output", {"fmu": fmi3(fmus, "cranger")})
    assert res["status"] == 2
    assert res["errors"][0] == "CrangerPlantFmi3: fmi3SetFloat64: x cannot be set (not a Float64 input or parameter)"


# -- FMI 2.0 and 3.0 together -------------------------------------------------------------
def test_fmi2_and_fmi3_plants_load_run_and_free_together(fmus):
    three = [fmi3(fmus, "cranger"), fmi3(fmus, "cranger"), fmi3(fmus, "ropos_c1"), fmi3(fmus, "ropos_c1")]
    two = [str(fmus / "cranger.fmu"), str(fmus / "ropos_c1.fmu")]
    res = probe("fmi3_probe", "many_loads", {"fmi3": three, "fmi2": two, "rounds": 3})
    assert len(res["finals"]) == 3
    for f in res["finals"]:
        # the CS instances (even positions: cranger, ropos_c1) moved exactly as the FMI 2.0 plants did
        assert f["fmi3_cs"] == f["fmi2"]
        assert f["fmi2"][0] > 0.7
    assert res["finals"][0] == res["finals"][2]


# -- the build ---------------------------------------------------------------------------------
def test_build_is_idempotent_and_the_hash_follows_the_sources(tmp_path, monkeypatch):
    target = FMI3_TARGETS["fmi3/cranger_sym"]
    first = build_one_fmi3(target, tmp_path)
    assert first.built and first.path == tmp_path / "fmi3" / "cranger_sym.fmu"
    again = build_one_fmi3(target, tmp_path)
    assert not again.built
    assert build_one_fmi3(target, tmp_path, force=True).built
    with zipfile.ZipFile(first.path) as z:
        names = set(z.namelist())
        module = z.read("resources/slavemodule.txt").decode().strip()
    digest = source_hash(target)
    assert module == f"iqv_fmi3_cranger_sym_{digest}"
    assert f"resources/iqvlib_{digest}/plant_fmu/plant_slave_fmi3.py" in names
    assert "resources/pythonfmu/fmi2slave.py" in names and "resources/pythonfmu3/fmi3slave.py" in names
    assert "binaries/x86_64-linux/CrangerSymPlantFmi3.so" in names

    import shutil

    import orchestrator.build.fmi3 as b3

    shutil.copytree(b3.REPO_ROOT / "plant_fmu", tmp_path / "src" / "plant_fmu",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(b3.REPO_ROOT / "orchestrator", tmp_path / "src" / "orchestrator",
                    ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(b3, "REPO_ROOT", tmp_path / "src")
    assert source_hash(target) == digest
    f = tmp_path / "src" / "plant_fmu" / "model.py"
    f.write_text(f.read_text() + "\n# changed\n")
    assert source_hash(target) != digest


def test_iqv_build_lists_and_builds_the_fmi3_targets(tmp_path):
    res = run_cli("-m", "orchestrator.cli", "build", "--help")
    assert res.returncode == 0
    for v in vehicle_names():
        assert f"fmi3/{v}" in " ".join(res.stdout.split())
    res = run_cli("-m", "orchestrator.cli", "build", "fmi3/ropos_c2", "--dest", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "fmi3" / "ropos_c2.fmu").is_file()
    assert sorted(p.name for p in tmp_path.rglob("*.fmu")) == ["ropos_c2.fmu"]
