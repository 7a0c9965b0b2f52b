"""The figures: the panels the issue names, read back from the matplotlib objects (labels, data, limits; no pixels).

The data are either built by hand with a known answer (a vessel going stern first along a straight
path, commands beyond the limits) or a real closed loop run in-process (no FMI).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex

from orchestrator.errors import ScenarioError
from orchestrator.results import plots
from orchestrator.results.animate import check_format, write_animation, writer_available
from orchestrator.results.plots import PANELS, Annotation, FigureOptions, hull_outline, overview_figure, panel_figure

H = 0.05
LIMITS = dict(tau_u_max=120.0, tau_r_max=32.0, settling_band=0.1)


def stern_first(T: float = 40.0) -> dict[str, np.ndarray]:
    """A vessel on a straight path at heading atan2(0.1, 0.2), turning 180 deg in 10 s: then stern first."""
    t = np.arange(0.0, T + H / 2, H)
    tangent = math.atan2(0.1, 0.2)
    psi = tangent + math.pi * np.minimum(t / 10.0, 1.0)
    d = {"time": t, "x": 0.2 * t + 0.05, "y": 0.1 * t - 0.02, "psi": psi, "x_d": 0.2 * t, "y_d": 0.1 * t,
         "xd_dot": np.full_like(t, 0.2), "yd_dot": np.full_like(t, 0.1),
         "u": -0.22 * np.ones_like(t), "v": 0.01 * np.sin(t), "r": np.where(t < 10.0, math.pi / 10.0, 0.0),
         "tau_u": 150.0 * np.sin(0.5 * t), "tau_r": 40.0 * np.sin(t)}
    d["tau_u_applied"] = np.concatenate([[0.0], np.clip(d["tau_u"][:-1], -120.0, 120.0)])
    d["tau_r_applied"] = np.concatenate([[0.0], np.clip(d["tau_r"][:-1], -32.0, 32.0)])
    for k, s in (("K1", 1.0), ("K2", 0.5), ("K3", 0.25)):
        d[k] = s * (1.0 + np.cos(t))
    d["K"] = d["K1"] + d["K2"] + d["K3"]
    d["delta_zeta1"], d["delta_zeta2"] = 0.01 * np.sin(t), 0.02 * np.cos(t)
    return d


def by_ylabel(fig) -> dict[str, object]:
    return {ax.get_ylabel(): ax for ax in fig.axes if ax.get_ylabel()}


def line(ax, label: str):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, [ln.get_label() for ln in ax.get_lines()]
    return found[0]


def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


# -- the hull outline ----------------------------------------------------------------------------------

@pytest.mark.parametrize("psi, bow", [(0.0, (0.0, 1.0)), (math.pi / 2, (1.0, 0.0)), (math.pi, (0.0, -1.0)),
                                      (-math.pi / 2, (-1.0, 0.0)), (math.pi / 4, (math.sqrt(0.5), math.sqrt(0.5)))])
def test_the_hull_bow_points_along_the_heading_from_north(psi, bow):
    L = 2.0
    hull = hull_outline(np.array([10.0]), np.array([5.0]), np.array([psi]), L)[0]     # (E, N) vertices
    # the bow is vertex 0, half a length ahead of the centre: North for psi = 0, East for psi = pi/2
    assert hull[0] == pytest.approx((5.0 + L / 2 * bow[0], 10.0 + L / 2 * bow[1]), abs=1e-12)
    # the stern is square: its two corners are a beam apart and a half length behind
    stern = hull[2:4].mean(axis=0)
    assert stern == pytest.approx((5.0 - L / 2 * bow[0], 10.0 - L / 2 * bow[1]), abs=1e-12)


# -- the overview and its panels -----------------------------------------------------------------------

def test_path_panel_is_north_up_east_right_with_equal_axes_and_hulls():
    d = stern_first()
    fig = overview_figure(d, Annotation("title", "caption", (), **LIMITS))
    ax = next(a for a in fig.axes if plots.panel_title(a) == PANELS["path"].title)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("E [m]", "N [m]")
    assert ax.get_aspect() == 1.0 and not ax.xaxis_inverted() and not ax.yaxis_inverted()
    actual, desired = line(ax, "actual"), line(ax, "desired")
    assert np.array_equal(actual.get_xdata(), d["y"]) and np.array_equal(actual.get_ydata(), d["x"])
    assert np.array_equal(desired.get_xdata(), d["y_d"]) and np.array_equal(desired.get_ydata(), d["x_d"])
    start, end = line(ax, "start"), line(ax, "end")
    assert (start.get_xdata()[0], start.get_ydata()[0]) == (d["y"][0], d["x"][0])
    assert (end.get_xdata()[0], end.get_ydata()[0]) == (d["y"][-1], d["x"][-1])
    (hulls,) = ax.collections
    spacing = plots.hull_spacing(40.0)
    assert spacing == 5.0 and len(hulls.get_paths()) == int(40.0 / spacing) + 1
    assert hulls.get_label() == "hull every 5 s (bow pointed; not to scale)"
    # after the turn the bows point against the direction of travel (stern first)
    travel = np.array([0.1, 0.2]) / math.hypot(0.1, 0.2)                 # (E, N)
    for path in hulls.get_paths()[3:]:
        v = path.vertices[:5]
        bow_dir = v[0] - v[2:4].mean(axis=0)
        assert np.dot(bow_dir, travel) / np.linalg.norm(bow_dir) == pytest.approx(-1.0, abs=1e-9)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= d["y"].min() and x1 >= d["y"].max() and y0 <= d["x"].min() and y1 >= d["x"].max()


def test_heading_panel_psi_and_tangent_unwrapped_together_and_the_offset_continuous_on_the_stern_branch():
    d = stern_first()
    fig = overview_figure(d, Annotation(**LIMITS))
    axes = by_ylabel(fig)
    ax, off = axes["heading [deg]"], axes["offset [deg]"]
    psi = line(ax, r"$\psi$ (heading)").get_ydata()
    psi_d = line(ax, r"$\psi_d$ (path tangent)").get_ydata()
    assert psi_d == pytest.approx(math.degrees(math.atan2(0.1, 0.2)))
    o = line(off, r"$\psi-\psi_d$").get_ydata()
    assert np.isfinite(o).all() and np.max(np.abs(np.diff(o))) < 5.0   # continuous: no break, no wrap
    assert psi - psi_d == pytest.approx(o)                               # the two curves part by the offset only
    assert o[-1] == pytest.approx(180.0) and o[0] == pytest.approx(0.0)  # on the stern-first branch, 0 -> 180
    lo, hi = off.get_ylim()
    assert lo < 0.0 and hi > 270.0 and off.get_xlabel() == "t [s]"
    assert any("stern first" in t for t in legend_texts(off))


def test_the_offset_of_a_run_that_turns_through_the_wrap_stays_continuous():
    # psi - psi_d runs from 170 deg through 180 to 200 (= -160 wrapped): one line, centred on 180
    d = stern_first()
    t = d["time"]
    d["psi"] = math.atan2(0.1, 0.2) + np.radians(170.0 + 30.0 * t / t[-1])
    fig = overview_figure(d, Annotation(**LIMITS))
    o = line(by_ylabel(fig)["offset [deg]"], r"$\psi-\psi_d$").get_ydata()
    assert o[0] == pytest.approx(170.0) and o[-1] == pytest.approx(200.0) and np.max(np.abs(np.diff(o))) < 1.0


def test_inputs_demand_commanded_and_applied_each_on_its_own_axis_with_named_limits():
    d = stern_first()
    d["tau_u_demand"], d["tau_r_demand"] = 1.5 * d["tau_u"], 10.0 * d["tau_r"]
    d["f_u"], d["f_v"], d["f_r"] = (np.full_like(d["time"], v) for v in (15.0, 3.0, 1.0))
    fig = overview_figure(d, Annotation(**LIMITS))
    axes = by_ylabel(fig)
    ax_u, ax_r = axes[r"$\tau_u$ [N]"], axes[r"$\tau_r$ [N·m]"]
    for ax, name, lim in ((ax_u, "tau_u", 120.0), (ax_r, "tau_r", 32.0)):
        assert line(ax, "commanded").get_ydata() == pytest.approx(d[name][:-1])
        assert line(ax, "applied").get_ydata() == pytest.approx(d[f"{name}_applied"][1:])
        demand = next(ln for ln in ax.get_lines() if ln.get_label().startswith("demand (unsaturated)"))
        assert demand.get_ydata() == pytest.approx(d[f"{name}_demand"][:-1])
        assert f"limit ±{lim:g}" in legend_texts(ax)
        lo, hi = ax.get_ylim()
        assert lo <= -lim and hi >= lim
        limits = [ln for ln in ax.get_lines() if to_hex(ln.get_color()) == to_hex("C3")]
        assert sorted(ln.get_ydata()[0] for ln in limits) == [-lim, lim]
    # a demand far beyond the limit does not flatten the applied torque: the axis stops at 1.6 x the limit, said so
    assert ax_r.get_ylim()[1] == pytest.approx(1.1 * 1.6 * 32.0)
    assert any(t.startswith("demand (unsaturated), peak ") for t in legend_texts(ax_r))  # its peak, off the axis
    # the disturbance is drawn, in the units of its axis
    assert line(ax_u, "$f_u$ (disturbance)") and line(ax_r, "$f_r$ (disturbance)")
    # N and N m never share an axis
    assert [a for a in fig.axes if "[N]" in a.get_ylabel() and "N·m" in a.get_ylabel()] == []


def test_an_input_axis_is_scaled_to_the_data_and_names_a_limit_off_scale():
    # ROPOS-like: limits of 1600 and a torque of +-50 N m: the axis follows the data, the limit stays named
    d = stern_first()
    d["tau_r"] = 50.0 * np.sin(d["time"])
    d["tau_r_applied"] = np.concatenate([[0.0], d["tau_r"][:-1]])
    fig = overview_figure(d, Annotation(tau_u_max=1600.0, tau_r_max=1600.0, settling_band=0.1))
    ax_r = by_ylabel(fig)[r"$\tau_r$ [N·m]"]
    assert ax_r.get_ylim()[1] == pytest.approx(55.0, rel=1e-3)
    assert "limit ±1600 (off scale)" in legend_texts(ax_r)


def test_no_legend_covers_the_data_area_of_its_axes():
    d = stern_first()
    d["f_u"], d["f_v"], d["f_r"] = (np.full_like(d["time"], v) for v in (15.0, 3.0, 1.0))
    for fig in [overview_figure(d, Annotation("t", "c", (), **LIMITS))] + [panel_figure(k, d) for k in PANELS]:
        renderer = FigureCanvasAgg(fig).get_renderer()
        for ax in fig.axes:
            leg = ax.get_legend()
            if leg is None or not ax.axison:
                continue
            box, area = leg.get_window_extent(renderer), ax.get_window_extent(renderer)
            assert box.y0 >= area.y1 - 1.0, (plots.panel_title(ax), ax.get_ylabel())


def test_every_axis_has_units_and_angles_are_in_degrees():
    d = stern_first()
    fig = overview_figure(d, Annotation(**LIMITS))
    drawn = [a for a in fig.axes if a.axison]
    assert len(drawn) == sum(p.n_axes for p in PANELS.values()) == 10
    for ax in drawn:
        assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), ax.get_ylabel()
    axes = by_ylabel(fig)
    assert line(axes["yaw rate [deg/s]"], "$r$ (yaw rate)").get_ydata() == pytest.approx(np.degrees(d["r"]))
    assert set(axes) >= {"velocity [m/s]", "position error [m]", "kinetic energy [J]", "quasi-velocity error [m/s]"}
    assert "settling band 0.1 m" in legend_texts(axes["position error [m]"])
    bottoms = {a.get_xlabel() for a in drawn if a.get_xlabel()}
    assert bottoms == {"t [s]", "E [m]"}


def test_title_caption_and_warnings_are_on_the_overview():
    note = Annotation("cranger / bsiqv / linear: 80 s", "differs from the paper's case: ordering jacobi",
                      ("tau_r command chatters for 51 s", "not settled"), **LIMITS)
    texts = [t.get_text() for t in overview_figure(stern_first(), note).texts]
    assert texts[:2] == [note.title, note.caption]
    assert "warning: tau_r command chatters for 51 s" in texts and "warning: not settled" in texts


def test_panels_without_their_columns_are_left_out():
    d = {k: v for k, v in stern_first().items() if k not in ("K", "K1", "K2", "K3", "delta_zeta1", "delta_zeta2")}
    assert plots.available_panels(d) == ["path", "heading", "errors", "velocities", "inputs"]
    fig = overview_figure(d)
    assert sum(a.axison for a in fig.axes) == 8


@pytest.mark.parametrize("key", list(PANELS))
def test_each_panel_figure_has_its_title_and_axes(key):
    fig = panel_figure(key, stern_first(), Annotation("run", "caption", **LIMITS))
    assert len(fig.axes) == PANELS[key].n_axes
    assert plots.panel_title(fig.axes[0]) == PANELS[key].title
    assert [t.get_text() for t in fig.texts] == ["run", "caption"]


def test_write_figures_formats_resolution_and_panels(tmp_path):
    from PIL import Image

    d = stern_first()
    files = plots.write_figures(d, tmp_path / "png", Annotation(**LIMITS))
    assert [f.name for f in files] == ["overview.png"]
    with Image.open(files[0]) as im:
        assert im.size == (16 * 150, int(10.5 * 150)) and im.info["dpi"][0] == pytest.approx(150, abs=0.5)
    files = plots.write_figures(d, tmp_path / "all", Annotation(**LIMITS), FigureOptions("svg", panels=True))
    assert sorted(f.name for f in files) == sorted(["overview.svg"] + [f"{p.stem}.svg" for p in PANELS.values()])
    assert all(f.read_text().lstrip().startswith("<?xml") for f in files)
    (pdf,) = plots.write_figures(d, tmp_path / "pdf", options=FigureOptions("pdf"))
    assert pdf.read_bytes()[:5] == b"%PDF-"
    with pytest.raises(ValueError, match="figure format 'jpg'"):
        FigureOptions("jpg")


def test_a_real_closed_loop_draws_every_panel():
    from controller_fmu.bsiqv import Law
    from controller_fmu.laws import gain_preset
    from orchestrator.cosim.inprocess import simulate_inprocess
    from plant_fmu.vehicles import load_vehicle

    p = load_vehicle("cranger")
    d = simulate_inprocess(p, Law(p, gain_preset("bsiqv", "cranger", "linear")), "linear", 20.0)
    fig = overview_figure(d, Annotation(**LIMITS))
    assert sum(a.axison for a in fig.axes) == 10
    ax = next(a for a in fig.axes if plots.panel_title(a) == PANELS["path"].title)
    assert np.array_equal(line(ax, "actual").get_xdata(), d["y"])       # East = our y
    assert len(ax.collections[0].get_paths()) == 11                      # every 2 s over 20 s, both ends


# -- the animation ---------------------------------------------------------------------------------------

def test_gif_animation_frames(tmp_path):
    from PIL import Image

    path = write_animation(stern_first(20.0), tmp_path / "a.gif", Annotation("run"))
    with Image.open(path) as im:
        assert im.n_frames == 180 and im.size == (480, 480)


def test_mp4_needs_ffmpeg(tmp_path):
    if writer_available("mp4"):
        path = write_animation(stern_first(5.0), tmp_path / "a.mp4")
        assert path.stat().st_size > 0
    else:
        with pytest.raises(ScenarioError, match="--animate mp4: matplotlib has no writer for it here"):
            check_format("mp4")
    with pytest.raises(ScenarioError, match="use one of gif, mp4"):
        check_format("avi")


# -- thinning long series for a PNG (issue 23) ---------------------------------------------------------

def test_the_envelope_keeps_each_runs_first_minimum_and_maximum_and_the_ends():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=100_003))
    y[50_000] = 1e3                              # one spike: kept
    bins = 700
    idx = plots.envelope(y, bins)
    assert idx[0] == 0 and idx[-1] == len(y) - 1 and np.all(np.diff(idx) > 0)
    assert len(idx) <= 3 * bins + 1
    size = -(-len(y) // bins)
    for b in range(bins):                        # every run's extremes survive
        run = np.arange(b * size, min((b + 1) * size, len(y)))
        kept = idx[(idx >= run[0]) & (idx <= run[-1])]
        assert y[kept].min() == y[run].min() and y[kept].max() == y[run].max()
    assert 50_000 in idx
    short = np.arange(10.0)
    assert list(plots.envelope(short, 700)) == list(range(10))          # nothing to thin
    gap = y.copy()
    gap[10] = np.nan
    assert len(plots.envelope(gap, bins)) == len(y)                      # a gap stays a gap: kept whole


def _chattering(n: int) -> dict[str, np.ndarray]:
    """stern_first() stretched to n rows, with tau_u chattering between the limits at every step."""
    d = stern_first()
    t = np.linspace(0.0, 40.0, n)
    out = {k: np.interp(t, d["time"], v) for k, v in d.items()}
    out["time"] = t
    out["tau_u"] = np.where(np.arange(n) % 2, 150.0, -150.0)
    out["tau_u_applied"] = np.clip(out["tau_u"], -120.0, 120.0)
    return out


def test_a_long_run_is_drawn_thinned_into_a_png_with_the_same_pixels_and_whole_otherwise(tmp_path, monkeypatch):
    from PIL import Image

    d = _chattering(200_001)                     # ~140 points per pixel column of a time axis
    (png,) = plots.write_figures(d, tmp_path / "thin", Annotation(**LIMITS))
    monkeypatch.setattr(plots, "THIN_ABOVE", 10**9)
    (full,) = plots.write_figures(d, tmp_path / "full", Annotation(**LIMITS))
    a = np.asarray(Image.open(png).convert("L"), dtype=int)
    b = np.asarray(Image.open(full).convert("L"), dtype=int)
    # the same picture: the chattering band from limit to limit, the peaks, the ends (antialiasing and the
    # phase of dashes along a shorter polyline may differ at single pixels)
    assert (np.abs(a - b) > 64).mean() < 0.002, (np.abs(a - b) > 64).sum()
    monkeypatch.undo()
    with plots._style():                         # what the PNG drew: thinned series, the inputs' band intact
        token = plots._RASTER_DPI.set(150.0)
        try:
            fig = overview_figure(d, Annotation(**LIMITS))
        finally:
            plots._RASTER_DPI.reset(token)
    ax = by_ylabel(fig)[r"$\tau_u$ [N]"]
    applied = line(ax, "applied")
    assert len(applied.get_xdata()) < 20_000
    assert applied.get_ydata().min() == -120.0 and applied.get_ydata().max() == 120.0
    whole = overview_figure(d, Annotation(**LIMITS))     # not for a PNG (a caller's figure, SVG, PDF): every point
    assert len(line(by_ylabel(whole)[r"$\tau_u$ [N]"], "applied").get_xdata()) == len(d["time"]) - 1
