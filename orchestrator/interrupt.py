"""Ctrl-C and SIGTERM as a request to stop: never an exception raised inside an FMU.

Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread happens to be,
which in a co-simulation is usually inside a PythonFMU callback; PythonFMU turns any exception there
into ``fmi2Fatal`` and the instance can then not be freed (docs/design.md, trap F6).  Inside
:func:`deferred_signals` the two signals only record that they arrived; the master's stepping loop
(:meth:`orchestrator.master.CoSimulation.run`) looks at :data:`PENDING` once per step and ends the run
at the next communication point, with the rows computed so far kept and marked.  The entry points
then write what they have, free every FMU and exit with 128 + the signal number (130, 143).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

#: signal numbers received inside :func:`deferred_signals`, oldest first (the stepping loop reads it)
PENDING: list[int] = []

HANDLED = (signal.SIGINT, signal.SIGTERM)


def _record(signum: int, _frame: Any) -> None:
    PENDING.append(signum)


@contextlib.contextmanager
def deferred_signals() -> Iterator[list[int]]:
    """Within the block, SIGINT and SIGTERM append to :data:`PENDING` instead of interrupting.

    Only the main thread can install handlers; elsewhere the block changes nothing.
    """
    previous = {}
    try:
        for sig in HANDLED:
            previous[sig] = signal.signal(sig, _record)
    except ValueError:  # not the main thread
        pass
    try:
        yield PENDING
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def requested() -> int | None:
    """The first signal received, or None."""
    return PENDING[0] if PENDING else None


def describe(signum: int) -> str:
    """``SIGINT (Ctrl-C)`` / ``SIGTERM``."""
    name = signal.Signals(signum).name
    return f"{name} (Ctrl-C)" if signum == signal.SIGINT else name


def exit_status(signum: int) -> int:
    """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + int(signum)


def clear() -> None:
    """Forget the signals received (for a long-lived process that handled them)."""
    PENDING.clear()
