"""Interrupted, concurrent and starved runs, and system files that do not make sense (issue 15).

Every test here runs the real ``iqv-cosim`` in a subprocess and failed on the code before the fix
(checked by running this file against that tree): a Ctrl-C became fmi2Fatal or lost the rows, two
runs on one folder mixed their files, a full disk truncated the CSV without a marker, and the system
files below ran with exit status 0.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO, Terminal

H = 0.05


def _env(tmp: Path) -> dict[str, str]:
    (tmp / "tmp").mkdir(exist_ok=True)
    return dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", TMPDIR=str(tmp / "tmp"))


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", "cosim", *args]


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_the_run_cleanly_and_keeps_the_rows(fmus, tmp_path, sig, status):
    # On a terminal iqv-cosim shows its progress line: once it appears the run is stepping, however loaded
    # the machine is; the signal then lands in the stepping.
    out = tmp_path / "run"
    term = Terminal(_cli("--t-final", "4000", "--out", str(out), "--no-plots"), env=_env(tmp_path), cwd=REPO,
                    stdout=subprocess.DEVNULL)
    term.wait_text("t = ")
    term.proc.send_signal(sig)
    rc, lines = term.finish()
    err = "\n".join(lines)
    assert rc == status, err
    assert len(lines) == 1 and "interrupted by " + signal.Signals(sig).name in lines[0], err
    assert "Traceback" not in err and "fatal" not in err.lower()
    assert os.listdir(tmp_path / "tmp") == []                            # FMUs freed, folders removed
    marker = (out / "INCOMPLETE").read_text()
    assert "interrupted by " + signal.Signals(sig).name in marker
    rows = (out / "timeseries.csv").read_text().splitlines()
    t_last = float(rows[-1].split(",")[0])
    assert len(rows) - 1 == round(t_last / H) + 1 and 0 < t_last < 4000     # every row up to the stop
    assert f"t = {t_last:.6g} s" in marker
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False and "interrupted" in manifest["error"]


def test_two_runs_on_one_folder_one_gets_it(fmus, tmp_path):
    out = tmp_path / "shared"
    runs = [subprocess.Popen(_cli("--t-final", "20", "--out", str(out), "--no-plots", "-q",
                                  "--set", f"controller.k={k}"),
                             env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
            for k in (0.8, 1.1)]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in runs]
    assert sorted(rc for rc, _ in results) == [0, 1], results
    winner = runs[[rc for rc, _ in results].index(0)]
    loser_err = results[[rc for rc, _ in results].index(1)][1]
    assert len(loser_err.strip().splitlines()) == 1
    assert "being written by another run" in loser_err or "exists and is not empty" in loser_err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"][-2:] == winner.args[-2:]                   # the manifest is the winner's
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) - 1 == round(20 / H) + 1 and not (out / "INCOMPLETE").exists()


def _limit_file_size() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write beyond the limit then fails with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))


def test_a_full_disk_gives_one_line_and_a_marked_folder(fmus, tmp_path):
    # RLIMIT_FSIZE makes the kernel refuse a file beyond 1 MB as a full disk would (EFBIG): the FMUs'
    # members are smaller, the 160 s time series (2.2 MB) is not
    out = tmp_path / "full"
    res = subprocess.run(_cli("--t-final", "160", "--out", str(out), "--no-plots", "-q"), env=_env(tmp_path),
                         capture_output=True, text=True, cwd=REPO, preexec_fn=_limit_file_size, timeout=120)
    assert res.returncode == 1, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "timeseries.csv" in lines[0] and "File too large" in lines[0], res.stderr
    assert (out / "INCOMPLETE").exists()
    assert not (out / "timeseries.csv").exists()                             # nothing truncated left behind
    assert [p.name for p in out.iterdir() if p.name.endswith(".part")] == []


def _system(tmp_path: Path, fmus: Path, body: str) -> Path:
    path = tmp_path / "OspSystemStructure.xml"
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <StartTime>0.0</StartTime><BaseStepSize>0.05</BaseStepSize>
{body}
</OspSystemStructure>""")
    return path


def _sims(fmus: Path, initial: str = "") -> str:
    return (f'<Simulators><Simulator name="plant" source="{fmus / "cranger.fmu"}">{initial}</Simulator>'
            f'<Simulator name="controller" source="{fmus / "bsiqv.fmu"}"/></Simulators>')


def _conn(a: tuple[str, str], b: tuple[str, str]) -> str:
    return (f'<VariableConnection><Variable simulator="{a[0]}" name="{a[1]}"/>'
            f'<Variable simulator="{b[0]}" name="{b[1]}"/></VariableConnection>')


LOOP = [(("controller", v), ("plant", v)) for v in ("tau_u", "tau_r")] + \
       [(("plant", v), ("controller", v)) for v in ("x", "y", "psi", "u", "v", "r")]


