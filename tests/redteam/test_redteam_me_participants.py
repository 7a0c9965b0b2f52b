"""Red team, Model Exchange participants (issue 22): a third-party ME plant that diverges, hangs or chatters.

The plant is assets/model_hostile_vessel.h (C, FMI 2.0 ME, our plant's names, no identity: run with
``--vehicle cranger``) and assets/raising_vessel3.py (pythonfmu3, FMI 3.0 ME). Each test failed on the code
of issue 22 (f6d82aa):

* NaN derivatives are found at the step they appear and blamed on the plant as diverged (was, CVODE: "CVODE
  failed ... mxstep steps" naming neither the plant nor NaN, after 10 lines of SUNDIALS warnings under -q;
  RK4: the controller blamed, "input x = nan"; in a campaign reason ``fmu-error``); SUNDIALS's own warning
  lines are not printed even when CVODE does get NaN;
* a plant spinning in fmi2GetDerivatives: the first signal is only recorded, the second ends the run with
  its rows kept (was: deaf to SIGINT twice and SIGTERM; only kill -9, which loses every row);
* an event indicator that flips at every call is reported (a warning or an event count); was: 24x slower
  (17.8 s against 0.73 s for 5 s of RK4) and nothing said;
* a pythonfmu3 plant raising in its derivative function is one line with the rows kept (was: the host
  segfaulted, exit -11, its extraction folder left in TMPDIR).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from redteam_util import assert_one_line, cosim_cmd, env, lines, run, tree, wait_for

from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.model.scenario import Scenario


def _plant(hostile, out, *extra):
    return cosim_cmd("--plant", str(hostile), "--vehicle", "cranger", "--out", str(out), "--no-plots", "-q", *extra)


# 1. NaN derivatives


@pytest.mark.parametrize("solver", ["cvode", "rk4"])
def test_nan_derivatives_are_blamed_on_the_plant_as_diverged(hostile, tmp_path, solver):
    out = tmp_path / "o"
    res = run(_plant(hostile, out, "--t-final", "2", "--set", "plant.t_nan=1.02", "--solver", solver), tmp_path)
    line = assert_one_line(res, 1, "iqv-cosim: error: ")
    head = line.split(" (results up to")[0].lower()      # the message without the folder's path
    assert "plant" in head and ("nan" in head or "non-finite" in head), line
    assert "controller" not in head, line                # not the controller's fault
    assert (out / "INCOMPLETE").exists() and (out / "timeseries.csv").exists()


@pytest.mark.parametrize("solver", ["cvode", "rk4"])
def test_nan_derivatives_in_a_campaign_are_reason_diverged(client, hostile, tmp_path, solver):
    camp = Campaign(base=Scenario(plant=str(hostile), vehicle="cranger", t_final=2.0, solver=solver),
                    factors=[make_factor("plant.t_nan", [1.02, 1e300])])
    table = run_campaign(camp, tmp_path / "camp", client=client)
    rows = {r["plant.t_nan"]: r for r in table.to_dict("records")}
    assert rows[1e300]["status"] == "ok"
    bad = rows[1.02]
    # was: reason fmu-error ("CVODE failed ..." / "controller ... input x = nan")
    assert (bad["status"], bad["reason"]) == ("failed", "diverged"), (bad["reason"], bad["error"])
    assert "plant" in bad["error"], bad["error"]


SUNDIALS_UNCHECKED = """
import sys
import orchestrator.fmu.solvers as s
s._check_finite = lambda *a: None    # CVODE gets the NaN derivatives, as it did before they were checked
s.CVODE_MAX_STEPS = 100              # and gives up sooner (it warns within its first steps)
from orchestrator.cli.cosim import main
print("rc", main(sys.argv[1:]))
"""


def test_sundials_own_warning_lines_are_not_printed(hostile, tmp_path):
    res = run([sys.executable, "-c", SUNDIALS_UNCHECKED, "--plant", str(hostile), "--vehicle", "cranger", "--out",
               str(tmp_path / "o"), "--no-plots", "-q", "--t-final", "2", "--set", "plant.t_nan=1.02"], tmp_path)
    # was: 10 lines "[WARNING][rank 0][.../cvode.c:1507][CVode] Internal t = 1.02 and h = ... are such that t + h
    # = t on the next step" from SUNDIALS's logger (on stdout, under -q) besides our one line
    assert "[WARNING]" not in res.stdout + res.stderr, (res.stdout + res.stderr)[:600]
    assert len(lines(res)) == 1, res.stderr[-2000:]


# 2. a plant that hangs in its derivatives


@pytest.mark.parametrize("interface", ["me", "cs"])
def test_a_hung_plant_ends_on_the_second_signal_with_its_rows_kept(request, tmp_path, interface):
    # "cs": the plant as a co-simulation FMU, hung in fmi2DoStep, so the run steps in the compiled loop
    # (orchestrator/cosim/loop.c); the second signal's watchdog thread needs the GIL to save the rows, so the
    # loop must not hold it while an FMU computes (was, issue 23: deaf to the second Ctrl-C, only kill -9)
    hostile = request.getfixturevalue("hostile" if interface == "me" else "hostile_cs")
    if interface == "cs":   # the same plant without the hang: the compiled loop is the one that runs it
        probe = tmp_path / "probe"
        assert run(_plant(hostile, probe, "--t-final", "0.5"), tmp_path).returncode == 0
        assert json.loads((probe / "manifest.json").read_text())["loop"] == "compiled"
    out, marker = tmp_path / "o", tmp_path / "spinning"
    proc = subprocess.Popen(_plant(hostile, out, "--t-final", "5", "--set", "plant.t_spin=0.52"),
                            env=env(tmp_path, IQV_REDTEAM_SPIN_MARKER=str(marker)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        wait_for(marker.exists, 60, proc, "the plant started spinning")
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=2)          # the first may end it too (it need not: the FMU holds the thread)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pytest.fail("still running 10 s after the second Ctrl-C (was: deaf to SIGINT and SIGTERM)")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    res = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert_one_line(res, 130, "iqv-cosim: ", "SIGINT")
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) - 1 >= 11, "the rows up to t = 0.5 s are lost"          # 0, 0.05, ..., 0.5
    assert (out / "INCOMPLETE").exists()


# 3. an event indicator that flips at every call


def _mentions_events(obj, path=()) -> bool:
    """A count of events > 0 or a warning about events anywhere in a manifest or metrics document."""
    if isinstance(obj, dict):
        return any(("event" in str(k).lower() and isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)
                   or _mentions_events(v, (*path, k)) for k, v in obj.items())
    if isinstance(obj, list):
        return any(_mentions_events(v, path) for v in obj)
    return isinstance(obj, str) and "event" in obj.lower() and any("warning" in str(p) for p in path)


def test_an_event_indicator_flipping_at_every_call_is_reported(hostile, tmp_path):
    out = tmp_path / "o"
    res = run(cosim_cmd("--plant", str(hostile), "--vehicle", "cranger", "--out", str(out), "--no-plots",
                        "--t-final", "0.2", "--set", "plant.flip=1", "--solver", "rk4"), tmp_path)
    assert res.returncode == 0, res.stderr
    said = "event" in (res.stdout + res.stderr).replace(str(tmp_path), "").lower()
    manifest = json.loads((out / "manifest.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    # was: nothing in the summary, the warnings, the manifest or metrics.json (about 25 events a step, 24x slower)
    assert said or _mentions_events(manifest["fmus"]["plant"]) or _mentions_events(metrics), \
        (manifest["fmus"]["plant"], metrics.get("warnings"))


# 4. a pythonfmu3 plant that raises


def test_a_pythonfmu3_plant_raising_in_its_derivatives_is_one_line(raising_fmi3, tmp_path):
    out = tmp_path / "o"
    res = run(_plant(raising_fmi3, out, "--t-final", "2", "--solver", "rk4"), tmp_path)
    # was: exit -11 (segfault after the Python traceback), nothing written but INCOMPLETE, iqv_fmu_* left in TMPDIR
    assert_one_line(res, 1, "iqv-cosim: error: ", "plant", hide=tmp_path)
    assert (out / "timeseries.csv").exists(), lines(res)
    wait_for(lambda: tree(tmp_path / "tmp") == [], 5, what="TMPDIR emptied")
