"""Several runs in one figure (iqv-compare) and the account of a run from its own data (the README's paragraph)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import run_cli

from orchestrator.results.compare import compare_figure, read_run
from orchestrator.results.plots import panel_title
from orchestrator.results.stamp import read_stamp
from orchestrator.results.story import input_episodes, run_story


def _run(tmp_path, name, *args):
    out = tmp_path / name
    res = run_cli("-m", "orchestrator.cli", "cosim", "--t-final", "4", "--out", str(out), "--no-plots", "-q", *args)
    assert res.returncode == 0, res.stderr
    return out


def test_iqv_compare_overlays_run_folders_north_up_with_one_colour_each(fmus, tmp_path):
    a = _run(tmp_path, "a", "--controller", "bsiqv.fmu")
    b = _run(tmp_path, "b", "--controller", "gismc.fmu")
    png = tmp_path / "cmp.png"
    res = run_cli("-m", "orchestrator.cli", "compare", str(a), str(b), "--labels", "BS-IQV,GISMC", "--out", str(png))
    assert res.returncode == 0 and png.is_file() and read_stamp(png), res.stderr
    runs = [(lbl, read_run(f)[0]) for lbl, f in (("BS-IQV", a), ("GISMC", b))]
    fig = compare_figure(runs, "t", {"tau_u_max": 120.0, "tau_r_max": 32.0})
    path = next(ax for ax in fig.axes if panel_title(ax).startswith("path"))
    assert (path.get_xlabel(), path.get_ylabel(), path.get_aspect()) == ("E [m]", "N [m]", 1.0)
    for lbl, d in runs:  # East along x, North along y
        ln = next(ln for ln in path.get_lines() if ln.get_label() == lbl)
        assert np.array_equal(ln.get_xdata(), d["y"]) and np.array_equal(ln.get_ydata(), d["x"])
    for ax in fig.axes[1:]:
        assert {"BS-IQV", "GISMC"} <= {t.get_text() for t in ax.get_legend().get_texts()}
    res = run_cli("-m", "orchestrator.cli", "compare", str(tmp_path / "nothing"), "--out", str(png))
    assert res.returncode == 1 and "no timeseries.csv" in res.stderr


def test_input_episodes_and_the_story_of_a_run_with_a_second_manoeuvre():
    t = np.arange(0.0, 40.0 + 0.025, 0.05)
    tau_r = np.where((t > 0) & (t <= 5.0), -32.0, np.where((t > 20.0) & (t <= 22.0), 32.0, 3.0))
    eps = input_episodes(t, tau_r, 32.0)
    assert [(round(e.start, 6), round(e.end, 6)) for e in eps] == [(0.0, 5.0), (20.0, 22.0)]
    psi = np.where(t < 5.0, math.radians(17.0) + t * math.radians(40.0), math.radians(217.0))
    data = {"time": t, "psi": psi, "xd_dot": np.full_like(t, 0.1), "yd_dot": np.full_like(t, 0.1),
            "tau_r_applied": tau_r, "tau_r_demand": tau_r * 5.0, "r": np.where(t > 20.0, 0.5, 0.0),
            "w2_hat": t * 2.0}
    story = run_story(data, {"settling_time": 23.5, "settling_band": 0.1}, {"tau_r_max": 32.0})
    text = " ".join(story)
    assert "starts at ψ0 = 17.0°" in text and "turns by 200°" in text and "clockwise, to starboard" in text
    assert "stern first" in text
    assert "for 7.0 s in 2 episodes: 0–5 s, 20–22 s" in text and "5 × the limit" in text
    assert "From 20 s on a second manoeuvre" in text and "29°/s" in text
    assert "ŵ2 from 0 to 80" in text and "settling band for good at 23.5 s" in text


@pytest.mark.parametrize("law", ["bsiqv", "gismc", "adsmc"])
def test_the_law_reports_its_unsaturated_demand_and_commands_it_clipped(law):
    from orchestrator.campaign.inprocess_engine import inprocess_inputs
    from orchestrator.cosim.inprocess import simulate_inprocess
    from orchestrator.cosim.plan import plan_scenario
    from orchestrator.model.scenario import Scenario

    b = inprocess_inputs(plan_scenario(Scenario(plant="cranger.fmu", controller=f"{law}.fmu", t_final=30.0,
                                                x0=(0.7, 0.7, 2.0, 0.0, 0.0, 0.0)), build_missing=False))
    d = simulate_inprocess(b.plant, b.law, b.trajectory, b.t_final, b.h, b.x0, b.n_substeps, b.disturbance_scale,
                           b.s23, b.ordering)
    for key, lim in (("tau_u", 120.0), ("tau_r", 32.0)):
        assert np.array_equal(d[key], np.clip(d[f"{key}_demand"], -lim, lim))
    if law == "bsiqv":  # from this start BS-IQV's demand goes beyond its limits: a plain clip would hide it
        assert np.max(np.abs(d["tau_r_demand"])) > 32.0 and np.max(np.abs(d["tau_r"])) == 32.0