@pytest.mark.parametrize("case, words", [
    ("boolean maybe", "Boolean value 'maybe' is not one of true, false, 1, 0"),
    ("boolean into real", "plant.m11 is Real; the value given is a Boolean"),
    ("integer 1.5", "Integer value '1.5' is not an integer"),
    ("empty", "the system has no components"),
    ("disconnected", "the system has no connections"),
    ("force into position", "plant.tau_u_applied [N] -> controller.x [m]: the units differ"),
])
def test_system_files_that_make_no_sense_are_refused(fmus, tmp_path, case, words):
    conns = "<Connections>" + "".join(_conn(a, b) for a, b in LOOP) + "</Connections>"
    body = {
        "boolean maybe": _sims(fmus, '<InitialValues><InitialValue variable="m11"><Boolean value="maybe"/>'
                                     '</InitialValue></InitialValues>') + conns,
        "boolean into real": _sims(fmus, '<InitialValues><InitialValue variable="m11"><Boolean value="true"/>'
                                         '</InitialValue></InitialValues>') + conns,
        "integer 1.5": _sims(fmus, '<InitialValues><InitialValue variable="n_substeps"><Integer value="1.5"/>'
                                   '</InitialValue></InitialValues>') + conns,
        "empty": "<Simulators/>",
        "disconnected": _sims(fmus),
        "force into position": _sims(fmus) + "<Connections>" + _conn(("plant", "tau_u_applied"), ("controller", "x")) +
        "".join(_conn(a, b) for a, b in LOOP if b != ("controller", "x")) + "</Connections>",
    }[case]
    path = _system(tmp_path, fmus, body)
    res = subprocess.run(_cli("--system", str(path), "--t-final", "1", "--out", str(tmp_path / "o"), "--no-plots"),
                         env=_env(tmp_path), capture_output=True, text=True, cwd=REPO, timeout=120)
    assert res.returncode == 1, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and words in res.stderr, res.stderr
    assert not (tmp_path / "o").exists()


def test_an_osp_connection_listing_the_input_first_runs_as_libcosim_reads_it(fmus, tmp_path):
    # libcosim decides the direction by causality; the written order of the two <Variable> does not matter
    conns = "<Connections>" + "".join(_conn(b, a) if i % 2 else _conn(a, b) for i, (a, b) in enumerate(LOOP)) + \
        "</Connections>"
    path = _system(tmp_path, fmus, _sims(fmus) + conns)
    out = tmp_path / "o"
    res = subprocess.run(_cli("--system", str(path), "--t-final", "2", "--out", str(out), "--no-plots", "-q"),
                         env=_env(tmp_path), capture_output=True, text=True, cwd=REPO, timeout=120)
    assert res.returncode == 0, res.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["connections"]) == sorted(f"{a[0]}.{a[1]} -> {b[0]}.{b[1]}" for a, b in LOOP)


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_a_tool_starts_is_one_line_not_a_traceback(tmp_path, sig, status):
    # the console scripts defer the signals before importing the tool (orchestrator/cli/__init__.py): a module
    # that takes a while to import stands in for numpy + FMPy + the package, and tells us when it is busy
    (tmp_path / "slowtool.py").write_text("import sys, time\nprint('importing', flush=True)\ntime.sleep(3)\n"
                                          "def main():\n    print('ran', flush=True)\n    return 0\n")
    code = "from orchestrator.cli import Command, launch; launch(Command('slowtool', 'slowtool', 'a slow import'))"
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(_env(tmp_path), PYTHONPATH=f"{tmp_path}:{REPO}"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "importing"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert err.strip() == f"slowtool: interrupted by {interrupt_name(sig)} while starting; nothing was run"
    assert "ran" not in out


def interrupt_name(sig: int) -> str:
    from orchestrator.interrupt import describe

    return describe(sig)


@pytest.mark.parametrize("keep", [20000, 0.5])
def test_a_truncated_library_is_one_line_not_a_bus_error(fmus, tmp_path, keep):
    # dlopen maps a cut-short .so without complaint and the process then dies of SIGBUS, silently:
    # the ELF tables and loadable segments are checked against the file's size first
    import zipfile

    so = "binaries/linux64/CrangerPlant.so"
    bad = tmp_path / "cut.fmu"
    with zipfile.ZipFile(fmus / "cranger.fmu") as z, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as o:
        for n in z.namelist():
            data = z.read(n)
            o.writestr(n, data[:keep if isinstance(keep, int) else int(len(data) * keep)] if n == so else data)
    res = subprocess.run(_cli("--plant", str(bad), "--t-final", "1", "--out", str(tmp_path / "o"), "--no-plots"),
                         env=_env(tmp_path), capture_output=True, text=True, cwd=REPO, timeout=120)
    assert res.returncode == 1, (res.returncode, res.stderr)
    assert res.stderr.strip().splitlines() == [res.stderr.strip()] and "is truncated" in res.stderr
    assert os.listdir(tmp_path / "tmp") == [] and not (tmp_path / "o").exists()


def test_a_signal_outside_the_stepping_stops_at_once(fmus, tmp_path):
    # a build (all FMUs, several seconds): no FMU is loaded, so the signal stops it at once. (iqv-cosim's own
    # waiting points outside FMU code are gone: a FIFO scenario is refused unread, its build of 4 FMUs takes 0.5 s.)
    dest = tmp_path / "fmus"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "build", "--force", "--dest", str(dest)],
                            env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    import psutil

    # the observable state: the build is under way (its first builder subprocess runs), whatever the load
    while proc.poll() is None and not psutil.Process(proc.pid).children():
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and len(err.strip().splitlines()) == 1 and "interrupted by SIGINT" in err
    assert not list(dest.glob("*.part")) if dest.exists() else True
    workers = [p for p in psutil.process_iter(["cmdline"])     # this build's worker: its files are in our TMPDIR
               if "orchestrator.build.pythonfmu_worker" in " ".join(p.info["cmdline"] or [])
               and str(tmp_path) in " ".join(p.info["cmdline"] or [])]
    assert workers == []


