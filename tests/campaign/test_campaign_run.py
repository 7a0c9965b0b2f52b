"""The campaign engine (iqv-sweep) on a real Dask LocalCluster with the real FMUs.

The test process is only a Dask client: the FMUs are loaded by the worker processes (and by the
iqv-cosim subprocesses the results are compared with).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from helpers import REPO, descendants, run_cli, wait_for, wait_gone

from orchestrator.campaign import Campaign, CampaignError, make_factor, run_campaign
from orchestrator.campaign.cases import cosim_command
from orchestrator.campaign.design import design_points
from orchestrator.campaign.expand import expand
from orchestrator.campaign.factors import parse_vary
from orchestrator.campaign.store import load_rows
from orchestrator.model.scenario import Scenario

METRICS = ("MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "MIAC_tau", "mean_K", "max_abs_delta_zeta1",
           "settling_time", "final_position_error", "late_mean_position_error", "late_heading_offset")


def _rows(frame):
    return {int(r["index"]): r for r in frame.to_dict("records")}


def test_cases_on_warm_workers_equal_fresh_iqv_cosim_processes_bit_for_bit(client, tmp_path):
    # 8 short cases, two FMU sets: every worker runs several cases on the same (reset) instances
    camp = Campaign(base=Scenario(t_final=6.0), keep_timeseries=True,
                    factors=[make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]), make_factor("x0.psi", "0:1.5:4")])
    table = run_campaign(camp, tmp_path / "c", client=client, progress=False)
    rows = _rows(table)
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows.values())
    assert len({r["pid"] for r in rows.values()}) == 2          # both workers took part
    reused = [r for r in rows.values() if r["instance_runs"] >= 1]
    assert len(reused) >= 4                                      # most cases ran on reset instances
    assert {r["loop"] for r in rows.values()} == {"compiled"}    # the warm workers step in C (issue 23)
    cases = {c.index: c for c in expand(camp)}
    for r in [reused[0], reused[-1], min(rows.values(), key=lambda r: r["instance_runs"])]:
        case = cases[int(r["index"])]
        fresh = tmp_path / f"fresh{case.index}"
        res = run_cli("-m", "orchestrator.cli", "cosim", *cosim_command(case), "--out", str(fresh), "--no-plots", "-q")
        assert res.returncode == 0, res.stderr
        kept = tmp_path / "c" / "cases" / case.label
        assert (kept / "timeseries.csv").read_bytes() == (fresh / "timeseries.csv").read_bytes()
        assert (kept / "metrics.json").read_text() == (fresh / "metrics.json").read_text()
        m = json.loads((fresh / "metrics.json").read_text())
        for k in METRICS[:-2]:
            assert r[k] == m[k] or (m[k] is None and math.isnan(r[k])), k   # the table holds the same doubles


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
def test_campaign_cases_step_in_the_compiled_loop_and_the_table_says_so(client, tmp_path, native):
    # a worker that silently fell back to the Python loop (e.g. the loop library not built there, a participant
    # the compiled loop refuses) would still give the same rows; only the recorded loop tells, so it must be there
    camp = Campaign(base=Scenario(t_final=3.0), native=native, factors=[make_factor("x0.psi", [0.0, 0.5, 1.0])])
    rows = _rows(run_campaign(camp, tmp_path / "c", client=client, progress=False))
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows.values())
    assert [rows[i]["loop"] for i in sorted(rows)] == ["compiled"] * 3, rows
    manifest = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert all(("native/" in p) is native for p in manifest["fmu_builds"]), manifest["fmu_builds"]
    assert manifest["loops"] == {"compiled": 3}
    assert load_rows(tmp_path / "c")[rows[0]["key"]]["loop"] == "compiled"   # the journal keeps it too


def test_inprocess_engine_equals_the_fmu_engine_on_sampled_cases(client, tmp_path):
    factors = [make_factor("controller", ["bsiqv.fmu", "gismc.fmu", "adsmc.fmu"]),
               make_factor("x0.psi", {"uniform": [-3.0, 3.0]}), make_factor("error.m11", {"uniform": [-0.2, 0.2]}),
               make_factor("error.N_r", {"uniform": [-0.2, 0.2]}), make_factor("error.m23", {"uniform": [-0.2, 0.2]})]
    camp = Campaign(base=Scenario(t_final=10.0), factors=factors, design="random", samples=3, seed=7)
    fmu = _rows(run_campaign(camp, tmp_path / "fmu", client=client, progress=False))
    inp = _rows(run_campaign(camp, tmp_path / "inp", client=client, progress=False, engine="inprocess", batch=4))
    assert len(fmu) == len(inp) == 9
    assert {r["loop"] for r in inp.values()} == {"inprocess"}
    for i, a in fmu.items():
        b = inp[i]
        assert a["status"] == b["status"] == "ok"
        assert a["x0.psi"] == b["x0.psi"] and a["seed"] == b["seed"]
        for k in METRICS:
            if math.isnan(a[k]):
                assert math.isnan(b[k]), k
            else:
                assert abs(a[k] - b[k]) <= 1e-9 * max(1.0, abs(a[k])), (i, k, a[k], b[k])


def test_a_failing_case_is_recorded_and_the_rest_complete(client, tmp_path):
    # m33 = 1 makes M indefinite
    camp = Campaign(base=Scenario(t_final=4.0), factors=[make_factor("plant.m33", [1.0, 15.0, 30.0])])
    rows = _rows(run_campaign(camp, tmp_path / "f", client=client, progress=False))
    assert [rows[i]["status"] for i in range(3)] == ["failed", "ok", "ok"]
    # refused by the plan before the FMUs start (the single run refuses it with one line): the case fails, the
    # campaign goes on
    assert "M is not positive definite" in rows[0]["error"] and rows[0]["reason"] == "setup"
    assert not isinstance(rows[1]["error"], str) and rows[2]["RMS_e"] > 0
    # RK4 with one 2 s substep blows the plant up; 1e-5 s for 80 s is beyond the master's recorder cap
    camp = Campaign(base=Scenario(t_final=80.0, overrides={"plant.n_substeps": 1.0}),
                    factors=[make_factor("h", [2.0, 1e-5, 0.05])])
    rows = _rows(run_campaign(camp, tmp_path / "g", client=client, progress=False))
    assert [rows[i]["reason"] for i in range(2)] == ["diverged", "step-limit"] and rows[2]["status"] == "ok"
    assert "blew up" in rows[0]["error"] and "2 GiB" in rows[1]["error"]


def test_resume_skips_finished_cases(client, tmp_path):
    camp = Campaign(base=Scenario(t_final=3.0), factors=[make_factor("x0.psi", "0:1:6")])
    out = tmp_path / "r"
    first = run_campaign(camp, out, client=client, progress=False)
    assert len(first) == 6
    ran = []
    again = run_campaign(camp, out, client=client, progress=False, on_row=ran.append)
    assert ran == [] and again["key"].tolist() == first["key"].tolist()
    # drop two finished rows (as if the campaign had been stopped before them): only those run again
    lines = (out / "cases.jsonl").read_text().splitlines()
    (out / "cases.jsonl").write_text("\n".join(lines[:4]) + "\n")
    run_campaign(camp, out, client=client, progress=False, on_row=ran.append)
    assert sorted(r["key"] for r in ran) == sorted(set(first["key"]) - {json.loads(ln)["key"] for ln in lines[:4]})
    assert len(load_rows(out)) == 6


def test_design_grid_ranges_and_seeded_draws():
    psi = parse_vary("x0.psi=-pi:pi:5")
    assert psi.levels == pytest.approx((-math.pi, -math.pi / 2, 0.0, math.pi / 2, math.pi))
    half_open = make_factor("x0.psi", {"start": "-pi", "stop": "pi", "num": 16, "endpoint": False})
    assert len(half_open.levels) == 16 and max(half_open.levels) < math.pi
    pts = design_points([psi, make_factor("error.m11", "uniform(-0.2, 0.2)")], "random", 3, seed=5)
    assert len(pts) == 15 and {p.draw for p in pts} == {0, 1, 2}
    # a case's draw is reproducible from its recorded seed alone
    p = pts[4]
    assert np.random.default_rng(p.seed).uniform(-0.2, 0.2) == p.values["error.m11"]
    lhs = design_points([make_factor("error.m11", "uniform(-0.2, 0.2)"), make_factor("error.m22", "normal(0, 0.1)")],
                        "lhs", 8, seed=1)
    strata = sorted(int((p.values["error.m11"] + 0.2) / 0.4 * 8) for p in lhs)
    assert strata == list(range(8))                              # one point per stratum (Latin hypercube)


def test_coupled_centre_of_mass_factor_and_nominal_model_switch(fmus):
    com = make_factor("com", {"scale": ["plant.m13", "plant.m23"], "values": [2.0]})
    follows = expand(Campaign(factors=[com]))[0].scenario["overrides"]
    keeps = expand(Campaign(factors=[com], nominal_model="keeps",
                            base=Scenario(model_error=0.1)))[0].scenario["overrides"]
    from plant_fmu.vehicles import load_vehicle

    cr = load_vehicle("cranger")
    assert follows == {"plant.m13": 2 * cr.m13, "plant.m23": 2 * cr.m23}
    assert list(keeps.items())[2:] == [("controller.m13", cr.m13 * 1.1), ("controller.m23", cr.m23 * 1.1)]


def _one_line_error(args, tmp_path):
    out = tmp_path / "bad"
    res = run_cli("-m", "orchestrator.cli", "sweep", *args, "--out", str(out), "-q", timeout=120)
    assert res.returncode == 1, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iqv-sweep: error: "), res.stderr
    assert not (out / "cases.jsonl").exists()
    return lines[0]


@pytest.mark.parametrize("args, says", [
    (["--vary", "plant.m99=1:2:3"], "component 'plant' has no variable 'm99'"),
    (["--vary", "x0.psi=1:2:zero"], "must be a positive integer"),
    (["--vary", "x0.heading=0:1:3"], "the initial state has components"),
    (["--vary", "plant.m13=a:b:3"], "is not a number"),
    (["--vary", "controller=nosuch.fmu,bsiqv.fmu"], "nosuch.fmu: no such FMU file"),
    (["--vary", "error.m11=uniform(0.2,-0.2)"], "needs a < b"),
    (["--vary", "x0.psi=0:1:3", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
])
def test_bad_input_is_one_line_before_anything_runs(fmus, tmp_path, args, says):
    assert says in _one_line_error(args, tmp_path)


def test_bad_campaign_file_is_one_line(fmus, tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[campaign]\ndesign = "grid"\n[factors]\n"x0.psi" = "0:1:3"\n[base]\nplantt = "cranger.fmu"\n')
    assert "unknown key(s) plantt" in _one_line_error([str(f)], tmp_path)
    with pytest.raises(CampaignError, match="design 'random' needs samples"):
        expand(Campaign(factors=[make_factor("error.m11", "uniform(-1e-3, 1e-3)")], design="random"))


def test_sigint_stops_cleanly_keeps_finished_cases_and_a_rerun_completes(fmus, tmp_path):
    out = tmp_path / "s"
    # 120 cases: the tasks join cases once their time is known (about 0.25 s a task), and what is left after
    # the third row must outlast the signal
    cmd = [sys.executable, "-m", "orchestrator.cli", "sweep", "--t-final", "10", "--vary", "x0.psi=-3:3:120",
           "--workers", "2", "--out", str(out), "-q", "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO,
                            start_new_session=True)
    rows = out / "cases.jsonl"
    wait_for(lambda: rows.is_file() and len(rows.read_text().splitlines()) >= 3, proc, "three finished cases")
    children = descendants(proc.pid)
    assert len(children) >= 2
    os.killpg(proc.pid, signal.SIGINT)      # Ctrl-C on a terminal reaches the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "stopped by SIGINT" in err, err
    kept = load_rows(out)
    assert 3 <= len(kept) < 120 and all(r["status"] == "ok" for r in kept.values())
    assert wait_gone(children) == [], "worker processes outlived the campaign"
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert res.returncode == 0, res.stderr
    assert len(load_rows(out)) == 120 and len(rows.read_text().splitlines()) == 120   # nothing ran twice


def crash_on_second_level(cases, out_root):
    """A task function whose worker dies (SIGKILL, like a segfault) on the case with x0.psi = 0.5."""
    from orchestrator.campaign.worker import run_fmu_batch

    if any(c.factors.get("x0.psi") == 0.5 for c in cases):
        os.kill(os.getpid(), signal.SIGKILL)
    return run_fmu_batch(cases, out_root)


def test_a_case_that_kills_its_worker_twice_is_marked_failed_and_the_rest_complete(client, tmp_path):
    from orchestrator.campaign.engine import _Driver
    from orchestrator.campaign.progress import CampaignProgress
    from orchestrator.campaign.store import RowWriter

    client.register_plugin(__import__("orchestrator.campaign.worker", fromlist=["WarmWorkers"]).WarmWorkers())
    cases = expand(Campaign(base=Scenario(t_final=3.0), factors=[make_factor("x0.psi", "0:1:5")]))
    tmp_path.mkdir(exist_ok=True)
    writer = RowWriter(tmp_path)
    driver = _Driver(client, crash_on_second_level, str(tmp_path), writer, CampaignProgress(5, enabled=False), None)
    assert driver.run([[c] for c in cases]) is None
    writer.close()
    rows = {r["index"]: r for r in driver.rows}
    assert sorted(rows) == [0, 1, 2, 3, 4]
    assert rows[2]["status"] == "failed" and rows[2]["reason"] == "worker-died" and rows[2]["attempts"] == 2
    assert all(rows[i]["status"] == "ok" for i in (0, 1, 3, 4)), {i: rows[i]["error"] for i in rows}
    client.wait_for_workers(2, timeout=60)   # the nanny restarted the killed worker


def _driver(client, fn, tmp_path, n, adaptive=False):
    from orchestrator.campaign.engine import _Driver
    from orchestrator.campaign.progress import CampaignProgress
    from orchestrator.campaign.store import RowWriter

    tmp_path.mkdir(exist_ok=True)
    writer = RowWriter(tmp_path)
    return _Driver(client, fn, str(tmp_path), writer, CampaignProgress(n, enabled=False), None,
                   adaptive=adaptive), writer


def test_a_batch_whose_worker_dies_runs_again_one_case_per_task_and_only_the_culprit_fails(client, tmp_path):
    client.register_plugin(__import__("orchestrator.campaign.worker", fromlist=["WarmWorkers"]).WarmWorkers())
    cases = expand(Campaign(base=Scenario(t_final=3.0), factors=[make_factor("x0.psi", "0:1:5")]))
    driver, writer = _driver(client, crash_on_second_level, tmp_path, 5)
    assert driver.run([cases[:3], cases[3:]]) is None
    writer.close()
    rows = {r["index"]: r for r in driver.rows}
    # was: the batch ran again as a whole, died again, and all three of its cases were marked worker-died
    assert rows[2]["status"] == "failed" and rows[2]["reason"] == "worker-died" and rows[2]["attempts"] == 2
    assert [rows[i]["status"] for i in (0, 1, 3, 4)] == ["ok"] * 4, {i: rows[i].get("error") for i in rows}
    assert [rows[i]["attempts"] for i in (0, 1, 3, 4)] == [2, 2, 1, 1]
    client.wait_for_workers(2, timeout=60)


def sized_batch(cases, out_root):
    """The FMU engine's task function, each row tagged with the number of cases of its task."""
    from orchestrator.campaign.worker import run_fmu_batch

    rows = run_fmu_batch(cases, out_root)
    for r in rows:
        r["task_size"] = len(cases)
    return rows


