"""Interoperability: libcosim runs our loop, system-structure files round-trip, a foreign plant in our loop."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, assert_valid_with_units, probe, read_csv, run_cli

from orchestrator.model.mapping import number, parse_mapping

OURS = ["bsiqv", "gismc", "adsmc", "reference", "disturbance"]


@pytest.mark.parametrize("name", OURS)
def test_every_other_fmu_validates_with_units_descriptions_and_default_experiment(fmus, name):
    path = fmus / f"{name}.fmu"
    root = assert_valid_with_units(path)
    de = root.find("DefaultExperiment")
    assert (de.get("stepSize"), de.get("stopTime")) == ("0.05", "80.0")


def test_libcosim_runs_our_loop_from_the_osp_file_equal_to_our_jacobi_master(fmus, tmp_path):
    res = probe("interop_probe", "libcosim_vs_master", {"folder": str(tmp_path)})
    for col, diff in res["jacobi"].items():
        scale = max(1.0, res["scale"][col])
        assert diff <= 1e-9 * scale, (col, diff)
    # Gauss-Seidel applies the command one step earlier: stated tolerance 0.01 m, 0.05 rad
    assert res["gauss_seidel"]["plant.x"] < 0.01 and res["gauss_seidel"]["plant.y"] < 0.01
    assert res["gauss_seidel"]["plant.psi"] < 0.05
    assert res["gauss_seidel"]["plant.x"] > 1e-6          # and they do differ
    assert res["ssd_vs_osp"] == 0.0                       # libcosim reads both forms alike


def test_system_structure_round_trip_write_read_run_same_result(fmus, tmp_path):
    sysdir = tmp_path / "sys"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--write-system", str(sysdir), "--trajectory", "complex",
                  "--set", "controller.k=1.0")
    assert res.returncode == 0, res.stderr
    from orchestrator.systems.structure import read_system

    osp, ssd = read_system(sysdir / "OspSystemStructure.xml"), read_system(sysdir / "SystemStructure.ssd")
    assert osp.components == ssd.components and osp.parameters == ssd.parameters
    assert [str(c) for c in osp.connections] == [str(c) for c in ssd.connections]
    assert osp.h == ssd.h == 0.05 and ssd.t_final == 120.0
    assert ssd.parameters["controller"]["k"] == 1.0 and ssd.parameters["reference"]["trajectory"] == 1.0
    direct = tmp_path / "direct"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--trajectory", "complex", "--set", "controller.k=1.0",
                  "--t-final", "30", "--out", str(direct), "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    for form in ("OspSystemStructure.xml", "SystemStructure.ssd"):
        out = tmp_path / form
        res = run_cli("-m", "orchestrator.cli", "cosim", "--system", str(sysdir / form), "--t-final", "30",
                      "--out", str(out), "--no-plots", "-q")
        assert res.returncode == 0, res.stderr
        a, b = read_csv(direct / "timeseries.csv"), read_csv(out / "timeseries.csv")
        for col in ("plant.x", "plant.y", "plant.psi", "controller.tau_u", "controller.S2"):
            np.testing.assert_array_equal(a[col], b[col])
        assert json.loads((out / "metrics.json").read_text())["RMS_e"] == \
            json.loads((direct / "metrics.json").read_text())["RMS_e"]


def test_a_native_osp_style_plant_driven_by_our_controller_through_a_mapping_file(fmus, tmp_path):
    from interop.native_vessel.build import build_native_fmu

    native = build_native_fmu("cranger", tmp_path / "native")
    mapping = REPO / "interop" / "native_vessel" / "mapping.txt"
    outs = {}
    for label, plant in (("native", ["--plant", str(native), "--map", str(mapping)]), ("ours", [])):
        out = tmp_path / f"run_{label}"
        res = run_cli("-m", "orchestrator.cli", "cosim", *plant, "--out", str(out), "--no-plots", "-q")
        assert res.returncode == 0, res.stderr
        outs[label] = read_csv(out / "timeseries.csv")
    a, b = outs["native"], outs["ours"]
    assert "plant.position[3]" in a and "plant.psi" in a          # their column and ours, both recorded
    np.testing.assert_allclose(a["plant.psi"], np.radians(a["plant.position[3]"]), rtol=1e-15)
    # two independent implementations of the same RK4 model in one closed loop: stated 1e-9
    for col in ("plant.x", "plant.y", "plant.psi", "plant.u", "controller.tau_u", "controller.tau_r"):
        assert np.abs(a[col] - b[col]).max() < 1e-9 * max(1.0, np.abs(b[col]).max()), col


def test_mapping_lines_and_their_errors():
    m = parse_mapping("plant.psi = position[3] pi/180\nplant.x = pos[2] -1 0.5  # comment\n")
    assert m == {"plant": {"psi": ("position[3]", np.pi / 180, 0.0), "x": ("pos[2]", -1.0, 0.5)}}
    assert number("-3*pi/4") == -0.75 * np.pi
    from orchestrator.errors import ScenarioError

    with pytest.raises(ScenarioError, match="line 2: cannot read"):
        parse_mapping("plant.x = a\nplant y = b\n", "m.txt")
    with pytest.raises(ScenarioError, match="mapped twice"):
        parse_mapping("plant.x = a\nplant.x = b\n")
    with pytest.raises(ScenarioError, match="cannot read"):
        parse_mapping("plant.x = a __import__('os')\n")


def _doctored(src: Path, dst: Path, edit) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            result = edit(item.filename, data)
            if result is not None:
                zout.writestr(item.filename, result)
    return dst


@pytest.mark.parametrize("kind, words", [
    ("fmi1", "FMI 1.0 FMU; only FMI 2.0 and 3.0 FMUs are supported"),
    ("me", "binaries/linux64/CrangerPlant.so does not export fmi2"),  # says ME, but the binary is CS only
    ("nolinux", "no linux64 binary binaries/linux64/CrangerPlant.so (platforms in the FMU: win64)"),
])
def test_unusable_third_party_fmus_fail_with_one_line_that_says_which(fmus, tmp_path, kind, words):
    def edit(name, data):
        if name == "modelDescription.xml":
            text = data.decode()
            if kind == "fmi1":
                text = text.replace('fmiVersion="2.0"', 'fmiVersion="1.0"')
            if kind == "me":
                text = re.sub(r"<CoSimulation ", "<ModelExchange ", text)
            return text.encode()
        if kind == "nolinux" and name.startswith("binaries/linux64/"):
            return None
        return data
    bad = _doctored(fmus / "cranger.fmu", tmp_path / f"{kind}.fmu", edit)
    res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", str(bad), "--out", str(tmp_path / "r"))
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1, res.stderr
    assert words in lines[0], lines[0]


def test_aliases_on_the_command_line_carry_a_unit_conversion(fmus, tmp_path):
    # an identity alias on our own plant leaves the wiring as it was; an alias to a missing name is refused
    out = tmp_path / "alias"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--alias", "plant.x = x 1 0", "--t-final", "2", "--out", str(out),
                  "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert "plant.x -> controller.x" in man["connections"]
    res = run_cli("-m", "orchestrator.cli", "cosim", "--alias", "plant.psi = nope", "--out", str(tmp_path / "b"))
    assert res.returncode == 1 and "mapping plant.psi = nope: cranger.fmu has no variable 'nope'" in res.stderr
