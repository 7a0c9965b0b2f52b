"""One start path for every console script: signals deferred first, one error tail, one exit-code policy.

``iqv-cosim``, ``iqv-build``, ``iqv-paper`` and ``iqv-sweep`` (and ``python -m orchestrator.cli
COMMAND``, the same path) start in :func:`launch`.  Importing the package's modules (numpy, FMPy,
the campaign engine) takes a few tenths of a second; a Ctrl-C in that window would otherwise end in
a ``KeyboardInterrupt`` traceback and a SIGTERM would kill the process without a word.  Inside
:func:`orchestrator.interrupt.deferred_signals` a signal that arrives while the tool starts is
reported in one line before anything runs (exit 130 / 143), and one that arrives later is handled by
the tool itself (a run ends at the next step with its rows kept and marked).  This module imports
nothing heavy: only :mod:`orchestrator.interrupt` and :mod:`orchestrator.errors`.

Exit statuses, the same for every command:

====  ======================================================================================
0     done
1     a value, file or FMU that cannot be used, or a run that did not complete (one line)
2     a malformed command line: an unknown option, a missing value (argparse's own status)
130   stopped by SIGINT (Ctrl-C); 143: by SIGTERM (what was finished is kept and marked)
====  ======================================================================================

An unexpected exception (a bug of ours) is one line too, naming its type; ``--debug`` on any
command, or ``IQV_DEBUG=1`` in the environment, prints its traceback as well.
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import NamedTuple

from .. import interrupt
from ..errors import IqvError
from ..interrupt import exit_process


class Command(NamedTuple):
    """A console script: its name and the module whose ``main(argv) -> int`` it runs."""

    prog: str
    module: str
    doc: str


#: every command, by the name ``python -m orchestrator.cli NAME`` takes (the one list of them)
COMMANDS = {
    "cosim": Command("iqv-cosim", "orchestrator.cli.cosim", "one co-simulation run (or a system file)"),
    "build": Command("iqv-build", "orchestrator.cli.build", "build the FMUs into fmus/"),
    "paper": Command("iqv-paper", "orchestrator.cli.paper", "the paper suite and its report"),
    "sweep": Command("iqv-sweep", "orchestrator.cli.sweep", "campaigns: sweeps and Monte-Carlo studies on Dask"),
    "compare": Command("iqv-compare", "orchestrator.cli.compare", "several runs in one figure"),
}

#: the environment variable that turns on tracebacks for unexpected errors (as ``--debug`` does)
DEBUG_ENV = "IQV_DEBUG"
#: the option every command accepts for the same
DEBUG_FLAG = "--debug"


def debug_enabled(argv: Sequence[str] | None = None) -> bool:
    """Whether an unexpected error should print its traceback: ``--debug`` in ``argv`` or ``IQV_DEBUG``."""
    if os.environ.get(DEBUG_ENV, "").strip() not in ("", "0"):
        return True
    return argv is not None and DEBUG_FLAG in argv


def guarded(prog: str, body: Callable[[], int], argv: Sequence[str] | None = None) -> int:
    """Run a command's body with the one error tail: every failure is one line on stderr.

    :class:`~orchestrator.errors.IqvError` (what a user can mend) is ``prog: error: ...`` and exit 1;
    if a signal arrived meanwhile (a build subprocess killed by the same Ctrl-C) the signal's status
    wins.  ``OSError`` (a file, the disk) is the same line with its type.  Anything else is a bug of
    ours (or of a library below us): one line naming it, with the traceback under ``--debug``.
    ``SystemExit`` (argparse's exit 2, ``--help``) passes through.
    """
    try:
        return body()
    except IqvError as exc:
        signum = interrupt.requested()
        if signum is not None:
            print(f"{prog}: interrupted by {interrupt.describe(signum)} ({exc})", file=sys.stderr)
            return interrupt.exit_status(signum)
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file or the disk: the user can mend it, and it names the file
        return _unexpected(prog, exc, argv, "error")
    except MemoryError as exc:  # the machine, or a limit (ulimit -v): not a bug of ours
        print(f"{prog}: error: out of memory ({' '.join(str(exc).split())[:300] or 'MemoryError'})", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the last line of defence: still one line
        return _unexpected(prog, exc, argv, "internal error")


def _unexpected(prog: str, exc: BaseException, argv: Sequence[str] | None, label: str) -> int:
    debug = debug_enabled(sys.argv[1:] if argv is None else argv)
    if debug:
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    hint = "" if debug else f" (run with {DEBUG_FLAG} or {DEBUG_ENV}=1 for the traceback)"
    print(f"{prog}: {label}: {type(exc).__name__}: {' '.join(str(exc).split())}{hint}", file=sys.stderr)
    return 1


#: the smallest address-space limit a command starts under [bytes]: the default iqv-cosim run needs
#: 220-240 MiB on 2 cores (measured under ulimit -v: at 200 MiB OpenBLAS gives up with its own line, at 150
#: MiB lxml cannot map its library, at 220 MiB an FMU cannot start a thread), plus a third of margin
MIN_ADDRESS_SPACE = 320 * 2**20


def short_of_memory(prog: str) -> str | None:
    """The one line refusing to start under an address-space limit (``ulimit -v``) too small to run; else None.

    Below it the failures are not ours to word: OpenBLAS prints its own line and exits, an import fails
    half-way, a thread cannot start.
    """
    try:
        import resource
    except ImportError:  # Windows
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft >= MIN_ADDRESS_SPACE:
        return None
    return (f"{prog}: error: the address-space limit (ulimit -v) is {soft / 2**20:.0f} MiB, below the "
            f"{MIN_ADDRESS_SPACE / 2**20:.0f} MiB {prog} needs to run; raise it")


def launch(name: str | Command, argv: list[str] | None = None) -> None:
    """Start command ``name`` of :data:`COMMANDS` (or a :class:`Command`): defer signals, import it, run
    ``main(argv)``, exit.

    The process ends with :func:`orchestrator.interrupt.exit_process` (no interpreter finalisation:
    docs/design.md, trap F14).
    """
    command = COMMANDS[name] if isinstance(name, str) else name
    interrupt.PROGRAM["name"] = command.prog
    refused = short_of_memory(command.prog)
    if refused is not None:
        print(refused, file=sys.stderr)
        exit_process(1)
    with interrupt.deferred_signals():
        try:
            main = importlib.import_module(command.module).main
        except KeyboardInterrupt:  # pragma: no cover - only without deferred signals
            exit_process(130)
        except (MemoryError, ImportError, OSError) as exc:  # e.g. a library that cannot map its code (ulimit -v)
            print(f"{command.prog}: error: cannot start: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
                  f"{' (out of memory?)' if not isinstance(exc, MemoryError) else ''}", file=sys.stderr)
            exit_process(1)
        signum = interrupt.requested()
        if signum is not None:
            print(f"{command.prog}: interrupted by {interrupt.describe(signum)} while starting; nothing was run",
                  file=sys.stderr)
            exit_process(interrupt.exit_status(signum))
        status = guarded(command.prog, lambda: main(argv), sys.argv[1:] if argv is None else argv)
    exit_process(status)


def iqv_cosim() -> None:
    """``iqv-cosim``: one run (:mod:`orchestrator.cli.cosim`)."""
    launch("cosim")


def iqv_build() -> None:
    """``iqv-build``: build the FMUs (:mod:`orchestrator.cli.build`)."""
    launch("build")


def iqv_paper() -> None:
    """``iqv-paper``: the paper suite and its report (:mod:`orchestrator.cli.paper`)."""
    launch("paper")


def iqv_sweep() -> None:
    """``iqv-sweep``: campaigns (:mod:`orchestrator.cli.sweep`)."""
    launch("sweep")


def iqv_compare() -> None:
    """``iqv-compare``: several runs in one figure (:mod:`orchestrator.cli.compare`)."""
    launch("compare")
