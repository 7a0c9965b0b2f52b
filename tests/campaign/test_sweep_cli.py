"""iqv-sweep after a review: the defects a reviewer reproduced, each refused or drawn as it should be.

Each test here failed on the code before its fix (checked by running it against that code): the
heatmaps' psi0 mark, ``--metric`` checks, an ``--out`` that is a file, an incomplete campaign's plots,
the plot sub-parser's refusals and abbreviations, a missing ``--out``, an unreachable scheduler, the
factor named in a bad variable, distributions without a design, ``--seed`` on a grid, Sobol's warning,
the factor names in ``--help``.
"""

from __future__ import annotations

import json
import math
import shutil

import pytest
from helpers import run_cli

from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.campaign.factors import classify
from orchestrator.cli.sweep import main
from orchestrator.model.scenario import Scenario
from orchestrator.paper.start import calibrated_psi0

PSI = "-pi:pi:3"
GAINS = [0.8, 1.2]
N_CASES = 3 * len(GAINS)


def _sweep(*args, timeout=120):
    return run_cli("-m", "orchestrator.cli", "sweep", *args, timeout=timeout)


def _one_line(err: str, prefix: str = "iqv-sweep: error: ") -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix), err
    assert "Traceback" not in err and "Error: " not in err.replace("iqv-sweep: error: ", ""), err
    return lines[0]


@pytest.fixture(scope="module")
def heading_gain(fmus, tmp_path_factory):
    """A real 3 x 2 campaign (x0.psi x controller.k, bsiqv, in-process engine) in a folder of its own."""
    out = tmp_path_factory.mktemp("review") / "heading_gain"
    camp = Campaign(base=Scenario(t_final=10.0), engine="inprocess", name="heading_gain",
                    factors=[make_factor("x0.psi", PSI), make_factor("controller.k", GAINS)])
    table = run_campaign(camp, out, workers=1)
    assert len(table) == N_CASES and set(table["controller"]) == {"bsiqv"}
    return out


def _figure(folder, metric="RMS_e"):
    from orchestrator.campaign.plot import campaign_figures

    figs = [fig for path, fig in campaign_figures(folder, [metric]) if path.stem == metric]
    assert len(figs) == 1
    return figs[0]


# 1. the heatmap marks the start every case without an x0 uses: the controller's calibrated psi0


def test_heatmap_marks_the_controllers_calibrated_psi0(heading_gain):
    fig = _figure(heading_gain)
    (ax,) = [a for a in fig.axes if a.get_title() == "bsiqv"]
    marks = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert len(marks) == 1, [m.get_label() for m in marks]
    x = marks[0].get_xdata()
    cal = calibrated_psi0("bsiqv")
    assert cal is not None and abs(cal - math.pi / 4) > 0.1   # the old (wrong) mark was at pi/4
    assert x[0] == pytest.approx(cal, abs=1e-12) and x[1] == pytest.approx(cal, abs=1e-12)
    assert "calibrated" in marks[0].get_label()


# 2. --metric: an unknown or non-numeric column is refused, naming the numeric metrics


@pytest.mark.parametrize("metric, says", [("bogus", "is not in the table"),
                                          ("status", "is not a numeric column")])
def test_plot_refuses_an_unknown_or_non_numeric_metric(heading_gain, capsys, metric, says):
    assert main(["plot", str(heading_gain), "--metric", metric]) == 1
    line = _one_line(capsys.readouterr().err)
    assert says in line and f"'{metric}'" in line
    assert "numeric metrics: RMS_e, MIAC_tau" in line and line.endswith(", ...")


def test_plot_takes_a_numeric_metric_that_is_not_a_default(heading_gain, capsys):
    assert main(["plot", str(heading_gain), "--metric", "MIA_xe"]) == 0
    assert (heading_gain / "plots" / "MIA_xe.png").is_file()


# 3. --out naming a file


