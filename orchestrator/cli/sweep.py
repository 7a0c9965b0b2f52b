"""``iqv-sweep``: run a campaign (sweep or Monte-Carlo) of closed-loop runs on Dask, or plot one.

Examples::

    iqv-sweep campaigns/heading.toml --out runs/heading
    iqv-sweep --plant cranger.fmu --controller bsiqv.fmu --trajectory complex \\
              --vary x0.psi=-pi:pi:16 --vary plant.m13=0:36:7 --out runs/quick
    iqv-sweep --vary 'error.m11=uniform(-0.2,0.2)' --vary 'error.X_u=uniform(-0.2,0.2)' \\
              --design random --samples 500 --seed 1 --engine inprocess --out runs/mc
    iqv-sweep campaigns/heading.toml --out runs/heading --scheduler tcp://HOST:8786
    iqv-sweep plot runs/heading

Re-running into the same folder skips the finished cases; a folder holding another campaign is refused
unless --overwrite.  Exit status 0 when the campaign ran (failed
cases are results: see the ``status`` and ``error`` columns), 1 with one line for a bad campaign, 130 /
143 after Ctrl-C / SIGTERM (finished cases kept).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path
from typing import Any

from ..campaign.factors import DEFAULT_MAX_CASES, KNOWN_FACTOR_NAMES, CampaignError, CampaignWarning, parse_vary
from . import guarded

#: iqv-cosim options that iqv-sweep refuses (one line) instead of ignoring: they act on one run's folder
#: or are iqv-cosim's own commands
NOT_TAKEN = {"system": "--system", "write_system": "--write-system", "fmu": "--fmu", "input_file": "--input",
             "fmu_dirs": "--fmu-dir",
             "stop_on": "--stop-on",
             "fmt": "--format", "panels": "--panels", "animate": "--animate", "list_params": "--list-params",
             "explain": "--explain"}


def parser() -> argparse.ArgumentParser:
    """iqv-cosim's scenario options plus the campaign's."""
    from ..campaign.checks import DEFAULT_CASE_TIMEOUT
    from ..version import __version__
    from .cosim import parser as cosim_parser

    ap = cosim_parser()
    ap.prog = "iqv-sweep"
    ap.allow_abbrev = False  # "--overw" is not --overwrite, "--h 3" is not --help
    for action in ap._actions:
        if isinstance(action, argparse._VersionAction):
            action.version = f"iqv-sweep {__version__}"
    ap.description = ("Run a campaign of closed-loop co-simulations (a base scenario plus factors: full grid or "
                      "random designs) on Dask and write one results table. The scenario options are iqv-cosim's; "
                      "given with a campaign file they override its [base]. 'iqv-sweep plot DIR' redraws the maps.")
    ap.epilog = __doc__.split("\n\n", 1)[1]
    ap.set_defaults(plant=None, controller=None, reference=None, disturbance=None)
    helps: dict[str, str] = {dest: argparse.SUPPRESS for dest in NOT_TAKEN}
    helps.update({"out": "the campaign's folder (required; a re-run into it skips the finished cases)",
                  "overwrite": "replace another campaign found in --out (its rows, table, manifest, plots); "
                               "without it such a folder is refused",
             "no_plots": "skip the robustness maps at the end (iqv-sweep plot DIR draws them later)",
             "quiet": "no progress bar or lines, no summary"})
    for action in ap._actions:  # iqv-cosim's options that mean something else here (refused if given)
        if action.dest in helps:
            action.help = helps[action.dest]
    ap.add_argument("campaign", nargs="?", type=Path, help="campaign file (TOML; see campaigns/)")
    g = ap.add_argument_group("campaign")
    g.add_argument("--vary", action="append", default=[], metavar="NAME=VALUES",
                   help=f"a factor: NAME = {', '.join(KNOWN_FACTOR_NAMES)}; VALUES = a,b,c | a:b:n "
                        "(n points, inclusive) | uniform(a,b) | normal(mu,sigma); repeatable")
    g.add_argument("--design", help="grid (default), random, lhs or sobol")
    g.add_argument("--samples", type=int, help="random designs: number of random points")
    g.add_argument("--seed", type=int, help="random designs: seed [0]")
    g.add_argument("--nominal-model", dest="nominal_model", choices=("follows", "keeps"),
                   help="does the controller's nominal model follow plant parameters changed by factors? [follows]")
    g.add_argument("--name", help="campaign name [the file stem or 'campaign']")
    g = ap.add_argument_group("engine")
    g.add_argument("--engine", choices=("fmu", "inprocess"),
                   help="fmu: the FMUs through our master (default); inprocess: our vehicles and laws without FMI")
    g.add_argument("--workers", type=int, help="LocalCluster worker processes, 1 to 4 per core [one per core]")
    g.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. tcp://HOST:8786")
    g.add_argument("--ship-fmus", dest="ship_fmus", choices=("auto", "always", "never"), default="auto",
                   help="send the campaign's FMU files (and --map, --vehicle FILE.json) to the workers, checked by "
                        "SHA-256 and kept in "
                        "each worker's local directory: auto = unless the cluster is iqv-sweep's own LocalCluster "
                        "[auto]; never: the workers share the client's files at the same paths")
    g.add_argument("--batch", type=int, help="cases per Dask task [fmu: about 0.25 s of cases a task, from their "
                                             "times; inprocess: up to 64]")
    g.add_argument("--case-timeout", type=float, dest="case_timeout", metavar="S", default=DEFAULT_CASE_TIMEOUT,
                   help="a case running longer is stopped (its worker restarted) and becomes a failed row with "
                        f"reason timeout; inf: no limit [{DEFAULT_CASE_TIMEOUT:g}]")
    g.add_argument("--keep-timeseries", action="store_true", dest="keep_timeseries",
                   help="write a run folder (timeseries.csv, metrics.json, manifest.json) per case under DIR/cases/")
    g.add_argument("--retry-failed", action="store_true", dest="retry_failed",
                   help="run the failed cases of an earlier run again (default: skip every finished case)")
    g.add_argument("--max-cases", type=int, dest="max_cases", default=DEFAULT_MAX_CASES, metavar="N",
                   help=f"refuse a campaign of more cases, before any is made [{DEFAULT_MAX_CASES:,}]")
    g.add_argument("--dry-run", action="store_true", dest="dry_run", help="check and list the cases, run nothing")
    return ap


def campaign_from_args(args: argparse.Namespace) -> Any:
    """The campaign of the command line: a campaign file and/or scenario options, plus --vary factors."""
    import dataclasses

    from ..campaign.spec import Campaign, load_campaign, with_overrides
    from ..model.scenario import Scenario, parse_x0

    defaults = parser()
    for dest, opt in NOT_TAKEN.items():
        if hasattr(args, dest) and getattr(args, dest) != defaults.get_default(dest):
            hint = "use it with iqv-cosim on one case; --keep-timeseries keeps every case's run folder"
            raise CampaignError(f"{opt} is an iqv-cosim option that iqv-sweep does not take ({hint})")
    names = [f.name for f in dataclasses.fields(Scenario) if f.name not in ("x0", "disturbance_on", "overrides",
                                                                             "alias_lines")]
    fields: dict[str, Any] = {k: getattr(args, k) for k in names if hasattr(args, k)}
    if args.x0:
        fields["x0"] = parse_x0(args.x0)
    if args.no_disturbance:
        fields["disturbance_on"] = False
    if args.campaign is not None:
        camp = load_campaign(args.campaign, args.max_cases)
    else:
        base = Scenario.from_file(args.scenario) if args.scenario else Scenario()
        camp = Campaign(base=base, name=args.name or "campaign")
    if args.scenario and args.campaign is not None:
        raise CampaignError("--scenario and a campaign file both give the base scenario; use one")
    camp = with_overrides(camp, fields, args.sets, [parse_vary(v, args.max_cases) for v in args.vary])
    if args.aliases:
        camp.base.alias_lines = list(camp.base.alias_lines) + list(args.aliases)
    changes = {k: getattr(args, k) for k in ("design", "samples", "seed", "nominal_model", "engine", "name")
               if getattr(args, k) is not None}
    if args.keep_timeseries:
        changes["keep_timeseries"] = True
    if args.native:
        changes["native"] = True
    camp = dataclasses.replace(camp, **changes)
    camp.check()
    if args.seed is not None and (camp.design or ("random" if any(f.random for f in camp.factors) else "grid")) \
            == "grid":
        raise CampaignError(f"--seed {args.seed}: seed is for random designs (random, lhs, sobol); a grid has no "
                            "random draws")
    if not camp.factors:
        raise CampaignError("nothing varies: give a campaign file with [factors] or --vary NAME=VALUES")
    return camp


def apply_limits(args: argparse.Namespace) -> None:
    """iqv-cosim's FMU size limits: set in the environment, so the LocalCluster's workers inherit them
    (on an existing cluster set the same variables for the workers)."""
    import os

    from .cosim import LIMIT_FLAGS

    for flag, env, _, _ in LIMIT_FLAGS:
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise CampaignError(f"{flag} must be a positive number, not {value!r}")
            os.environ[env] = repr(value)


def _run(args: argparse.Namespace) -> int:
    from .. import interrupt
    from ..campaign.api import CampaignInterrupted, run_cases_to_table
    from ..campaign.checks import check_batch, check_case_timeout, check_workers
    from ..campaign.engine import EngineSettings
    from ..campaign.expand import expand

    if args.max_cases < 1:
        raise CampaignError(f"--max-cases {args.max_cases}: a positive number of cases")
    check_workers(args.workers, args.scheduler)
    check_batch(args.batch)
    case_timeout = check_case_timeout(args.case_timeout)
    apply_limits(args)
    if args.paper_case is not None:
        from ..paper.start import use_paper_case

        use_paper_case(args.paper_case)
    if args.quiet:  # the rows say what Dask's own log lines would (a worker died, a connection closed)
        from ..campaign.engine import quiet_dask_logs

        quiet_dask_logs()
    interrupt.stop_at_once()  # while it sets up (expands, checks, claims the folder) a signal stops it at once
    camp = campaign_from_args(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CampaignWarning)
        cases = expand(camp, args.max_cases, lambda line: print(f"iqv-sweep: warning: {line}", file=sys.stderr))
    for w in caught:  # ours as one line each; any other warning as Python would have shown it
        if issubclass(w.category, CampaignWarning):
            print(f"iqv-sweep: warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    if args.dry_run:
        for c in cases:
            print(c.index, c.key, " ".join(f"{k}={v}" for k, v in c.factors.items()))
        if not args.quiet:
            print(f"{len(cases)} case(s); nothing run (--dry-run)")
        return 0
    settings = EngineSettings(engine=camp.engine, workers=args.workers, scheduler=args.scheduler,
                              batch=args.batch, progress=not args.quiet, case_timeout=case_timeout,
                              ship_fmus=args.ship_fmus)
    try:
        frame = run_cases_to_table(cases, args.out, settings, camp, args.retry_failed, overwrite=args.overwrite)
    except (CampaignInterrupted, interrupt.Interrupted) as exc:
        if isinstance(exc, CampaignInterrupted):
            n = int((exc.table["status"] == "ok").sum()) if len(exc.table) else 0
        else:  # stopped at once (while it set up, or wrote the table): the journal says what finished
            from ..campaign.store import load_rows

            n = sum(r["status"] == "ok" for r in load_rows(args.out).values()) if args.out.is_dir() else 0
        if not args.out.is_dir():  # stopped before any case finished: the folder it made is gone again
            print(f"iqv-sweep: stopped by {interrupt.describe(exc.signum)} before any case finished; nothing was "
                  "kept", file=sys.stderr)
        else:
            print(f"iqv-sweep: stopped by {interrupt.describe(exc.signum)}: {n} finished case(s) kept in "
                  f"{args.out}; run the same command again to go on", file=sys.stderr)
        return interrupt.exit_status(exc.signum)
    interrupt.stop_at_once(False)  # the campaign is written: a signal now only cuts the summary and the maps short
    ok = int((frame["status"] == "ok").sum())
    if not args.quiet:
        print(f"{len(frame)} case(s): {ok} ok, {len(frame) - ok} failed; table: {args.out / 'results.parquet'} "
              f"(and results.csv), manifest: {args.out / 'campaign.json'}")
    if not args.no_plots:
        from ..campaign.plot import plot_campaign

        for p in plot_campaign(args.out):
            if interrupt.requested() is not None:
                break
            if not args.quiet:
                print(p)
    late = interrupt.requested()
    if late is not None:
        print(f"iqv-sweep: interrupted by {interrupt.describe(late)} after the campaign; its {len(frame)} case(s) "
              f"are complete in {args.out}", file=sys.stderr)
        return interrupt.exit_status(late)
    return 0


def main(argv: list[str] | None = None) -> int:
    from .. import interrupt

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return guarded("iqv-sweep", lambda: _main(argv), argv)
    except interrupt.Interrupted as exc:  # while it set up: nothing was run, nothing half-written
        print(f"iqv-sweep: stopped by {interrupt.describe(exc.signum)} while setting up the campaign; no case "
              "was run", file=sys.stderr)
        return interrupt.exit_status(exc.signum)


def _main(argv: list[str]) -> int:
    if argv[:1] == ["plot"]:
        return _plot(argv[1:])
    ap = parser()
    args = ap.parse_args(argv)
    if args.out is None:  # a malformed command line: exit status 2, as argparse's own refusals
        ap.error("--out DIR is required (the campaign's folder; a re-run into it resumes)")
    return _run(args)


def _plot(argv: list[str]) -> int:
    from .parser import OneLineParser

    ap = OneLineParser(prog="iqv-sweep plot", description="Robustness maps of a finished campaign.")
    ap.add_argument("dir", type=Path, help="the campaign's folder (results.parquet)")
    ap.add_argument("--metric", action="append", dest="metrics",
                    help="a numeric column of the results table to map (repeatable) [RMS_e, MIAC_tau]")
    args = ap.parse_args(argv)
    from ..campaign.plot import completeness, plot_campaign

    state = completeness(args.dir)
    if state.incomplete:
        print(f"iqv-sweep: {args.dir} is an interrupted campaign ({state.title}); the maps show those cases only")
    for p in plot_campaign(args.dir, args.metrics):
        print(p)
    return 0
