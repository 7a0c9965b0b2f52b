"""The figures of one run, in the conventions of Fossen's MSS / PythonVehicleSimulator.

Our earth frame is North-East (:mod:`orchestrator.results.heading`): ``x`` is North, ``y`` East and
``psi`` the heading from North.  The path plot therefore has East to the right and North up,
equal axes, and draws the hull as a small outline (bow pointed, stern square) every few seconds so
that the heading and stern-first travel can be seen.  Angles are drawn in degrees and rates in
deg/s; the data stay SI.

Panels (``PANELS``; the letters are the paper's panels (a)-(f) of Figures 2-16):

* ``path`` (a): desired and actual path, start and end, hull outlines;
* ``heading``: psi and the path tangent psi_d unwrapped together, and the offset psi - psi_d without jumps,
  centred on the branch travelled (bow first: 0 deg, stern first: 180 deg);
* ``errors`` (b): body-frame errors x_e, y_e and ||e|| with the settling band;
* ``velocities`` (c): u, v [m/s] on one axis, r [deg/s] on another;
* ``inputs`` (d): the law's unsaturated demand, the command and the applied tau_u [N] and tau_r [N m], each
  on its own axis scaled to the data, with the saturation limits drawn (named at the edge when off scale)
  and the disturbance f_u, f_v [N], f_r [N m];
* ``energy`` (e): K, K1..K3 [J];  ``quasi`` (f): Delta zeta1, Delta zeta2 [m/s].

:func:`write_figures` writes ``overview.<fmt>`` (every panel on one page, with the run's title,
what differs from the paper's case and the warnings) and, on request, each panel on its own.
Legends stand above their axes, never over the data.  The figure functions return
:class:`matplotlib.figure.Figure` objects (no pyplot state), so tests can read the axes back.
"""

from __future__ import annotations

import contextvars
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .heading import continuous_offset, heading_series
from .metrics import body_frame_errors

FORMATS = ("png", "svg", "pdf")
#: resolution of PNG figures [dots per inch]
PNG_DPI = 150
#: zlib level of PNG figures: 1 writes the overview in half the time of PIL's default 6, 16 % larger
PNG_COMPRESS_LEVEL = 1
#: a time series is thinned for a raster figure only when it has more than this many points per pixel
#: column of its axes (:func:`envelope`; the default 80 s run has fewer: it is drawn as recorded)
THIN_ABOVE = 4
#: about this many hull outlines along the path (the spacing is rounded to a "nice" number of seconds)
HULL_OUTLINES = 12
HULL_SPACINGS = (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)
#: hull length drawn, as a share of the larger extent of the path plot (not the vehicle's size)
HULL_SHARE = 0.06
#: hull outline in body axes per unit length: x_b forward (bow at +0.5), y_b to starboard
HULL_SHAPE = np.array([(0.5, 0.0), (0.1, 0.17), (-0.5, 0.17), (-0.5, -0.17), (0.1, -0.17)])
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 7.5,
         "xtick.labelsize": 8, "ytick.labelsize": 8, "lines.linewidth": 1.1, "axes.grid": True,
         "grid.alpha": 0.3, "legend.framealpha": 0.8, "svg.fonttype": "none"}
DEG = 180.0 / math.pi


@dataclasses.dataclass(frozen=True)
class FigureOptions:
    """How figures are written: file format, resolution, and whether each panel gets its own file."""

    fmt: str = "png"
    panels: bool = False
    dpi: int = PNG_DPI
    animation: str | None = None     # also write animation.<gif|mp4> (orchestrator.results.animate)

    def __post_init__(self) -> None:
        if self.fmt not in FORMATS:
            raise ValueError(f"figure format {self.fmt!r}: use one of {', '.join(FORMATS)}")


