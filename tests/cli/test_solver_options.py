"""iqv-cosim with a Model Exchange plant: --solver/--rtol/--substeps reach the integrator and the manifest."""

from __future__ import annotations

import json

import numpy as np
from helpers import run_cli


def _run(tmp_path, name, *args):
    out = tmp_path / name
    res = run_cli("-m", "orchestrator.cli", "cosim", "--t-final", "20", "--out", str(out), "--no-plots", "-q", *args)
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    return data, json.loads((out / "manifest.json").read_text())


def test_the_native_plant_as_model_exchange_under_rk4_equals_the_cs_plant(fmus, tmp_path):
    cs, _ = _run(tmp_path, "cs", "--plant", "cranger.fmu")
    me, manifest = _run(tmp_path, "me", "--plant", "cranger_me.fmu", "--solver", "rk4")
    plant = manifest["fmus"]["plant"]
    assert plant["interface"] == "ModelExchange"
    assert plant["integration"] == {"interface": "ModelExchange", "solver": "rk4", "substeps": 10}
    for col in ("plantx", "planty", "plantpsi", "plantu", "plantv", "plantr", "controllertau_u"):
        assert np.max(np.abs(me[col] - cs[col])) < 1e-10, col       # our RK4, 10 substeps = the CS plant's
    _, manifest = _run(tmp_path, "cv", "--plant", "cranger_me.fmu", "--solver", "cvode", "--rtol", "1e-9")
    assert manifest["fmus"]["plant"]["integration"]["rtol"] == 1e-9
    _, manifest = _run(tmp_path, "both", "--plant", "cranger_me.fmu")   # both interfaces, no solver: CS
    assert manifest["fmus"]["plant"]["interface"] == "CoSimulation" and manifest["fmus"]["plant"]["integration"] is None


def test_solver_options_that_do_not_fit_are_one_line(fmus, tmp_path):
    for args, words in ((["--solver", "rk4", "--rtol", "1e-6"], "rtol applies to the cvode solver only"),
                        (["--substeps", "5"], "substeps applies to the rk4 and euler solvers only"),
                        (["--max-members", "5"], "members"),
                        (["--max-extracted-mb", "-1"], "--max-extracted-mb must be a positive number")):
        res = run_cli("-m", "orchestrator.cli", "cosim", "--out", str(tmp_path / "x"), "--no-plots", *args)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 1 and len(lines) == 1 and words in lines[0], (args, res.stderr)
        assert not (tmp_path / "x").exists()


def test_the_scenario_packed_as_an_ssp_archive_runs_as_written(fmus, tmp_path):
    res = run_cli("-m", "orchestrator.cli", "cosim", "--write-system", str(tmp_path / "loop.ssp"), "--t-final", "20",
                  "--set", "controller.k=1.0")
    assert res.returncode == 0, res.stderr
    direct, _ = _run(tmp_path, "direct", "--set", "controller.k=1.0")
    packed, manifest = _run(tmp_path, "packed", "--system", str(tmp_path / "loop.ssp"))
    assert manifest["derived"]["system_file"].endswith("SystemStructure.ssd")
    for col in ("plantx", "planty", "plantpsi"):            # the archive carries the FMUs and every value
        assert np.max(np.abs(packed[col] - direct[col])) < 1e-12, col


def test_the_native_plant_under_cvode_at_rtol_1e_10_stays_within_1e_6_m_of_the_cs_plant(fmus, tmp_path):
    # the paper's case, 80 s: the closed loop with our CVode integrating the ME plant against the loop with
    # the co-simulation plant (measured: 2.5e-7 m)
    out = {}
    for name, args in (("cs", ["--plant", "cranger.fmu"]),
                       ("me", ["--plant", "cranger_me.fmu", "--solver", "cvode", "--rtol", "1e-10"])):
        path = tmp_path / name
        res = run_cli("-m", "orchestrator.cli", "cosim", "--out", str(path), "--no-plots", "-q", *args)
        assert res.returncode == 0, res.stderr
        out[name] = np.genfromtxt(path / "timeseries.csv", delimiter=",", names=True)
    dev = max(float(np.max(np.abs(out["me"][c] - out["cs"][c]))) for c in ("plantx", "planty"))
    assert 0 < dev < 1e-6, dev
