"""iqv-sweep against hostile or careless input: refused up front in one line, nothing silently ignored.

Each test here failed on the code before the fix it covers (checked by running it against that code):
the in-process engine's refusals, a folder holding another campaign, scratch files and the INCOMPLETE
marker after a real signal, the case and worker limits, sweep values checked before the first case,
the manifest / --version / -q / quiet API, units and legends of the maps, TOML types.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from helpers import REPO, descendants, run_cli, wait_for, wait_gone

from orchestrator.campaign import Campaign, CampaignError, make_factor, run_campaign
from orchestrator.campaign.store import load_rows
from orchestrator.model.scenario import Scenario


def _sweep(*args, cwd=None, timeout=120):
    return run_cli("-m", "orchestrator.cli", "sweep", *args, timeout=timeout, cwd=cwd)


def _one_line(res, says):
    assert res.returncode == 1, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iqv-sweep: error: "), res.stderr
    assert says in lines[0], lines[0]
    return lines[0]


# 1. the in-process engine refuses what it cannot honour, naming the option


@pytest.mark.parametrize("extra, says", [
    (["--solver", "rk4"], "--solver rk4"),
    (["--rtol", "1e-6"], "--rtol 1e-06"),
    (["--solver", "euler", "--substeps", "4"], "--solver euler"),
    (["--keep-timeseries"], "--keep-timeseries"),
    (["--reference", "{ref}"], "--reference"),
    (["--disturbance", "{ref}"], "--disturbance"),
    (["--map", "{map}"], "--map"),
    (["--alias", "plant.x=x"], "--alias"),
])
def test_inprocess_engine_refuses_options_it_cannot_honour(fmus, tmp_path, extra, says):
    other = tmp_path / "my_reference.fmu"      # a copy under another name: not the paper's reference
    shutil.copy(fmus / "reference.fmu", other)
    mapping = tmp_path / "m.map"
    mapping.write_text("plant.x = x\n")
    extra = [a.format(ref=other, map=mapping) for a in extra]
    out = tmp_path / "o"
    res = _sweep("--engine", "inprocess", "--t-final", "2", "--vary", "x0.psi=0,1", *extra, "--out", str(out), "-q")
    line = _one_line(res, says)
    assert "--engine inprocess cannot honour" in line and "--engine fmu" in line
    assert not out.exists()


def test_inprocess_engine_refuses_a_third_party_plant_even_with_a_vehicle_preset(fmus, tmp_path):
    import zipfile

    foreign = tmp_path / "their_vessel.fmu"     # our plant without our identity: a third-party FMU with our names
    with zipfile.ZipFile(fmus / "cranger.fmu") as zin, zipfile.ZipFile(foreign, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                assert b'<Tool name="iqv-cosim">' in data
                data = data.replace(b'<Tool name="iqv-cosim">', b'<Tool name="someone-else">')
            zout.writestr(item, data)
    res = _sweep("--engine", "inprocess", "--plant", str(foreign), "--vehicle", "cranger", "--t-final", "2",
                 "--vary", "x0.psi=0,1", "--out", str(tmp_path / "o"), "-q")
    _one_line(res, f"--engine inprocess cannot honour --plant {foreign}: not an iqv-cosim plant FMU")
    assert not (tmp_path / "o").exists()


def test_inprocess_refusal_holds_in_the_python_api(fmus, tmp_path):
    camp = Campaign(base=Scenario(t_final=2.0), factors=[make_factor("x0.psi", [0.0, 1.0])])
    with pytest.raises(CampaignError, match="cannot honour --keep-timeseries"):
        run_campaign(camp, tmp_path / "o", engine="inprocess", keep_timeseries=True)
    with pytest.raises(CampaignError, match="cannot honour --solver cvode"):
        run_campaign(Campaign(base=Scenario(solver="cvode"), factors=camp.factors), tmp_path / "o",
                     engine="inprocess")
    assert not (tmp_path / "o").exists()


# 2. a folder holding another campaign


def test_a_folder_holding_another_campaign_is_refused_unless_overwrite(client, tmp_path):
    out = tmp_path / "c"
    a = Campaign(base=Scenario(t_final=2.0), factors=[make_factor("x0.psi", [0.0, 1.0])], engine="inprocess")
    first = run_campaign(a, out, client=client)
    assert len(first) == 2 and (first["status"] == "ok").all()
    rows_before = (out / "cases.jsonl").read_text()
    b = Campaign(base=Scenario(t_final=2.0), factors=[make_factor("x0.psi", [0.0, 0.5, 1.0])], engine="inprocess")
    with pytest.raises(CampaignError, match="holds another campaign.*--overwrite"):
        run_campaign(b, out, client=client)
    c = Campaign(base=Scenario(t_final=3.0), factors=a.factors, engine="inprocess")   # same factors, other base
    with pytest.raises(CampaignError, match=r"another campaign .*base scenario \(t_final\)"):
        run_campaign(c, out, client=client)
    assert (out / "cases.jsonl").read_text() == rows_before          # nothing was touched
    ran = []
    again = run_campaign(a, out, client=client, on_row=ran.append)     # the same campaign resumes
    assert ran == [] and again["key"].tolist() == first["key"].tolist()
    replaced = run_campaign(b, out, client=client, overwrite=True)
    assert len(replaced) == 3 and sorted(replaced["x0.psi"]) == [0.0, 0.5, 1.0]
    assert len(load_rows(out)) == 3 and len((out / "cases.jsonl").read_text().splitlines()) == 3
    assert json.loads((out / "campaign.json").read_text())["definition"]["factors"][0]["levels"] == [0.0, 0.5, 1.0]
    # a folder with files that are not a campaign's
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine\n")
    with pytest.raises(CampaignError, match="not empty and holds no campaign"):
        run_campaign(a, foreign, client=client)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_cli_refuses_another_campaign_in_one_line(fmus, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    manifest = {"campaign": {"name": "other", "design": None, "samples": None, "seed": 0, "nominal_model": "follows",
                             "factors": [{"name": "plant.m13", "kind": "set", "targets": ["plant.m13"],
                                          "levels": [0.0, 12.0], "distribution": None}]}, "engine": "fmu"}
    (out / "campaign.json").write_text(json.dumps(manifest))   # what an earlier (older) iqv-sweep recorded
    (out / "cases.jsonl").write_text("")
    res = _sweep("--t-final", "2", "--vary", "x0.psi=0,1", "--out", str(out), "-q", "--no-plots")
    assert "holds another campaign ('other': factors plant.m13 there, x0.psi here)" in _one_line(res, "--overwrite")


# 3. interrupted by a real signal: rows kept, INCOMPLETE, complete = false, no scratch files left


def _wait_rows(path, n, proc):
    """Wait until the campaign has written ``n`` rows (its ending first fails)."""
    wait_for(lambda: path.is_file() and len(path.read_text().splitlines()) >= n, proc, f"{n} rows in {path}")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_leaves_no_scratch_files_and_marks_the_folder_incomplete(fmus, tmp_path, sig):
    tmp, cwd = tmp_path / "tmp", tmp_path / "cwd"
    tmp.mkdir()
    cwd.mkdir()
    out = cwd / "run"
    # 120 cases: tasks join cases once their time is known, and what is left after the third row must outlast
    # the signal
    cmd = [sys.executable, "-m", "orchestrator.cli", "sweep", "--t-final", "10", "--vary", "x0.psi=-3:3:120",
           "--workers", "2", "--out", str(out), "-q", "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", TMPDIR=str(tmp))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=cwd,
                            start_new_session=True)
    _wait_rows(out / "cases.jsonl", 3, proc)
    children = descendants(proc.pid)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)          # Ctrl-C reaches the process group
    else:
        proc.send_signal(sig)             # kill PID / a batch system: the main process only
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    name = signal.Signals(sig).name
    assert f"stopped by {name}" in err
    assert (out / "INCOMPLETE").read_text().startswith(f"stopped by {name}")
    manifest = json.loads((out / "campaign.json").read_text())
    assert manifest["complete"] is False and manifest["interrupted_by"] == sig
    kept = load_rows(out)
    assert 3 <= len(kept) < 120 and all(r["status"] == "ok" for r in kept.values())
    assert wait_gone(children) == []      # the workers and their nannies end with the campaign
    assert sorted(p.name for p in tmp.iterdir()) == []          # no iqv_fmu_*, iqv_sweep_*, dask-scratch-space
    assert sorted(p.name for p in cwd.iterdir()) == ["run"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not (out / "INCOMPLETE").exists() and json.loads((out / "campaign.json").read_text())["complete"] is True
    assert len(load_rows(out)) == 120 and len((out / "cases.jsonl").read_text().splitlines()) == 120
    assert sorted(p.name for p in tmp.iterdir()) == [] and sorted(p.name for p in cwd.iterdir()) == ["run"]


# 4. limits on cases and workers


@pytest.mark.parametrize("args, says", [
    (["--vary", "x0.psi=0:1:4", "--vary", "plant.m13=0:1:3", "--max-cases", "10"],
     "the campaign has 12 cases (x0.psi 4 x plant.m13 3), more than the limit of 10; --max-cases N raises it"),
    (["--vary", "x0.psi=0:1:100000000"], "100,000,000 points, more than the limit of 1,000,000 cases"),
    (["--vary", "x0.psi=0:1:2000", "--vary", "x0.u=0:1:1000"], "the campaign has 2,000,000 cases"),
    (["--vary", "error.m11=uniform(-0.1,0.1)", "--design", "random", "--samples", "5", "--max-cases", "4"],
     "5 cases (samples 5)"),
    (["--vary", "x0.psi=0,1", "--workers", "0"], "--workers 0: a positive number"),
    (["--vary", "x0.psi=0,1", "--workers", "1000"], "more than 4 per core"),
    (["--vary", "x0.psi=0,1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "with --scheduler"),
    (["--vary", "x0.psi=0,1", "--batch", "0"], "--batch 0"),
])
def test_case_and_worker_limits_are_one_line_before_anything_is_built(fmus, tmp_path, args, says):
    t0 = time.monotonic()
    _one_line(_sweep(*args, "--dry-run", "--out", str(tmp_path / "o")), says)
    assert time.monotonic() - t0 < 60          # refused before the cases were made (a generous bound)


def test_max_cases_raises_the_limit(fmus, tmp_path):
    res = _sweep("--vary", "x0.psi=0:1:4", "--vary", "plant.m13=0:1:3", "--max-cases", "12", "--dry-run", "-q",
                 "--out", str(tmp_path / "o"))
    assert res.returncode == 0, res.stderr
    assert len(res.stdout.splitlines()) == 12


# 5. invalid sweep values are refused before the first case


@pytest.mark.parametrize("vary, says", [
    ("ordering=gauss-seidel,foo", "case 1 (ordering=foo): scenario: ordering must be one of gauss-seidel, jacobi"),
    ("plant.n_substeps=10,1.5", "case 1 (plant.n_substeps=1.5): plant.n_substeps = 1.5: plant.n_substeps is an "
                                "Integer variable"),
    ("controller.anti_windup=0,2.5", "controller.anti_windup = 2.5"),
])
def test_invalid_sweep_values_are_refused_before_the_first_case(fmus, tmp_path, vary, says):
    out = tmp_path / "o"
    _one_line(_sweep("--t-final", "2", "--vary", vary, "--out", str(out), "-q", "--no-plots"), says)
    assert not out.exists()


def test_linked_factor_values_are_checked_too(fmus, tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[base]\nt_final = 2.0\n[factors]\npair = [{h = 0.05, "x0.psi" = 0.0}, {h = -1.0, "x0.psi" = 1.0}]\n')
    out = tmp_path / "o"
    _one_line(_sweep(str(f), "--out", str(out), "-q"), "case 1 (h=-1, x0.psi=1): scenario: h must be > 0, not -1.0")
    f.write_text('[factors]\npair = [{t_final = 2.0, "x0.psi" = 0.0}, {t_final = 0.0, "x0.psi" = 1.0}]\n')
    _one_line(_sweep(str(f), "--out", str(out), "-q"), "t_final must be > 0")
    _one_line(_sweep("--step", "-1", "--vary", "x0.psi=0,1", "--out", str(out), "-q"), "h must be > 0, not -1.0")
    assert not out.exists()


# 6. the manifest, --version, -q, a quiet library call


def test_quiet_run_prints_nothing_and_the_manifest_agrees_with_the_rows(fmus, tmp_path):
    out = tmp_path / "o"
    res = _sweep("--engine", "inprocess", "--t-final", "2", "--vary", "x0.psi=0,1", "--workers", "1",
                 "--out", str(out), "-q")
    assert res.returncode == 0, res.stderr
    assert res.stdout == "" and res.stderr == ""
    manifest = json.loads((out / "campaign.json").read_text())
    compiled = [r["compiled"] for r in load_rows(out).values()]
    assert len(compiled) == 2 and len(set(compiled)) == 1
    numba = manifest["versions"]["numba"]
    assert numba.startswith("not used") is (not compiled[0]), (numba, compiled)
    assert (out / "plots" / "RMS_e.png").is_file() and manifest["complete"] is True


def test_version_names_iqv_sweep():
    from orchestrator import __version__

    res = _sweep("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"iqv-sweep {__version__}"


def test_run_campaign_is_quiet_by_default(client, tmp_path, capfd):
    camp = Campaign(base=Scenario(t_final=2.0), factors=[make_factor("x0.psi", [0.0, 1.0])], engine="inprocess")
    capfd.readouterr()
    run_campaign(camp, tmp_path / "o", client=client)
    assert capfd.readouterr() == ("", "")
    run_campaign(camp, tmp_path / "p", client=client, progress=True)
    assert "2/2 cases" in capfd.readouterr().err


# 7. units and legends of the maps


def _xlabel(fig, ax):
    """An axes' x label, or the figure's one x label of a row of heatmaps."""
    sup = getattr(fig, "_supxlabel", None)
    return ax.get_xlabel() or (sup.get_text() if sup is not None else "")


def _ylabel(ax):
    """An axes' y label, or that of the axes it shares y with (a row of heatmaps labels the first only)."""
    return ax.get_ylabel() or next((a.get_ylabel() for a in ax.get_shared_y_axes().get_siblings(ax)
                                    if a.get_ylabel()), "")