@dataclasses.dataclass(frozen=True)
class Annotation:
    """What a figure says besides the data."""

    title: str = ""
    caption: str = ""                      # e.g. what differs from the paper's case
    warnings: tuple[str, ...] = ()
    tau_u_max: float | None = None         # [N]
    tau_r_max: float | None = None         # [N m]
    settling_band: float | None = None     # [m]


class Panel(NamedTuple):
    """One panel: its file stem, title, number of stacked axes and drawing function."""

    stem: str
    title: str
    n_axes: int
    draw: Callable[..., None]
    needs: tuple[str, ...]


#: the resolution [dpi] the figure being drawn is rasterised at, when :func:`write_figures` writes a PNG (None:
#: a vector format or a caller that keeps every point; then nothing is thinned)
_RASTER_DPI: contextvars.ContextVar[float | None] = contextvars.ContextVar("raster_dpi", default=None)


def envelope(y: np.ndarray, bins: int) -> np.ndarray:
    """The indices of ``y`` that keep, in each of ``bins`` consecutive runs of samples, its first sample, its
    minimum and its maximum (in their order), and the last sample.

    Drawn with one run per pixel column or less, the line covers the same pixels as all of ``y``: each
    column spans the same minimum and maximum, so chattering stays a solid band and a saturation plateau
    stays flat at its limit.  A series with a NaN or an infinity is kept whole (its gaps stay gaps).

    Parameters
    ----------
    y : ndarray
        The samples, in time order.
    bins : int
        How many runs (at least 1).

    Returns
    -------
    ndarray of int
        Sorted indices into ``y``.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= 3 * bins or not np.isfinite(y).all():
        return np.arange(n)
    size = -(-n // bins)
    pad = np.concatenate([y, np.full(size * bins - n, y[-1])]).reshape(bins, size)
    first = np.arange(bins) * size
    idx = np.concatenate([first, first + pad.argmin(axis=1), first + pad.argmax(axis=1), [n - 1]])
    return np.unique(np.minimum(idx, n - 1))


def _thinned(ax, t: Any, *ys: Any) -> tuple[Any, ...]:
    """``t`` and ``ys`` as drawn on ``ax``: every point, or for a PNG with more than :data:`THIN_ABOVE` points
    per pixel column the :func:`envelope` of each series on one run per column (one index set for all)."""
    dpi = _RASTER_DPI.get()
    if dpi is None or not len(t):
        return (t, *ys)
    columns = max(1, math.ceil(ax.get_position().width * ax.figure.get_figwidth() * dpi))
    if len(t) <= THIN_ABOVE * columns:
        return (t, *ys)
    idx = np.unique(np.concatenate([envelope(np.asarray(y, dtype=float), columns) for y in ys]))
    return (np.asarray(t)[idx], *(np.asarray(y)[idx] for y in ys))


def _plot(ax, t: Any, y: Any, *fmt: str, **kwargs: Any) -> None:
    """``ax.plot(t, y, ...)`` of a time series, thinned for a raster figure (:func:`_thinned`)."""
    tt, yy = _thinned(ax, t, y)
    ax.plot(tt, yy, *fmt, **kwargs)


def _style():
    import matplotlib

    return matplotlib.rc_context(STYLE)


#: at most this many legend entries in one row above an axes
LEGEND_COLUMNS = 3


def _legend(ax, loc: str = "best", ncol: int = 1, title: str | None = None) -> None:
    """The legend of ``ax`` above it (outside the data area), in rows of up to LEGEND_COLUMNS entries."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=min(len(handles), LEGEND_COLUMNS),
              frameon=False, borderaxespad=0.15, handlelength=1.8, columnspacing=1.1, title=title,
              alignment="left", title_fontproperties={"weight": "bold", "size": STYLE["axes.titlesize"]})


def panel_title(ax) -> str:
    """The title :func:`_title` gave ``ax`` (its legend's title, or its own)."""
    leg = ax.get_legend()
    text = leg.get_title().get_text() if leg is not None else ""
    return text or ax.get_title(loc="left") or ax.get_title()


