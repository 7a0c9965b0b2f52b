"""``iqv-cosim`` as a user runs it, in a subprocess: outputs, bad input, partial results."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import run_cli


def cli(*args, cwd=None):
    return run_cli("-m", "orchestrator.cli", "cosim", *args, cwd=cwd)


def one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("iqv-cosim: error: ")
    assert "Traceback" not in res.stderr
    return lines[0]


def test_default_run_writes_series_metrics_manifest_and_figures(fmus, tmp_path):
    out = tmp_path / "run"
    res = cli("--out", str(out), "--t-final", "20", "--panels")
    assert res.returncode == 0, res.stderr
    assert "MIAC tau_u" in res.stdout
    assert "no paper column: t_final 20 s (paper: 80 s)" in res.stdout   # a 20 s mean is not Table 2's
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
    assert (out / "fig_heading.png").is_file() and (out / "overview.png").is_file()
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
    (["--step", "0"], "h must be > 0, not 0.0"),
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


# -- finding one's way ------------------------------------------------------------------------------------

def _table(text: str, section: str, columns: int = 5) -> dict[str, list[str]]:
    """name -> [name, type, unit, start, ...rest] of one section of --list-params (split on blanks)."""
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(section))
    rows = {}
    for ln in lines[i + 2:]:
        if not ln.startswith("  "):
            break
        cells = ln.split(None, columns - 1)
        rows[cells[0]] = cells
    return rows


@pytest.mark.parametrize("name", ["cranger", "bsiqv", "gismc", "reference", "disturbance"])
def test_list_params_matches_the_model_description(fmus, name):
    from fmpy import read_model_description

    res = cli("--list-params", f"{name}.fmu")
    assert res.returncode == 0, res.stderr
    md = read_model_description(str(fmus / f"{name}.fmu"))
    params = _table(res.stdout, "parameters")
    expected = [v for v in md.modelVariables if v.causality == "parameter"]
    assert list(params) == [v.name for v in expected]
    for v in expected:
        _, typ, unit, start, description = params[v.name]
        assert typ == v.type and unit == (v.unit or "-") and description == v.description
        assert float(start) == float(v.start)
    for causality, section in (("input", "inputs"), ("output", "outputs")):
        names = [v.name for v in md.modelVariables if v.causality == causality]
        assert list(_table(res.stdout, section) if names else {}) == names


def test_list_params_of_a_role_shows_what_the_run_sets(fmus):
    from controller_fmu.laws import gain_preset
    from plant_fmu.vehicles import load_vehicle

    res = cli("--list-params", "controller", "--plant", "ropos_c1", "--trajectory", "complex", "--set",
              "controller.k=0.7", "--model-error", "0.1")
    assert res.returncode == 0, res.stderr
    rows = _table(res.stdout, "parameters", columns=6)          # name, type, unit, start, this run, ...
    gains = gain_preset("bsiqv", "ropos_c1", "complex")
    assert float(rows["g2"][4]) == pytest.approx(gains["g2"], rel=1e-5)
    assert float(rows["k"][4]) == 0.7 and float(rows["k"][3]) != 0.7
    assert float(rows["m11"][4]) == pytest.approx(1.1 * load_vehicle("ropos_c1").m11, rel=1e-5)


def test_version_help_and_explain():
    from orchestrator import __version__
    from orchestrator.results.summary import GLOSSARY
    from plant_fmu.vehicles import vehicle_names

    assert cli("--version").stdout.strip() == f"iqv-cosim {__version__}"
    res = cli("--help")
    text = " ".join(res.stdout.split())
    for v in vehicle_names():
        assert v in text
    for word in ("MIAC", "MIA", "x_e, y_e", "settling", "K, K1..K3", "Delta zeta", "chattering", "--list-params",
                 "--explain", "--format", "--panels", "--animate"):
        assert word in res.stdout, word
    assert cli("--explain").stdout == GLOSSARY


@pytest.mark.parametrize("args, words", [
    (["--plant", "crnger"], "crnger: no such FMU file (looked in . and"),
    (["--plant", "crnger"], "; did you mean cranger.fmu"),
    (["--set", "plnat.m11=300"], "; did you mean plant.m11?"),
    (["--set", "controller.kk=1"], "component 'controller' has no variable 'kk'; did you mean k"),
    (["--set", "tau_u_mx=100"], "; did you mean tau_u_max"),
    (["--set", "controller.K=1"], "has no variable 'K'; did you mean k?"),            # was: no suggestion
    (["--set", "controller.Delta=0.1"], "did you mean delta,"),
    (["--list-params", "bsiqf"], "; did you mean bsiqv.fmu"),
    (["--list-params", "controler"], "neither an FMU nor a role; did you mean controller (roles: "),  # was: no FMU
    (["--no-plots", "--panels"], "--panels sets how figures are drawn, but --no-plots draws none"),
    (["--no-plots", "--animate"], "--animate sets how figures are drawn, but --no-plots draws none"),
])
def test_unknown_names_get_suggestions(fmus, tmp_path, args, words):
    line = one_error_line(cli("--out", str(tmp_path / "r"), "--t-final", "1", *args))
    assert words in line, line


def test_suspicious_values_warn_but_run(fmus, tmp_path):
    res = cli("--x0", "0.7,0.7,45,0,0,0", "--model-error", "1.5", "--t-final", "1", "--no-plots", "-q",
              "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 2 and all(ln.startswith("iqv-cosim: warning: ") for ln in lines)
    assert "|psi0| = 45 rad is more than 2 pi" in lines[0] and "45 deg would be 0.7854 rad" in lines[0]
    assert "model error 1.5" in lines[1]
    quiet = cli("--x0", "0.7,0.7,6.2,0,0,0", "--model-error", "-0.9", "--t-final", "1", "--no-plots", "-q",
                "--out", str(tmp_path / "q"))
    assert quiet.returncode == 0 and quiet.stderr == ""
    # below -1 it is an error, and only the error is printed
    assert "must be a fraction > -1" in one_error_line(cli("--model-error", "-1.5", "--out", str(tmp_path / "e")))


def test_system_with_options_it_does_not_use_is_an_error(fmus, tmp_path):
    sysdir = tmp_path / "sys"
    assert cli("--write-system", str(sysdir)).returncode == 0
    osp = str(sysdir / "OspSystemStructure.xml")
    line = one_error_line(cli("--system", osp, "--set", "controller.k=1.2", "--x0", "0,0,0,0,0,0",
                              "--plant", "ropos_c1", "--out", str(tmp_path / "r")))
    assert "does not use --plant, --x0, --set" in line
    assert not (tmp_path / "r").exists()
    res = cli("--system", osp, "--t-final", "2", "--step", "0.1", "--no-plots", "--out", str(tmp_path / "ok"))
    assert res.returncode == 0, res.stderr
    man = json.loads((tmp_path / "ok" / "manifest.json").read_text())
    assert man["settings"]["h"] == 0.1 and man["settings"]["t_final"] == 2.0
    assert "no paper column: a system file" in res.stdout


def test_a_scenario_file_keeps_its_plant(fmus, tmp_path):
    # the FMU options have no parser default any more, so they do not override the file's
    sc = tmp_path / "s.json"
    sc.write_text(json.dumps({"plant": "ropos_c1.fmu", "t_final": 1.0}))
    out = tmp_path / "r"
    assert cli("--scenario", str(sc), "--out", str(out), "--no-plots", "-q").returncode == 0
    assert json.loads((out / "manifest.json").read_text())["scenario"]["plant"] == "ropos_c1.fmu"


def test_figure_format_panels_and_animation(fmus, tmp_path):
    from PIL import Image

    out = tmp_path / "r"
    res = cli("--t-final", "5", "--format", "svg", "--panels", "--animate", "-q", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert (out / "overview.svg").is_file() and (out / "fig_heading.svg").is_file()
    assert not list(out.glob("*.png"))
    with Image.open(out / "animation.gif") as im:
        assert im.n_frames == 101                        # every sample of 5 s at 0.05 s (fewer than 180)


def test_usage_errors_are_one_line_and_a_negative_x0_is_a_value(fmus, tmp_path):
    for args, words in ((["--bogus"], "unrecognized arguments: --bogus"),
                        (["--out", ""], "empty path"),
                        (["--scenario", " "], "empty path"),
                        (["--step"], "expected one argument")):
        res = cli(*args)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.returncode == 2 and len(lines) == 1 and words in lines[0], (args, res.stderr)
        assert lines[0].startswith("iqv-cosim: error: ") and "--help" in lines[0]
    res = cli("--x0", "")
    assert "--x0 '': empty" in one_error_line(res)
    out = tmp_path / "neg"
    res = cli("--x0", "-0.5,0.7,-pi/4,0,0,0", "--t-final", "0.5", "--no-plots", "-q", "--out", str(out))
    assert res.returncode == 0, res.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    plant = manifest["settings"]["parameters"]["plant"]
    assert [plant["x0"], plant["y0"], plant["psi0"]] == pytest.approx([-0.5, 0.7, -np.pi / 4])


def test_default_output_folders_of_one_second_do_not_collide(tmp_path, monkeypatch):
    from orchestrator.cli.cosim import default_out

    monkeypatch.chdir(tmp_path)
    first = default_out("a-b-linear")
    first.mkdir(parents=True)
    second = default_out("a-b-linear")
    assert second != first and second.name.startswith(first.name)     # the same second gets "-2"


def test_solver_options_without_a_model_exchange_fmu_are_an_error(fmus, tmp_path):
    res = cli("--solver", "rk4", "--out", str(tmp_path / "x"), "--no-plots", "--t-final", "1")
    line = one_error_line(res)
    assert "none of" in line and "Model Exchange" in line
    assert not (tmp_path / "x" / "timeseries.csv").exists()


def test_a_set_that_the_run_would_overwrite_or_contradict_is_refused(fmus, tmp_path):
    line = one_error_line(cli("--set", "plant.tau_u=5", "--t-final", "1", "--no-plots", "--out", str(tmp_path / "a")))
    assert "plant.tau_u is an input fed by controller.tau_u" in line     # was overwritten at the first exchange
    line = one_error_line(cli("--set", "plant.psi0=1", "--x0", "0.7,0.7,0,0,0,0", "--t-final", "1", "--no-plots",
                              "--out", str(tmp_path / "b")))
    assert "both --x0 and --set plant.psi0" in line
    out = tmp_path / "c"
    res = cli("--set", "plant.psi0=1", "--t-final", "0.5", "--no-plots", "-q", "--out", str(out))
    assert res.returncode == 0, res.stderr
    derived = json.loads((out / "manifest.json").read_text())["derived"]
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    psi_first = float(rows[1][rows[0].index("plant.psi")])
    assert derived["x0"][2] == psi_first == 1.0 and "psi0 from --set" in derived["x0_source"]   # the record is the run


def test_no_lock_file_is_left_behind(fmus, tmp_path):
    out = tmp_path / "done"
    assert cli("--t-final", "0.5", "--no-plots", "-q", "--out", str(out)).returncode == 0
    assert not (out / ".iqv-run.lock").exists() and (out / "timeseries.csv").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's own file")
    assert "not empty" in one_error_line(cli("--t-final", "0.5", "--no-plots", "--out", str(mine)))
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]       # refused: the folder as it was


def test_write_system_keeps_existing_files_and_writes_ssd_alone_for_a_scaled_mapping(fmus, tmp_path):
    sysdir = tmp_path / "sys"
    assert cli("--write-system", str(sysdir)).returncode == 0
    before = (sysdir / "SystemStructure.ssd").read_bytes()
    line = one_error_line(cli("--write-system", str(sysdir), "--trajectory", "complex"))
    assert "exist(s)" in line and "--overwrite" in line
    assert (sysdir / "SystemStructure.ssd").read_bytes() == before               # was replaced silently
    assert cli("--write-system", str(sysdir), "--trajectory", "complex", "--overwrite").returncode == 0
    assert (sysdir / "SystemStructure.ssd").read_bytes() != before
    scaled = tmp_path / "scaled"
    res = cli("--write-system", str(scaled), "--alias", "disturbance.f_u = f_u 2")
    assert res.returncode == 0 and "wrote only SystemStructure.ssd" in res.stderr, res.stderr   # was: error, empty DIR
    assert sorted(p.name for p in scaled.iterdir()) == ["SystemStructure.ssd"]
    assert 'factor="2' in (scaled / "SystemStructure.ssd").read_text()


@pytest.mark.parametrize("args, words", [
    (["--model-error", "1e400"], "model_error must be a finite number, not inf"),    # was a warning, then an error
    (["--step", "-1"], "h must be > 0"),
    (["--model-error", "-1"], "must be a fraction > -1"),
])
def test_values_the_run_refuses_are_one_error_line_before_any_warning(fmus, tmp_path, args, words):
    line = one_error_line(cli("--t-final", "1", "--no-plots", "--out", str(tmp_path / "o"), *args))
    assert words in line and not (tmp_path / "o").exists()


def test_a_scenario_file_with_a_bad_ordering_or_trajectory_is_refused(fmus, tmp_path):
    for key, value in (("ordering", "foo"), ("trajectory", "circle")):
        path = tmp_path / f"{key}.json"
        path.write_text(json.dumps({key: value}))
        line = one_error_line(cli("--scenario", str(path), "--no-plots", "--out", str(tmp_path / "o")))
        assert f"{key} must be one of" in line and repr(value) in line


def test_an_fmi3_plant_is_named_as_such_in_the_run_title(fmus, tmp_path):
    out = tmp_path / "f3"
    assert cli("--plant", "fmi3/cranger.fmu", "--t-final", "1", "--no-plots", "-q", "--out", str(out)).returncode == 0
    title = json.loads((out / "manifest.json").read_text())["derived"]["title"]
    assert title == "cranger (FMI 3.0) / bsiqv / linear"             # was "cranger / bsiqv / linear", as FMI 2.0's
