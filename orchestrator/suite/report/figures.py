"""The report's figures: the paths of the three controllers per vehicle, and the per-run panels."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..cases import CONTROLLERS, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import run_of


def comparison_figures(results: Mapping[str, Any], fig_dir: Path) -> list[str]:
    """One figure per vehicle: desired and actual paths of every controller, both trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    for v in VEHICLES:
        fig, axes = plt.subplots(1, 2, figsize=(13, 5))
        for ax, traj in zip(axes, TRAJECTORIES):
            first = True
            for i, c in enumerate(CONTROLLERS):
                r = run_of(results, "main", v, c, traj)
                if r is None or "path" not in r["extra"]:
                    continue
                p = r["extra"]["path"]
                if first:
                    ax.plot(p["x_d"], p["y_d"], "k--", lw=1.2, label="desired")
                    first = False
                ax.plot(p["x"], p["y"], f"C{i}", lw=1.2, label=TITLES[c])
            ax.set_title(f"{VEHICLE_TITLES[v]}, {traj} path")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"compare-{v}.png"
        fig.savefig(fig_dir / name, dpi=90)
        plt.close(fig)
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
