"""The console scripts: SIGINT and SIGTERM are deferred before anything heavy is imported.

``iqv-cosim``, ``iqv-build``, ``iqv-paper`` and ``iqv-sweep`` start here.  Importing the package's
modules (numpy, FMPy, the campaign engine) takes a few tenths of a second; a Ctrl-C in that window
would otherwise end in a ``KeyboardInterrupt`` traceback and a SIGTERM would kill the process without
a word.  Inside :func:`orchestrator.interrupt.deferred_signals` a signal that arrives while the tool
starts is reported in one line before anything runs (exit 130 / 143), and one that arrives later is
handled by the tool itself (a run ends at the next step with its rows kept and marked).
"""

from __future__ import annotations

import importlib
import os
import sys

from . import interrupt


def exit_process(code: int) -> None:
    """End a command-line process that has loaded FMUs: flush, then ``os._exit(code)``.

    PythonFMU 0.7.0 binaries can corrupt the heap while the interpreter shuts down after their
    libraries were loaded and unloaded (measured: 1 of 300 normal exits aborted with "corrupted
    double-linked list"; upstream NTNU-IHB/PythonFMU#228 reports the same; docs/design.md, trap F14).
    Every FMU is terminated and freed before this is called, and every file is closed, so skipping
    interpreter finalisation loses nothing.  Only for ``__main__`` entry points: never call it from
    library code.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _launch(module: str, prog: str) -> None:
    with interrupt.deferred_signals():
        main = importlib.import_module(module).main
        signum = interrupt.requested()
        if signum is not None:
            print(f"{prog}: interrupted by {interrupt.describe(signum)} while starting; nothing was run",
                  file=sys.stderr)
            exit_process(interrupt.exit_status(signum))
        status = main()
    exit_process(status)


def iqv_cosim() -> None:
    """``iqv-cosim``: one run (orchestrator.cli)."""
    _launch("orchestrator.cli", "iqv-cosim")


def iqv_build() -> None:
    """``iqv-build``: build the FMUs (orchestrator.build)."""
    _launch("orchestrator.build", "iqv-build")


def iqv_paper() -> None:
    """``iqv-paper``: the paper suite and its report (orchestrator.paper)."""
    _launch("orchestrator.paper", "iqv-paper")


def iqv_sweep() -> None:
    """``iqv-sweep``: campaigns (orchestrator.campaign.cli)."""
    _launch("orchestrator.campaign.cli", "iqv-sweep")
