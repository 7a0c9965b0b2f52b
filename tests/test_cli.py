"""``iqv-cosim`` as a user runs it, in a subprocess: outputs, bad input, partial results."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import run_cli


def cli(*args, cwd=None):
    return run_cli("-m", "orchestrator.cli", *args, cwd=cwd)


def one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("iqv-cosim: error: ")
    assert "Traceback" not in res.stderr
    return lines[0]


def test_default_run_writes_series_metrics_manifest_and_figures(fmus, tmp_path):
    out = tmp_path / "run"
    res = cli("--out", str(out), "--t-final", "20")
    assert res.returncode == 0, res.stderr
    assert "MIAC_tau_u" in res.stdout and "paper" in res.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    manifest = json.loads((out / "manifest.json").read_text())
    assert metrics["complete"] is True and metrics["t_end"] == 20.0
    assert manifest["settings"]["h"] == 0.05 and manifest["settings"]["ordering"] == "gauss-seidel"
    assert manifest["derived"]["gain_preset"] == "bsiqv / cranger / linear"
    assert manifest["fmus"]["plant"]["version"].startswith("0.1.0+")
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "time" and "plant.x" in header and "controller.tau_u" in header
    assert body.shape[0] == 401 and body[-1, 0] == pytest.approx(20.0)
    # the metrics file is computed from exactly this series (recomputed here independently)
    col = {h: body[:, i] for i, h in enumerate(header)}
    t = col["time"]
    mia_ye = np.trapezoid(np.abs(-np.sin(col["plant.psi"]) * (col["plant.x"] - col["reference.x_d"])
                                 + np.cos(col["plant.psi"]) * (col["plant.y"] - col["reference.y_d"])), t) / 20.0
    assert metrics["MIA_ye"] == pytest.approx(mia_ye, rel=1e-12)
    for panel in "abcdef":
        assert list(out.glob(f"fig_{panel}_*.png")), panel
    assert not (out / "INCOMPLETE").exists()


def test_an_existing_output_folder_is_not_overwritten(fmus, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    line = one_error_line(cli("--out", str(out), "--t-final", "1"))
    assert "exists and is not empty" in line
    assert (out / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize("args, words", [
    (["--plant", "no_such_plant.fmu"], "no_such_plant.fmu: no such FMU file"),
    (["--plant", "bsiqv.fmu"], "not a plant FMU"),
    (["--controller", "cranger.fmu"], "not a controller FMU"),
    (["--set", "controller.kk=1"], "component 'controller' has no variable 'kk'"),
    (["--set", "foo=1"], "no component has a parameter or input named 'foo'"),
    (["--set", "m11"], "expected name=value"),
    (["--set", "plant.x=3"], "plant.x is an output"),
    (["--disturbance", "cranger.fmu"], "matches outputs of several components"),
    (["--step", "0"], "step size h = 0.0 must be a positive number"),
    (["--set", "plant.m33=1"], "M is not positive definite"),
    (["--x0", "1,2,3"], "expected six"),
])
def test_bad_input_exits_non_zero_with_one_clear_line(fmus, tmp_path, args, words):
    line = one_error_line(cli("--out", str(tmp_path / "r"), "--t-final", "1", *args))
    assert words in line, line


def test_not_an_fmu_and_fmi1(tmp_path, fmus):
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    assert "not an FMU (not a zip archive)" in one_error_line(cli("--plant", str(junk), "--out", str(tmp_path / "r")))


def test_a_run_that_blows_up_keeps_its_rows_and_is_marked_incomplete(fmus, tmp_path):
    out = tmp_path / "run"
    # a disturbance of ~6e5 N with one RK4 substep drives the plant past RK4's stability limit
    res = cli("--out", str(out), "--t-final", "10", "--set", "disturbance.scale=40000",
              "--set", "plant.n_substeps=1")
    line = one_error_line(res)
    assert "plant (cranger.fmu): fmi2DoStep at t = " in line and "blew up" in line
    assert "marked INCOMPLETE" in line
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and "blew up" in metrics["error"]
    assert (out / "INCOMPLETE").read_text().startswith("run stopped at t = ")
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert 2 <= len(rows) - 1 < 201           # some rows, not the full 10 s
    assert all(np.isfinite(np.array(rows[1:], dtype=float)).ravel())
    assert float(rows[-1][0]) == pytest.approx(metrics["t_end"]) and metrics["t_end"] > 0


def test_help_names_every_option_a_user_needs():
    res = cli("--help")
    assert res.returncode == 0
    for opt in ("--plant", "--controller", "--trajectory", "--t-final", "--step", "--x0", "--no-disturbance",
                "--model-error", "--ordering", "--set", "--scenario", "--out"):
        assert opt in res.stdout, opt


def test_scenario_file_and_command_line_override(fmus, tmp_path):
    sc = tmp_path / "s.json"
    sc.write_text(json.dumps({"trajectory": "complex", "t_final": 2.0, "sets": ["controller.k=1.5"]}))
    out = tmp_path / "run"
    res = cli("--scenario", str(sc), "--t-final", "1", "--out", str(out), "--no-plots")
    assert res.returncode == 0, res.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["scenario"]["trajectory"] == "complex" and man["settings"]["t_final"] == 1.0
    assert man["settings"]["parameters"]["controller"]["k"] == 1.5
    assert man["settings"]["parameters"]["reference"]["trajectory"] == 1.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"trajectry": "linear"}))
    assert "unknown key(s) trajectry" in one_error_line(cli("--scenario", str(bad), "--out", str(tmp_path / "x")))


@pytest.mark.parametrize("args, words", [
    (["--t-final", "inf"], "t_final must be a finite number, not inf"),
    (["--t-final", "1e9", "--step", "1e-6"], "GiB this master keeps in memory"),
    (["--set", "plant.n_substeps=4294967301"], "n_substeps is a 32-bit Integer"),
    (["--set", "reference.trajectory=1"], "set the path with --trajectory"),
])
def test_more_bad_input_one_line_each(fmus, tmp_path, args, words):
    assert words in one_error_line(cli("--out", str(tmp_path / "r"), *args))
    assert not (tmp_path / "r").exists()          # a run that never started leaves no folder


def test_out_is_a_file_and_bad_scenario_types(tmp_path, fmus):
    f = tmp_path / "afile"
    f.write_text("x")
    assert "is a file" in one_error_line(cli("--out", str(f)))
    sc = tmp_path / "s.json"
    for content, words in (('{"h": "abc"}', "h must be a finite number"), ("[1, 2]", "expected a JSON object"),
                           ('{"x0": 5}', "x0 must be six finite numbers"), ('{"sets": "k=1"}', "list of strings")):
        sc.write_text(content)
        assert words in one_error_line(cli("--scenario", str(sc), "--out", str(tmp_path / "o")))


def test_plant_overrides_reach_the_controllers_nominal_model(fmus, tmp_path):
    out = tmp_path / "r"
    res = cli("--set", "plant.tau_u_max=60", "--set", "plant.m13=0", "--t-final", "1", "--out", str(out),
              "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    params = json.loads((out / "manifest.json").read_text())["settings"]["parameters"]
    assert params["controller"]["tau_u_max"] == params["plant"]["tau_u_max"] == 60.0
    assert params["controller"]["m13"] == 0.0
    assert json.loads((out / "manifest.json").read_text())["derived"]["gain_preset"] == "bsiqv / cranger / linear"
