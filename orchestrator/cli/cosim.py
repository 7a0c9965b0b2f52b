"""``iqv-cosim``: run the paper's closed loop (or your own FMUs) as an FMI co-simulation.

Examples::

    iqv-cosim                                    # C-Ranger + BS-IQV, linear path, 80 s
    iqv-cosim --plant ropos_c1.fmu --controller gismc.fmu --trajectory complex
    iqv-cosim --set controller.k=1.2 --set plant.n_substeps=20 --ordering jacobi
    iqv-cosim --plant my_vessel.fmu --vehicle cranger     # a third-party plant, C-Ranger gains
    iqv-cosim --list-params controller                    # every parameter of an FMU, with units
    iqv-cosim --explain                                   # what the summary's rows and warnings mean

Exit status 0 on success; 1 with one line ``iqv-cosim: error: ...`` on failure
(a run that stopped early keeps what it produced, marked INCOMPLETE).  The summary, the
warnings and the paper comparison are :mod:`orchestrator.results.summary`'s.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from controller_fmu.reference import FINAL_TIME, TRAJECTORIES
from plant_fmu.vehicles import vehicle_names

from .. import interrupt
from ..errors import FmuError, ScenarioError
from ..fmu.archive import ArchiveLimits
from ..fmu.solvers import DEFAULT_RTOL, DEFAULT_SUBSTEPS, METHODS, SolverOptions
from ..model.overrides import parse_overrides
from ..model.roles import ROLES
from ..model.scenario import ORDERINGS, Scenario, parse_x0
from ..results.animate import ANIMATION_FORMATS
from ..results.plots import FORMATS, PNG_DPI
from ..results.summary import GLOSSARY, format_summary
from ..suggest import near_names

if TYPE_CHECKING:
    from ..cosim.outcome import RunOutcome
from ..version import __version__
from . import guarded
from .parser import OneLineParser, Subcommand, expand_subcommand, subcommand_help

#: the FMU options' defaults (None in the parser, so that a given option can be told from a default)
DEFAULT_FMUS = {role: getattr(Scenario, role) for role in ("plant", "controller", "reference", "disturbance")}
#: options that --system does not use: the file says all of it (dest -> option as typed)
#: size limits for untrusted FMU files (orchestrator.fmu.archive): option, environment variable, what it bounds
LIMIT_FLAGS = (("--max-description-mb", "IQV_FMU_MAX_DESCRIPTION_MB", "modelDescription.xml is larger, in MiB",
                ArchiveLimits.max_description_bytes / 2**20),
               ("--max-extracted-mb", "IQV_FMU_MAX_EXTRACTED_MB", "members would extract to more, in MiB",
                ArchiveLimits.max_extracted_bytes / 2**20),
               ("--max-members", "IQV_FMU_MAX_MEMBERS", "archive has more members", ArchiveLimits.max_members),
               ("--max-variables", "IQV_FMU_MAX_VARIABLES", "modelDescription.xml declares more variables",
                ArchiveLimits.max_variables))
NOT_WITH_SYSTEM = {"plant": "--plant", "controller": "--controller", "reference": "--reference",
                   "disturbance": "--disturbance", "write_system": "--write-system", "scenario": "--scenario",
                   "trajectory": "--trajectory", "x0": "--x0", "no_disturbance": "--no-disturbance",
                   "model_error": "--model-error", "vehicle": "--vehicle", "mapping": "--map", "aliases": "--alias",
                   "sets": "--set", "native": "--native"}
#: the modes of iqv-cosim besides a run (the first word of the command line; the flags stay aliases)
SUBCOMMANDS = (
    Subcommand("list-params", "--list-params", True, "every parameter, input and output of an FMU or a role"),
    Subcommand("explain", "--explain", False, "the glossary of the summary and the warnings"),
    Subcommand("system", "--system", True, "run an OspSystemStructure.xml, SystemStructure.ssd or .ssp as written"),
    Subcommand("run-fmu", "--fmu", True, "run one FMU alone (its default experiment; inputs from --input CSV)"),
    Subcommand("write-system", "--write-system", True, "write the scenario as system files (a folder) or an .ssp"),
)
EPILOG = f"""\
{subcommand_help("iqv-cosim", SUBCOMMANDS)}

