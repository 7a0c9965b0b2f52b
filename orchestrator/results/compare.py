"""Several runs in one figure (e.g. the three controllers on one case), in the conventions of :mod:`.plots`.

:func:`compare_figure` draws, for runs given as ``(label, data)`` with the columns of a run
(:func:`read_run`: a run folder's ``timeseries.csv``), the paths (East right, North up, equal axes) and,
against time, ||e||, the heading offset psi - psi_d (continuous, on each run's branch), the applied
tau_u and tau_r with the limits; one colour per run, legends above the axes.  :func:`draw_paths` is the
path overlay alone (the paper report's comparison figures use it).  ``iqv-compare`` is the command.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from .heading import continuous_offset, heading_series
from .plots import DEG, STYLE, _legend, _style, _title, input_limits

#: the time-series panels of the comparison: (title, y label)
TIME_PANELS = (("distance to the desired point", "‖e‖ [m]"), ("heading offset", "ψ − ψ_d [deg]"),
               ("surge force, applied", "τ_u [N]"), ("yaw moment, applied", "τ_r [N·m]"))


def read_run(folder: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A run folder's time series (plant-view names: ``x``, ``tau_u_applied``, ...) and its manifest's ``derived``."""
    import pandas as pd

    folder = Path(folder)
    ts = pd.read_csv(folder / "timeseries.csv")
    data: dict[str, np.ndarray] = {}
    for c in ts.columns:
        data.setdefault(c.split(".", 1)[-1], ts[c].to_numpy(dtype=float))
    manifest = folder / "manifest.json"
    derived = json.loads(manifest.read_text()).get("derived", {}) if manifest.is_file() else {}
    return data, derived


def draw_paths(ax: Any, runs: Sequence[tuple[str, Mapping[str, Any]]]) -> None:
    """Desired path (of the first run) dashed and every run's path; East right, North up, equal axes."""
    for i, (label, d) in enumerate(runs):
        x, y = np.asarray(d["x"], dtype=float), np.asarray(d["y"], dtype=float)
        if i == 0:
            ax.plot(d["y_d"], d["x_d"], "k--", lw=1.1, label="desired")
        ax.plot(y, x, color=f"C{i}", lw=1.2, label=label)
        ax.plot(y[0], x[0], "o", color=f"C{i}", ms=4)
        ax.plot(y[-1], x[-1], "s", color=f"C{i}", ms=4)
    ax.set_xlabel("E [m]")
    ax.set_ylabel("N [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    _legend(ax)


def compare_figure(runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], title: str = "",
                   limits: Mapping[str, float] | None = None) -> Any:
    """Paths and time series of ``runs`` overlaid (module docstring); a :class:`matplotlib.figure.Figure`."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MultipleLocator

    if not runs:
        raise ValueError("nothing to compare: no runs")
    limits = dict(limits or {})
    with _style():
        fig = Figure(figsize=(15.0, 8.5))
        gs = fig.add_gridspec(4, 2, left=0.05, right=0.99, top=0.86 if title else 0.9, bottom=0.07, hspace=0.75,
                              wspace=0.15, width_ratios=(1.0, 1.35))
        ax_p = fig.add_subplot(gs[:, 0])
        draw_paths(ax_p, runs)
        _title(ax_p, "path (o start, ■ end)")
        axes = [fig.add_subplot(gs[k, 1]) for k in range(4)]
        for ax in axes[:-1]:
            ax.sharex(axes[-1])
            ax.tick_params(labelbottom=False)
        for i, (label, d) in enumerate(runs):
            t = np.asarray(d["time"], dtype=float)
            c = f"C{i}"
            axes[0].plot(t, np.hypot(d["x"] - d["x_d"], d["y"] - d["y_d"]), color=c, label=label)
            axes[1].plot(t, continuous_offset(t, heading_series(d)) * DEG, color=c, label=label)
            axes[2].step(t[1:], np.asarray(d["tau_u_applied"])[1:], where="pre", color=c, label=label)
            axes[3].step(t[1:], np.asarray(d["tau_r_applied"])[1:], where="pre", color=c, label=label)
        for ax, key in ((axes[2], "tau_u"), (axes[3], "tau_r")):
            lim = limits.get(f"{key}_max")
            lo, hi = input_limits([np.asarray(d[f"{key}_applied"]) for _, d in runs], lim, None)
            if lim is not None:
                ax.axhline(lim, color="C3", ls="--", lw=0.9, label=f"limit ±{lim:g}" + ("" if lim <= hi else
                                                                                       " (off scale)"))
                ax.axhline(-lim, color="C3", ls="--", lw=0.9)
            ax.set_ylim(lo, hi)
        for ax, (name, ylabel) in zip(axes, TIME_PANELS):
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            _legend(ax)
            _title(ax, name)
        axes[1].yaxis.set_major_locator(MultipleLocator(90.0))
        axes[-1].set_xlabel("t [s]")
        if title:
            fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=cast(float, STYLE["axes.titlesize"]) + 2,
                     weight="bold")
    return fig
