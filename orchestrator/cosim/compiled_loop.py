"""The master's stepping loop compiled: the same steps as :meth:`CoSimulation._step_loop`, in C.

The FMUs are read, loaded, instantiated and initialised through FMPy as ever; only the loop that calls
each participant's doStep and its Real getter and setter and fills the recorder runs in ``loop.c``
(:mod:`orchestrator.cosim.loop_library`), on the master's own arrays (the bus of
:class:`~orchestrator.cosim.master._Bus`, the recorder's rows).  It gives the Python loop's results bit for
bit (the same operations in the same order; ``tests/cosim/test_compiled_loop.py`` runs the scenarios through
both and compares the bytes).  Around the loop, nothing is lost:

* an error status ends the step as in Python: the loop stops at the call and this module raises the
  participant's own error (:meth:`~orchestrator.fmu.base.FmuParticipant.step_failed`, ``call_failed``),
  which names the FMU and its log; an FMU's own end (``fmi2Discard`` with ``fmi2Terminated``, FMI 3's
  ``terminateSimulation``) becomes the same :class:`~orchestrator.fmu.base.SimulationEnded`;
* a non-finite recorded value stops the loop at the step it appears;
* ``--stop-on`` on a Real output is checked in C after every step;
* signals: after every step the loop runs Python's signal handlers (``PyErr_CheckSignals``: the deferred
  handler of :mod:`orchestrator.interrupt` records the signal) and stops at ``t_(k+1)`` when
  :data:`orchestrator.interrupt.PENDING` is not empty, as the Python loop does; it also returns to Python
  every :data:`CHUNK` steps (64 when a progress callback is given), where ``progress`` is called as before
  and other threads get the interpreter;
* the GIL: the loop lets it go while the FMUs compute each step (``PyEval_SaveThread``), as FMPy's ctypes
  calls do on the Python path, and takes it back for the signal check: a PythonFMU FMU takes it for its
  Python, an FMU's log messages reach Python through the callbacks as before (``echo`` included), and
  another thread runs meanwhile (the watchdog of :func:`orchestrator.interrupt.escalation`, which saves the
  rows on a second signal while an FMU hangs in its doStep; a campaign worker's Dask threads).

When it runs (:func:`fallback_reason` says why not): every participant is a co-simulation FMU that offers
its C calls (:meth:`~orchestrator.fmu.base.FmuParticipant.loop_calls`: FMI 2.0 and 3.0 co-simulation), every
signal is a Real (FMI 3: Float64) scalar (the typed channels of :mod:`orchestrator.cosim.channels` stay in
Python), and the library could be built (a C compiler at first use).  Otherwise, or with ``IQV_LOOP=python``,
the Python loop runs.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .. import interrupt
from ..errors import PlanError
from ..fmu.base import FmuParticipant, LoopCalls
from ..model.connections import Connection
from .loop_library import loop_library, unavailable_reason

__all__ = ["CHUNK", "LOOPS", "CompiledLoop", "fallback_reason", "participant_reason", "requested_loop"]

#: the loop returns to Python at least every CHUNK steps (every 64 when progress is reported)
CHUNK = 1024
#: the values of ``IQV_LOOP`` and of ``CoSimulation.run(loop=...)``
LOOPS = ("auto", "compiled", "python")

# iqv_run's return codes (loop.c)
_CHUNK_DONE, _COMPLETED, _DIVERGED, _STOPPED, _INTERRUPTED, _CALL_FAILED, _PYTHON_ERROR = range(7)
_OP_SET, _OP_STEP, _OP_GET = range(3)
_STOP_OPS = {None: 1, "<": 2, "<=": 3, ">": 4, ">=": 5, "==": 6, "!=": 7}


class _Component(ctypes.Structure):
    _fields_ = [("fmi", ctypes.c_int32), ("scaled", ctypes.c_int32), ("instance", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get", ctypes.c_void_p), ("get_vr", ctypes.c_void_p),
                ("n_get", ctypes.c_int64), ("get_dst", ctypes.c_void_p), ("set", ctypes.c_void_p),
                ("set_vr", ctypes.c_void_p), ("n_set", ctypes.c_int64), ("set_buf", ctypes.c_void_p),
                ("set_src", ctypes.c_void_p), ("gain", ctypes.c_void_p), ("offset", ctypes.c_void_p)]


class _Loop(ctypes.Structure):
    _fields_ = [("comp", ctypes.c_void_p), ("n_comp", ctypes.c_int64), ("record_after", ctypes.c_int64),
                ("gauss_seidel", ctypes.c_int64), ("n_steps", ctypes.c_int64), ("t0", ctypes.c_double),
                ("h", ctypes.c_double), ("bus", ctypes.c_void_p), ("record_index", ctypes.c_void_p),
                ("n_record", ctypes.c_int64), ("rows", ctypes.c_void_p), ("stop_op", ctypes.c_int64),
                ("stop_index", ctypes.c_int64), ("stop_factor", ctypes.c_double), ("stop_offset", ctypes.c_double),
                ("stop_value", ctypes.c_double), ("check_signals", ctypes.c_void_p), ("list_size", ctypes.c_void_p),
                ("pending", ctypes.c_void_p), ("save_thread", ctypes.c_void_p), ("restore_thread", ctypes.c_void_p),
                ("k", ctypes.c_int64), ("recorded", ctypes.c_int64),
                ("failed_comp", ctypes.c_int64), ("failed_op", ctypes.c_int64), ("status", ctypes.c_int64),
                ("terminate", ctypes.c_int64), ("last_time", ctypes.c_double)]


def _address(fn: Any) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


_PYTHON_API = (_address(ctypes.pythonapi.PyErr_CheckSignals), _address(ctypes.pythonapi.PyList_Size),
               _address(ctypes.pythonapi.PyEval_SaveThread), _address(ctypes.pythonapi.PyEval_RestoreThread))


def requested_loop(loop: str | None) -> str:
    """The loop asked for: ``loop``, else ``$IQV_LOOP``, else ``auto`` (compiled where it can run)."""
    choice = (loop or os.environ.get("IQV_LOOP") or "auto").strip().lower()
    if choice not in LOOPS:
        raise PlanError(f"loop must be one of {', '.join(LOOPS)}, not {choice!r} (IQV_LOOP or run(loop=...))")
    return choice


def fallback_reason(fmus: Mapping[str, FmuParticipant], typed: object | None) -> str | None:
    """Why this run steps in Python (one line), or None when the compiled loop can run it.

    Parameters
    ----------
    fmus : mapping name -> participant
        The run's participants.
    typed : TypedChannels or None
        The run's typed channels (None when every signal is a Real).
    """
    why = participant_reason(fmus)
    if why is not None:
        return why
    if typed is not None:
        return "the run has signals that are not Real (typed channels step in Python)"
    return unavailable_reason()


def participant_reason(fmus: Mapping[str, FmuParticipant]) -> str | None:
    """Why a participant cannot be stepped by the compiled loop (one line), or None when every one can (a
    co-simulation FMU that offers its C calls); asks nothing of the loop's library."""
    for name, f in fmus.items():
        calls = getattr(f, "loop_calls", None)
        if calls is None or getattr(calls, "__func__", None) is FmuParticipant.loop_calls:
            kind = getattr(f, "interface", "") or type(f).__name__
            return f"{name} is {kind}, which the master steps in Python"
        if "do_step" in vars(f):
            return f"{name}'s do_step is replaced on the instance"
    return None


