"""``iqv-build``: build the iqv-cosim FMUs into ``fmus/`` (the library: :mod:`orchestrator.build`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import interrupt
from ..build.fmi3 import FMI3_TARGETS, Fmi3Target
from ..build.native_twins import TwinTarget
from ..build.targets import TARGETS, TWIN_TARGETS, Target, build_fmus
from ..errors import IqvError
from . import guarded
from .parser import OneLineParser


def main(argv: list[str] | None = None) -> int:

    targets: list[Target | Fmi3Target | TwinTarget] = [*TARGETS.values(), *FMI3_TARGETS.values(),
                                                       *TWIN_TARGETS.values()]
    listing = "\n".join(f"  {t.name + '.fmu':<24} {t.doc}" for t in targets)
    ap = OneLineParser(
        prog="iqv-build", description="Build the iqv-cosim FMUs into fmus/.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"targets:\n{listing}\n\nThe PythonFMU FMUs (FMI 2.0 Co-Simulation; fmi3/*: FMI 3.0) run in a Python "
               "host's interpreter or,\nin a host without Python, in this venv's Python, which their binary (a loader "
               "shim compiled here) finds by itself.\nThe *_me FMUs are native C (FMI 2.0 Model Exchange + "
               "Co-Simulation, no Python at run time),\nand native/* are the native C twins of the PythonFMU FMUs "
               "(FMI 2.0 Co-Simulation, translated from the same Python;\nchoose them with iqv-cosim --native or "
               "iqv-sweep --native); both are compiled here with $CC or cc/gcc/clang\nand FMPy's FMI 2.0 headers. "
               "Without a C compiler the default build leaves them out and says so.")
    ap.add_argument("names", nargs="*", help="targets (default all; see below)")
    ap.add_argument("--dest", type=Path, default=None, help="output folder (default: fmus/)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = ap.parse_args(argv)
    return guarded("iqv-build", lambda: _build(args), argv)


def _build(args: argparse.Namespace) -> int:
    with interrupt.deferred_signals():  # a signal stops the build at once (no FMU is loaded in this process)
        interrupt.stop_at_once()
        try:
            build_fmus(args.names or None, args.dest, args.force, verbose=True)
        except interrupt.Interrupted:
            pass  # reported below; the FMU being built is not written (it is renamed into place when complete)
        except (KeyError, RuntimeError, OSError, IqvError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) else str(exc)
            if interrupt.requested() is None:
                print(f"iqv-build: error: {str(msg).splitlines()[0]}", file=sys.stderr)
                return 1
    signum = interrupt.requested()  # the first signal: it stays the same once received
    if signum is not None:
        print(f"iqv-build: interrupted by {interrupt.describe(signum)}; "
              "the FMUs built so far are complete, no partial file is left", file=sys.stderr)
        return interrupt.exit_status(signum)
    return 0
