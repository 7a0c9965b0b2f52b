"""``iqv-cosim``: run the paper's closed loop (or your own FMUs) as an FMI co-simulation.

Examples::

    iqv-cosim                                    # C-Ranger + BS-IQV, linear path, 80 s
    iqv-cosim --plant ropos_c1.fmu --controller gismc.fmu --trajectory complex
    iqv-cosim --set controller.k=1.2 --set plant.n_substeps=20 --ordering jacobi
    iqv-cosim --plant my_vessel.fmu --vehicle cranger     # a third-party plant, C-Ranger gains

Exit status 0 on success; 1 with one line ``iqv-cosim: error: ...`` on failure
(a run that stopped early keeps what it produced, marked INCOMPLETE).
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time
from pathlib import Path

from controller_fmu.reference import FINAL_TIME, TRAJECTORIES

from . import interrupt
from .errors import IqvError, ScenarioError
from .mapping import number
from .master import ORDERINGS
from .scenario import Scenario

SUMMARY = ("MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "MIAC_tau", "mean_K", "max_abs_tau_u_applied",
           "time_in_saturation_u", "settling_time", "final_position_error")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="iqv-cosim",
        description="Co-simulate trajectory tracking of an underactuated vessel (Herman, Sensors 2025) "
                    "from FMI 2.0 co-simulation FMUs: plant, controller, reference and disturbance. "
                    "Bare FMU names are looked up in fmus/ and our own FMUs are built there if missing.",
        epilog="Outputs: timeseries.csv, metrics.json, manifest.json and the figure panels (a)-(f) in --out.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_argument_group("FMUs")
    g.add_argument("--plant", default="cranger.fmu",
                   help="plant FMU (ours: cranger, ropos_c1, ropos_c2 and *_sym twins) [cranger.fmu]")
    g.add_argument("--controller", default="bsiqv.fmu", help="controller FMU (bsiqv, gismc, adsmc) [bsiqv.fmu]")
    g.add_argument("--reference", default="reference.fmu", help="reference trajectory FMU [reference.fmu]")
    g.add_argument("--disturbance", default="disturbance.fmu", help="disturbance FMU [disturbance.fmu]")
    g.add_argument("--system", type=Path, metavar="FILE",
                   help="run an OspSystemStructure.xml or SystemStructure.ssd as written (instead of the FMU options)")
    g.add_argument("--write-system", type=Path, metavar="DIR", dest="write_system",
                   help="write the scenario as OspSystemStructure.xml and SystemStructure.ssd into DIR and exit")
    g = ap.add_argument_group("scenario")
    g.add_argument("--scenario", type=Path, help="JSON file with any of the options below (options given here win)")
    g.add_argument("--trajectory", choices=TRAJECTORIES, help="desired path: eq. 56 or eq. 57 [linear]")
    g.add_argument("--t-final", type=float, dest="t_final",
                   help=f"final time [s] (default {FINAL_TIME['linear']:g} linear, {FINAL_TIME['complex']:g} complex)")
    g.add_argument("--step", type=float, dest="h", help="communication step h [s] [0.05]")
    g.add_argument("--x0", help="initial state x,y,psi,u,v,r [m,m,rad,m/s,m/s,rad/s] [0.7,0.7,pi/4,0,0,0]")
    g.add_argument("--no-disturbance", action="store_true", help="switch the paper's disturbance off")
    g.add_argument("--model-error", type=float, dest="model_error",
                   help="controller's nominal inertia and drag = plant's x (1 + value) [0]")
    g.add_argument("--vehicle", help="gain preset vehicle (default: recognised from the plant's parameters)")
    g.add_argument("--ordering", choices=ORDERINGS, help="master algorithm [gauss-seidel]")
    g.add_argument("--map", dest="mapping", metavar="FILE",
                   help="mapping of a third-party FMU's variables to ours (component.ours = theirs [factor [offset]])")
    g.add_argument("--alias", action="append", default=[], dest="aliases", metavar="COMP.OURS=THEIRS [F [O]]",
                   help="one mapping line on the command line (our = F * their + O); repeatable, added to --map")
    g.add_argument("--set", action="append", default=[], dest="sets", metavar="[COMP.]NAME=VALUE",
                   help="override a parameter (COMP: plant, controller, reference, disturbance); repeatable")
    g = ap.add_argument_group("output")
    g.add_argument("--out", type=Path, help="output folder [runs/<plant>-<controller>-<trajectory>-<time>]")
    g.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    g.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    g.add_argument("-q", "--quiet", action="store_true", help="no progress line and no summary")
    return ap


def _x0(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(number(v) for v in text.split(","))
    except (ValueError, SyntaxError, ArithmeticError, RecursionError):
        raise ScenarioError(f"--x0 {text!r}: expected six numbers x,y,psi,u,v,r (pi allowed, e.g. pi/4)") from None
    if len(vals) != 6 or not all(map(math.isfinite, vals)):
        raise ScenarioError(f"--x0 {text!r}: expected six finite numbers x,y,psi,u,v,r, got {len(vals)}")
    return vals


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    fields = dict(plant=args.plant, controller=args.controller, reference=args.reference,
                  disturbance=args.disturbance, trajectory=args.trajectory, t_final=args.t_final, h=args.h,
                  model_error=args.model_error, ordering=args.ordering, vehicle=args.vehicle,
                  mapping=args.mapping)
    if args.x0:
        fields["x0"] = _x0(args.x0)
    if args.no_disturbance:
        fields["disturbance_on"] = False
    if args.scenario:
        sc = Scenario.from_file(args.scenario, **fields)
    else:
        sc = Scenario(**{k: v for k, v in fields.items() if v is not None})
    sc.sets = list(sc.sets) + list(args.sets)
    sc.alias_lines = list(args.aliases)
    return sc


class Progress:
    """A one-line progress indicator on stderr, refreshed at most 4 times a second."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, t: float, t_final: float) -> None:
        now = time.monotonic()
        if self.enabled and (now - self.last > 0.25 or t >= t_final):
            self.last = now
            sys.stderr.write(f"\r  t = {t:7.2f} / {t_final:g} s ({100 * t / t_final:5.1f} %)")
            if t >= t_final:
                sys.stderr.write("\n")
            sys.stderr.flush()