class CompiledLoop:
    """The compiled loop over the master's arrays (built after initialisation).

    What does not change between runs of one :class:`~orchestrator.cosim.master.CoSimulation` (the
    components, their C calls, value references, bus slices and connection buffers) is built once;
    :meth:`arm` points the loop at the next run's rows, steps and stop condition, so a warm campaign
    worker builds it once per set of FMUs, not per case.

    Parameters
    ----------
    fmus : mapping name -> participant
        The participants, all offering :meth:`~orchestrator.fmu.base.FmuParticipant.loop_calls`.
    order : list of str
        The stepping order.
    reads : mapping name -> list of str
        What each component reads into its slice of ``bus`` (``_Bus.reads``).
    feeds : mapping name -> list of Connection
        The Real connections into each component (``_Bus.feeds``).
    index : mapping (component, variable) -> int
        The bus index of every read value.
    bus, record_index, rows : ndarray
        The master's bus, the recorded columns' bus indices and the preallocated rows.
    n_steps, t0, h, gauss_seidel, record_after
        The run's steps, start time [s], step [s], ordering and Gauss-Seidel record point.
    stop : (op, bus index, factor, offset, value) or None
        The user's stop condition on a Real output.
    """

    def __init__(self, fmus: Mapping[str, FmuParticipant], order: Sequence[str], reads: Mapping[str, Sequence[str]],
                 feeds: Mapping[str, Sequence[Connection]], index: Mapping[tuple[str, str], int], bus: np.ndarray,
                 record_index: np.ndarray, rows: np.ndarray, n_steps: int, t0: float, h: float, gauss_seidel: bool,
                 record_after: int, stop: tuple[str | None, int, float, float, float] | None = None) -> None:
        lib = loop_library()
        if lib is None:
            raise PlanError(f"the compiled loop is not available: {unavailable_reason()}")
        self._lib = lib
        self.fmus, self.order = fmus, list(order)
        self._keep: list[Any] = [bus]  # every array the C side points to lives as long as this object
        comps = (_Component * max(len(self.order), 1))()
        for i, name in enumerate(self.order):
            self._component(comps[i], fmus[name], fmus[name].loop_calls(), reads.get(name, []), feeds.get(name, []),
                            index, bus, name)
        self._keep.append(comps)
        self._comps = comps
        self._bus = bus
        self._record_index = np.ascontiguousarray(record_index, dtype=np.int64)
        self._keep.append(self._record_index)
        assert bus.dtype == np.float64
        self._keep.append(interrupt.PENDING)
        if lib.iqv_sizes(0) != ctypes.sizeof(_Component) or lib.iqv_sizes(1) != ctypes.sizeof(_Loop):
            raise PlanError("the compiled loop's library does not match this module (rebuild: remove "
                            f"{os.environ.get('IQV_LOOP_CACHE_DIR', 'the cache folder')})")
        self.arm(rows, n_steps, t0, h, gauss_seidel, record_after, stop)

    def arm(self, rows: np.ndarray, n_steps: int, t0: float, h: float, gauss_seidel: bool, record_after: int,
            stop: tuple[str | None, int, float, float, float] | None = None) -> None:
        """Set up the next run: its preallocated ``rows``, steps, times, ordering and stop condition (the
        components, the bus and the recorded columns stay as built)."""
        assert rows.flags.c_contiguous and rows.dtype == np.float64 and rows.shape[1] == len(self._record_index)
        self._rows = rows  # the C side points to it: it lives as long as this run's loop
        self.n_steps, self.t0, self.h = n_steps, t0, h
        self.k = 0
        self.recorded = 0
        op, stop_index, factor, offset, value = (None, 0, 1.0, 0.0, 0.0) if stop is None else stop
        self.loop = _Loop(comp=ctypes.addressof(self._comps), n_comp=len(self.order), record_after=record_after,
                          gauss_seidel=int(gauss_seidel), n_steps=n_steps, t0=t0, h=h, bus=self._bus.ctypes.data,
                          record_index=self._record_index.ctypes.data, n_record=len(self._record_index),
                          rows=rows.ctypes.data, stop_op=0 if stop is None else _STOP_OPS[op], stop_index=stop_index,
                          stop_factor=factor, stop_offset=offset, stop_value=value, check_signals=_PYTHON_API[0],
                          list_size=_PYTHON_API[1], pending=id(interrupt.PENDING), save_thread=_PYTHON_API[2],
                          restore_thread=_PYTHON_API[3])

    def _array(self, values: Sequence[Any] | np.ndarray, dtype: Any) -> int:
        a = np.ascontiguousarray(values, dtype=dtype)
        self._keep.append(a)
        return int(a.ctypes.data)

    def _component(self, c: _Component, f: FmuParticipant, calls: LoopCalls | None, reads: Sequence[str],
                   feeds: Sequence[Connection], index: Mapping[tuple[str, str], int], bus: np.ndarray,
                   name: str) -> None:
        assert calls is not None
        c.fmi, c.instance, c.do_step = calls.fmi, calls.instance, calls.do_step
        if reads:
            start = index[(name, reads[0])]
            assert [index[(name, v)] for v in reads] == list(range(start, start + len(reads)))
            c.get, c.n_get = calls.get_real, len(reads)
            c.get_vr = self._array([f.variable(v).valueReference for v in reads], np.uint32)
            c.get_dst = int(bus.ctypes.data) + 8 * start
        if feeds:
            gain = np.array([x.gain for x in feeds], dtype=np.float64)
            offset = np.array([x.offset for x in feeds], dtype=np.float64)
            c.set, c.n_set = calls.set_real, len(feeds)
            c.set_vr = self._array([f.variable(x.dst_var).valueReference for x in feeds], np.uint32)
            c.set_buf = self._array(np.zeros(len(feeds)), np.float64)
            c.set_src = self._array([index[(x.src, x.src_var)] for x in feeds], np.int64)
            c.gain, c.offset = self._array(gain, np.float64), self._array(offset, np.float64)
            c.scaled = int(not (np.all(gain == 1.0) and np.all(offset == 0.0)))  # as _Bus._writer decides

    def run(self, progress: Callable[[float, float], None] | None = None) -> tuple[int, str, int | None]:
        """Step to the end or to the first event; returns (rows recorded, why: ``completed``, ``diverged``,
        ``stopped`` or ``interrupted``, the signal).

        A failed call raises the participant's error (or :class:`~orchestrator.fmu.base.SimulationEnded`)
        with :attr:`k` (the step) and :attr:`recorded` (the rows recorded) set, as the Python loop has them.
        """
        run, loop = self._lib.iqv_run, ctypes.byref(self.loop)
        chunk = 64 if progress is not None else CHUNK
        t_final = self.t0 + self.n_steps * self.h
        k = 0
        while True:
            # chunks end after the steps k with k % 64 == 0, where the Python loop reports progress
            end = min(self.n_steps, 1 if k == 0 else k + chunk)
            code = run(loop, k, end)
            self.k, self.recorded = int(self.loop.k), int(self.loop.recorded)
            if code == _CHUNK_DONE:
                if progress is not None:
                    t = self.t0 + (end - 1) * self.h
                    progress(t + self.h, t_final)
                k = end
                continue
            if code == _COMPLETED:
                if progress is not None:
                    if not (self.n_steps - 1) & 63:  # the last step is one the Python loop reports after
                        t = self.t0 + (self.n_steps - 1) * self.h
                        progress(t + self.h, t_final)
                    progress(t_final, t_final)
                return self.recorded, "completed", None
            if code == _DIVERGED:
                return self.recorded, "diverged", None
            if code == _STOPPED:
                return self.recorded, "stopped", None
            if code == _INTERRUPTED:
                return self.recorded, "interrupted", interrupt.PENDING[0]
            if code == _CALL_FAILED:
                self._raise_failure()
            raise AssertionError(f"iqv_run returned {code}")  # _PYTHON_ERROR raises in ctypes itself

    def _raise_failure(self) -> None:
        L = self.loop
        f = self.fmus[self.order[L.failed_comp]]
        status = int(L.status)
        if L.failed_op == _OP_STEP:
            t = self.t0 + self.k * self.h
            f.step_failed(t, self.h, status, bool(L.terminate), float(L.last_time))
            raise AssertionError("step_failed returned")
        raise f.call_failed(L.failed_op == _OP_SET, status)
