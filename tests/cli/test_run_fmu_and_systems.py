"""Any FMU or system from the command line: run-fmu (one FMU, its default experiment, inputs from a CSV, every
variable type settable), single-component systems with the FMUs' DefaultExperiment, per-component solvers,
an FMU's own end (exit 0), and a summary that fits a run without a vessel.  Third-party FMUs: the Reference FMUs."""

from __future__ import annotations

import json

import pytest
from helpers import NO_REFERENCE_FMUS, reference_fmus, run_cli

REF = reference_fmus()
pytestmark = pytest.mark.skipif(REF is None, reason=NO_REFERENCE_FMUS)


def cli(*args: str):
    return run_cli("-m", "orchestrator.cli", "cosim", *args)


def test_an_fmu_that_ends_the_simulation_ends_the_run_cleanly_with_its_row(tmp_path):
    # was: INCOMPLETE, exit 1, the t = 9 s row dropped (fmi2Discard + fmi2Terminated taken for a failure)
    out = tmp_path / "stair"
    res = cli("run-fmu", str(REF / "fmi2" / "Stair.fmu"), "--out", str(out), "--no-plots")
    assert res.returncode == 0 and res.stderr == "", res.stderr
    assert "ended by Stair at t = 9 s: the FMU ended the simulation (fmi2DoStep returned fmi2Discard with " \
           "fmi2Terminated)" in res.stdout
    assert "note: Stair.fmu: no step size: h = 0.2 s, from Stair's DefaultExperiment" in res.stdout
    assert "MIA" not in res.stdout and "paper" not in res.stdout           # no vessel indices, no paper note
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert lines[0] == "time,Stair.counter" and lines[1] == "0.0,1" and lines[-1] == "9.0,10" and len(lines) == 47
    assert not (out / "INCOMPLETE").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stop"] == {"reason": "ended-by-fmu", "by": "Stair", "t": 9.0,
                                "how": "fmi2DoStep returned fmi2Discard with fmi2Terminated"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] and metrics["ended_by"] == "Stair" and metrics["t_end"] == 9.0
    assert metrics["signals"]["Stair.counter"] == {"first": 1, "last": 10, "min": 1, "max": 10}


def test_run_fmu_sets_every_type_and_feeds_inputs_from_a_csv(tmp_path):
    import pandas as pd

    table = tmp_path / "in.csv"
    table.write_text('time,Float64_continuous_input,Int32_input,Boolean_input,String_input\n'
                     '0,0,1,false,"x, y"\n1,2,1,false,"x, y"\n1,2,5,true,"q""q"\n2,4,7,true,"q""q"\n')
    out = tmp_path / "ft"
    res = cli("run-fmu", str(REF / "fmi3" / "Feedthrough.fmu"), "--input", str(table), "--step", "0.5",
              "--set", "Int8_input=-128", "--set", "UInt64_input=18446744073709551615", "--set", "Binary_input=ff00",
              "--set", "Enumeration_input=Option 2", "--set", "Float32_discrete_input=0.1", "--out", str(out), "-q")
    assert res.returncode == 0, res.stderr
    csv = pd.read_csv(out / "timeseries.csv", keep_default_na=False)
    assert list(csv["time"]) == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert list(csv["Feedthrough.Float64_continuous_output"]) == [0.0, 0.0, 1.0, 2.0, 3.0]   # u(t_k) at t_(k+1)
    assert list(csv["Feedthrough.Int32_output"]) == [1, 1, 1, 5, 5]
    assert list(csv["Feedthrough.Boolean_output"]) == [False, False, False, True, True]
    assert list(csv["Feedthrough.String_output"]) == ["x, y", "x, y", "x, y", 'q"q', 'q"q']
    assert set(csv["Feedthrough.Int8_output"]) == {-128} and set(csv["Feedthrough.Enumeration_output"]) == {2}
    assert set(csv["Feedthrough.Binary_output"]) == {"0xff00"}
    assert set(csv["Feedthrough.Float32_discrete_output"]) == {0.1}   # float32's shortest decimal
    assert list(csv["input.Int32_input"]) == [1, 1, 5, 5, 7]           # the inputs fed are recorded too
    pq = pd.read_parquet(out / "timeseries.parquet")                   # every column in its own type
    assert str(pq["Feedthrough.UInt64_output"].dtype) == "uint64" and pq["Feedthrough.UInt64_output"][0] == 2**64 - 1
    assert str(pq["Feedthrough.Float32_discrete_output"].dtype) == "float32"
    assert pq["Feedthrough.Binary_output"][0] == b"\xff\x00" and pq["Feedthrough.String_output"][4] == 'q"q'


