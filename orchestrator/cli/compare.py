"""``iqv-compare``: several runs in one figure (paths, ||e||, heading offset, applied inputs), e.g. the three
controllers on one case (the library: :mod:`orchestrator.results.compare`).

    iqv-compare runs/a runs/b runs/c --out compare.png          # run folders written by iqv-cosim
    iqv-compare --plant ropos_c1.fmu --trajectory complex --out compare.png   # runs the three controllers first
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from . import guarded
from .parser import OneLineParser


def parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="iqv-compare", description=__doc__.split("\n\n")[0],
                       epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="*", type=Path, help="run folders (timeseries.csv, manifest.json) to overlay")
    ap.add_argument("--labels", default=None, help="comma-separated labels, one per run [the folders' titles]")
    ap.add_argument("--plant", default=None, help="instead of folders: run this plant with each --controllers")
    ap.add_argument("--trajectory", default="linear", choices=("linear", "complex"), help="path of those runs")
    ap.add_argument("--controllers", default="bsiqv.fmu,gismc.fmu,adsmc.fmu",
                    help="controllers to run with --plant, comma-separated [the three of the paper]")
    ap.add_argument("--paper-case", type=Path, default=None, metavar="FILE",
                    help="the calibration file the runs start from (iqv-paper calibrate writes one)")
    ap.add_argument("--out", type=Path, default=Path("compare.png"), help="the figure (.png, .svg, .pdf) [compare.png]")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    return guarded("iqv-compare", lambda: _main(args), argv)


def _runs(args: argparse.Namespace) -> tuple[list[tuple[str, Any]], dict[str, float], str]:
    from ..results.compare import read_run

    if args.plant is not None:
        if args.runs:
            raise ScenarioError("give run folders or --plant, not both")
        from ..cosim.run import run_scenario
        from ..model.scenario import Scenario

        runs, limits = [], {}
        for ctrl in [c.strip() for c in args.controllers.split(",") if c.strip()]:
            outcome = run_scenario(Scenario(plant=args.plant, controller=ctrl, trajectory=args.trajectory))
            if not outcome.complete:
                raise ScenarioError(f"{ctrl}: the run did not complete ({outcome.metrics.get('error')})")
            runs.append((Path(ctrl).stem, outcome.data))
            limits = outcome.info.get("limits", {})
        return runs, limits, f"{Path(args.plant).stem}, {args.trajectory} path"
    if not args.runs:
        raise ScenarioError("nothing to compare: give run folders or --plant FMU")
    labels = [s.strip() for s in args.labels.split(",")] if args.labels else []
    if labels and len(labels) != len(args.runs):
        raise ScenarioError(f"--labels has {len(labels)} labels for {len(args.runs)} runs")
    runs, limits = [], {}
    for i, folder in enumerate(args.runs):
        if not (folder / "timeseries.csv").is_file():
            raise ScenarioError(f"{folder}: no timeseries.csv (not a run folder of iqv-cosim)")
        data, derived = read_run(folder)
        runs.append((labels[i] if labels else derived.get("title") or folder.name, data))
        limits = derived.get("limits", limits)
    return runs, limits, ""


def _main(args: argparse.Namespace) -> int:
    from ..results.compare import compare_figure
    from ..results.stamp import save_figure

    if args.paper_case is not None:
        from ..paper.start import use_paper_case

        use_paper_case(args.paper_case)
    if args.out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ScenarioError(f"--out {args.out}: give a .png, .svg or .pdf file")
    runs, limits, title = _runs(args)
    fig = compare_figure(runs, title, limits)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, args.out, ("orchestrator.results.compare",), dpi=120)
    print(f"{len(runs)} runs compared: {args.out}")
    return 0
