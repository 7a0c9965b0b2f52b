"""The paper's figure panels (a)-(f) of Figures 2-16 for one run, as PNG files.

(a) desired and realised x-y path (equal axes), (b) body-frame position errors,
(c) velocities, (d) applied force and torque with the thrust limits, (e) kinetic
energy K, K1..K3, (f) quasi-velocity errors Delta zeta1, Delta zeta2.  Axes: x
horizontal, y vertical (the paper's "left-handed" remark concerns only how its
figures are drawn; docs/design.md §2.1).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .metrics import body_frame_errors

PANELS = {
    "a": "path", "b": "position_errors", "c": "velocities", "d": "force_torque", "e": "kinetic_energy",
    "f": "quasi_velocity_errors",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_panels(data: Mapping[str, np.ndarray], out_dir: str | Path, title: str = "",
                tau_u_max: float | None = None, tau_r_max: float | None = None) -> list[Path]:
    """Write ``fig_<letter>_<name>.png`` for each panel that the data allows, and ``overview.png``.

    ``data`` holds plant and reference columns by plain name (``x``, ``x_d``,
    ``tau_u_applied``, ``K1``, ``delta_zeta1`` ...) and ``time``.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = data["time"]
    x_e, y_e = body_frame_errors(data["x"], data["y"], data["psi"], data["x_d"], data["y_d"])
    drawers = {
        "a": lambda ax: _path(ax, data),
        "b": lambda ax: _lines(ax, t, {"$x_e$": x_e, "$y_e$": y_e}, "position error [m]"),
        "c": lambda ax: _lines(ax, t, {"$u$ [m/s]": data["u"], "$v$ [m/s]": data["v"], "$r$ [rad/s]": data["r"]},
                               "velocity"),
        "d": lambda ax: _force(ax, t, data, tau_u_max, tau_r_max),
        "e": lambda ax: _lines(ax, t, {k: data[k] for k in ("K", "K1", "K2", "K3") if k in data}, "energy [J]"),
        "f": lambda ax: _lines(ax, t, {r"$\Delta\zeta_1$": data.get("delta_zeta1"),
                                       r"$\Delta\zeta_2$": data.get("delta_zeta2")}, "quasi-velocity error [m/s]"),
    }
    available = [k for k in PANELS if k not in "ef" or (k == "e" and "K" in data) or
                 (k == "f" and "delta_zeta1" in data)]
    files = []
    for key in available:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        drawers[key](ax)
        ax.set_title(f"({key}) {title}".strip(), fontsize=10)
        fig.tight_layout()
        path = out / f"fig_{key}_{PANELS[key]}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, key in zip(axes.flat, PANELS):
        if key in available:
            drawers[key](ax)
            ax.set_title(f"({key})", fontsize=10)
        else:
            ax.set_axis_off()
    fig.suptitle(title)
    fig.tight_layout()
    path = out / "overview.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    files.append(path)
    return files


def _path(ax, data: Mapping[str, np.ndarray]) -> None:
    ax.plot(data["x_d"], data["y_d"], "k--", lw=1.2, label="desired")
    ax.plot(data["x"], data["y"], "C0", lw=1.4, label="realised")
    ax.plot(data["x"][0], data["y"][0], "C0o", ms=4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _lines(ax, t: np.ndarray, series: Mapping[str, np.ndarray | None], ylabel: str) -> None:
    for label, y in series.items():
        if y is not None:
            ax.plot(t, y, lw=1.1, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _force(ax, t: np.ndarray, data: Mapping[str, np.ndarray], tau_u_max: float | None,
           tau_r_max: float | None) -> None:
    # row k holds the force applied over [t_(k-1), t_k]: draw it as steps ending at t_k
    ax.step(t[1:], data["tau_u_applied"][1:], where="pre", lw=1.1, label=r"$\tau_u$ [N]")
    ax.step(t[1:], data["tau_r_applied"][1:], where="pre", lw=1.1, label=r"$\tau_r$ [N m]")
    for lim, c in ((tau_u_max, "C0"), (tau_r_max, "C1")):
        if lim is not None:
            ax.axhline(lim, color=c, ls=":", lw=1)
            ax.axhline(-lim, color=c, ls=":", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("applied force / torque (limits dotted)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
