"""The report's figures: the paths of the three controllers per vehicle, and the per-run panels."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..cases import CONTROLLERS, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import run_of


def comparison_figures(results: Mapping[str, Any], fig_dir: Path) -> list[str]:
    """One figure per vehicle: desired and actual paths of every controller, both trajectories (North up)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from ...results.compare import draw_paths
    from ...results.plots import _style, _title
    from ...results.stamp import save_figure

    names = []
    for v in VEHICLES:
        with _style():
            fig = Figure(figsize=(13, 6.2))
            axes = fig.subplots(1, 2)
            for ax, traj in zip(axes, TRAJECTORIES):
                runs = [(TITLES[c], r["extra"]["path"]) for c in CONTROLLERS
                        if (r := run_of(results, "main", v, c, traj)) is not None and "path" in r["extra"]]
                if runs:
                    draw_paths(ax, runs)
                _title(ax, f"{VEHICLE_TITLES[v]}, {traj} path (o start, ■ end)")
            fig.subplots_adjust(left=0.06, right=0.98, bottom=0.09, top=0.86, wspace=0.18)
        name = f"compare-{v}.png"
        save_figure(fig, fig_dir / name, (__name__, "orchestrator.results.compare"), dpi=90)
        names.append(name)
    return names


def section_figures(w: Callable[[str], None], results: Mapping[str, Any], out: Path, fig_dir: Path) -> None:
    """## Figures: the comparison figures and a link to every main run's panels (copied into ``fig_dir``)."""
    w("## Figures")
    w("")
    for name in comparison_figures(results, fig_dir):
        w(f"![{name}](figures/{name})")
        w("")
    w("Per run, the panels (a)–(f) of the paper's Figures 2–16 (path, position errors, velocities, force and "
      "torque with limits, kinetic energies, Δζ):")
    w("")
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                src = out / "cases" / "main" / f"{v}-{c}-{traj}" / "overview.png"
                name = f"{v}-{c}-{traj}.png"
                if src.is_file():
                    shutil.copy2(src, fig_dir / name)
                if (fig_dir / name).is_file():  # copied now, or kept from the run (--report-only)
                    w(f"* [{VEHICLE_TITLES[v]}, {traj}, {TITLES[c]}](figures/{name})")
    w("")
