"""The compiled stepping loop (orchestrator/cosim/loop.c) against the Python loop: the same bits, the same ends.

Each case runs on one CoSimulation through ``loop="python"`` and then ``loop="auto"`` (the compiled loop
where it can run), in a subprocess (tests/probes/compiled_loop_probe.py), and every part of the two results is
compared byte for byte: times, values, columns, typed columns, how and where the run ended, the error line.
The cases cover what the Python loop does around its steps: both orderings, FMI 2.0 and 3.0 co-simulation,
PythonFMU, native and third-party FMUs, a mapping's gains and offsets, ``--stop-on``, an FMU's own end,
an error status mid-run (FMI 2 and 3), a non-finite output, a signal while stepping; and the cases the
compiled loop leaves to Python (Model Exchange, typed signals), which must say so.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from assets.c_fmus import CS, ME, build_test_fmu
from helpers import NO_REFERENCE_FMUS, REPO, probe, reference_fmus, wait_for

REF = reference_fmus()


@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory) -> Path:
    """Native test FMUs (tests/assets, gcc): the lag and the gain as FMI 2.0 and 3.0 co-simulation, a lag as ME."""
    out = tmp_path_factory.mktemp("c_fmus")
    for model in ("lag", "gain"):
        for fmi in (2, 3):
            build_test_fmu(model, fmi, (CS,), out)
    build_test_fmu("lag", 2, (ME,), out)
    return out


@pytest.fixture(scope="module")
def native_vessel(tmp_path_factory) -> Path:
    from interop.native_vessel import build

    return build.build_native_fmu("cranger", tmp_path_factory.mktemp("vessel"))


def _compare(cases: list[dict]) -> dict[str, dict]:
    return {c["name"]: c for c in probe("compiled_loop_probe", "compare", {"cases": cases})["cases"]}


def _assert_same(res: dict, loop: str = "compiled") -> None:
    assert res["differ"] == [], res
    assert res["loop"].split(":")[0] == loop, res
    assert res["python_loop"].startswith("python: asked for"), res


def test_our_fmus_give_the_same_bits_through_both_loops(fmus, native_vessel):
    mapping = str(REPO / "interop" / "native_vessel" / "mapping.txt")
    cases = [
        {"name": "paper-gs", "scenario": {"t_final": 20.0}},
        {"name": "paper-jacobi", "scenario": {"t_final": 20.0, "ordering": "jacobi", "trajectory": "complex"}},
        {"name": "native-plant", "scenario": {"t_final": 20.0, "plant": "ropos_c1_me.fmu", "controller": "gismc.fmu"}},
        {"name": "fmi3-plant", "scenario": {"t_final": 10.0, "plant": "fmi3/cranger.fmu", "controller": "adsmc.fmu"}},
        {"name": "mapped", "scenario": {"t_final": 20.0, "plant": str(native_vessel), "mapping": mapping,
                                        "vehicle": "cranger", "ordering": "jacobi"}},
        {"name": "stop-on", "scenario": {"t_final": 20.0}, "stop_on": "plant.x > 1.2"},
        {"name": "signal", "scenario": {"t_final": 20.0}, "signal_at": 6.0},
    ]
    res = _compare(cases)
    for name in res:
        _assert_same(res[name])
    for name in ("paper-gs", "paper-jacobi", "native-plant", "fmi3-plant", "mapped"):
        assert res[name]["complete"] and res[name]["stop_reason"] == "completed", res[name]
    stop = res["stop-on"]
    assert stop["complete"] and stop["stop_reason"] == "stop-condition" and stop["ended"]["by"] == "--stop-on"
    assert 1.0 < stop["t_last"] < 20.0
    sig = res["signal"]   # a signal at the progress report after t = 6.4 s: the run stops one step later
    assert sig["stop_reason"] == "interrupted" and not sig["complete"] and sig["t_last"] == pytest.approx(6.5)
    assert "interrupted by SIGINT (Ctrl-C) at t = 6.5 s" == sig["error"]


def test_native_fmus_give_the_same_bits_and_the_same_ends_through_both_loops(c_fmus):
    lag2, lag3 = str(c_fmus / "lag_fmi2_cs.fmu"), str(c_fmus / "lag_fmi3_cs.fmu")
    gain2, gain3 = str(c_fmus / "gain_fmi2_cs.fmu"), str(c_fmus / "gain_fmi3_cs.fmu")
    loop = [["plant", "y", "controller", "y", 1.3], ["controller", "u", "plant", "u", 0.7, 0.1]]
    # a gain of 1e300 on the measurement: the loop blows up and the next input it is fed is refused
    blow = [["plant", "y", "controller", "y", 1e300], ["controller", "u", "plant", "u", 1.0, 0.25]]
    cases = []
    for ordering in ("gauss-seidel", "jacobi"):
        for fmi, (ctrl, plant) in {2: (gain2, lag3), 3: (gain3, lag2)}.items():
            comps = {"controller": ctrl, "plant": plant}
            cases.append({"name": f"loop-{fmi}-{ordering}", "components": comps, "connections": loop,
                          "t_final": 3.0, "h": 0.05, "ordering": ordering})
            cases.append({"name": f"error-{fmi}-{ordering}", "components": comps, "connections": blow,
                          "t_final": 3.0, "h": 0.05, "ordering": ordering})
    # the set-point jump after t_on = 0.33 s overflows the state: non-finite from the step that crosses it
    cases.append({"name": "non-finite", "components": {"lag": lag2}, "connections": [], "parameters":
                  {"lag": {"a": 1e308}}, "t_final": 2.0, "h": 0.05})
    res = _compare(cases)
    for name in res:
        _assert_same(res[name])
    for ordering in ("gauss-seidel", "jacobi"):
        for fmi in (2, 3):
            assert res[f"loop-{fmi}-{ordering}"]["complete"], res[f"loop-{fmi}-{ordering}"]
            err = res[f"error-{fmi}-{ordering}"]
            assert not err["complete"] and err["stop_reason"] == "fmu-error", err
            assert "returned error: value is not finite" in err["error"] and err["rows"] > 2, err
    nf = res["non-finite"]
    assert nf["stop_reason"] == "diverged" and nf["finite"] and nf["t_last"] == pytest.approx(0.30), nf
    assert nf["error"].startswith("lag.y = ") and nf["error"].endswith(" at t = 0.35 s (non-finite output)"), nf


def test_a_warm_cosimulation_reuses_its_bus_and_compiled_loop_and_gives_a_fresh_runs_bits(fmus, c_fmus):
    """A campaign worker's cases on one CoSimulation: the bus and the compiled loop are built by the first run and
    re-armed for the next ones (other parameters, final time, stop condition); every run equals the same run on
    a fresh CoSimulation byte for byte."""
    ours = probe("compiled_loop_probe", "rerun", {"case": {"name": "paper", "scenario": {"t_final": 20.0}}, "runs": [
        {}, {"parameters": {"plant": {"psi0": 0.3, "x0": 1.1}}, "t_final": 12.0},
        {"parameters": {"plant": {"psi0": 0.9}}, "stop_on": "plant.x > 1.2"},
        {"parameters": {"plant": {"psi0": 0.9}}},                      # no stop condition after one
        {"parameters": {"plant": {"psi0": 0.5}}, "ordering": "jacobi"},
        {"parameters": {"plant": {"psi0": 0.5}}, "record": {"plant": ["x", "y"], "controller": ["tau_u"]}}]})["runs"]
    lag, gain = str(c_fmus / "lag_fmi2_cs.fmu"), str(c_fmus / "gain_fmi3_cs.fmu")
    native = probe("compiled_loop_probe", "rerun", {"case": {
        "name": "native", "components": {"controller": gain, "plant": lag}, "t_final": 3.0, "h": 0.05,
        "connections": [["plant", "y", "controller", "y", 1.3], ["controller", "u", "plant", "u", 0.7, 0.1]]},
        "runs": [{}, {"t_final": 1.5, "parameters": {"plant": {"a": 2.5}}},
                 {"t_final": 2.0, "parameters": {"plant": {"a": 1.5}}}]})["runs"]
    for runs in (ours, native):
        for r in runs:
            assert r["differ"] == [] and r["loop"] == "compiled", r
        assert runs[1]["kept"] == runs[0]["kept"] == runs[2]["kept"], runs  # built once, re-armed twice
    assert [r["rows"] for r in native] == [61, 31, 41]
    assert ours[2]["stop_reason"] == "stop-condition" and ours[1]["rows"] == 241
    assert ours[3]["stop_reason"] == "completed" and ours[3]["rows"] == 401 and ours[4]["kept"] == ours[0]["kept"]
    assert ours[5]["kept"][0] != ours[0]["kept"][0]                     # another record plan: a new bus


def test_a_warm_cosimulation_with_a_model_exchange_plant_gives_a_fresh_runs_bits_and_events(fmus):
    """The Python loop on a kept CoSimulation with a Model Exchange plant: each run equals a fresh one, its
    input event at t0 included (the writer of an ME participant remembers the inputs it set last)."""
    case = {"name": "me", "components": {"disturbance": str(fmus / "disturbance.fmu"),
                                         "plant": str(fmus / "cranger_me.fmu")},
            "parameters": {"disturbance": {"enabled": 0}}, "t_final": 2.0, "h": 0.05, "solver": {"plant": "rk4"}}
    runs = probe("compiled_loop_probe", "rerun", {"case": case, "runs": [{}, {}, {"t_final": 1.0}]})["runs"]
    for r in runs:
        # was: the warm runs kept the first run's bus, whose ME writer had the last inputs: no event at t0
        assert r["differ"] == [] and r["events"] == r["fresh_events"], r
        assert r["loop"].startswith("python: plant is ModelExchange"), r
    assert runs[0]["events"]["plant"] >= 1


@pytest.mark.skipif(REF is None, reason=NO_REFERENCE_FMUS)
def test_reference_fmus_and_their_own_end_through_both_loops():
    cases = []
    for fmi in (2, 3):
        for model, t_final, h in (("BouncingBall", 3.0, 0.01), ("VanDerPol", 20.0, 0.01), ("Dahlquist", 10.0, 0.1)):
            cases.append({"name": f"{model}-{fmi}", "components": {model: str(REF / f"fmi{fmi}" / f"{model}.fmu")},
                          "connections": [], "t_final": t_final, "h": h})
        # Stair ends the simulation at 9 s; recording no Integer keeps it on the compiled loop.  Each loop gets
        # a fresh instance: after fmi2Reset / fmi3Reset, Stair discards its first step (the FMU's own behaviour)
        stair = str(REF / f"fmi{fmi}" / "Stair.fmu")
        cases.append({"name": f"Stair-{fmi}", "components": {"Stair": stair}, "connections": [], "t_final": 12.0,
                      "h": 0.2, "record": {"Stair": []}, "fresh": True})
        cases.append({"name": f"Stair-typed-{fmi}", "components": {"Stair": stair}, "connections": [],
                      "t_final": 12.0, "h": 0.2, "fresh": True})
    res = _compare(cases)
    for fmi in (2, 3):
        for model in ("BouncingBall", "VanDerPol", "Dahlquist", "Stair"):
            _assert_same(res[f"{model}-{fmi}"])
        stair = res[f"Stair-{fmi}"]
        assert stair["stop_reason"] == "ended-by-fmu" and stair["ended"]["by"] == "Stair" and stair["complete"]
        assert stair["t_last"] == pytest.approx(9.0)
        typed = res[f"Stair-typed-{fmi}"]   # an Integer output: the typed channels step in Python
        _assert_same(typed, loop="python")
        assert typed["loop"] == "python: the run has signals that are not Real (typed channels step in Python)"
        assert typed["stop_reason"] == "ended-by-fmu" and typed["t_last"] == pytest.approx(9.0)


def test_what_the_compiled_loop_leaves_to_python_says_so(fmus, c_fmus):
    me = {"components": {"lag": str(c_fmus / "lag_fmi2_me.fmu")}, "connections": [], "t_final": 1.0, "h": 0.1}
    assert probe("compiled_loop_probe", "loop_of", {"case": me})["loop"] == \
        "python: lag is ModelExchange, which the master steps in Python"
    refused = probe("compiled_loop_probe", "loop_of", {"case": me, "loop": "compiled"})
    assert refused == {"raised": "the compiled stepping loop cannot run this: lag is ModelExchange, which the master "
                                 "steps in Python"}
    bad = probe("compiled_loop_probe", "loop_of", {"case": me, "loop": "fast"})
    assert bad["raised"].startswith("loop must be one of auto, compiled, python, not 'fast'")


NO_COMPILER = """
import json
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
from orchestrator.interrupt import exit_process
cosim, _ = build_cosimulation(Scenario(t_final=1.0), build_missing=False)  # the FMUs as built, never rebuilt here
r = cosim.run(1.0)
cosim.close()
print(json.dumps({"loop": r.loop, "complete": r.complete}), flush=True)
exit_process(0)
"""


def test_without_a_c_compiler_the_run_steps_in_python_and_says_why(fmus, tmp_path):
    # the run takes the FMUs of fmus/ as they are: with build_missing (was) the missing compiler made them stale
    # (their loader shim needs one) and rebuilt them without it in the shared folder, under a test of the
    # hosts table running beside it in the other pytest worker
    env = dict(os.environ, PYTHONPATH=str(REPO), CC="no-such-compiler-iqv", IQV_LOOP_CACHE_DIR=str(tmp_path / "c"))
    res = subprocess.run([sys.executable, "-c", NO_COMPILER], capture_output=True, text=True, env=env, cwd=REPO,
                         timeout=300)
    out = res.stdout.strip().splitlines()[-1]
    assert '"complete": true' in out and '"loop": "python: CC=no-such-compiler-iqv: no such compiler' in out, res
    assert not (tmp_path / "c").exists() or not list((tmp_path / "c").rglob("*.so"))


LONG_NATIVE_RUN = """
import json, sys
from orchestrator import interrupt
from orchestrator.cosim import compiled_loop
from orchestrator.cosim.master import Connection, CoSimulation
compiled_loop.CHUNK = 10**9   # never back to Python between steps: only the C loop's own check can stop it
comps = {"controller": sys.argv[1], "plant": sys.argv[2]}
conns = [Connection("plant", "y", "controller", "y"), Connection("controller", "u", "plant", "u")]
with interrupt.deferred_signals(), CoSimulation(comps, connections=conns) as cosim:
    print("stepping", flush=True)
    r = cosim.run(2e5, 0.05, record={"plant": ["y"]})