Outputs in --out: timeseries.csv, metrics.json (indices, warnings, paper comparison), manifest.json
and overview.png (every panel on one page; --panels adds each panel as its own file, --animate a GIF).

{GLOSSARY}"""


#: options whose value may start with "-" (a negative first number): "--x0 -1,0,..." is read as "--x0=-1,0,..."
VALUE_MAY_BE_NEGATIVE = ("--x0", "--set", "--alias", "--vary")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--x0 -pi/4,0,0,0,0,0`` -> ``--x0=-pi/4,0,0,0,0,0`` (argparse would take the value for an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in VALUE_MAY_BE_NEGATIVE and i + 1 < len(argv) and argv[i + 1].startswith("-") \
                and not argv[i + 1].startswith("--"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="iqv-cosim",
        description="Co-simulate trajectory tracking of an underactuated vessel (Herman, Sensors 2025) "
                    "from FMI 2.0 co-simulation FMUs: plant, controller, reference and disturbance. "
                    "Bare FMU names are looked up in fmus/ and our own FMUs are built there if missing.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"iqv-cosim {__version__}")
    g = ap.add_argument_group("information (print and exit)")
    g.add_argument("--list-params", metavar="FMU", dest="list_params",
                   help="print every parameter (unit, start value, description), input and output of an FMU; "
                        "FMU is a file, a bare name in fmus/, or a role (plant, controller, reference, disturbance): "
                        "then the FMU of that option, with the values this scenario would set")
    g.add_argument("--explain", action="store_true", help="print the glossary of the summary and the warnings")
    g = ap.add_argument_group("FMUs")
    g.add_argument("--plant", help=f"plant FMU (ours: {', '.join(f'{v}.fmu' for v in vehicle_names())}) "
                                   f"[{DEFAULT_FMUS['plant']}]")
    g.add_argument("--controller", help=f"controller FMU (bsiqv, gismc, adsmc) [{DEFAULT_FMUS['controller']}]")
    g.add_argument("--reference", help=f"reference trajectory FMU [{DEFAULT_FMUS['reference']}]")
    g.add_argument("--disturbance", help=f"disturbance FMU [{DEFAULT_FMUS['disturbance']}]")
    for flag, env, what, default in LIMIT_FLAGS:
        g.add_argument(flag, type=float, metavar="N", help=f"refuse an FMU whose {what} (or set {env}) [{default:g}]")
    g.add_argument("--native", action="store_true",
                   help="use the native C twins of our FMUs (fmus/native/, translated from the same Python, no "
                        "Python inside; built first if missing); third-party and *_me FMUs stay as given")
    g.add_argument("--system", type=path_argument, metavar="FILE",
                   help="run an OspSystemStructure.xml, a SystemStructure.ssd or an .ssp archive as written; of the "
                        "options below only the solver options, "
                        "--t-final, --step, --ordering and the output options apply (others are an error)")
    g.add_argument("--fmu", type=path_argument, metavar="FILE",
                   help="run one FMU alone, any FMU (FMI 2.0 or 3.0, CS or ME): its DefaultExperiment unless "
                        "--t-final/--step say otherwise, --set for its variables, --input for its inputs, the "
                        "solver options for Model Exchange")
    g.add_argument("--input", type=path_argument, metavar="CSV", dest="input_file",
                   help="with --fmu: the FMU's inputs over time, FMPy's format (a time column, then one column per "
                        "input; a time given twice is a step)")
    g.add_argument("--fmu-dir", type=path_argument, metavar="DIR", dest="fmu_dirs", action="append", default=[],
                   help="with --system: FMUs from DIR may be loaded too (by default only those in the system file's "
                        "folder, iqv-cosim's built FMUs, or an .ssp's own members); repeatable")
    g.add_argument("--write-system", type=path_argument, metavar="DIR|FILE.ssp", dest="write_system",
                   help="write the scenario as OspSystemStructure.xml and SystemStructure.ssd into DIR, or as one "
                        "SSP archive (SSD + FMUs) when the name ends in .ssp, and exit")
    g = ap.add_argument_group("scenario")
    g.add_argument("--scenario", type=path_argument,
                   help="JSON file with any of the options below (options given here win)")
    g.add_argument("--trajectory", choices=TRAJECTORIES, help="desired path: eq. 56 or eq. 57 [linear]")
    g.add_argument("--t-final", type=float, dest="t_final",
                   help=f"final time [s] (default {FINAL_TIME['linear']:g} linear, {FINAL_TIME['complex']:g} complex)")
    g.add_argument("--step", type=float, dest="h", help="communication step h [s] [0.05]")
    g.add_argument("--x0", help="initial state x,y,psi,u,v,r [m,m,rad,m/s,m/s,rad/s] [0.7,0.7,psi0,0,0,0 with the "
                   "controller's calibrated psi0; pi/4 for a third-party controller]")
    g.add_argument("--paper-case", type=path_argument, dest="paper_case", metavar="FILE",
                   help="the calibration file of the paper's start (one written by iqv-paper calibrate DIR) "
                        "[orchestrator/paper/data/paper_case.json]")
    g.add_argument("--no-disturbance", action="store_true", help="switch the paper's disturbance off")
    g.add_argument("--model-error", type=float, dest="model_error",
                   help="controller's nominal inertia and drag = plant's x (1 + value) [0]")
    g.add_argument("--vehicle", choices=vehicle_names(), metavar="VEHICLE",
                   help=f"gain preset vehicle, one of {', '.join(vehicle_names())} "
                        "(default: recognised from the plant's parameters)")
    g.add_argument("--ordering", choices=ORDERINGS, help="master algorithm [gauss-seidel]")
    g.add_argument("--stop-on", dest="stop_on", metavar="COMP.VAR[OP VALUE]",
                   help="end the run cleanly (exit 0, the row kept) after the first step at whose end the output "
                        "COMP.VAR is true, or COMP.VAR OP VALUE holds (OP: < <= > >= == !=), e.g. 'plant.x>10'")
    g.add_argument("--solver", type=solver_argument, metavar="[COMP=]METHOD[,...]",
                   help=f"integrate Model Exchange FMUs with this solver ({', '.join(METHODS)}; an FMU with both "
                        "interfaces then runs as ME; default: co-simulation where the FMU has it, else cvode); with "
                        "--system, COMP=METHOD,... chooses per component (the others run as co-simulation where they "
                        "can)")
    g.add_argument("--rtol", type=float, help=f"cvode relative tolerance [{DEFAULT_RTOL:g}]")
    g.add_argument("--atol", type=float, help="cvode absolute tolerance, times each state's nominal [rtol]")
    g.add_argument("--substeps", type=int, help=f"rk4/euler internal steps per communication step [{DEFAULT_SUBSTEPS}]")
    g.add_argument("--map", dest="mapping", metavar="FILE", type=lambda t: str(path_argument(t)),
                   help="mapping of a third-party FMU's variables to ours (component.ours = theirs [factor [offset]])")
    g.add_argument("--alias", action="append", default=[], dest="aliases", metavar="COMP.OURS=THEIRS [F [O]]",
                   help="one mapping line on the command line (our = F * their + O); repeatable, added to --map")
    g.add_argument("--set", action="append", default=[], dest="sets", metavar="[COMP.]NAME=VALUE",
                   help="override a parameter (COMP: plant, controller, reference, disturbance); repeatable")
    g = ap.add_argument_group("output")
    g.add_argument("--out", type=path_argument, help="output folder [runs/<plant>-<controller>-<trajectory>-<time>]")
    g.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    g.add_argument("--no-plots", action="store_true", help="skip the figures")
    g.add_argument("--format", choices=FORMATS, dest="fmt",
                   help=f"figure file format [png, {PNG_DPI} dpi]")
    g.add_argument("--panels", action="store_true",
                   help="also write each panel as its own file (fig_a_path, fig_heading, ...; slower)")
    g.add_argument("--animate", nargs="?", const="gif", choices=ANIMATION_FORMATS, metavar="gif|mp4",
                   help="also write animation.gif (or .mp4, needs ffmpeg) of the vessel along the path")
    g.add_argument("-q", "--quiet", action="store_true", help="no progress line and no summary")
    return ap


def solver_argument(text: str) -> str:
    """``--solver``: a method, or ``COMP=METHOD`` pairs separated by commas (checked here, used later)."""
    for part in text.split(","):
        method = part.split("=", 1)[-1].strip()
        comp = part.split("=", 1)[0].strip() if "=" in part else None
        if method not in METHODS or (comp is not None and not comp):
            raise argparse.ArgumentTypeError(f"{text!r}: expected one of {', '.join(METHODS)} or COMP=METHOD,... "
                                             f"(METHOD: {', '.join(METHODS)})")
    return text


def solver_choice(args: argparse.Namespace) -> SolverOptions | dict[str, SolverOptions] | None:
    """The solver options of ``--solver [COMP=]METHOD[,...]``, ``--rtol``, ``--atol``, ``--substeps``: one
    :class:`SolverOptions` for every Model Exchange candidate, or one per named component."""
    text = args.solver
    if text is None or "=" not in text:
        return Scenario(solver=text, rtol=args.rtol, atol=args.atol, substeps=args.substeps).solver_options()
    out: dict[str, SolverOptions] = {}
    for part in text.split(","):
        comp, method = (x.strip() for x in part.split("=", 1))
        if comp in out:
            raise ScenarioError(f"--solver {text}: {comp} is given twice")
        cvode = method == "cvode"
        out[comp] = SolverOptions(method, args.rtol if cvode else None, args.atol if cvode else None,
                                  None if cvode else args.substeps)
    methods = {o.method for o in out.values()}
    for flag, value, ok in (("--rtol", args.rtol, "cvode" in methods), ("--atol", args.atol, "cvode" in methods),
                            ("--substeps", args.substeps, bool(methods - {"cvode"}))):
        if value is not None and not ok:
            raise ScenarioError(f"{flag} applies to {'cvode' if flag != '--substeps' else 'rk4 and euler'}, and "
                                f"--solver {text} names no component with it")
    return out


def stop_condition(args: argparse.Namespace, single: str | None = None):  # noqa: ANN201  (StopCondition | None)
    """``--stop-on`` read (one line if malformed); for run-fmu a bare ``VAR...`` names the FMU's output."""
    from ..model.stop import parse_stop_condition

    if args.stop_on is None:
        return None
    text = args.stop_on
    if single is not None and not text.startswith(f"{single}."):
        text = f"{single}.{text}"
    return parse_stop_condition(text)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    if args.solver is not None and "=" in args.solver:
        raise ScenarioError(f"--solver {args.solver}: a solver per component is for --system and run-fmu; a "
                            "scenario's Model Exchange candidate is its plant: give --solver METHOD")
    fields = dict(plant=args.plant, controller=args.controller, reference=args.reference,
                  disturbance=args.disturbance, trajectory=args.trajectory, t_final=args.t_final, h=args.h,
                  model_error=args.model_error, ordering=args.ordering, vehicle=args.vehicle,
                  mapping=args.mapping, solver=args.solver, rtol=args.rtol, atol=args.atol, substeps=args.substeps)
    if args.x0 is not None:
        fields["x0"] = parse_x0(args.x0)
    if args.no_disturbance:
        fields["disturbance_on"] = False
    if args.scenario:
        sc = Scenario.from_file(args.scenario, **fields)
    else:
        sc = Scenario(**{k: v for k, v in fields.items() if v is not None})
    sc.overrides = {**sc.overrides, **parse_overrides(args.sets)}  # the command line's --set win over the file's
    sc.alias_lines = list(args.aliases)
    if args.native:
        from ..cosim.native import native_scenario

        sc = native_scenario(sc)
    return sc


