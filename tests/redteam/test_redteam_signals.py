"""Red team, signals (issue 22): a campaign stops at every phase, and a hung case cannot hold it forever.

Each test failed on the code of issue 22 (f6d82aa). A signal "at a phase" is sent by the process to itself
from a patched function of that phase (as tests/test_hardening.py does for an FMU's instantiation), so the
moment is exact and no test sleeps.

* a SIGTERM or Ctrl-C while iqv-sweep expands the cases or claims its folder stops it at once (exit 143 /
  130, one line, no case run, nothing left in TMPDIR); was: forgotten, the whole campaign ran, exit 0.
  (A Ctrl-C while the cluster starts is not forgotten, but 1 run in 3 printed ~30 lines of
  ``distributed.worker - ERROR``: too rare for a test here);
* a stop before any case finished does not claim "0 finished case(s) kept in D" for a D it removed;
* ``--case-timeout``: a case that hangs (an ME plant spinning in fmi2GetDerivatives) becomes a failed row
  with reason ``timeout``, and the campaign ends (was: the option does not exist; the campaign never ends);
* a second signal while the campaign's main thread is stuck ends it at once: the worker processes killed,
  the scratch folder removed, one line (was: the second signal was recorded like the first).

Not a test here: a SIGTERM to the process group while a case hangs ended the campaign (exit 143) but printed
2-3 raw ``distributed.scheduler - ERROR - Task ... marked as failed because 1 workers died`` lines under -q
in 2 of 3 runs (a race with the cluster's close); test_engine_contract.py has a deterministic case of
those lines (a worker that dies).

The hung single run (a second signal ends it, rows kept) is in test_me_participants.py.
"""

from __future__ import annotations

import signal
import subprocess

import pytest
from redteam_util import assert_one_line, entry_cmd, env, run, sweep_cmd, tree, wait_for

from orchestrator.campaign.store import load_rows

SMALL = ("--engine", "inprocess", "--t-final", "1", "--vary", "x0.psi=0,1", "--workers", "1", "-q", "--no-plots")

HOOKS = {
    # the cases are being expanded and checked (at 10^5 cases this takes minutes today)
    "expanding": ("import os, signal\nimport orchestrator.campaign.expand as m\nreal = m.expand\n"
                  "def hooked(*a, **k):\n    os.kill(os.getpid(), signal.SIG)\n    return real(*a, **k)\n"
                  "m.expand = hooked"),
    # the folder is being claimed (another campaign's manifest compared, old files removed with --overwrite)
    "claiming the folder": ("import os, signal\nimport orchestrator.campaign.api as m\nreal = m.claim_folder\n"
                            "def hooked(*a, **k):\n    os.kill(os.getpid(), signal.SIG)\n    return real(*a, **k)\n"
                            "m.claim_folder = hooked"),
}


@pytest.mark.parametrize("phase, sig", [("expanding", signal.SIGTERM), ("claiming the folder", signal.SIGINT)])
def test_a_signal_during_the_set_up_stops_the_campaign_at_once(fmus, tmp_path, phase, sig):
    out = tmp_path / "camp"
    hook = HOOKS[phase].replace("signal.SIG)", f"signal.{signal.Signals(sig).name})")
    res = run(entry_cmd("iqv_sweep", hook, *SMALL, "--out", str(out)), tmp_path, timeout=120)
    # was: rc 0, both cases run and written (the deferred signal was cleared before the cases started)
    assert_one_line(res, 128 + sig, "iqv-sweep: ", signal.Signals(sig).name)
    if out.exists():
        assert load_rows(out) == {}
    wait_for(lambda: tree(tmp_path / "tmp") == [], 10, what="TMPDIR emptied")