SIGNAL_WHILE_INSTANTIATING = """
import json, os, signal
from orchestrator import interrupt
from orchestrator.fmu.fmi2 import Fmu
from orchestrator.cosim.plan import plan_scenario
from orchestrator.model.scenario import Scenario

real = Fmu.instantiate
def instantiate(self, *a, **k):          # a Ctrl-C arrives while the controller FMU instantiates
    if self.name == "controller":
        os.kill(os.getpid(), signal.SIGINT)
    return real(self, *a, **k)
Fmu.instantiate = instantiate
with interrupt.deferred_signals():
    interrupt.stop_at_once(True)         # as iqv-cosim: outside FMU code a signal stops at once
    try:
        with plan_scenario(Scenario(t_final=10.0)).cosimulation() as cosim:
            r = cosim.run(10.0, 0.05)
        print(json.dumps({"interrupted_by": r.interrupted_by, "rows": len(r.time), "complete": r.complete}))
    except BaseException as exc:
        print(json.dumps({"raised": type(exc).__name__ + ": " + str(exc)}))
"""


def test_a_signal_while_an_fmu_instantiates_is_recorded_and_ends_the_run_at_the_first_step(fmus, tmp_path):
    # old code: the signal raised Interrupted inside PythonFMU's instantiate ("Fatal py exception encountered")
    res = subprocess.run([sys.executable, "-c", SIGNAL_WHILE_INSTANTIATING], env=_env(tmp_path), capture_output=True,
                         text=True, cwd=REPO, timeout=120)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out == {"interrupted_by": int(signal.SIGINT), "rows": 2, "complete": False}, (out, res.stderr)
    assert os.listdir(tmp_path / "tmp") == []


STALE_WATCHDOG = """
import os, signal, threading, time
from orchestrator import interrupt
gate = threading.Event()
real_read = os.read
entered = {}
def held_read(fd, n):  # a watchdog holds the byte it read until the gate opens (a thread the GIL starves)
    me = threading.get_ident()
    entered[me] = entered.get(me, 0) + 1
    data = real_read(fd, n)
    if data and threading.current_thread().name == "iqv-signal-watchdog":
        gate.wait(60)
    return data
os.read = held_read
def until(cond):
    deadline = time.monotonic() + 60
    while not cond():
        assert time.monotonic() < deadline
        time.sleep(0.005)
with interrupt.deferred_signals():          # block 1: one signal, handled
    first = interrupt._WATCH["thread"]
    os.kill(os.getpid(), signal.SIGINT)
    until(lambda: interrupt.PENDING)
interrupt.clear()
with interrupt.deferred_signals():          # block 2: its watchdog is another thread
    gate.set()                              # block 1's watchdog now gets to its late byte
    first.join(60)
    second = interrupt._WATCH["thread"]
    os.kill(os.getpid(), signal.SIGINT)     # block 2's first signal
    until(lambda: entered.get(second.ident, 0) >= 2)  # its watchdog has counted it and reads on
    print("seen", interrupt._WATCH["seen"], flush=True)
"""


def test_a_late_byte_of_an_ended_blocks_watchdog_is_not_a_second_signal(tmp_path):
    # a long-lived process (a test probe, a worker) handles a signal in one deferred_signals block and gets one
    # more in a later block: that is a first signal, not an escalation; was: the first block's watchdog, starved
    # of the GIL, counted its byte after the second block had started, and that block's one signal ended the
    # process ("stopped by a second SIGINT") - flaky in tests/cosim/test_compiled_loop.py's signal case
    res = subprocess.run([sys.executable, "-c", STALE_WATCHDOG], capture_output=True, text=True, env=_env(tmp_path),
                         cwd=REPO, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "seen 1", (res.returncode, res.stdout, res.stderr[-2000:])
