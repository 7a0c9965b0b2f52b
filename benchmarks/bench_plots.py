"""Figure time of one run (C-Ranger, BS-IQV, linear, 80 s): before and after issue 11, side by side.

Run: .venv/bin/python benchmarks/bench_plots.py [--repeats 5] [--baseline REV]

The baseline is ``orchestrator/results/plots.py`` as it was at git revision REV (default: the last commit
before the NE figures; ``git`` must be on PATH), loaded from ``git show`` and called as it was
(``plot_panels``: six panels and an overview, PNG).  The alternatives are measured interleaved in
one process, on the data of one run made here:

* ``baseline``  the old ``plot_panels`` (7 files: panels (a)-(f) at 110 dpi and overview at 90 dpi)
* ``overview``  :func:`orchestrator.results.plots.write_figures`, the default (overview.png only, 150 dpi)
* ``panels``    the same with ``FigureOptions(panels=True)`` (overview + 7 panels, 150 dpi)
* ``run``       the run itself without figures (plan, FMUs, 1600 steps, metrics, files)

It prints the medians, the ratios to the baseline and the figure share of a whole run.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

from orchestrator.build.targets import build_fmus
from orchestrator.cosim.run import run_scenario
from orchestrator.interrupt import exit_process
from orchestrator.model.scenario import Scenario
from orchestrator.results.plots import FigureOptions, figure_annotation, write_figures

REPO = Path(__file__).resolve().parents[1]
#: the last commit whose orchestrator/results/plots.py drew the old x-y figures
BASELINE = "cfb976b"


def baseline_module(rev: str) -> types.ModuleType:
    src = subprocess.run(["git", "show", f"{rev}:orchestrator/results/plots.py"], cwd=REPO, check=True,
                         capture_output=True, text=True).stdout
    mod = types.ModuleType("orchestrator._plots_baseline")
    mod.__package__ = "orchestrator"
    exec(compile(src, f"{rev}:orchestrator/results/plots.py", "exec"), mod.__dict__)
    return mod


def timed(fn, arg) -> float:
    t0 = time.perf_counter()
    fn(arg)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the old plots.py [{BASELINE}]")
    args = ap.parse_args()
    build_fmus()
    old = baseline_module(args.baseline)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        first = run_scenario(Scenario(), root / "first", plots=False)
        data, note = first.data, figure_annotation(first)
        lim = first.info["limits"]
        alternatives = {
            "baseline": lambda d: old.plot_panels(data, d, "cranger / bsiqv / linear", lim["tau_u_max"],
                                                  lim["tau_r_max"]),
            "overview": lambda d: write_figures(data, d, note, FigureOptions()),
            "panels": lambda d: write_figures(data, d, note, FigureOptions(panels=True)),
            "run": lambda d: run_scenario(Scenario(), Path(d) / "r", plots=False),
        }
        for name, fn in alternatives.items():  # warm-up: imports, font cache, FMU unzip
            fn(root / f"warm-{name}")
        times: dict[str, list[float]] = {k: [] for k in alternatives}
        for i in range(args.repeats):
            for name, fn in alternatives.items():
                times[name].append(timed(fn, root / f"{name}-{i}"))
        sizes = {name: sum(f.stat().st_size for f in (root / f"{name}-0").rglob("*.png")) for name in alternatives}
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"medians over {args.repeats} interleaved repeats (baseline = plots.py at {args.baseline}):")
    for name in ("baseline", "overview", "panels"):
        print(f"  {name:<9} {med[name]:6.3f} s   ratio to baseline {med[name] / med['baseline']:5.2f}   "
              f"PNG bytes {sizes[name]:>9,}")
    print(f"  run without figures {med['run']:6.3f} s")
    for name in ("baseline", "overview", "panels"):
        share = med[name] / (med[name] + med["run"])
        print(f"  figure share of a whole run with {name:<8}: {share:.0%}")
    sys.stdout.flush()
    exit_process(0)


if __name__ == "__main__":
    main()