def test_a_stop_before_any_case_finished_does_not_claim_rows_kept_in_a_removed_folder(fmus, tmp_path):
    out = tmp_path / "camp"
    hook = ("import os, signal\nimport orchestrator.campaign.engine as m\nreal = m._Driver.run\n"
            "def hooked(self, tasks):\n    os.kill(os.getpid(), signal.SIGTERM)\n    return real(self, tasks)\n"
            "m._Driver.run = hooked")
    res = run(entry_cmd("iqv_sweep", hook, *SMALL, "--out", str(out)), tmp_path, timeout=120)
    line = assert_one_line(res, 143, "iqv-sweep: ", "SIGTERM")
    # was: "stopped by SIGTERM: 0 finished case(s) kept in .../camp; run the same command again" -- and camp is gone
    assert out.exists() or f"kept in {out}" not in line, line


def _hung_campaign(hostile, out, *extra):
    return sweep_cmd("--plant", str(hostile), "--vehicle", "cranger", "--t-final", "2",
                     "--vary", "plant.t_spin=0.52,1e300", "--workers", "2", "--out", str(out), "-q", "--no-plots",
                     *extra)


def test_a_hung_case_becomes_a_failed_row_with_reason_timeout(hostile, tmp_path):
    out = tmp_path / "camp"
    res = run(_hung_campaign(hostile, out, "--case-timeout", "3"), tmp_path, timeout=120)
    # was: "unrecognized arguments: --case-timeout 3" (exit 2); without it the campaign never ends
    assert res.returncode == 0, res.stderr[-2000:]
    rows = {r["plant.t_spin"]: r for r in load_rows(out).values()}
    assert rows[1e300]["status"] == "ok"
    assert rows[0.52]["status"] == "failed" and rows[0.52]["reason"] == "timeout", rows[0.52]


def test_a_hung_case_among_joined_tasks_times_out_alone_and_no_other_case_dies_with_its_worker(hostile_cs, tmp_path):
    # 20 cases of a few milliseconds: after the first ones the engine joins them into tasks, so the hung case
    # (it spins from t = 0.52 s) stops a task of several; its cases run again one by one
    out = tmp_path / "camp"
    spins = ["1e300"] * 7 + ["0.52"] + ["1e299"] * 12
    levels = ",".join(f"{v[:-3]}{300 - i}" if v != "0.52" else v for i, v in enumerate(spins))
    res = run(sweep_cmd("--plant", str(hostile_cs), "--vehicle", "cranger", "--t-final", "2", "--vary",
                        f"plant.t_spin={levels}", "--workers", "2", "--out", str(out), "-q", "--no-plots",
                        "--case-timeout", "3"), tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    rows = load_rows(out).values()
    assert len(rows) == 20
    failed = [r for r in rows if r["status"] != "ok"]
    assert [(r["plant.t_spin"], r["reason"]) for r in failed] == [(0.52, "timeout")], failed
    # was: the next task after a timeout could go to the worker being stopped, and die with it (attempts 2)
    assert all(r["attempts"] == 1 for r in rows), [(r["index"], r["attempts"]) for r in rows]


def test_a_second_signal_while_the_campaign_is_stuck_ends_it_at_once(fmus, tmp_path):
    # two signals at the start of the cases, then the main thread stuck (as when the cluster's close waits for a
    # worker that spins in C): only the second signal's watchdog can end the process
    out = tmp_path / "camp"
    hook = ("import os, signal, threading\nimport orchestrator.campaign.engine as m\n"
            "def hooked(self, tasks):\n    os.kill(os.getpid(), signal.SIGTERM)\n"
            "    os.kill(os.getpid(), signal.SIGTERM)\n    threading.Event().wait()\n"
            "m._Driver.run = hooked")
    proc = subprocess.Popen(entry_cmd("iqv_sweep", hook, *SMALL, "--out", str(out)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env(tmp_path), start_new_session=True)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    res = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    # was: the second signal was recorded like the first, and the process waited for the stuck thread for good
    assert_one_line(res, 143, "iqv-sweep: ", "second SIGTERM", "worker processes were killed")
    wait_for(lambda: tree(tmp_path / "tmp") == [], 10, what="TMPDIR emptied (the cluster's scratch folder)")
