"""Ctrl-C and SIGTERM as a request to stop: never an exception raised inside an FMU.

Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread happens to be,
which in a co-simulation is usually inside a PythonFMU callback; PythonFMU turns any exception there
into ``fmi2Fatal`` and the instance can then not be freed (docs/design.md, trap F6).  Inside
:func:`deferred_signals` the two signals only record that they arrived; the master's stepping loop
(:meth:`orchestrator.cosim.master.CoSimulation.run`) looks at :data:`PENDING` once per step and ends the run
at the next communication point, with the rows computed so far kept and marked.  The entry points
then write what they have, free every FMU and exit with 128 + the signal number (130, 143).

A second signal escalates, even while the main thread is inside a C function that does not return (an
FMU spinning in ``fmi2GetDerivatives`` never lets Python run its handler): :func:`deferred_signals`
also gives the signals a wake-up descriptor (:func:`signal.set_wakeup_fd`, written by the C-level handler
whatever the main thread does) that a watchdog thread reads.  At the second signal the watchdog runs the
escalation hooks registered with :func:`escalation` (a run writes the rows it has; a campaign stops its
worker processes), prints one line and ends the process (:func:`exit_process`, 128 + the signal).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

#: signal numbers received inside :func:`deferred_signals`, oldest first (the stepping loop reads it)
PENDING: list[int] = []

HANDLED = (signal.SIGINT, signal.SIGTERM)

#: ``immediate``: outside FMU code a signal raises :class:`Interrupted` at once (a command-line tool
#: that can be stopped anywhere else: reading a file, waiting for a build); ``held``: how many
#: co-simulations have FMUs loaded (then a signal is only recorded, and the stepping loop acts on it)
_STATE = {"immediate": False, "held": 0, "deferring": 0}
#: the watchdog of the second signal: the wake-up pipe, how many deferred blocks are open, the signals it saw
#: the watchdog's state; ``generation`` names the current watchdog: one whose block has ended (its pipe closed)
#: may still be reading a byte of that block's signal, which must not count towards a later block's second signal
_WATCH: dict[str, Any] = {"depth": 0, "pipe": None, "thread": None, "seen": 0, "previous_fd": -1, "generation": 0}
_WATCH_LOCK = threading.Lock()
#: escalation hooks (a function of the signal number returning what it kept, one phrase, or None), last first
_HOOKS: list[Callable[[int], str | None]] = []
#: the program named in the escalation's line (set by the console scripts' start path)
PROGRAM = {"name": os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "iqv"}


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
    """Within the block, SIGINT and SIGTERM append to :data:`PENDING` instead of interrupting; a second
    one escalates (see the module docstring).

    Only the main thread can install handlers; elsewhere the block changes nothing.  Blocks may nest; the
    state of :func:`stop_at_once` is restored when a block ends.
    """
    previous = {}
    immediate = _STATE["immediate"]
    try:
        for sig in HANDLED:
            previous[sig] = signal.signal(sig, _record)
    except ValueError:  # not the main thread
        pass
    watching = bool(previous) and _start_watch()
    _STATE["deferring"] += bool(previous)
    try:
        yield PENDING
    finally:
        _STATE["deferring"] -= bool(previous)
        if watching:
            _stop_watch()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _STATE["immediate"] = immediate


def deferring() -> bool:
    """Whether a :func:`deferred_signals` block is open (a console script; a library call has none)."""
    return _STATE["deferring"] > 0


def raise_pending() -> None:
    """Raise :class:`Interrupted` for a signal recorded earlier (e.g. while FMUs were held during a set-up)."""
    if PENDING:
        raise Interrupted(PENDING[0])


@contextlib.contextmanager
def recorded_only() -> Iterator[None]:
    """Within a :func:`stop_at_once` block: only record signals here (code that must not be cut anywhere,
    e.g. while a cluster of worker processes starts or stops); the state is restored afterwards."""
    immediate = _STATE["immediate"]
    _STATE["immediate"] = False
    try:
        yield
    finally:
        _STATE["immediate"] = immediate


@contextlib.contextmanager
def escalation(hook: Callable[[int], str | None]) -> Iterator[None]:
    """Within the block, a second signal runs ``hook(signum)`` before the process ends (from the watchdog
    thread: the main thread may be stuck in a C call).  It returns what it kept, as a phrase for the line."""
    _HOOKS.append(hook)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            _HOOKS.remove(hook)


def _start_watch() -> bool:
    """Install the wake-up descriptor and start the watchdog (outermost block only); False if not possible."""
    with _WATCH_LOCK:
        _WATCH["depth"] += 1
        if _WATCH["depth"] > 1:
            return True
        try:
            r, w = os.pipe()
            os.set_blocking(w, False)
            _WATCH["previous_fd"] = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except (OSError, ValueError, AttributeError):
            _WATCH["depth"] -= 1
            return False
        _WATCH["pipe"], _WATCH["seen"] = (r, w), 0
        _WATCH["generation"] += 1
        thread = threading.Thread(target=_watch, args=(r, _WATCH["generation"]), name="iqv-signal-watchdog",
                                  daemon=True)
        _WATCH["thread"] = thread
        thread.start()
        return True


def _stop_watch() -> None:
    with _WATCH_LOCK:
        _WATCH["depth"] -= 1
        if _WATCH["depth"] > 0:
            return
        with contextlib.suppress(OSError, ValueError):
            signal.set_wakeup_fd(_WATCH["previous_fd"])
        pipe, _WATCH["pipe"] = _WATCH["pipe"], None
        _WATCH["generation"] += 1  # what the ending watchdog still reads belongs to this block: not counted
    if pipe is not None:
        with contextlib.suppress(OSError):
            os.close(pipe[1])  # the watchdog reads end-of-file and ends; it closes its end


def _watch(fd: int, generation: int) -> None:
    """The watchdog of one outermost block (``generation``): count the signals the C-level handler reports;
    escalate at the second one.  Once its block has ended it only drains its pipe."""
    try:
        while True:
            try:
                data = os.read(fd, 64)
            except InterruptedError:
                continue
            if not data:
                return
            for signum in data:
                with _WATCH_LOCK:
                    if signum not in HANDLED or _WATCH["generation"] != generation:
                        continue
                    _WATCH["seen"] += 1
                    second = _WATCH["seen"] >= 2
                if second:
                    escalate(signum)
    except OSError:
        return
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)


def escalate(signum: int) -> None:
    """The second signal: run the escalation hooks, print one line, end the process with 128 + ``signum``."""
    kept = []
    for hook in reversed(list(_HOOKS)):
        try:
            said = hook(signum)
        except Exception as exc:  # noqa: BLE001  (the process ends anyway; say what could not be kept)
            said = f"could not keep the rows ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
        if said:
            kept.append(said)
    tail = "; ".join(kept) if kept else "ended at once"
    try:
        sys.stderr.write(f"{PROGRAM['name']}: stopped by a second {describe(signum)}: {tail}\n")
    except (OSError, ValueError):
        pass
    exit_process(exit_status(signum))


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
    _WATCH["seen"] = 0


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
