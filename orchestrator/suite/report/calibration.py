"""The report's calibration sections: psi0 per law (criterion, sensitivity table and curves) and travel direction."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ...paper.start import calibrated_psi0, paper_case_data
from ..calibration import CRITERION, FLAT_MARGIN, HeadingCalibration, calibrate, case_distance
from ..cases import CONTROLLERS, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES

Writer = Callable[[str], None]
TWIN_TITLES = {"cranger_sym": "C-Ranger twin", "ropos_c1_sym": "ROPOS Case 1 twin"}


def deg(v: float) -> str:
    """An angle in rad as degrees, to 0.1 deg (the campaign's grid is 5.625 deg)."""
    return f"{math.degrees(v):.1f}°"


def flatness(c: HeadingCalibration) -> str:
    """One sentence on how flat or sharp the optimum of ``c`` is (from the grid, measured)."""
    step = math.degrees(c.headings[1] - c.headings[0])
    lo, hi = c.band
    width = (math.degrees(hi - lo) % 360) + step
    worse = max(c.neighbours) - c.distance
    kind = "sharp" if worse > FLAT_MARGIN else "flat"
    return (f"{kind}: one grid step ({step:.3g}°) away D = {c.neighbours[0]:.3f} / {c.neighbours[1]:.3f} "
            f"(+{worse:.3f} at worst); the headings within +{FLAT_MARGIN} of the minimum around it span "
            f"{deg(lo)} … {deg(hi)} ({width:.3g}°), {c.n_within} of {len(c.headings)} grid headings in all")


def calibration_figure(heading: Any, cals: dict[str, HeadingCalibration], fig_dir: Path) -> str:
    """``calibration.png``: D(psi) per law (thick) and each paper case's distance (thin)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cals), figsize=(5 * len(cals), 4), sharey=True, squeeze=False)
    rows = heading.to_dict("records")
    for ax, (law, c) in zip(axes[0], cals.items()):
        for i, (v, traj) in enumerate((v, t) for t in TRAJECTORIES for v in VEHICLES):
            sel = sorted((r["x0.psi"], case_distance(r)) for r in rows
                         if r["controller"] == law and r["plant"] == v and r["trajectory"] == traj)
            if sel:
                ax.plot(np.degrees([s[0] for s in sel]), [s[1] for s in sel], lw=0.7, alpha=0.6, color=f"C{i}",
                        label=f"{VEHICLE_TITLES[v]} {traj}")
        ax.plot(np.degrees(c.headings), c.distances, "k-", lw=2.2, label="D (mean of the six)")
        ax.axvline(math.degrees(c.psi0), color="k", ls=":", lw=1.2, label=f"calibrated ψ0 = {deg(c.psi0)}")
        ax.axvline(45.0, color="grey", ls="--", lw=0.8, label="former default π/4")
        ax.set_title(f"{TITLES[law]}: ψ0_c = {deg(c.psi0)}, D = {c.distance:.3f}")
        ax.set_xlabel("ψ0 [deg]")
        ax.set_xlim(-180, 180)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean |log(ours / paper)|")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    name = "calibration.png"
    fig.savefig(fig_dir / name, dpi=90)
    plt.close(fig)
    return name


def section_calibration(w: Writer, heading: Any, fig_dir: Path, source: str) -> dict[str, HeadingCalibration]:
    """## The calibrated initial heading: criterion, result per law, flatness, curves, full table."""
    w("## The initial heading ψ0: calibrated, because the paper does not state it")
    w("")
    if heading is None:
        w(f"The heading study is missing ({source}); the calibration cannot be shown.")
        w("")
        return {}
    found = calibrate(heading.to_dict("records"))
    cals = {c: found[c] for c in CONTROLLERS if c in found}
    data = paper_case_data()
    n_h = len(next(iter(cals.values())).headings)
    w("The paper gives the start only as \"p_d0 = [0.7, 0.7]\" (read as the vehicle's position, at rest; "
      "docs/design.md A14) and no heading. Its heading decides several of the largest gaps, so ψ0 is "
      f"calibrated: one value per controller, the same for all six of its cases, from `campaigns/heading.toml` "
      f"({len(heading)} runs: {n_h} headings over [−180°, 180°) × the 18 paper cases and BS-IQV's twins; "
      f"results in `{source}`). Criterion: {CRITERION}. In a formula, with r_{{k,i}}(ψ) = ours / paper for case "
      "k and index i,")
    w("")
    w("    D_c(ψ) = (1/36) Σ_k Σ_i |log r_{k,i}(ψ)|,   ψ0_c = argmin over the grid of D_c(ψ).")
    w("")
    w("The presets use it: `iqv-cosim` with no `--x0` on a paper case, `iqv-paper` and the campaigns whose base "
      "gives no x0 start each controller at (0.7, 0.7, ψ0_c) at rest; `--x0` overrides; a third-party controller "
      "starts at the former default (0.7, 0.7, π/4). The values live in `orchestrator/paper/data/paper_case.json` "
      "(`iqv-paper --calibrate DIR` rewrites it from a heading study).")
    w("")
    w("| controller | calibrated ψ0 | D(ψ0) | D at π/4 (former default) | D at 0 | how flat the optimum is |")
    w("|---|---|---|---|---|---|")
    for law, c in cals.items():
        w(f"| {TITLES[law]} | {c.psi0:.4f} rad ({deg(c.psi0)}) | {c.distance:.3f} | {c.at(math.pi / 4):.3f} | "
          f"{c.at(0.0):.3f} | {flatness(c)} |")
    w("")
    stale = [law for law, c in cals.items() if (psi0 := calibrated_psi0(law)) is None
             or not math.isclose(psi0, c.psi0, abs_tol=1e-12)]
    if stale:
        w(f"**The data file disagrees with this study for {', '.join(stale)}** (it says "
          + ", ".join(f"{law} {data['psi0'].get(law, {}).get('psi0')}" for law in stale)
          + "): the runs of this report used the data file; run `iqv-paper --calibrate` and regenerate.")
    else:
        w("The data file holds exactly these values (checked when this report was written).")
    w("")
    name = calibration_figure(heading, cals, fig_dir)
    w(f"![{name}](figures/{name})")
    w("")
    w("Thin lines: the distance of each of the six cases; thick: their mean D. Full sensitivity table (D_c(ψ) at "
      "every heading of the grid; **bold**: the minimum):")
    w("")
    w("| ψ0 | " + " | ".join(f"D {TITLES[law]}" for law in cals) + " |")
    w("|---|" + "---|" * len(cals))
    grid = next(iter(cals.values())).headings
    for i, psi in enumerate(grid):
        cells = []
        for c in cals.values():
            d = c.distances[i]
            text = f"{d:.3f}" if math.isfinite(d) else "–"
            cells.append(f"**{text}**" if math.isclose(psi, c.psi0, abs_tol=1e-12) else text)
        w(f"| {deg(psi)} | " + " | ".join(cells) + " |")
    w("")
    return cals


def _char(u: float, off: float) -> str:
    if not (math.isfinite(u) and math.isfinite(off)):
        return "·"
    if u < 0 and off > math.pi / 2:
        return "S"
    if u > 0 and off < math.pi / 2:
        return "B"
    return "x"


def section_travel(w: Writer, heading: Any) -> None:
    """## Stern-first or bow-first, for every case and heading of the heading study."""
    if heading is None:
        return
    w("## Stern-first or bow-first, for every case and start heading")
    w("")
    w("From the heading study, over the last 25 % of each run: ū = mean surge speed, θ = mean |ψ − ψ_d| (the "
      "heading's offset from the path tangent). **S** = stern-first (ū < 0 and θ > 90°), **B** = bow-first (ū > 0 "
      "and θ < 90°), **x** = neither (the two signs disagree: a vehicle that circles or crabs), · = the run "
      "failed. The strip has one character per heading from −180° in steps of "
      f"{360 / heading['x0.psi'].nunique():.4g}°.")
    w("")
    w("| case | at the calibrated ψ0: ū [m/s], θ | stern-first headings | θ min … max | per heading (−180° → 180°) |")
    w("|---|---|---|---|---|")
    rows = heading.to_dict("records")
    pairs = [(v, c) for v in VEHICLES for c in CONTROLLERS] + [(v, "bsiqv") for v in TWIN_TITLES]
    for traj in TRAJECTORIES:
        for v, c in pairs:
            sel = sorted((r for r in rows if r["plant"] == v and r["controller"] == c and r["trajectory"] == traj),
                         key=lambda r: r["x0.psi"])
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "ok"]
            chars = "".join(_char(r["late_mean_u"], r["late_heading_offset"]) if r["status"] == "ok" else "·"
                            for r in sel)
            psi0 = calibrated_psi0(c)
            at = min(sel, key=lambda r: abs(math.remainder(r["x0.psi"] - psi0, 2 * math.pi))) if psi0 is not None \
                else None
            here = (f"{at['late_mean_u']:+.3f}, {math.degrees(at['late_heading_offset']):.0f}°"
                    if at is not None and at["status"] == "ok" else "–")
            offs = [math.degrees(r["late_heading_offset"]) for r in ok]
            title = VEHICLE_TITLES.get(v) or TWIN_TITLES[v]
            w(f"| {title} {traj} {TITLES[c]} | {here} | {chars.count('S')} of {len(sel)} | "
              f"{min(offs):.0f}° … {max(offs):.0f}° | `{chars}` |" if offs else
              f"| {title} {traj} {TITLES[c]} | {here} | – | – | `{chars}` |")
    w("")