def _check_axes(fig):
    row_legend = {t.get_text() for leg in fig.legends for t in leg.get_texts()}
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            assert "[" in ax.get_ylabel() and ax.get_ylabel().rstrip().endswith("]"), ax.get_ylabel()
            continue
        for label in (_xlabel(fig, ax), _ylabel(ax)):
            assert label and "[" in label and "]" in label, label
        series = [ln for ln in ax.get_lines() if len(ln.get_xdata()) and not ln.get_label().startswith("_")]
        if len(ax.get_lines()) + len(ax.collections) > 1:
            assert ax.get_legend() is not None or row_legend, ax.get_title()
            shown = {t.get_text() for t in ax.get_legend().get_texts()} if ax.get_legend() else row_legend
            assert {ln.get_label() for ln in series} <= shown


def test_every_map_has_units_on_its_axes_and_a_legend(client, tmp_path):
    from orchestrator.campaign.plot import campaign_figures

    line = Campaign(base=Scenario(t_final=2.0), engine="inprocess",
                    factors=[make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]), make_factor("plant.m13", [0, 12])])
    heat = Campaign(base=Scenario(t_final=2.0), engine="inprocess",
                    factors=[make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]), make_factor("x0.psi", [0, 1]),
                             make_factor("h", [0.05, 0.1])])
    ecdf = Campaign(base=Scenario(t_final=2.0), engine="inprocess", design="random", samples=3,
                    factors=[make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]),
                             make_factor("error.m11", "uniform(-0.1, 0.1)")])
    labels = {}
    for name, camp in (("line", line), ("heat", heat), ("ecdf", ecdf)):
        run_campaign(camp, tmp_path / name, client=client)
        figs = campaign_figures(tmp_path / name)
        assert figs
        for _, fig in figs:
            _check_axes(fig)
            labels[name] = [_xlabel(fig, a) for a in fig.axes]
    assert "plant.m13 [kg.m]" in labels["line"]                        # the unit the plant FMU states
    assert "initial heading ψ0 [rad]" in labels["heat"]
    assert labels["ecdf"][0].startswith("MIAC_tau [N+N.m]")


