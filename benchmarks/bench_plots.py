"""Figure time of one run (C-Ranger, BS-IQV, linear, 80 s): before and after issues 11 and 23, side by side.

Run: .venv/bin/python benchmarks/bench_plots.py [--repeats 5] [--baseline REV] [--before REV]

Two older versions of ``orchestrator/results/plots.py`` are loaded from ``git show`` (``git`` must be on
PATH) and called as they were: the baseline (REV, default: the last commit before the NE figures;
``plot_panels``: six panels and an overview, PNG) and ``before`` (``--before``, default: the last commit
before issue 23's cheaper overview: PNG at zlib level 6, every point drawn).  The alternatives are
measured interleaved in one process (CPU time: the machine is shared), on the data of one run made here
and of one 2-hour run (144,000 steps, the native twins; the figure has ~45 points per pixel column):

* ``baseline``  the old ``plot_panels`` (7 files: panels (a)-(f) at 110 dpi and overview at 90 dpi)
* ``before``    ``write_figures`` before issue 23 (overview.png only, 150 dpi)
* ``overview``  :func:`orchestrator.results.plots.write_figures`, the default (overview.png only, 150 dpi)
* ``panels``    the same with ``FigureOptions(panels=True)`` (overview + 7 panels, 150 dpi)
* ``before 2h``, ``overview 2h``  the two overviews of the 2-hour run
* ``run``       the run itself without figures (plan, FMUs, 1600 steps, metrics, files)

It prints the medians, the ratios to the baseline and to ``before``, and the figure share of a whole run.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

from orchestrator.build.targets import build_fmus
from orchestrator.cosim.native import native_scenario
from orchestrator.cosim.run import run_scenario
from orchestrator.interrupt import exit_process
from orchestrator.model.scenario import Scenario
from orchestrator.results.plots import FigureOptions, figure_annotation, write_figures

REPO = Path(__file__).resolve().parents[1]
#: the last commit whose orchestrator/results/plots.py drew the old x-y figures
BASELINE = "cfb976b"
#: the last commit before issue 23's overview (PNG at zlib level 6, every point drawn)
BEFORE = "e70327d"


def baseline_module(rev: str, package: str = "orchestrator.results") -> types.ModuleType:
    for path in ("orchestrator/results/plots.py", "orchestrator/plots.py"):  # before the packages: the latter
        res = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=REPO, capture_output=True, text=True)
        if res.returncode == 0:
            break
    else:
        raise SystemExit(f"no plots.py at git revision {rev}: {res.stderr.strip()}")
    mod = types.ModuleType(f"{package}._plots_{rev}")
    mod.__package__ = package
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    mod.__spec__ = importlib.util.find_spec("orchestrator.results.plots")  # what save_figure's stamp hashes
    exec(compile(res.stdout, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod


def timed(fn, arg) -> float:
    t0 = time.process_time()
    fn(arg)
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the old plots.py [{BASELINE}]")
    ap.add_argument("--before", default=BEFORE, help=f"git revision of plots.py before issue 23 [{BEFORE}]")
    args = ap.parse_args()
    build_fmus()
    old = baseline_module(args.baseline)
    before = baseline_module(args.before)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        first = run_scenario(Scenario(), root / "first", plots=False)
        data, note = first.data, figure_annotation(first)
        lim = first.info["limits"]
        long = run_scenario(native_scenario(Scenario(t_final=7200.0)), root / "long", plots=False)
        data_2h, note_2h = long.data, figure_annotation(long)
        alternatives = {
            "baseline": lambda d: old.plot_panels(data, d, "cranger / bsiqv / linear", lim["tau_u_max"],
                                                  lim["tau_r_max"]),
            "before": lambda d: before.write_figures(data, d, note, before.FigureOptions()),
            "overview": lambda d: write_figures(data, d, note, FigureOptions()),
            "panels": lambda d: write_figures(data, d, note, FigureOptions(panels=True)),
            "before 2h": lambda d: before.write_figures(data_2h, d, note_2h, before.FigureOptions()),
            "overview 2h": lambda d: write_figures(data_2h, d, note_2h, FigureOptions()),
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
    print(f"CPU time, medians over {args.repeats} interleaved repeats (baseline = plots.py at {args.baseline}, "
          f"before = plots.py at {args.before}; load average {os.getloadavg()[0]:.1f}):")
    for name in ("baseline", "before", "overview", "panels"):
        print(f"  {name:<11} {med[name]:6.3f} s   ratio to baseline {med[name] / med['baseline']:5.2f}   "
              f"to before {med[name] / med['before']:5.2f}   PNG bytes {sizes[name]:>9,}")
    for name in ("before 2h", "overview 2h"):
        print(f"  {name:<11} {med[name]:6.3f} s   ratio to before 2h {med[name] / med['before 2h']:5.2f}   "
              f"PNG bytes {sizes[name]:>9,}   ({len(data_2h['time']):,} rows)")
    print(f"  run without figures {med['run']:6.3f} s")
    for name in ("baseline", "before", "overview", "panels"):
        share = med[name] / (med[name] + med["run"])
        print(f"  figure share of a whole run with {name:<8}: {share:.0%}")
    sys.stdout.flush()
    exit_process(0)


if __name__ == "__main__":
    main()