def _title(ax, title: str) -> None:
    """The panel's title: as the title of the legend above the axes (or the axes title without a legend)."""
    if ax.get_legend() is not None:
        _legend(ax, title=title)
    else:
        ax.set_title(title, loc="left")


# -- the path ---------------------------------------------------------------------------------------

def hull_outline(x: np.ndarray, y: np.ndarray, psi: np.ndarray, length: float) -> np.ndarray:
    """Hull outlines at poses (x = N, y = E, psi from North): array (k, 5, 2) of (E, N) vertices.

    A body point (x_b, y_b) lies at N = x + x_b cos(psi) - y_b sin(psi),
    E = y + x_b sin(psi) + y_b cos(psi) (eq. 3); vertex 0 is the bow.
    """
    x, y, psi = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, psi))
    xb, yb = HULL_SHAPE[:, 0] * length, HULL_SHAPE[:, 1] * length
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    north = x[:, None] + xb * c - yb * s
    east = y[:, None] + xb * s + yb * c
    return np.stack([east, north], axis=-1)


def hull_spacing(duration: float) -> float:
    """The smallest of ``HULL_SPACINGS`` that gives at most ``HULL_OUTLINES`` outlines [s]."""
    for dt in HULL_SPACINGS:
        if duration / dt <= HULL_OUTLINES:
            return dt
    return duration / HULL_OUTLINES


