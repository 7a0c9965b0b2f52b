"""The overview of a run without a vessel: every recorded number over time, one panel per component.

Reals are lines; Integer, Enumeration and Boolean signals are drawn as steps (they are piecewise
constant between events); Strings and Binary are left out (their values are in ``timeseries.csv``).
A component with more than :data:`MAX_LINES` numeric columns shows the first ones and says how many it left out.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAX_LINES", "MAX_PANELS", "signal_figure", "write_signal_figure"]

#: lines drawn in one component's panel at most
MAX_LINES = 12
#: panels (components) on one page at most
MAX_PANELS = 8


def signal_figure(time: np.ndarray, columns: Mapping[str, np.ndarray], title: str = ""):  # noqa: ANN201
    """A :class:`matplotlib.figure.Figure` of the numeric ``columns`` (``component.variable`` -> values)."""
    from matplotlib.figure import Figure

    panels: dict[str, list[tuple[str, np.ndarray]]] = {}
    for name, v in columns.items():
        v = np.asarray(v)
        if v.dtype.kind not in "biuf":
            continue
        comp, _, var = name.partition(".")
        panels.setdefault(comp, []).append((var or name, v))
    shown = list(panels.items())[:MAX_PANELS]
    fig = Figure(figsize=(8.0, 1.0 + 2.2 * max(len(shown), 1)), layout="constrained")
    axes = fig.subplots(max(len(shown), 1), 1, squeeze=False, sharex=True)[:, 0]
    for ax, (comp, lines) in zip(axes, shown):
        for var, v in lines[:MAX_LINES]:
            discrete = v.dtype.kind in "biu"
            ax.plot(time, v.astype(float), label=var, drawstyle="steps-post" if discrete else "default",
                    linewidth=1.1)
        more = f" (+{len(lines) - MAX_LINES} not drawn)" if len(lines) > MAX_LINES else ""
        ax.set_title(f"{comp}{more}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7.5, loc="best", ncol=2 if len(lines) > 4 else 1)
    if not shown:
        axes[0].text(0.5, 0.5, "no numeric signal recorded", ha="center", va="center", transform=axes[0].transAxes)
    axes[-1].set_xlabel("t [s]")
    if len(panels) > MAX_PANELS:
        title += f" ({len(panels) - MAX_PANELS} more components not drawn)"
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def write_signal_figure(time: np.ndarray, columns: Mapping[str, np.ndarray], path: str | Path, title: str = "",
                        dpi: int = 150) -> Path:
    """Write :func:`signal_figure` to ``path`` (its suffix is the format)."""
    path = Path(path)
    fig = signal_figure(time, columns, title)
    kwargs: dict[str, Any] = {"format": path.suffix.lstrip(".")}
    if path.suffix == ".png":
        kwargs["dpi"] = dpi
    fig.savefig(path, **kwargs)
    return path