# 8. types in a campaign file


@pytest.mark.parametrize("text, says", [
    ('[campaign]\nname = 5\n[factors]\n"x0.psi" = [0, 1]\n', "[campaign] name must be a string, not 5"),
    ('[campaign]\nsamples = "10"\n[factors]\n"x0.psi" = [0, 1]\n', "[campaign] samples must be an integer, not '10'"),
    ('[campaign]\nkeep_timeseries = "yes"\n[factors]\n"x0.psi" = [0, 1]\n', "keep_timeseries must be true or false"),
    ('[factors]\n"x0.psi" = {start = 0, stop = 1, num = "3"}\n',
     "num must be an integer (num = 16), not '3' (a string)"),
    ('[factors]\n"x0.psi" = true\n', "factor 'x0.psi': expected numbers"),
    ('[factors]\ncontroller = ["bsiqv.fmu", 2]\n', "expected a name (a string), not 2 (an integer)"),
    ('[factors]\n"x0.psi" = [0, 1979-05-27]\n', "expected a number, not datetime.date(1979, 5, 27)"),
    ('campaign = 3\n[factors]\n"x0.psi" = [0, 1]\n', "[campaign] must be a table"),
])
def test_campaign_file_types_are_one_line(fmus, tmp_path, text, says):
    f = tmp_path / "c.toml"
    f.write_text(text)
    _one_line(_sweep(str(f), "--out", str(tmp_path / "o"), "--dry-run"), says)