@pytest.mark.parametrize("args, words", [
    (["--input", "x.csv"], "--input feeds the inputs of one FMU run alone"),
    (["run-fmu", "{ref}/fmi3/Feedthrough.fmu", "--set", "Int8_input=300"], "Int8_input is Int8; 300 is outside"),
    (["run-fmu", "{ref}/fmi3/Feedthrough.fmu", "--set", "Boolean_input=maybe"],
     "Boolean_input is Boolean; the value given is a text ('maybe')"),
    (["run-fmu", "{ref}/fmi2/Stair.fmu", "--plant", "cranger.fmu"], "run-fmu runs"),
])
def test_run_fmu_refusals_are_one_line(tmp_path, args, words):
    res = cli(*(a.replace("{ref}", str(REF)) for a in args), "--out", str(tmp_path / "o"), "--no-plots")
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1 and len(lines) == 1 and words in lines[0], res.stderr
    assert not (tmp_path / "o").exists()


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" name="ref" version="1.0">
  <ssd:System name="ref">
    <ssd:Elements>{elements}</ssd:Elements>
    <ssd:Connections>{connections}</ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def _component(name: str, path: str) -> str:
    return f'<ssd:Component name="{name}" source="{path}" type="application/x-fmu-sharedlibrary"/>'


def test_a_single_component_system_runs_with_the_fmus_default_experiment(tmp_path):
    # was: "the system has no connections"; and an SSD without a step ran at 0.05 s without a word
    ssd = tmp_path / "SystemStructure.ssd"
    ssd.write_text(SSD.format(elements=_component("ball", str(REF / "fmi2" / "BouncingBall.fmu")), connections=""))
    out = tmp_path / "o"
    res = cli("system", str(ssd), "--fmu-dir", str(REF / "fmi2"), "--out", str(out), "--no-plots")
    assert res.returncode == 0, res.stderr
    assert "note: SystemStructure.ssd: no step size in the file: h = 0.01 s, from ball's DefaultExperiment" \
        in res.stdout
    assert "note: SystemStructure.ssd: no stop time in the file: 3 s, from ball's DefaultExperiment" in res.stdout
    assert "signal" in res.stdout.splitlines()[3] and "ball.h" in res.stdout
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["h"] == 0.01 and manifest["settings"]["t_final"] == 3.0
    assert (out / "timeseries.csv").read_text().splitlines()[-1].startswith("3.0,")


def test_a_system_chooses_the_solver_per_component(tmp_path):
    # was: --solver turned every ME-capable FMU of a system into ME; no per-component choice
    ssd = tmp_path / "SystemStructure.ssd"
    ssd.write_text(SSD.format(
        elements=_component("decay", str(REF / "fmi2" / "Dahlquist.fmu")) +
        _component("pass", str(REF / "fmi2" / "Feedthrough.fmu")),
        connections='<ssd:Connection startElement="decay" startConnector="x" endElement="pass" '
                    'endConnector="Float64_continuous_input"/>'))
    runs = {}
    for label, solver in (("one", "decay=rk4"), ("all", "cvode")):
        out = tmp_path / label
        res = cli("system", str(ssd), "--fmu-dir", str(REF / "fmi2"), "--solver", solver, "--t-final", "1",
                  "--out", str(out), "--no-plots", "-q")
        assert res.returncode == 0, res.stderr
        runs[label] = json.loads((out / "manifest.json").read_text())["fmus"]
    assert runs["one"]["decay"]["integration"] == {"interface": "ModelExchange", "solver": "rk4", "substeps": 10}
    assert runs["one"]["pass"]["interface"] == "CoSimulation"
    assert runs["all"]["decay"]["interface"] == runs["all"]["pass"]["interface"] == "ModelExchange"
    res = cli("system", str(ssd), "--fmu-dir", str(REF / "fmi2"), "--solver", "nobody=rk4", "--out",
              str(tmp_path / "x"), "--no-plots")
    assert res.returncode == 1 and "solver given for unknown component(s) nobody" in res.stderr


def test_list_params_shows_every_type_and_an_array_shape():
    res = cli("list-params", str(REF / "fmi3" / "StateSpace.fmu"))
    assert res.returncode == 0, res.stderr
    assert "FMI 3.0, CS, ME" in res.stdout.splitlines()[0]
    assert any(line.split()[:2] == ["A", "Float64[3,3]"] for line in res.stdout.splitlines())
    res = cli("list-params", str(REF / "fmi3" / "Feedthrough.fmu"))
    assert res.returncode == 0
    assert " Binary " in res.stdout and " UInt64 " in res.stdout and " Enumeration " in res.stdout


def test_a_stop_the_user_asks_for_ends_the_run_cleanly(tmp_path):
    out = tmp_path / "ball"
    res = cli("run-fmu", str(REF / "fmi3" / "BouncingBall.fmu"), "--solver", "rk4", "--stop-on", "v>3", "--out",
              str(out), "--no-plots")
    assert res.returncode == 0 and "stopped at t = 0.46 s: --stop-on BouncingBall.v > 3 held" in res.stdout, res
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stop"] == {"reason": "stop-condition", "by": "--stop-on", "t": 0.46,
                                "how": "--stop-on BouncingBall.v > 3"}
    last = (out / "timeseries.csv").read_text().splitlines()[-1].split(",")
    assert last[0] == "0.46" and float(last[2]) > 3 and not (out / "INCOMPLETE").exists()   # the row kept
    res = cli("run-fmu", str(REF / "fmi3" / "BouncingBall.fmu"), "--stop-on", "v>>3", "--out", str(tmp_path / "x"))
    assert res.returncode == 1 and "--stop-on 'fmu.v>>3': '>3' is not a number" in res.stderr
    assert not (tmp_path / "x").exists()