def print_summary(metrics: dict, paper: dict | None) -> None:
    print(f"{'index':<24}{'ours':>12}" + (f"{'paper':>12}{'ratio':>8}" if paper else ""))
    for k in SUMMARY:
        if k not in metrics or metrics[k] is None:
            continue
        v = metrics[k]
        line = f"{k:<24}{v:>12.4g}"
        if paper and k in paper:
            line += f"{paper[k]:>12.4g}{v / paper[k]:>8.2f}"
        print(line)


def paper_row(info: dict, sc: Scenario) -> dict | None:
    """The paper's Table 2-4 row for this case, if the run is one of the paper's cases."""
    from .paper_data import paper_row as row

    vehicle, law = info.get("vehicle"), info.get("law")
    if vehicle is None or law is None or vehicle.endswith("_sym"):
        return None
    return row(vehicle, law, sc.trajectory)


def main(argv: list[str] | None = None) -> int:
    """Parse, run, report; SIGINT and SIGTERM end the run at the next step (exit 130 / 143, one line)."""
    args = parser().parse_args(argv)
    with interrupt.deferred_signals():
        status = _main(args, argv)
    signum = interrupt.requested()
    if signum is not None and status in (0, 1):
        return interrupt.exit_status(signum)
    return status


def _main(args: argparse.Namespace, argv: list[str] | None) -> int:
    from .run import run_scenario

    command = ["iqv-cosim", *(argv if argv is not None else sys.argv[1:])]
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        if args.system:
            from .run import run_system

            out = args.out or Path("runs") / f"{args.system.stem}-{stamp}"
            outcome = run_system(args.system, out, t_final=args.t_final, h=args.h,
                                 ordering=args.ordering or "gauss-seidel", plots=not args.no_plots,
                                 overwrite=args.overwrite, progress=Progress(not args.quiet), command=command)
            if not args.quiet:
                print(f"{args.system}: {outcome.metrics.get('t_end')} s; results in {out}")
                print_summary(outcome.metrics, None)
            return _finish(outcome, out)
        sc = scenario_from_args(args)
        if args.write_system:
            from .systemstructure import spec_from_scenario, write_osp, write_ssd

            spec = spec_from_scenario(sc)
            for p in (write_osp(spec, args.write_system), write_ssd(spec, args.write_system)):
                print(p)
            return 0
        out = args.out or Path("runs") / f"{Path(sc.plant).stem}-{Path(sc.controller).stem}-{sc.trajectory}-{stamp}"
        outcome = run_scenario(sc, out, plots=not args.no_plots, overwrite=args.overwrite,
                               progress=Progress(not args.quiet), command=command)
    except IqvError as exc:
        signum = interrupt.requested()
        if signum is not None:  # e.g. a build subprocess killed by the same Ctrl-C
            print(f"iqv-cosim: interrupted by {interrupt.describe(signum)} ({exc})", file=sys.stderr)
            return interrupt.exit_status(signum)
        print(f"iqv-cosim: error: {exc}", file=sys.stderr)
        return 1
    except (OSError, ValueError, TypeError, ArithmeticError) as exc:  # a last line of defence: still one line
        print(f"iqv-cosim: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("iqv-cosim: interrupted", file=sys.stderr)
        return 130
    if not args.quiet:
        print(f"{Path(sc.plant).name} + {Path(sc.controller).name}, {sc.trajectory} path, "
              f"{outcome.metrics.get('t_end')} s, h = {sc.h} s, {sc.ordering}: results in {out}")
        print_summary(outcome.metrics, paper_row(outcome.info, sc))
    return _finish(outcome, out)


def _finish(outcome: object, out: Path) -> int:
    signum = outcome.result.interrupted_by
    if signum is not None:
        print(f"iqv-cosim: {outcome.result.error}; the rows computed so far are in {out}, marked INCOMPLETE",
              file=sys.stderr)
        return interrupt.exit_status(signum)
    if interrupt.requested() is not None:
        print(f"iqv-cosim: interrupted by {interrupt.describe(interrupt.requested())} after the run; "
              f"the results in {out} are {'complete' if outcome.complete else 'marked INCOMPLETE'}", file=sys.stderr)
        return interrupt.exit_status(interrupt.requested())
    if not outcome.complete:
        print(f"iqv-cosim: error: {outcome.result.error} (results up to the failure kept in {out}, "
              "marked INCOMPLETE)", file=sys.stderr)
        return 1
    return 0


def entry() -> None:
    """Console-script entry point: :func:`main`, then end the process without finalisation."""
    from .fmu import exit_process

    exit_process(main())


if __name__ == "__main__":
    entry()