def test_a_second_sweep_into_a_folder_being_written_is_refused(fmus, tmp_path):
    out = tmp_path / "run"
    cmd = ["--t-final", "60", "--vary", "x0.psi=-3:3:8", "--workers", "1", "--out", str(out), "-q", "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    first = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "sweep", *cmd], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    _wait_rows(out / "cases.jsonl", 1, first)
    # the first sweep holds the folder while stopped (it could otherwise finish its cases before the second starts)
    os.kill(first.pid, signal.SIGSTOP)
    try:
        second = _sweep(*cmd)                               # was: both ran the same cases into one table
    finally:
        os.kill(first.pid, signal.SIGCONT)
    _one_line(second, f"output folder {out} is being written by another run")
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert len(load_rows(out)) == 8 and len((out / "cases.jsonl").read_text().splitlines()) == 8
    assert not (out / ".iqv-run.lock").exists()             # nothing of the lock stays behind


@pytest.mark.parametrize("args, says", [
    (("--vary", "x0.psi=0:360:3"), "factor 'x0.psi' (2 of 3 cases): |psi0| = 360 rad is more than 2 pi"),
    (("--vary", "model_error=0:20:3"), "factor 'model_error' (2 of 3 cases), e.g. 20"),
    (("--x0", "0.7,0.7,112.5,0,0,0", "--vary", "plant.m13=0,1"), "base x0 (2 of 2 cases): |psi0| = 112.5 rad"),
])
def test_a_campaign_gives_the_value_warnings_of_a_single_run(fmus, tmp_path, args, says):
    res = _sweep("--engine", "inprocess", "--t-final", "0.2", *args, "--out", str(tmp_path / "c"), "-q")
    assert res.returncode == 0, res.stderr
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("iqv-sweep: warning:")]
    assert len(warned) == 1 and says in warned[0], res.stderr


@pytest.mark.parametrize("vary, says", [
    ("error.m99=0,0.1", "factor 'error.m99': the plant cranger.fmu has no parameter 'm99'"),
    ("scale:plant.m12=1,2", "factor 'scale:plant.m12': the plant cranger.fmu has no parameter 'm12' with a start "
                            "value (did you mean"),
])
def test_a_scale_or_error_factor_on_a_parameter_the_plant_lacks_names_it(fmus, tmp_path, vary, says):
    out = tmp_path / "c"
    res = _sweep("--engine", "inprocess", "--t-final", "0.2", "--vary", vary, "--out", str(out), "-q")
    assert res.returncode == 1 and says in _one_line(res, says)
    assert not (out / "results.parquet").exists()