def input_warnings(sc: Scenario) -> list[str]:
    """Values that are allowed but most likely a mistake (one line each; :mod:`orchestrator.model.value_warnings`)."""
    from ..model.value_warnings import scenario_warnings

    return scenario_warnings(sc.x0, sc.model_error)


def ignored_by_system(args: argparse.Namespace) -> list[str]:
    """The options given together with --system that it would not use."""
    return [opt for dest, opt in NOT_WITH_SYSTEM.items() if getattr(args, dest) not in (None, False, [])]


def figure_options(args: argparse.Namespace):
    """:class:`~orchestrator.results.plots.FigureOptions` from the output options (False with --no-plots)."""
    from ..results.plots import FigureOptions

    if args.no_plots:
        given = [o for o, v in (("--format", args.fmt), ("--panels", args.panels), ("--animate", args.animate)) if v]
        if given:
            verb = "sets" if len(given) == 1 else "set"
            raise ScenarioError(f"{' and '.join(given)} {verb} how figures are drawn, but --no-plots draws none")
        return False
    if args.animate:
        from ..results.animate import check_format

        check_format(args.animate)
    return FigureOptions(fmt=args.fmt or "png", panels=args.panels, animation=args.animate)


def list_params(args: argparse.Namespace) -> str:
    """The text of ``--list-params``: an FMU file or name, or a role of this scenario (with its values)."""
    from ..cosim.plan import plan_scenario, resolve_fmu
    from ..fmu.listing import listing

    if args.list_params in ROLES:
        plan = plan_scenario(scenario_from_args(args))
        return listing(plan.paths[args.list_params], plan.parameters.get(args.list_params, {}))
    try:
        return listing(resolve_fmu(args.list_params))
    except FmuError:
        near = [r for r in near_names(args.list_params, ROLES, n=1) if "/" not in args.list_params]
        if near and not Path(args.list_params).suffix:  # a misspelt role, not an FMU name
            raise ScenarioError(f"--list-params {args.list_params}: neither an FMU nor a role; did you mean "
                                f"{near[0]} (roles: {', '.join(ROLES)})?") from None
        raise


