"""Ctrl-C and SIGTERM as a request to stop: never an exception raised inside an FMU.

Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread happens to be,
which in a co-simulation is usually inside a PythonFMU callback; PythonFMU turns any exception there
into ``fmi2Fatal`` and the instance can then not be freed (docs/design.md, trap F6).  Inside
:func:`deferred_signals` the two signals only record that they arrived; the master's stepping loop
(:meth:`orchestrator.cosim.master.CoSimulation.run`) looks at :data:`PENDING` once per step and ends the run
at the next communication point, with the rows computed so far kept and marked.  The entry points
then write what they have, free every FMU and exit with 128 + the signal number (130, 143).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from typing import Any

#: signal numbers received inside :func:`deferred_signals`, oldest first (the stepping loop reads it)
PENDING: list[int] = []

HANDLED = (signal.SIGINT, signal.SIGTERM)

#: ``immediate``: outside FMU code a signal raises :class:`Interrupted` at once (a command-line tool
#: that can be stopped anywhere else: reading a file, waiting for a build); ``held``: how many
#: co-simulations have FMUs loaded (then a signal is only recorded, and the stepping loop acts on it)
_STATE = {"immediate": False, "held": 0}


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived while no FMU was loaded (:func:`stop_at_once`); ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {describe(signum)}")
        self.signum = signum


def _record(signum: int, _frame: Any) -> None:
    PENDING.append(signum)
    if _STATE["immediate"] and _STATE["held"] == 0:
        raise Interrupted(signum)


def stop_at_once(on: bool = True) -> None:
    """Within :func:`deferred_signals`, let a signal raise :class:`Interrupted` wherever no FMU is loaded.

    While a co-simulation holds FMUs (:func:`hold` ... :func:`release`) the signal is still only
    recorded: an exception inside a PythonFMU callback would be fmi2Fatal (docs/design.md, trap F6).
    A signal recorded there raises nothing later; the stepping loop ends the run at the next step.
    """
    _STATE["immediate"] = on


def hold() -> None:
    """A co-simulation loaded FMUs: record signals only, until :func:`release`."""
    _STATE["held"] += 1


def release() -> None:
    """The co-simulation freed its FMUs (the counterpart of :func:`hold`)."""
    _STATE["held"] = max(0, _STATE["held"] - 1)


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
        _STATE["immediate"] = False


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