print(json.dumps({"loop": r.loop, "rows": len(r.time), "t_last": float(r.time[-1]), "error": r.error}), flush=True)
interrupt.exit_process(0)
"""


def test_a_signal_stops_the_compiled_loop_of_native_fmus_at_the_next_step(c_fmus, tmp_path):
    # no Python runs inside these FMUs: only the loop's own look at the signal handlers after each step can stop
    # it (without it, the run goes on to its 4,000,000th step); 4e6 steps take several seconds even unloaded
    proc = subprocess.Popen([sys.executable, "-c", LONG_NATIVE_RUN, str(c_fmus / "gain_fmi2_cs.fmu"),
                             str(c_fmus / "lag_fmi2_cs.fmu")], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(REPO)), cwd=REPO)
    assert proc.stdout is not None
    wait_for(lambda: proc.stdout.readline().strip() == "stepping", proc, what="the run to start")
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    import json

    res = json.loads(out.strip().splitlines()[-1])
    assert res["loop"] == "compiled" and res["rows"] < 4_000_001, res
    assert res["error"] == f"interrupted by SIGINT (Ctrl-C) at t = {res['t_last']:.6g} s", res
    assert res["rows"] == round(res["t_last"] / 0.05) + 1, res   # every row up to the stop


def test_the_loop_source_is_what_the_library_was_built_from():
    # the cache is keyed on the source: an edited loop.c is built again, never an old library loaded
    code = textwrap.dedent("""
        from orchestrator.cosim import loop_library as L
        print(L._key(L.SOURCE.read_bytes()) != L._key(L.SOURCE.read_bytes() + b" "))
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert res.stdout.strip() == "True", res.stderr