def test_out_that_is_a_file_is_one_line(fmus, tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("mine\n")
    code = main(["--engine", "inprocess", "--t-final", "2", "--vary", "x0.psi=0,1", "--out", str(target), "-q"])
    assert code == 1
    line = _one_line(capsys.readouterr().err)
    assert line == f"iqv-sweep: error: output folder {target} is a file; choose another --out"
    assert target.read_text() == "mine\n"


# 4. an interrupted campaign's maps say so, with the real counts


def test_plot_of_an_incomplete_campaign_says_so(heading_gain, tmp_path, capsys):
    import pandas as pd

    folder = tmp_path / "cut"
    shutil.copytree(heading_gain, folder)
    kept = 2     # as a run stopped after two cases leaves it: two rows, INCOMPLETE, complete false
    table = pd.read_parquet(folder / "results.parquet").iloc[:kept]
    table.to_parquet(folder / "results.parquet", index=False)
    (folder / "INCOMPLETE").write_text("stopped by SIGINT with 2 of 6 case(s) finished\n")
    manifest = json.loads((folder / "campaign.json").read_text())
    manifest["complete"] = False
    (folder / "campaign.json").write_text(json.dumps(manifest))
    says = f"INCOMPLETE: {kept} of {N_CASES} cases"
    assert says in _figure(folder)._suptitle.get_text()
    assert main(["plot", str(folder)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line for line in out if "INCOMPLETE" in line] == [
        f"iqv-sweep: {folder} is an interrupted campaign ({says}); the maps show those cases only"]
    assert "INCOMPLETE" not in _figure(heading_gain)._suptitle.get_text()   # a finished one does not


# 5. the plot sub-parser refuses in one line; no parser takes abbreviations


@pytest.mark.parametrize("argv, says", [
    (["plot"], "the following arguments are required: dir"),
    (["plot", "D", "extra"], "unrecognized arguments: extra"),
    (["plot", "D", "--bogus"], "unrecognized arguments: --bogus"),
    (["plot", "D", "--metr", "RMS_e"], "unrecognized arguments: --metr"),
    (["--h", "3"], "unrecognized arguments: --h"),
    (["--overw", "--vary", "x0.psi=0,1", "--out", "D", "--dry-run"], "unrecognized arguments: --overw"),
])
def test_parser_refusals_are_one_line_and_take_no_abbreviation(capsys, argv, says):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    prog = "iqv-sweep plot" if argv[0] == "plot" else "iqv-sweep"
    line = _one_line(captured.err, f"{prog}: error: ")
    assert says in line and captured.out == ""      # --h did not print the help


# 6. a missing --out is a malformed command line (exit status 2)


def test_missing_out_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--vary", "x0.psi=0,1", "--t-final", "5"])
    assert exc.value.code == 2
    assert "--out DIR is required" in _one_line(capsys.readouterr().err)


# 7. an unreachable scheduler leaves no folder (and does not mark an existing one)


@pytest.mark.parametrize("exists", [False, True])
def test_unreachable_scheduler_touches_no_folder(fmus, tmp_path, capsys, monkeypatch, exists):
    from orchestrator.campaign import engine

    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", 1)
    out = tmp_path / "D"
    if exists:
        out.mkdir()
    code = main(["--engine", "inprocess", "--t-final", "2", "--vary", "x0.psi=0,1", "--scheduler", "tcp://127.0.0.1:1",
                 "--out", str(out), "-q"])
    assert code == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in _one_line(capsys.readouterr().err)
    assert out.is_dir() == exists
    assert not exists or list(out.iterdir()) == []


# 8. a variable the component does not have is named by the factor that sets it


def test_unknown_variable_names_the_factor(fmus, capsys):
    assert main(["--vary", "controller.kk=1,2", "--t-final", "5", "--out", "D", "--dry-run"]) == 1
    line = _one_line(capsys.readouterr().err)
    assert "factor 'controller.kk'" in line and "no variable 'kk'" in line and "--set" not in line


# 9. a distribution without a design


def test_distribution_without_design_says_what_to_add(capsys):
    assert main(["--vary", "controller.k=uniform(0,1)", "--t-final", "5", "--out", "D", "--dry-run"]) == 1
    line = _one_line(capsys.readouterr().err)
    assert "a distribution (controller.k) needs --design random|lhs|sobol and --samples N" in line


# 10. --seed on a grid is refused (as --samples is); on a random design it is taken


def test_seed_on_a_grid_is_refused(capsys):
    assert main(["--vary", "x0.psi=0,1", "--seed", "3", "--t-final", "5", "--out", "D", "--dry-run"]) == 1
    assert "seed is for random designs" in _one_line(capsys.readouterr().err)


def test_seed_on_a_random_design_is_taken(fmus, capsys):
    argv = ["--vary", "controller.k=uniform(0.5,1)", "--design", "random", "--samples", "2", "--t-final", "5",
            "--out", "D", "--dry-run", "-q"]
    assert main([*argv, "--seed", "3"]) == 0
    a = capsys.readouterr().out
    assert main([*argv, "--seed", "4"]) == 0
    b = capsys.readouterr().out
    assert len(a.splitlines()) == 2 and a != b     # the seed changes the draws


# 11. Sobol with samples not a power of two: one warning line of ours


def test_sobol_warning_is_one_line(fmus):
    res = _sweep("--vary", "controller.k=uniform(0.5,1)", "--design", "sobol", "--samples", "5", "--t-final", "5",
                 "--out", "D", "--dry-run", "-q")
    assert res.returncode == 0, res.stderr
    line = _one_line(res.stderr, "iqv-sweep: warning: ")
    assert "power of 2" in line and "samples = 5" in line and "UserWarning" not in res.stderr
    assert len(res.stdout.splitlines()) == 5
    quiet = _sweep("--vary", "controller.k=uniform(0.5,1)", "--design", "sobol", "--samples", "4", "--t-final", "5",
                   "--out", "D", "--dry-run", "-q")
    assert quiet.returncode == 0 and quiet.stderr == ""


# 12. --help lists every factor name the parser takes


def test_help_lists_every_factor_name(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    vary = text[text.index("--vary NAME=VALUES a factor: NAME ="):]
    vary = vary[:vary.index("; VALUES")]
    names = [n.strip() for n in vary.split("NAME = ", 1)[1].split(", ")]
    for want in ("x0.x", "x0.y", "x0.psi", "x0.u", "x0.v", "x0.r", "reference.X", "t_final", "ordering", "h",
                 "model_error", "error.X", "plant.X", "controller.X", "disturbance.X", "plant", "controller",
                 "trajectory", "nominal_model", "scale:plant.A,plant.B"):
        assert want in names, (want, names)
    for name in names:   # and every listed name is one the factor parser takes
        classify(name.replace(".X", ".m11").replace("plant.A,plant.B", "plant.m13,plant.m23"))


def test_seed_on_a_grid_in_a_campaign_file_is_refused(tmp_path):
    from orchestrator.campaign import CampaignError, load_campaign

    path = tmp_path / "grid.toml"
    path.write_text('[campaign]\nseed = 3\n\n[factors]\n"x0.psi" = [0, 1]\n')
    with pytest.raises(CampaignError, match=r"\[campaign\] seed is for random designs"):
        load_campaign(path)
    path.write_text('[campaign]\nseed = 3\nsamples = 2\n\n[factors]\n"controller.k" = {uniform = [0.5, 1]}\n')
    assert load_campaign(path).seed == 3
