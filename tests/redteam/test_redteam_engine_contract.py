"""Red team, one engine contract (issue 22): what the FMU engine refuses, the in-process engine refuses too,
every failure has a documented reason, and the campaign's up-front checks say what is wrong.

Each test failed on the code of issue 22 (f6d82aa):

* h = 0.03 with t_final = 1: the FMU engine fails the case ("must be a positive multiple of h"), the
  in-process engine ran it to 0.99 s and said "ok";
* a recorder beyond the 2 GiB cap: the FMU engine fails the case as ``step-limit`` before it allocates;
  the in-process engine allocated it (h = 1e-7: 3 GB, then a 10^7-step run) or, when that failed, raised
  ``MemoryError`` out of the task: a row with the undocumented reason ``error`` and a 13-line Dask
  traceback on stderr under -q, exit 0;
* a worker that dies (a segfault in an FMU): 10 raw lines under -q (the FMU's traceback, twice, and
  ``distributed.scheduler - ERROR``); a pythonfmu3 plant raising in its derivatives took its worker down;
* iqv-cosim under address-space limits of 110-200 MiB: 9-24 line ImportError tracebacks, a 20-line
  KeyboardInterrupt and exit -2, or OpenBLAS's own line and no line of ours;
* ``--vary plant.x=1,2`` (an output) passes the up-front checks; ``error.foo`` / ``scale:plant.foo`` say
  "two cases are the same scenario" instead of naming the unknown parameter.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from helpers import REPO
from redteam_util import assert_one_line, cosim_cmd, env, limit_address_space, lines, run, sweep_cmd

from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.campaign.expand import expand
from orchestrator.campaign.factors import CampaignError
from orchestrator.campaign.store import load_rows
from orchestrator.model.scenario import Scenario


def _documented_reasons() -> set[str]:
    text = " ".join((REPO / "README.md").read_text().split())
    m = re.search(r"A failing case is a row with its reason \(([^)]*)\)", text)
    assert m, "README no longer lists the reasons of a failed case"
    return {r.strip() for r in m.group(1).split(",")}


# 1. the step must divide the horizon


def _outcome(client, camp, out):
    try:
        row = run_campaign(camp, out, client=client).to_dict("records")[0]
        return row["status"], row["reason"]
    except CampaignError as exc:
        return "refused", "multiple of h" in str(exc)


def test_the_inprocess_engine_refuses_a_step_that_does_not_divide_the_horizon_as_the_fmu_engine_does(client, tmp_path):
    outcomes = {}
    for engine in ("fmu", "inprocess"):
        camp = Campaign(base=Scenario(t_final=1.0), factors=[make_factor("h", [0.03])], engine=engine)
        outcomes[engine] = _outcome(client, camp, tmp_path / engine)
    assert outcomes["fmu"][0] != "ok"
    # was: fmu ('failed', 'fmu-error'), inprocess ('ok', None): 33 steps, to 0.99 s
    assert outcomes["inprocess"] == outcomes["fmu"], outcomes


# 2. the memory cap and MemoryError

JUST_OVER_THE_CAP = """
import json
from orchestrator.campaign import Campaign, make_factor
from orchestrator.campaign.expand import expand
from orchestrator.campaign.inprocess_engine import run_inprocess_batch
from orchestrator.model.scenario import Scenario
cases = expand(Campaign(base=Scenario(t_final=1.0), factors=[make_factor("h", [1e-7])], engine="inprocess"))
try:
    row = run_inprocess_batch(cases)[0]
    print(json.dumps({k: row.get(k) for k in ("status", "reason", "error")}))
except BaseException as exc:
    print(json.dumps({"raised": f"{type(exc).__name__}: {exc}"}))
"""


def test_the_inprocess_engine_refuses_a_recorder_beyond_the_cap_before_allocating_it(fmus, tmp_path):
    # h = 1e-7 over 1 s: 10^7 + 1 rows x 37 columns = 2.76 GiB, beyond the FMU engine's 2 GiB. Under a 1.5 GiB
    # address-space limit an engine that allocates first gets MemoryError at once (instead of 3 GB and a
    # 10^7-step run); one that checks the cap first never gets there.
    res = subprocess.run([sys.executable, "-c", JUST_OVER_THE_CAP], capture_output=True, text=True, timeout=120,
                         env=env(tmp_path, IQV_NUMBA="0"), cwd=tmp_path, preexec_fn=limit_address_space(3 * 2**29))
    got = json.loads(res.stdout.strip().splitlines()[-1])
    # was: {"raised": "MemoryError: Unable to allocate 2.76 GiB ..."}
    assert got.get("status") == "failed" and got.get("reason") == "step-limit", got
    assert "2 GiB" in got["error"], got["error"]


MEMORY = """
import json
from orchestrator.campaign import Campaign, make_factor
from orchestrator.campaign.expand import expand
from orchestrator.campaign.inprocess_engine import run_inprocess_batch
from orchestrator.model.scenario import Scenario
rows = {}
for t_final, h in ((5.0, 1e-9), (1.0, 1.0 / 6_500_000)):
    cases = expand(Campaign(base=Scenario(t_final=t_final), factors=[make_factor("h", [h])], engine="inprocess"))
    row = run_inprocess_batch(cases)[0]
    rows[repr(h)] = {k: row.get(k) for k in ("status", "reason", "error")}