def draw_path(ax, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(a) desired and actual path, East right and North up, with hull outlines, start and end."""
    from matplotlib.collections import PolyCollection

    t = np.asarray(data["time"], dtype=float)
    x, y = np.asarray(data["x"], dtype=float), np.asarray(data["y"], dtype=float)
    ax.plot(data["y_d"], data["x_d"], "k--", lw=1.0, label="desired")
    ax.plot(y, x, color="C0", label="actual")
    extent = max(np.ptp(np.concatenate([y, data["y_d"]])), np.ptp(np.concatenate([x, data["x_d"]])), 1e-3)
    dt = hull_spacing(t[-1] - t[0])
    idx = np.unique(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, dt)))
    idx = idx[idx < len(t)]
    hulls = hull_outline(x[idx], y[idx], np.asarray(data["psi"])[idx], HULL_SHARE * extent)
    # an (N, 5, 2) array is a valid sequence of polygons (matplotlib's docs); its stubs accept only a Sequence
    ax.add_collection(PolyCollection(hulls, facecolors="C0",  # type: ignore[arg-type]
                                     edgecolors="k", alpha=0.5, lw=0.6, zorder=3,
                                     label=f"hull every {dt:g} s (bow pointed; not to scale)"))
    ax.plot(y[0], x[0], "o", color="C2", ms=6, label="start", zorder=5)
    ax.plot(y[-1], x[-1], "s", color="C3", ms=6, label="end", zorder=5)
    ax.autoscale_view()
    ax.set_xlabel("E [m]")
    ax.set_ylabel("N [m]")
    ax.set_aspect("equal", adjustable="datalim")
    _legend(ax)


# -- time series ------------------------------------------------------------------------------------

def draw_heading(ax_psi, ax_off, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """psi and psi_d unwrapped together [deg]; the offset psi - psi_d without jumps, on the branch travelled [deg]."""
    t = np.asarray(data["time"], dtype=float)
    s = heading_series(data)
    offset = continuous_offset(t, s)
    psi = np.where(np.isfinite(s.psi_d), s.psi_d + offset, s.psi)
    _plot(ax_psi, t, psi * DEG, color="C0", label=r"$\psi$ (heading)")
    _plot(ax_psi, t, s.psi_d * DEG, "k--", lw=1.0, label=r"$\psi_d$ (path tangent)")
    ax_psi.set_ylabel("heading [deg]")
    _legend(ax_psi)
    off = offset * DEG
    late = np.nanmean(off[t >= t[-1] - 0.25 * (t[-1] - t[0])]) if np.isfinite(off).any() else 0.0
    stern = abs(math.remainder(late, 360.0)) > 90.0
    centre = 180.0 if stern else 0.0
    _plot(ax_off, t, off, color="C3", label=r"$\psi-\psi_d$")
    ax_off.axhline(centre, color="0.4", ls=":", lw=1.0,
                   label="180°: stern first" if stern else "0°: bow first")
    for edge in (centre - 90.0, centre + 90.0):
        ax_off.axhline(edge, color="0.6", ls=":", lw=0.8,
                       label="±90° from it: the other branch" if edge < centre else None)
    lo, hi = float(np.nanmin(off)), float(np.nanmax(off))
    ax_off.set_ylim(min(lo, centre - 100.0) - 10.0, max(hi, centre + 100.0) + 10.0)
    ax_off.yaxis.set_major_locator(_multiple(90.0))
    ax_off.set_ylabel("offset [deg]")
    ax_off.set_xlabel("t [s]")
    _legend(ax_off)


def _multiple(step: float):
    from matplotlib.ticker import MultipleLocator

    return MultipleLocator(step)


def draw_errors(ax, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(b) body-frame errors x_e, y_e and the distance ||e|| [m], with the settling band."""
    t = data["time"]
    x_e, y_e = body_frame_errors(data["x"], data["y"], data["psi"], data["x_d"], data["y_d"])
    _plot(ax, t, x_e, label="$x_e$")
    _plot(ax, t, y_e, label="$y_e$")
    _plot(ax, t, np.hypot(x_e, y_e), color="0.3", lw=0.9, label=r"$\|e\|$")
    if note.settling_band is not None:
        ax.axhline(note.settling_band, color="C2", ls=":", lw=1.0, label=f"settling band {note.settling_band:g} m")
    ax.set_ylabel("position error [m]")
    ax.set_xlabel("t [s]")
    _legend(ax, ncol=2)


def draw_velocities(ax_uv, ax_r, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(c) u, v [m/s] and r [deg/s] on separate axes."""
    t = data["time"]
    _plot(ax_uv, t, data["u"], label="$u$ (surge)")
    _plot(ax_uv, t, data["v"], label="$v$ (sway)")
    ax_uv.set_ylabel("velocity [m/s]")
    _legend(ax_uv)
    _plot(ax_r, t, np.asarray(data["r"]) * DEG, color="C2", label="$r$ (yaw rate)")
    ax_r.set_ylabel("yaw rate [deg/s]")
    ax_r.set_xlabel("t [s]")
    _legend(ax_r)


#: the demand may widen an input axis up to this multiple of the limit; beyond it the axis is clipped (noted)
DEMAND_SPAN = 1.6


def input_limits(values: Sequence[np.ndarray | None], limit: float | None,
                 demand: np.ndarray | None) -> tuple[float, float]:
    """The y range of an input axis: the applied and commanded data (and the demand up to DEMAND_SPAN x the
    limit), +-10 %; the limit itself only widens it when it is within 1.5 x of the data."""
    finite = [np.asarray(v, dtype=float)[np.isfinite(v)] for v in values if v is not None]
    top = max([float(np.max(np.abs(v))) for v in finite if v.size] + [1e-9])
    if demand is not None and np.isfinite(demand).any():
        d = float(np.nanmax(np.abs(demand)))
        top = max(top, min(d, DEMAND_SPAN * limit) if limit else d)
    if limit is not None and limit <= 1.5 * top:
        top = max(top, limit)
    return -1.1 * top, 1.1 * top


def _input(ax, t: np.ndarray, commanded: np.ndarray | None, applied: np.ndarray, limit: float | None,
           symbol: str, unit: str, color: str, demand: np.ndarray | None = None,
           disturbance: Sequence[tuple[str, np.ndarray | None]] = ()) -> None:
    # row k of a command (and of the demand) is computed at t_k and held over [t_k, t_(k+1)] (the last row
    # repeats it); row k of the applied force is what acted over [t_(k-1), t_k]
    lo, hi = input_limits([applied, commanded] + [f for _, f in disturbance], limit, demand)
    if demand is not None:
        peak = float(np.nanmax(np.abs(demand))) if np.isfinite(demand).any() else 0.0
        ax.step(*_thinned(ax, t[:-1], demand[:-1]), where="post", color="C4", lw=0.9, ls=(0, (3, 1.5)),
                label="demand (unsaturated)" + (f", peak {peak:.3g}" if peak > hi else ""))
    ax.step(*_thinned(ax, t[1:], applied[1:]), where="pre", color=color, lw=1.4, label="applied")
    if commanded is not None:
        ax.step(*_thinned(ax, t[:-1], commanded[:-1]), where="post", color="k", lw=0.7, alpha=0.75,
                label="commanded")
    for label, f in disturbance:
        if f is not None:
            _plot(ax, t, f, color="0.45", lw=0.8, ls="-.", label=label)
    ax.set_ylim(lo, hi)
    if limit is not None:
        inside = limit <= hi
        ax.axhline(limit, color="C3", ls="--", lw=0.9, label=f"limit ±{limit:g}" + ("" if inside else " (off scale)"))
        ax.axhline(-limit, color="C3", ls="--", lw=0.9)
        ax.set_ylim(lo, hi)  # a limit off scale keeps its legend entry, not the axis range
    ax.set_ylabel(f"{symbol} [{unit}]")
    _legend(ax, ncol=3)


def draw_inputs(ax_u, ax_r, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(d) the law's demand, commanded and applied tau_u [N] and tau_r [N m], the limits, the disturbance."""
    t = np.asarray(data["time"], dtype=float)

    def col(name: str) -> np.ndarray | None:
        return np.asarray(data[name], dtype=float) if name in data else None

    dist_u = [(lbl, col(n)) for n, lbl in (("f_u", "$f_u$ (disturbance)"), ("f_v", "$f_v$ (sway)")) if n in data]
    dist_r = [("$f_r$ (disturbance)", col("f_r"))] if "f_r" in data else []
    _input(ax_u, t, col("tau_u"), np.asarray(data["tau_u_applied"]), note.tau_u_max, r"$\tau_u$", "N", "C0",
           col("tau_u_demand"), dist_u)
    _input(ax_r, t, col("tau_r"), np.asarray(data["tau_r_applied"]), note.tau_r_max, r"$\tau_r$", "N·m", "C1",
           col("tau_r_demand"), dist_r)
    ax_r.set_xlabel("t [s]")


def draw_energy(ax, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(e) kinetic energy K and its quasi-velocity parts K1..K3 [J]."""
    t = data["time"]
    for k in ("K", "K1", "K2", "K3"):
        if k in data:
            _plot(ax, t, data[k], lw=1.3 if k == "K" else 1.0, label=f"${k[0]}_{k[1:]}$" if len(k) > 1 else "$K$")
    ax.set_ylabel("kinetic energy [J]")
    ax.set_xlabel("t [s]")
    _legend(ax, ncol=4)


def draw_quasi(ax, data: Mapping[str, np.ndarray], note: Annotation) -> None:
    """(f) quasi-velocity errors Delta zeta1 = zeta1 - u, Delta zeta2 = zeta2 - v [m/s]."""
    t = data["time"]
    _plot(ax, t, data["delta_zeta1"], label=r"$\Delta\zeta_1$")
    if "delta_zeta2" in data:
        _plot(ax, t, data["delta_zeta2"], label=r"$\Delta\zeta_2$")
    ax.set_ylabel("quasi-velocity error [m/s]")
    ax.set_xlabel("t [s]")
    _legend(ax, ncol=2)


PANELS: dict[str, Panel] = {
    "path": Panel("fig_a_path", "(a) path", 1, draw_path, ("x", "y", "psi", "x_d", "y_d")),
    "heading": Panel("fig_heading", "heading against the path", 2, draw_heading, ("psi", "xd_dot", "yd_dot")),
    "errors": Panel("fig_b_position_errors", "(b) position errors", 1, draw_errors, ("x", "y", "psi", "x_d", "y_d")),
    "velocities": Panel("fig_c_velocities", "(c) velocities", 2, draw_velocities, ("u", "v", "r")),
    "inputs": Panel("fig_d_force_torque", "(d) force and torque", 2, draw_inputs, ("tau_u_applied", "tau_r_applied")),
    "energy": Panel("fig_e_kinetic_energy", "(e) kinetic energy", 1, draw_energy, ("K",)),
    "quasi": Panel("fig_f_quasi_velocity_errors", "(f) quasi-velocity errors", 1, draw_quasi, ("delta_zeta1",)),
}


def available_panels(data: Mapping[str, Any]) -> list[str]:
    """The panels whose columns ``data`` has."""
    return [k for k, p in PANELS.items() if all(n in data for n in p.needs)]


# -- figures ----------------------------------------------------------------------------------------

def _thin(axes: Sequence[Any]) -> None:
    """Fewer ticks, and no x tick labels above the lowest of stacked axes (ticks are costly to draw)."""
    from matplotlib.ticker import AutoLocator, MaxNLocator

    for ax in axes:
        if ax.get_aspect() == "auto":
            for axis, n in ((ax.yaxis, 5), (ax.xaxis, 8)):
                if type(axis.get_major_locator()) is AutoLocator:
                    axis.set_major_locator(MaxNLocator(nbins=n, steps=(1, 2, 2.5, 5, 10)))
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)

def _header(fig, note: Annotation, top: float) -> None:
    if note.title:
        fig.text(0.5, top, note.title, ha="center", va="top", fontsize=12, weight="bold")
    if note.caption:
        fig.text(0.5, top - 0.032 * (11 / fig.get_figheight()), note.caption, ha="center", va="top", fontsize=9,
                 color="0.25")


def overview_figure(data: Mapping[str, np.ndarray], note: Annotation | None = None):
    """Every available panel on one page (path on the left), with title, caption and warnings."""
    from matplotlib.figure import Figure

    note = note or Annotation()
    with _style():
        fig = Figure(figsize=(16.0, 10.5))
        n_warn = min(len(note.warnings), 6)
        bottom = 0.056 + 0.019 * n_warn
        gs = fig.add_gridspec(4, 3, left=0.045, right=0.99, top=0.88, bottom=bottom, hspace=0.62, wspace=0.2,
                              width_ratios=(1.15, 1.0, 1.0))
        slots = {"path": [gs[0:3, 0]], "errors": [gs[3, 0]], "heading": [gs[0, 1], gs[1, 1]],
                 "inputs": [gs[2, 1], gs[3, 1]], "velocities": [gs[0, 2], gs[1, 2]], "energy": [gs[2, 2]],
                 "quasi": [gs[3, 2]]}
        have = available_panels(data)
        for key, cells in slots.items():
            axes = [fig.add_subplot(c) for c in cells]
            if key not in have:
                for ax in axes:
                    ax.set_axis_off()
                continue
            if len(axes) == 2:
                axes[0].sharex(axes[1])
            PANELS[key].draw(*axes, data, note)
            _title(axes[0], PANELS[key].title)
            _thin(axes)
        _header(fig, note, 0.985)
        for i, w in enumerate(note.warnings[:n_warn]):
            fig.text(0.01, 0.006 + 0.019 * (n_warn - 1 - i), f"warning: {w}", color="C3", fontsize=9, va="bottom")
        if len(note.warnings) > n_warn:
            fig.text(0.99, 0.005, f"... and {len(note.warnings) - n_warn} more warnings in metrics.json",
                     color="C3", fontsize=8, ha="right", va="bottom")
    return fig


def panel_figure(key: str, data: Mapping[str, np.ndarray], note: Annotation | None = None):
    """One panel of :data:`PANELS` as its own figure, titled with the run and the caption."""
    from matplotlib.figure import Figure

    note = note or Annotation()
    p = PANELS[key]
    with _style():
        tall = key == "path"
        fig = Figure(figsize=(7.0, 7.0 if tall else 3.4 + 1.9 * p.n_axes))
        head = 0.7 if (note.title or note.caption) else 0.3
        top = 1.0 - head / fig.get_figheight()
        gs = fig.add_gridspec(p.n_axes, 1, left=0.12, right=0.97, top=top - 0.09,
                              bottom=0.5 / fig.get_figheight() + 0.03, hspace=0.45)
        axes = [fig.add_subplot(gs[i, 0]) for i in range(p.n_axes)]
        if p.n_axes == 2:
            axes[0].sharex(axes[1])
        p.draw(*axes, data, note)
        _title(axes[0], p.title)
        _thin(axes)
        _header(fig, note, 0.99)
    return fig


def write_figures(data: Mapping[str, np.ndarray], out_dir: str | Path, note: Annotation | None = None,
                  options: FigureOptions | None = None) -> list[Path]:
    """Write ``overview.<fmt>`` and, with ``options.panels``, ``<panel stem>.<fmt>`` for each panel; returns
    the files written (the animation, ``options.animation``, is
    :func:`orchestrator.results.animate.write_animation`'s)."""
    note, options = note or Annotation(), options or FigureOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    figures: Sequence[tuple[str, Callable[[], Any]]] = [("overview", lambda: overview_figure(data, note))]
    if options.panels:
        figures = [*figures, *((PANELS[k].stem, (lambda k=k: panel_figure(k, data, note)))
                               for k in available_panels(data))]
    from .stamp import save_figure

    for stem, make in figures:
        path = out / f"{stem}.{options.fmt}"
        kwargs: dict[str, Any] = {"format": options.fmt}
        raster = None
        if options.fmt == "png":
            kwargs["dpi"] = options.dpi
            kwargs["pil_kwargs"] = {"compress_level": PNG_COMPRESS_LEVEL}
            raster = _RASTER_DPI.set(float(options.dpi))
        try:
            fig = make()
        finally:
            if raster is not None:
                _RASTER_DPI.reset(raster)
        save_figure(fig, path, (__name__, "orchestrator.results.metrics"), **kwargs)
        files.append(path)
    return files


def figure_annotation(outcome: Any) -> Annotation:
    """The :class:`Annotation` of a run (a :class:`~orchestrator.cosim.run.RunOutcome`): title with the run's
    settings, a caption saying what differs from the paper's case, the warnings and the limits."""
    info = outcome.info
    return annotation_of(info.get("title", ""), outcome.result.settings, outcome.complete, outcome.metrics,
                         info.get("limits", {}))


def annotation_of(title: str, settings: Mapping[str, Any] | None, complete: bool, metrics: Mapping[str, Any],
                  limits: Mapping[str, float]) -> Annotation:
    """:func:`figure_annotation` from its parts (a run's title, settings, completeness, metrics and limits)."""
    if settings:
        title += f": {settings.get('t_final', 0) - settings.get('t0', 0):g} s, h = {settings.get('h'):g} s, " \
                 f"{settings.get('ordering')}"
    if not complete:
        title += f" (INCOMPLETE, stopped at t = {metrics.get('t_end') or 0:.10g} s)"
    paper = metrics.get("paper") or {}
    if paper.get("is_paper_case"):
        caption = "the paper's case unchanged"
    elif paper.get("differences"):
        caption = "differs from the paper's case: " + "; ".join(paper["differences"])
    else:
        caption = ""
    return Annotation(title, caption, tuple(w["message"] for w in metrics.get("warnings", [])),
                      limits.get("tau_u_max"), limits.get("tau_r_max"), metrics.get("settling_band"))