def test_the_fmu_engine_joins_short_cases_into_tasks_once_their_time_is_known(client, tmp_path):
    from orchestrator.campaign.engine import FMU_BATCH_MAX, FMU_TASK_S

    client.register_plugin(__import__("orchestrator.campaign.worker", fromlist=["WarmWorkers"]).WarmWorkers())
    cases = expand(Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", "0:1.5:40")]))
    driver, writer = _driver(client, sized_batch, tmp_path, len(cases), adaptive=True)
    assert driver.run([[c] for c in cases]) is None
    writer.close()
    rows = sorted(driver.rows, key=lambda r: r["index"])
    assert [r["index"] for r in rows] == list(range(40)) and all(r["status"] == "ok" for r in rows)
    sizes = [r["task_size"] for r in rows]
    assert sizes[:2] == [1, 1]                      # one per task until a case per worker has finished
    assert max(sizes) > 1 and max(sizes) <= FMU_BATCH_MAX
    walls = sorted(r["wall_s"] for r in rows)
    assert max(sizes) <= max(2, FMU_TASK_S / walls[0])  # about FMU_TASK_S a task, from the cases' own times
    assert len({r["pid"] for r in rows}) == 2       # an even share: both workers took part


def test_a_tasks_time_limit_counts_from_the_latest_of_its_cases_that_said_it_is_stepping():
    from orchestrator.campaign.engine import LOAD_ALLOWANCE, _Driver
    from orchestrator.campaign.progress import CampaignProgress

    cases = expand(Campaign(base=Scenario(t_final=3.0), factors=[make_factor("x0.psi", "0:1:4")]))
    driver = _Driver(None, sized_batch, "", None, CampaignProgress(4, enabled=False), None, case_timeout=30.0)
    driver.started = {"task": 100.0, "one": 100.0, "old": 100.0}
    driver.stepping = {cases[0].key: 101.0, cases[1].key: 140.0, cases[3].key: 90.0}  # cases[3]: an earlier try
    # was: 100 + 30 x 3 for every batch, also when a case of it had said when it started stepping
    assert driver._deadline("task", cases[:3]) == 170.0
    assert driver._deadline("old", cases[2:]) == 100.0 + 30.0 * 2   # none announced in this try: per case
    assert driver._deadline("one", cases[2:3]) == 100.0 + 30.0 + LOAD_ALLOWANCE
    # the FMU engine's cases also say when their run begins: the one that began last is the running one
    driver.loading = {cases[0].key: 100.5, cases[1].key: 139.0}
    assert driver._deadline("task", cases[:3]) == 170.0             # cases[1] began at 139 and steps since 140
    driver.loading[cases[2].key] = 150.0                             # cases[2] began, loads its FMUs again
    assert driver._deadline("task", cases[:3]) == 150.0 + 30.0 + LOAD_ALLOWANCE


class _Future:
    def __init__(self, key):
        self.key = key

    def add_done_callback(self, fn):
        pass

    def done(self):
        return False

    def release(self):
        pass


class _Client:
    """What the driver asks of a Dask client, for one worker that never finishes a task."""

    def __init__(self):
        self.submitted = []

    def scheduler_info(self, n_workers=-1):
        return {"workers": {"tcp://w": {"nthreads": 1}}}

    def submit(self, fn, batch, out_root, pure=False, key=""):
        self.submitted.append([c.index for c in batch])
        return _Future(key)

    def processing(self):
        return {}


def test_a_late_joined_task_runs_again_one_case_per_task_and_is_never_joined_again():
    from orchestrator.campaign.engine import _Driver
    from orchestrator.campaign.progress import CampaignProgress

    cases = expand(Campaign(base=Scenario(t_final=3.0), factors=[make_factor("x0.psi", "0:1:30")]))
    client = _Client()
    driver = _Driver(client, sized_batch, "", None, CampaignProgress(30, enabled=False), None, case_timeout=5.0,
                     adaptive=True)
    driver.case_times.extend([0.01] * 4)               # cases of 10 ms: 25 a task
    driver.pending.extend(([c], 1) for c in cases)
    driver.fill()
    assert client.submitted == [list(range(25))]
    (late,) = driver.live
    driver.started[late] -= 1000.0                       # it hangs: later than case_timeout and the allowance
    driver.expire()
    driver.fill()
    # was: the same 25 cases joined again into one task, late again after every time limit, for good
    assert client.submitted[1] == [0] and len(driver.live) == 1
    assert [b for b, _ in driver.pending][:24] == [[c] for c in cases[1:25]]


def test_the_fmu_engines_cases_per_task_follow_the_cases_times_and_what_is_left():
    from orchestrator.campaign.engine import FMU_BATCH_MAX, _Driver
    from orchestrator.campaign.progress import CampaignProgress

    driver = _Driver(None, sized_batch, "", None, CampaignProgress(4, enabled=False), None, adaptive=True)
    driver.slots = 2
    driver.pending.extend(([i], 1) for i in range(1000))
    assert driver.batch_size() == 1                 # no case finished yet
    driver.case_times.extend([1.2, 0.01])           # a worker's first case loads its FMUs
    assert driver.batch_size() == 25                # 0.25 s / 0.01 s
    driver.case_times.extend([0.001] * 16)
    assert driver.batch_size() == FMU_BATCH_MAX
    driver.pending = type(driver.pending)(list(driver.pending)[:9])
    assert driver.batch_size() == 5                 # the 10 cases left (this one and 9), shared by 2 workers
