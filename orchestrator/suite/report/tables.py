"""The report's tables of numbers: manifest, vehicle constants, Tables 2-4, energies, steady behaviour."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from plant_fmu.model import coupling_index, iqv_coefficients
from plant_fmu.vehicles import load_vehicle

from ..cases import CONTROLLERS, ENERGIES, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import fmt, ratio_of, run_of

#: a cell differing from the paper by more than this is explained in the report
EXPLAIN_ABOVE = 0.25


def section_manifest(w: Callable[[str], None], man: Mapping[str, Any], results: Mapping[str, Any],
                     studies: Any = None) -> None:
    """## Run manifest: the command, the studies read, the start of each controller, the versions."""
    w("## Run manifest")
    w("")
    vers = man.get("versions", {})
    w(f"* command: `{' '.join(man.get('command', []))}`; {man.get('n_runs', len(results))} runs in "
      f"{man.get('jobs', '?')} processes, wall time {fmt(man.get('wall_time_s'), 3)} s (studies included: "
      f"{fmt(man.get('studies_wall_time_s'), 3)} s); started {man.get('started', '?')}, finished "
      f"{man.get('finished', '?')}")
    w("* regenerate all of it (the studies, the calibration, the suite, this report and docs/robustness/report.md): "
      "`iqv-paper --docs docs/paper --run-studies docs/robustness`; from the committed results only, without "
      "running anything: `iqv-paper --report-only --out docs/paper --studies docs/robustness`")
    if studies is not None:
        from ..studies import STUDIES, display

        w("* campaign files and results read: " + "; ".join(
            f"`campaigns/{n}.toml` → `{display(studies.folder)}/{n}/results.parquet` "
            f"({len(getattr(studies, n)) if getattr(studies, n) is not None else 'missing'} runs)" for n in STUDIES))
    starts = {c: r["extra"].get("x0") for c in CONTROLLERS
              if (r := run_of(results, "main", "cranger", c, "linear")) is not None}
    start_text = ", ".join(f"{TITLES[c]} ψ0 = {x0[2]:.4f} rad ({math.degrees(x0[2]):.1f}°)"
                           for c, x0 in starts.items() if x0)
    w("* master: Gauss–Seidel (controller, plant, sources), communication step 0.05 s, plant RK4 with 10 "
      "substeps; initial state (0.7, 0.7, ψ0) at rest with ψ0 calibrated per controller "
      f"({start_text or 'not recorded'}); disturbance of §5.4 on; nominal model = plant parameters, W = 0.2; "
      "gains and limits of §6–§7")
    w("* versions: " + ", ".join(f"{k} {v}" for k, v in vers.items()))
    w("")


def section_constants(w: Callable[[str], None], pdata: Mapping[str, Any]) -> None:
    """## Vehicle constants (Appendix B): N-hat and chi, ours and the paper's."""
    w("## Vehicle constants (Appendix B)")
    w("")
    w("| vehicle | N̂1 | N̂2 | N̂3 ours | N̂3 paper | χ ours | χ paper |")
    w("|---|---|---|---|---|---|---|")
    for v in VEHICLES:
        p = load_vehicle(v)
        q = iqv_coefficients(p)
        w(f"| {VEHICLE_TITLES[v]} | {q.N1:g} | {q.N2:g} | {q.N3:.5g} | {pdata['N_hat'][v][2]:g} | "
          f"{coupling_index(p):.4f} | {pdata['chi'][v]:g} |")
    w("")


#: a cell of Tables 2-4 that differs by more than EXPLAIN_ABOVE: run, index, ours, paper, ratio
BigCell = tuple[str, str, float, float, float]


def section_tables_2_4(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> list[BigCell]:
    """## Tables 2-4; returns the cells that differ by more than EXPLAIN_ABOVE (run, index, ours, paper, ratio)."""
    big: list[BigCell] = []
    for table, vehicles, trajs in ((2, ("cranger",), TRAJECTORIES), (3, ("ropos_c1", "ropos_c2"), ("linear",)),
                                   (4, ("ropos_c1", "ropos_c2"), ("complex",))):
        w(f"## Table {table}")
        w("")
        w("| vehicle | path | controller | " + " | ".join(f"{k} ours / paper (ratio)" for k in INDICES) + " |")
        w("|---|---|---|" + "---|" * len(INDICES))
        for traj in trajs:
            for v in vehicles:
                for c in CONTROLLERS:
                    r = run_of(results, "main", v, c, traj)
                    pr = paper.get((v, c, traj), {})
                    cells = []
                    for k in INDICES:
                        ours = r["metrics"].get(k) if r else None
                        ratio = ratio_of(ours, pr.get(k))
                        cells.append(f"{fmt(ours)} / {fmt(pr.get(k))} ({fmt(ratio, 2)})")
                        if ratio is not None and ours is not None and abs(ratio - 1) > EXPLAIN_ABOVE:
                            big.append((f"{VEHICLE_TITLES[v]} {traj} {TITLES[c]}", k, ours, pr[k], ratio))
                    flag = "" if r and r["complete"] else " **(incomplete)**"
                    w(f"| {VEHICLE_TITLES[v]} | {traj} | {TITLES[c]}{flag} | " + " | ".join(cells) + " |")
        w("")
    return big


def section_energies(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> None:
    """## Mean kinetic energies of BS-IQV (Section 6)."""
    w("## Mean kinetic energies of BS-IQV (Section 6)")
    w("")
    w("| vehicle | path | " + " | ".join(f"{k} ours / paper (ratio)" for k in ENERGIES) + " |")
    w("|---|---|" + "---|" * len(ENERGIES))
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r = run_of(results, "main", v, "bsiqv", traj)
            pr = paper.get((v, "bsiqv", traj), {})
            cells = [f"{fmt(r['metrics'].get(k) if r else None)} / {fmt(pr.get(k))} "
                     f"({fmt(ratio_of(r['metrics'].get(k) if r else None, pr.get(k)), 2)})" for k in ENERGIES]
            w(f"| {VEHICLE_TITLES[v]} | {traj} | " + " | ".join(cells) + " |")
    w("")


def section_steady(w: Callable[[str], None], results: Mapping[str, Any]) -> None:
    """## Steady behaviour of every main run over the last 25 % of the horizon."""
    w("## Steady behaviour of every run (last 25 % of the horizon)")
    w("")
    w("| run | late ‖e‖ [m] | late \\|y_e\\| [m] | \\|y_e\\| trend [m/s] | late u [m/s] | heading offset from the path "
      "[rad] | settling time [s] | max \\|τ_u\\| [N] |")
    w("|---|---|---|---|---|---|---|---|")
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                r = run_of(results, "main", v, c, traj)
                if r is None:
                    continue
                e, m = r["extra"], r["metrics"]
                w(f"| {VEHICLE_TITLES[v]} {traj} {TITLES[c]} | {fmt(e['late_mean_position_error'], 3)} | "
                  f"{fmt(e['late_mean_abs_ye'], 3)} | {fmt(e['late_ye_trend'], 2)} | {fmt(e['late_mean_u'], 3)} | "
                  f"{fmt(e['late_heading_offset'], 3)} | {fmt(m.get('settling_time'), 3)} | "
                  f"{fmt(m.get('max_abs_tau_u_applied'), 4)} |")
    w("")