print(json.dumps(rows))
"""


def test_a_memory_error_is_a_documented_reason_and_no_traceback(fmus, tmp_path):
    # h = 1e-9 over 5 s: a 1.35 TiB recorder, which no machine allocates; h = 1/6.5e6 over 1 s: 1.79 GiB, under
    # the 2 GiB cap but over what a 1.5 GiB address space leaves (a real MemoryError)
    res = subprocess.run([sys.executable, "-c", MEMORY], capture_output=True, text=True, timeout=120,
                         env=env(tmp_path, IQV_NUMBA="0"), cwd=tmp_path, preexec_fn=limit_address_space(3 * 2**29))
    assert res.returncode == 0, res.stderr[-2000:]
    rows = json.loads(res.stdout.strip().splitlines()[-1])
    cap, memory = rows[repr(1e-9)], rows[repr(1.0 / 6_500_000)]
    # was: reason "error" (not in README's list), "MemoryError: Unable to allocate 1.35 TiB ...", raised out of
    # the task ("distributed.worker - ERROR - Compute Failed" and its traceback, 13 lines under -q)
    assert cap["reason"] == "step-limit", cap          # what the FMU engine says for it
    assert memory["status"] == "failed" and memory["reason"] in _documented_reasons(), memory
    assert memory["reason"] == "out-of-memory" and "MemoryError" in memory["error"], memory


def test_iqv_cosim_under_a_tight_address_space_limit_is_one_line(fmus, tmp_path):
    # Where a limit bites (imports, OpenBLAS's buffers, an FMU's instantiation) moves with the environment,
    # so several limits are tried; each must end as a run (exit 0) or in one line of ours.
    bad = []
    for mib in (110, 130, 140, 150, 180, 200):
        res = run(cosim_cmd("--t-final", "1", "--out", str(tmp_path / f"o{mib}"), "--no-plots", "-q"), tmp_path,
                  timeout=120, preexec=limit_address_space(mib * 2**20))
        got = lines(res)
        if not (res.returncode == 0 or (res.returncode == 1 and len(got) == 1
                                        and got[0].startswith("iqv-cosim: error: "))):
            bad.append(f"{mib} MiB: rc {res.returncode}, {len(got)} line(s), last: {got[-1][:100] if got else ''}")
    # was (one run): 110, 180, 200 MiB: only "OpenBLAS error: Memory allocation still failed ..." and exit 1;
    # 130: exit -2 after a 20-line KeyboardInterrupt traceback; 140, 150: 9-24 lines ending in ImportError
    assert bad == [], "\n".join(bad)


def test_a_worker_that_dies_leaves_a_row_and_no_raw_dask_lines(hostile, tmp_path):
    # the hostile plant raises SIGSEGV from t_crash on: its worker process dies, twice (the retry on the other
    # worker), so the case is a row with reason worker-died
    out = tmp_path / "camp"
    res = run(sweep_cmd("--plant", str(hostile), "--vehicle", "cranger", "--solver", "rk4", "--t-final", "1",
                        "--vary", "plant.t_crash=0.52", "--workers", "2", "--out", str(out), "-q", "--no-plots"),
              tmp_path, timeout=180)
    assert res.returncode == 0, res.stderr[-2000:]
    row = next(iter(load_rows(out).values()))
    assert row["status"] == "failed" and row["reason"] == "worker-died" and row["attempts"] == 2, row
    assert row["reason"] in _documented_reasons()
    # was: under -q, "distributed.scheduler - ERROR - Task ... marked as failed because 1 workers died while trying
    # to run it" (and, for the pythonfmu3 plant of test_redteam_me_participants.py, its traceback twice): 10 lines
    assert res.stderr == "", res.stderr[-2000:]


def test_a_pythonfmu3_plant_that_raises_in_a_campaign_is_an_fmu_error_row(client, raising_fmi3, tmp_path):
    camp = Campaign(base=Scenario(plant=str(raising_fmi3), vehicle="cranger", t_final=2.0, solver="rk4"),
                    factors=[make_factor("x0.psi", [0.0])])
    row = run_campaign(camp, tmp_path / "camp", client=client).to_dict("records")[0]
    # was: the worker died twice (PythonFMU3's binary segfaults after the Python traceback): reason worker-died
    assert (row["status"], row["reason"]) == ("failed", "fmu-error"), (row["reason"], row["error"])
    assert "RuntimeError: the model cannot go on" in row["error"], row["error"]


# 3. the campaign's up-front checks


def test_an_output_as_a_campaign_factor_is_refused_up_front(fmus):
    camp = Campaign(base=Scenario(t_final=1.0), factors=[make_factor("plant.x", [1.0, 2.0])], engine="inprocess")
    # was: two cases made (and later run, each failing)
    with pytest.raises(CampaignError, match=r"plant\.x.*output|output.*plant\.x"):
        expand(camp)


@pytest.mark.parametrize("factor", ["error.foo", "scale:plant.foo"])
def test_an_unknown_parameter_in_a_factor_is_named(fmus, factor):
    camp = Campaign(base=Scenario(t_final=1.0), factors=[make_factor(factor, [0.1, 0.2])], engine="inprocess")
    with pytest.raises(CampaignError) as info:
        expand(camp)
    # was: "two cases are the same scenario (e.g. case 0: error.foo=0.1); remove the repeated levels"
    assert "foo" in str(info.value) and "same scenario" not in str(info.value), str(info.value)


def test_an_output_as_a_campaign_factor_is_one_line_from_iqv_sweep(fmus, tmp_path):
    res = run(sweep_cmd("--engine", "inprocess", "--t-final", "1", "--vary", "plant.x=1,2", "--dry-run",
                        "--out", str(tmp_path / "o")), tmp_path, timeout=120)
    # was: exit 0 and the two cases listed
    assert_one_line(res, 1, "iqv-sweep: error: ", "plant.x")