class Progress:
    """A one-line progress indicator on stderr, refreshed at most 4 times a second."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.last = 0.0
        self.shown = False  # a progress line is open (not yet ended by a newline)

    def __call__(self, t: float, t_final: float) -> None:
        now = time.monotonic()
        if self.enabled and (now - self.last > 0.25 or t >= t_final):
            self.last = now
            sys.stderr.write(f"\r  t = {t:7.2f} / {t_final:g} s ({100 * t / t_final:5.1f} %)")
            self.shown = t < t_final
            if t >= t_final:
                sys.stderr.write("\n")
            sys.stderr.flush()

    def close(self) -> None:
        """End the progress line of a run that stopped before t_final (so what follows starts a line)."""
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
            self.shown = False


def main(argv: list[str] | None = None) -> int:
    """Parse, run, report; SIGINT and SIGTERM end the run at the next step (exit 130 / 143, one line)."""
    words = expand_subcommand(sys.argv[1:] if argv is None else argv, SUBCOMMANDS)
    args = parser().parse_args(join_negative_values(words))
    for flag, env, _, _ in LIMIT_FLAGS:  # the limits apply to every FMU read in this process and its children
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                print(f"iqv-cosim: error: {flag} must be a positive number, not {value!r}", file=sys.stderr)
                return 1
            os.environ[env] = repr(value)
    with interrupt.deferred_signals():
        interrupt.stop_at_once()  # outside FMU code (reading files, building, writing) a signal stops at once
        try:
            status = guarded("iqv-cosim", lambda: _main(args, argv), argv)
        except interrupt.Interrupted as exc:
            out = args.out
            kept = out is not None and (Path(out) / "INCOMPLETE").is_file()
            print(f"iqv-cosim: {exc}; " + (f"what was written is in {out}, marked INCOMPLETE" if kept
                                           else "nothing of this run was written"), file=sys.stderr)
            return interrupt.exit_status(exc.signum)
    signum = interrupt.requested()
    if signum is not None and status in (0, 1):
        return interrupt.exit_status(signum)
    return status


def default_out(name: str) -> Path:
    """``runs/<name>-<date>-<time>``, with ``-2``, ``-3``, ... when a run of the same second has that name."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{name}-{stamp}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def path_argument(text: str) -> Path:
    """A path option's value: never empty (``--out ""`` would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path; give one or leave the option out")
    return Path(text)


def check_paths(args: argparse.Namespace) -> None:
    """Options with a value may not be empty (an empty --x0 would be ignored)."""
    if args.x0 is not None and not args.x0.strip():
        raise ScenarioError(f"--x0 {args.x0!r}: empty; give six numbers or leave the option out")


def _main(args: argparse.Namespace, argv: list[str] | None) -> int:
    command = ["iqv-cosim", *(argv if argv is not None else sys.argv[1:])]
    progress = Progress(not args.quiet)
    try:
        check_paths(args)
        if args.paper_case is not None:
            from ..paper.start import use_paper_case

            use_paper_case(args.paper_case)
        if args.explain:
            print(GLOSSARY, end="")
            return 0
        if args.list_params:
            print(list_params(args))
            return 0
        if args.input_file is not None and args.fmu is None:
            raise ScenarioError("--input feeds the inputs of one FMU run alone: give it with run-fmu FILE (--fmu)")
        if args.fmu is not None:
            if args.system:
                raise ScenarioError("run-fmu (--fmu) and system (--system) are two modes; give one")
            return _run_fmu(args, command, progress)
        if args.system:
            return _run_system(args, command, progress)
        if args.fmu_dirs:
            raise ScenarioError("--fmu-dir says where the FMUs of a system file may come from; it applies to "
                                "--system FILE only")
        return _run_scenario(args, command, progress)
    finally:
        progress.close()


def _run_system(args: argparse.Namespace, command: list[str], progress: Progress) -> int:
    from ..systems.run import run_system

    ignored = ignored_by_system(args)
    if ignored:
        raise ScenarioError(f"--system runs {args.system} as written and does not use {', '.join(ignored)}; "
                            "put them into the file, or run the scenario without --system")
    out = args.out or default_out(args.system.stem)
    notes: list[str] = []
    outcome = run_system(args.system, out, t_final=args.t_final, h=args.h, ordering=args.ordering or "gauss-seidel",
                         plots=figure_options(args), overwrite=args.overwrite, progress=progress, command=command,
                         solver=solver_choice(args), notes=notes.append, stop_on=stop_condition(args),
                         fmu_dirs=args.fmu_dirs)
    progress.close()
    if not args.quiet:
        for line in notes:
            print(f"note: {line}")
        print(f"{args.system}: {_seconds(outcome.metrics.get('t_end'))}; results in {out}")
        print(format_summary(outcome.metrics))
    return _finish(outcome, out)


#: options run-fmu does not use (dest -> option as typed): the scenario's roles and the system's wiring
NOT_WITH_FMU = {k: v for k, v in NOT_WITH_SYSTEM.items() if k != "sets"} | {"ordering": "--ordering"}


def _run_fmu(args: argparse.Namespace, command: list[str], progress: Progress) -> int:
    from ..model.overrides import parse_overrides
    from ..systems.run import run_fmu

    ignored = [opt for dest, opt in NOT_WITH_FMU.items() if getattr(args, dest) not in (None, False, [])]
    if ignored:
        raise ScenarioError(f"run-fmu runs {args.fmu} alone and does not use {', '.join(ignored)}")
    if not args.fmu.is_file():
        raise FmuError(f"{args.fmu}: no such FMU file")
    solver = solver_choice(args)
    if isinstance(solver, dict):
        raise ScenarioError(f"--solver {args.solver}: run-fmu has one component; give --solver METHOD")
    parameters = {}
    for name, value in parse_overrides(args.sets).items():
        parameters[name.split(".", 1)[1] if name.startswith("fmu.") else name] = value
    out = args.out or default_out(args.fmu.stem)
    notes: list[str] = []
    outcome = run_fmu(args.fmu, out, args.input_file, t_final=args.t_final, h=args.h, parameters=parameters,
                      plots=figure_options(args), overwrite=args.overwrite, progress=progress, command=command,
                      solver=solver, notes=notes.append, stop_on=stop_condition(args, "fmu"))
    progress.close()
    if not args.quiet:
        for line in notes:
            print(f"note: {line}")
        print(f"{args.fmu}: {_seconds(outcome.metrics.get('t_end'))}; results in {out}")
        print(format_summary(outcome.metrics))
    return _finish(outcome, out)


def _run_scenario(args: argparse.Namespace, command: list[str], progress: Progress) -> int:
    from ..cosim.run import run_scenario

    plots = figure_options(args)
    sc = scenario_from_args(args)
    sc.check("command line")  # a value the run would refuse is an error before any warning about it
    for line in input_warnings(sc):
        print(f"iqv-cosim: warning: {line}", file=sys.stderr)
    if args.write_system:
        unused = [flag for flag, v in (("--out", args.out), ("--no-plots", args.no_plots), ("--format", args.fmt),
                                       ("--panels", args.panels), ("--animate", args.animate)) if v]
        if unused:
            raise ScenarioError(f"--write-system writes the system files and runs nothing, so {', '.join(unused)} "
                                "would do nothing; run the files with --system FILE and give them there")
        for p in write_system(sc, args.write_system, args.overwrite, ordering_given=args.ordering is not None):
            if not args.quiet:
                print(p)
        return 0
    out = args.out or default_out(f"{Path(sc.plant).stem}-{Path(sc.controller).stem}-{sc.trajectory}")
    outcome = run_scenario(sc, out, plots=plots, overwrite=args.overwrite, progress=progress, command=command,
                           stop_on=stop_condition(args))
    progress.close()
    if not args.quiet:
        print(f"{_fmu_name(sc.plant)} + {_fmu_name(sc.controller)}, {sc.trajectory} path, "
              f"{_seconds(outcome.metrics.get('t_end'))}, h = {sc.h:g} s, {sc.ordering}: results in {out}")
        print(format_summary(outcome.metrics))
    return _finish(outcome, out)


def write_system(sc: Scenario, target: Path, overwrite: bool, ordering_given: bool = False) -> list[Path]:
    """``--write-system``: the scenario as an .ssp archive, or as OSP and SSD files in a folder; the paths written.

    Existing files are replaced only with ``--overwrite``; a mapping with a factor or offset has no OSP form, so
    then only the SSD is written (with a warning).  What the files cannot hold gets a warning line each: the
    master's ordering (none of the formats has one) and, in OspSystemStructure.xml, the stop time.
    """
    from ..systems.structure import spec_from_scenario, write_osp, write_ssd

    spec = spec_from_scenario(sc)
    ssp = target.suffix == ".ssp"
    linear = [c for c in spec.connections if (c.gain, c.offset) != (1.0, 0.0)]
    names = [target] if ssp else [target / "SystemStructure.ssd"] + ([] if linear else
                                                                      [target / "OspSystemStructure.xml"])
    existing = [str(p) for p in names if p.exists()]
    if existing and not overwrite:
        raise ScenarioError(f"{', '.join(existing)} exist(s); choose another --write-system or pass --overwrite")
    if ssp:  # one archive: the SSD and the FMUs (orchestrator.systems.ssp)
        from ..systems.ssp import write_ssp

        return [write_ssp(spec, target)]
    if ordering_given or sc.ordering != "gauss-seidel":
        print(f"iqv-cosim: warning: the system files hold no master ordering; run them with --system FILE "
              f"--ordering {sc.ordering}", file=sys.stderr)
    if linear:
        print(f"iqv-cosim: warning: connection {linear[0]} scales or offsets a value, which OspSystemStructure.xml "
              "cannot express: wrote only SystemStructure.ssd", file=sys.stderr)
        return [write_ssd(spec, target)]
    from ..systems.run import SYSTEM_DURATION

    if sc.final_time != SYSTEM_DURATION:
        print(f"iqv-cosim: warning: OspSystemStructure.xml holds no stop time (SystemStructure.ssd does; --system "
              f"runs it {SYSTEM_DURATION:g} s): run it with --system FILE --t-final {sc.final_time:g}",
              file=sys.stderr)
    return [write_osp(spec, target), write_ssd(spec, target)]


def _fmu_name(name: str) -> str:
    """``cranger.fmu``, ``fmi3/cranger.fmu``, ``native/cranger.fmu`` (the FMI 3.0 and native builds have the same
    file name)."""
    p = Path(name)
    return f"{p.parent.name}/{p.name}" if p.parent.name in ("fmi3", "native") else p.name


def _seconds(t: float | None) -> str:
    """``1776.6 s`` (not ``1776.6000000000001 s``)."""
    return "no time recorded" if t is None else f"{t:.10g} s"


def _finish(outcome: RunOutcome, out: Path) -> int:
    signum = outcome.result.interrupted_by
    if signum is not None:
        print(f"iqv-cosim: {outcome.result.error}; the rows computed so far are in {out}, marked INCOMPLETE",
              file=sys.stderr)
        return interrupt.exit_status(signum)
    late = interrupt.requested()  # the first signal: it stays the same once received
    if late is not None:
        print(f"iqv-cosim: interrupted by {interrupt.describe(late)} after the run; "
              f"the results in {out} are {'complete' if outcome.complete else 'marked INCOMPLETE'}", file=sys.stderr)
        return interrupt.exit_status(late)
    if not outcome.complete:
        print(f"iqv-cosim: error: {outcome.result.error} (results up to the failure kept in {out}, "
              "marked INCOMPLETE)", file=sys.stderr)
        return 1
    return 0
