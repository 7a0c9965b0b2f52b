"""The native twins (fmus/native/*.fmu, orchestrator/build/native_twins.py) against their PythonFMU FMUs.

What is held here (the translator alone: tests/building/test_translate.py):

* the twin has the PythonFMU FMU's model description (variables, value references, causality, variability,
  units, start values, default experiment, log categories, identity) and no Python in its binary;
* per step on random inputs, bit for bit, through FMPy: every law with its options, both sources; the same
  statuses, error messages and log categories for bad parameters and inputs and for a plant that diverges
  (``iqvDiverged``, the category the host classifies a divergence by);
* the plant from the same route is bit for bit the hand-written C plant (plant_fmu/native/plant.c, CS);
* paper cases through our master, all FMUs native (chosen by orchestrator.cosim.native.native_scenario): every
  recorded column bit for bit the all-PythonFMU run (a subset here, one per law; all 18:
  ``benchmarks/bench_native_laws.py --cases all``);
* FMU state get/set/serialize; a law defined in a test gets its twin with no code of its own; iqv-build without a
  C compiler builds the rest and says so in one line.

The FMUs with PythonFMU inside run in fresh interpreters (tests/probes/native_*_probe.py).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from helpers import REPO, probe

LAWS = ("bsiqv", "gismc", "adsmc")
VEHICLES = ("cranger", "ropos_c1", "ropos_c2")
TWINS = (*LAWS, "reference", "disturbance", *VEHICLES, "cranger_sym")
#: uniform ranges of the random inputs (wider than the paper's, still where the laws are defined)
CONTROLLER_INPUTS = {"x": (-5, 5), "y": (-5, 5), "psi": (-4, 4), "u": (-1, 1), "v": (-0.5, 0.5), "r": (-0.5, 0.5),
                     "x_d": (-5, 5), "y_d": (-5, 5), "xd_dot": (-0.5, 0.5), "yd_dot": (-0.5, 0.5),
                     "xd_ddot": (-0.05, 0.05), "yd_ddot": (-0.05, 0.05)}
PLANT_INPUTS = {"tau_u": (-150, 150), "tau_r": (-40, 40), "f_u": (-20, 20), "f_v": (-10, 10), "f_r": (-10, 10)}
#: per law: option variants, and settings both twins must refuse (the same status and message)
VARIANTS = {"bsiqv": [{}, {"anti_windup": 1}, {"delta_sign": -1}, {"zeta_dot_method": 1}, {"lambda2_literal": 1},
                      {"W": 3.0}, {"s23": -1}],
            "gismc": [{}, {"switching": 1}, {"anti_windup": 0}, {"m22": 1e9}],
            "adsmc": [{}, {"guidance": 0}, {"accel_filter_ms": 0}, {"accel_filter_ms": 20}, {"switching": 1},
                      {"anti_windup": 0}]}
REFUSED = {"bsiqv": [{"delta": 0.0}, {"k": -2.5e-7}, {"W": math.nan}, {"delta_sign": 0}, {"m33": -5.0},
                     {"mu1": math.inf}, {"x": math.nan}],
           "gismc": [{"kx": -1.0}, {"switching": 3}, {"X_uu": -1.0}],
           "adsmc": [{"accel_filter_ms": 1001}, {"c1": 0.0}, {"tau_r_max": 0.0}]}
#: one paper case per law, the three vehicles and both paths among them (all 18: the benchmark)
PAPER_SUBSET = [["cranger", "bsiqv", "complex"], ["ropos_c1", "gismc", "linear"], ["ropos_c2", "adsmc", "complex"]]


@pytest.fixture(scope="module")
def native(fmus):
    """The native twins iqv-build made beside the PythonFMU FMUs (fmus/native/, same file names)."""
    return fmus / "native"


def _description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("name", TWINS)
def test_the_twin_has_the_pythonfmu_model_description_and_no_python_inside(fmus, native, name):
    py, nat = _description(fmus / f"{name}.fmu"), _description(native / f"{name}.fmu")

    def variables(root):
        return [(sv.attrib, [(c.tag, c.attrib) for c in sv]) for sv in root.iter("ScalarVariable")]

    assert variables(py) == variables(nat)
    for path in ("UnitDefinitions", "DefaultExperiment", "ModelStructure", "LogCategories"):
        assert ET.tostring(py.find(path)) == ET.tostring(nat.find(path)), path
    ident = [t for t in nat.iterfind("VendorAnnotations/Tool") if t.get("name") == "iqv-cosim"][0].find("Identity")
    assert ident.attrib == py.find("VendorAnnotations/Tool/Identity").attrib       # kind, name, build, version
    assert nat.get("modelName") == py.get("modelName") and nat.get("guid") != py.get("guid")
    cs = nat.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false" and cs.get("modelIdentifier") == py.find("CoSimulation").get(
        "modelIdentifier")
    with zipfile.ZipFile(native / f"{name}.fmu") as z:
        libs = [n for n in z.namelist() if n.startswith("binaries/")]
        assert libs == [f"binaries/linux64/{cs.get('modelIdentifier')}.so"]
        assert not [n for n in z.namelist() if n.startswith("resources/")]
        lib = Path(os.environ.get("TMPDIR", "/tmp")) / f"iqv_twin_{os.getpid()}_{name}.so"
        lib.write_bytes(z.read(libs[0]))
    try:
        needed = re.findall(r"NEEDED.*\[(.*)\]", subprocess.run(["readelf", "-d", str(lib)], capture_output=True,
                                                                text=True).stdout)
        undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True).stdout
    finally:
        lib.unlink()
    assert needed and all(n.startswith(("libm.so", "libc.so")) for n in needed), needed
    assert "Py" not in undefined


def test_the_law_twins_step_bit_for_bit_and_refuse_alike(fmus, native):
    """250 steps of random measurements and references per option variant of every law: every variable of the
    native twin equals the PythonFMU FMU's after every step, to the bit; settings the PythonFMU FMU refuses,
    the twin refuses with the same status, the same messages and the same log categories."""
    requests = []
    for name in LAWS:
        pair = {"python": str(fmus / f"{name}.fmu"), "native": str(native / f"{name}.fmu"), "h": 0.05, "seed": 11,
                "scale": CONTROLLER_INPUTS}
        requests += [{**pair, "steps": 250, "settings": VARIANTS[name]},
                     {**pair, "steps": 3, "settings": REFUSED[name]}]
    results = probe("native_twin_probe", *requests, timeout=900)
    for k, name in enumerate(LAWS):
        for run in results[2 * k]["runs"]:
            assert run["status"] == {"py": "ok", "c": "ok"} and run["rows"] == 251, (name, run["status"])
            differing = {n: d for n, d in run["diff"].items() if d["differ"] or d["signbits"]}
            assert not differing, (name, run["settings"], differing)
            assert run["finite"]
        for run in results[2 * k + 1]["runs"]:
            assert run["status"]["py"] == run["status"]["c"] != "ok", (name, run)
            assert run["messages"]["py"] == run["messages"]["native"] and run["messages"]["py"], run["messages"]
            assert run["categories"]["py"] == run["categories"]["native"], run["categories"]


def test_the_source_and_plant_twins_step_and_fail_alike(fmus, native):
    """The sources over 2400 steps (their options, and values they refuse); the plant on random forces, and
    driven until it diverges: the same numbers, statuses, messages, and the divergence under the same FMI log
    category (plant_fmu.DIVERGED_LOG_CATEGORY), by which a host tells a divergence from another error."""
    from plant_fmu import DIVERGED_LOG_CATEGORY

    cases = {"reference": [{}, {"trajectory": 1}, {"trajectory": 1, "t_start": 3.3, "x_off": -1.5, "y_off": 0.25},
                           {"trajectory": 5}, {"x_off": math.inf}],
             "disturbance": [{}, {"scale": 0.7}, {"enabled": 0}, {"scale": 1e300}, {"enabled": 2}, {"scale": math.nan}]}
    requests = [{"python": str(fmus / f"{n}.fmu"), "native": str(native / f"{n}.fmu"), "steps": 2400, "h": 0.05,
                 "seed": 11, "settings": s, "scale": {}} for n, s in cases.items()]
    plant = {"python": str(fmus / "ropos_c2.fmu"), "native": str(native / "ropos_c2.fmu"), "h": 0.05, "seed": 5}
    requests.append({**plant, "steps": 300, "settings": [{}, {"n_substeps": 3}, {"s23": -1}], "scale": PLANT_INPUTS})
    requests.append({**plant, "steps": 50, "settings": [{"tau_u_max": 1e308}, {"m11": -1.0}],
                     "scale": {"tau_u": (1e307, 1e308)}})
    results = probe("native_twin_probe", *requests, timeout=900)
    for res in results[:3]:
        for run in res["runs"]:
            assert run["status"]["py"] == run["status"]["c"], run["status"]
            assert not any(d["differ"] or d["signbits"] for d in run["diff"].values()), run["settings"]
            assert run["messages"]["py"] == run["messages"]["native"], run["messages"]
    assert all(run["status"]["c"] == "ok" for run in results[2]["runs"])
    diverged, refused = results[3]["runs"]
    for run in (diverged, refused):
        assert run["status"]["py"] == run["status"]["c"] != "ok"
        assert run["messages"]["py"] == run["messages"]["native"] and run["categories"]["py"] == run["categories"][
            "native"], run
    assert "plant blew up" in diverged["messages"]["native"][0]
    assert diverged["categories"]["native"] == [DIVERGED_LOG_CATEGORY]
    assert set(refused["categories"]["native"]) == {"logStatusError"}


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_the_translated_plant_is_the_hand_written_c_plant_bit_for_bit(fmus, native, vehicle):
    """The plant from the same route (its slave's Python; M^-1 by the adjugate, as plant.c computes it):
    3000 random steps of the CS interface give exactly what plant_fmu/native/plant.c gives."""
    from orchestrator.fmu import Fmu

    outs = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
            "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3"]
    rng = np.random.default_rng(2)
    inputs = rng.uniform([lo for lo, _ in PLANT_INPUTS.values()], [hi for _, hi in PLANT_INPUTS.values()],
                         (3000, len(PLANT_INPUTS)))
    rows = []
    with Fmu(fmus / f"{vehicle}_me.fmu") as hand, Fmu(native / f"{vehicle}.fmu") as gen:
        for f in (hand, gen):
            f.instantiate(0.0)
            f.initialise({"n_substeps": 7})
            put, buf = f.real_setter(list(PLANT_INPUTS))
            get = f.real_getter(outs)
            out = []
            for k, u in enumerate(inputs):
                buf[:] = list(u)
                put()
                f.do_step(k * 0.05, 0.05)
                out.append(list(get()))
            rows.append(np.array(out))
    assert np.array_equal(rows[0], rows[1]) and np.isfinite(rows[1]).all()


def test_paper_cases_all_native_are_bit_for_bit_the_pythonfmu_runs():
    """Paper cases through our master, every FMU native (native_scenario, as iqv-cosim --native): every recorded
    column of the all-PythonFMU run, every bit (the same operations, no FMA, the same libm, one M^-1)."""
    runs = probe("native_loop_probe", {"cases": PAPER_SUBSET, "plant": "native"}, timeout=900)["runs"]
    assert [r["case"] for r in runs] == PAPER_SUBSET
    for r in runs:
        assert r["bit_identical"], (r["case"], r["max_abs"], r["differing_columns"][:5])
        assert r["rows"] == {"linear": 1601, "complex": 2401}[r["case"][2]]


def test_the_twin_keeps_and_restores_its_fmu_state(native):
    """fmi2GetFMUstate / SetFMUstate and the serialized form: a run resumed from a saved state repeats itself."""
    from orchestrator.fmu import Fmu

    with Fmu(native / "adsmc.fmu") as f:
        f.instantiate(0.0)
        f.initialise({})
        names = list(CONTROLLER_INPUTS)
        put, buf = f.real_setter(names)
        get = f.real_getter(["tau_u", "tau_r", "S1", "w1_hat"])
        rng = np.random.default_rng(4)
        inputs = rng.uniform(-0.5, 0.5, (60, len(names)))

        def steps(k0):
            out = []
            for k, u in enumerate(inputs[k0:k0 + 20]):
                buf[:] = list(u)
                put()
                f.do_step((k0 + k) * 0.05, 0.05)
                out.append(list(get()))
            return out

        steps(0)
        slave = f.slave
        state = slave.getFMUstate()
        blob = slave.serializeFMUstate(state)
        first = steps(20)
        slave.setFMUstate(state)
        again = steps(20)
        slave.setFMUstate(slave.deSerializeFMUstate(blob))
        third = steps(20)
        assert first == again == third and first != steps(40)


def _fourth_law():
    """LAW_SOURCE and PRESETS of tests/laws/test_fourth_law.py (another folder: loaded by path)."""
    folder = REPO / "tests" / "laws"
    spec = importlib.util.spec_from_file_location("fourth_law", folder / "test_fourth_law.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(folder))   # it imports its neighbour test_law_contract
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(folder))
    return module.LAW_SOURCE, module.PRESETS


def test_a_law_defined_in_a_test_gets_its_native_build_with_no_code_of_its_own(tmp_path):
    """tests/laws/test_fourth_law.py's law (no kernel: it overrides step, with min/max and its gains by name),
    written into a copy of the packages with its gains: ``iqv-build native/constant_thrust`` builds its PythonFMU
    FMU and its twin, and the two step alike, bit for bit, and refuse alike."""
    law_source, presets = _fourth_law()
    root = tmp_path / "repo"
    root.mkdir()
    for pkg in ("plant_fmu", "controller_fmu", "orchestrator"):
        shutil.copytree(REPO / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(REPO / "pyproject.toml", root / "pyproject.toml")
    (root / "controller_fmu" / "constant_thrust.py").write_text(law_source)
    gains = root / "controller_fmu" / "data" / "gains.json"
    data = json.loads(gains.read_text())
    data["laws"]["constant_thrust"] = presets
    gains.write_text(json.dumps(data, indent=1))
    env = dict(os.environ, PYTHONPATH=str(root), IQV_FMU_DIR=str(root / "fmus"))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build", "native/constant_thrust"],
                         capture_output=True, text=True, env=env, cwd=root, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    built = [ln.split(": ")[0] for ln in res.stdout.splitlines() if ": built in " in ln]
    assert built == [str(root / "fmus" / "constant_thrust.fmu"), str(root / "fmus" / "native" / "constant_thrust.fmu")]
    req = {"python": str(root / "fmus" / "constant_thrust.fmu"),
           "native": str(root / "fmus" / "native" / "constant_thrust.fmu"), "steps": 400, "h": 0.05, "seed": 3,
           "settings": [{}, {"T": 500.0}, {"T": -1e9}, {"tau_u_max": -1.0}], "scale": CONTROLLER_INPUTS}
    res = subprocess.run([sys.executable, str(REPO / "tests" / "probes" / "native_twin_probe.py")],
                         input=json.dumps(req), capture_output=True, text=True, env=env, cwd=root, timeout=600)
    runs = json.loads(res.stdout.split("@@RESULT@@")[1])["runs"]
    for run in runs[:3]:
        assert run["status"] == {"py": "ok", "c": "ok"}
        assert not any(d["differ"] for d in run["diff"].values()), run["settings"]
    assert runs[0]["diff"]["tau_u"]["abs"] == 0.0 and runs[3]["status"]["c"] == runs[3]["status"]["py"] != "ok"
    assert runs[3]["messages"]["py"] == runs[3]["messages"]["native"]


def test_without_a_c_compiler_iqv_build_builds_the_pythonfmu_fmus_and_says_so_in_one_line(fmus, tmp_path):
    """The default build (every target) on a machine with no C compiler: the PythonFMU and FMI 3.0 FMUs are
    built (without their loader shim, which needs the compiler), the native ones left out, and one line says why
    (both); exit status 0.  A native
    target named explicitly is an error of one line (tests/plant/test_native_plant.py)."""
    dest = tmp_path / "fmus"
    shutil.copytree(fmus, dest, ignore=shutil.ignore_patterns("native", "*_me.fmu", ".iqv-build-stamps.json"))
    env = dict(os.environ, PYTHONPATH=str(REPO), PATH="/nonexistent", CC="")
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build", "--dest", str(dest)], capture_output=True,
                         text=True, env=env, cwd=REPO, timeout=300)
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("iqv-build: no C compiler found") and "PythonFMU FMUs only" in \
        lines[0], res.stderr
    # without a compiler the PythonFMU FMUs lose their loader shim, so they are rebuilt (the shim is in their hash)
    assert "cranger.fmu: built" in res.stdout and "fmi3/cranger.fmu: built" in res.stdout, res.stdout
    assert "loader shim" in lines[0]
    assert "_me.fmu" not in res.stdout and "native/" not in res.stdout and not (dest / "native").exists()
