"""Defects a new-user review reproduced in iqv-cosim and iqv-paper; each test failed on the code before the fix."""

from __future__ import annotations

import json

from helpers import run_cli


def cli(*args, cwd=None):
    return run_cli("-m", "orchestrator.cli", "cosim", *args, cwd=cwd)


def one_line(res, status=1) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == status and len(lines) == 1 and "Traceback" not in res.stderr, (res.returncode,
                                                                                           res.stderr)
    return lines[0]


def test_no_option_is_abbreviated(tmp_path):
    # was: "--h 0" ran --help (exit 0, the value ignored) and "--overw" was taken for --overwrite
    assert "unrecognized arguments: --h" in one_line(cli("--h", "0", "--out", str(tmp_path / "a")), status=2)
    assert "--overw" in one_line(cli("--overw", "--t-final", "1", "--out", str(tmp_path / "b")), status=2)


def test_iqv_paper_refusals_are_one_line_and_create_nothing(tmp_path):
    line = one_line(run_cli("-m", "orchestrator.cli", "paper", "--bogus"), status=2)  # was: the usage block + a line
    assert line == "iqv-paper: error: unrecognized arguments: --bogus (see iqv-paper --help)"
    for args, words in ((["--workers", "0"], "--workers 0: a positive number"),
                        (["--report-only"], "results.json does not exist"),
                        (["--report-only", "--studies", str(tmp_path / "none")], "does not exist")):
        out = tmp_path / "pp"
        assert words in one_line(run_cli("-m", "orchestrator.cli", "paper", "--out", str(out), *args))
        assert not out.exists()                                                   # was: an empty folder


def test_write_system_says_what_its_files_cannot_hold(fmus, tmp_path):
    line = one_line(cli("--write-system", str(tmp_path / "s0"), "--panels", "--out", str(tmp_path / "zz")))
    assert "runs nothing, so --out, --panels would do nothing" in line and not (tmp_path / "s0").exists()
    res = cli("--write-system", str(tmp_path / "s1"), "--step", "0.1", "--t-final", "7", "--ordering", "jacobi",
              "-q")
    assert res.returncode == 0 and res.stdout == ""                                # -q: nothing on stdout
    warnings = res.stderr.strip().splitlines()
    assert len(warnings) == 2 and "--ordering jacobi" in warnings[0] and "--t-final 7" in warnings[1], warnings
    res = cli("--system", str(tmp_path / "s1" / "OspSystemStructure.xml"), "--t-final", "7", "--ordering",
              "jacobi", "--no-plots", "-q", "--out", str(tmp_path / "run"))
    settings = json.loads((tmp_path / "run" / "manifest.json").read_text())["settings"]
    assert res.returncode == 0 and settings["t_final"] == 7.0 and settings["ordering"] == "jacobi"
    assert settings["h"] == 0.1


def test_a_plant_value_the_model_refuses_is_blamed_on_the_plant(fmus, tmp_path):
    # was: "controller (bsiqv.fmu): initialisation failed: ... m11 = -5.0 must be > 0"
    for value, words in (("-5", "m11 = -5.0 must be > 0"), ("nan", "is not a finite number")):
        line = one_line(cli("--set", f"plant.m11={value}", "--t-final", "1", "--out", str(tmp_path / value)))
        assert line.startswith(f"iqv-cosim: error: --set plant.m11={value}: ") and words in line, line
        assert "controller" not in line


def test_a_variable_set_twice_is_refused_and_the_command_line_overrides_the_file(fmus, tmp_path):
    line = one_line(cli("--set", "k=1.2", "--set", "controller.k=1.3", "--t-final", "1", "--out", str(tmp_path / "a")))
    assert "controller.k is set twice (to 1.2 and 1.3)" in line                   # was: the last one won silently
    sc = tmp_path / "sc.json"
    sc.write_text(json.dumps({"sets": ["controller.k=1.1"]}))
    out = tmp_path / "b"
    assert cli("--scenario", str(sc), "--set", "controller.k=1.3", "--t-final", "1", "--no-plots", "-q",
               "--out", str(out)).returncode == 0
    assert json.loads((out / "manifest.json").read_text())["settings"]["parameters"]["controller"]["k"] == 1.3


def test_a_file_that_is_no_mapping_is_one_readable_line(fmus, tmp_path):
    bad = tmp_path / "sc.json"
    bad.write_text(json.dumps({"t_final": 5, "trajectory": "complex", "sets": ["controller.k=1.1"]}))
    line = one_line(cli("--map", str(bad), "--t-final", "1", "--out", str(tmp_path / "o")))
    assert f"{bad}, line 1: cannot read" in line and "expected 'component.our_name = their_name" in line
    assert "unknown component" not in line                                       # was: the JSON cut up as names


def test_the_summary_line_names_the_fmi3_plant_and_solver_refusals_name_the_options(fmus, tmp_path):
    res = cli("--plant", "fmi3/cranger.fmu", "--t-final", "1", "--no-plots", "--out", str(tmp_path / "f3"))
    assert res.returncode == 0 and res.stdout.startswith("fmi3/cranger.fmu + bsiqv.fmu, linear path"), res.stdout
    line = one_line(cli("--rtol", "1e-3", "--t-final", "1", "--out", str(tmp_path / "r")))
    assert "(--solver, --rtol, --atol, --substeps)" in line and "(cvode)" not in line


def test_a_plant_without_identity_warns_that_the_controller_keeps_its_fmu_defaults():
    import dataclasses

    from orchestrator.model.context import RunContext
    from orchestrator.model.scenario import Scenario
    from orchestrator.results.summary import _vehicle_warnings

    run = RunContext(Scenario(), {}, vehicle=None, law="bsiqv",
                     gain_preset="controller FMU defaults (--vehicle not known: a third-party FMU states no identity)")
    (w,) = _vehicle_warnings(run)
    assert w.code == "no_gain_preset" and "--vehicle NAME" in w.message
    assert _vehicle_warnings(dataclasses.replace(run, vehicle="cranger", gain_preset="bsiqv / cranger / linear")) == []
