"""The road not taken: the master's stepping loop in numba, calling the FMUs' C functions by address.

For ``benchmarks/bench_engines.py`` only, to measure it against the C loop the master uses
(``orchestrator/cosim/loop.c``) on the same FMUs in the same run.  It does what the C loop does per step
(FMI 2.0 co-simulation only: write the inputs from the bus, doStep, read the outputs into the bus, record the
row, check it is finite, run Python's signal handlers and look at ``interrupt.PENDING``), with the same
constructor and ``run`` as :class:`orchestrator.cosim.compiled_loop.CompiledLoop`, so the benchmark swaps
it in for the master's own; a failed call only ends the loop here (no messages, no stop condition).

numba cannot call a C function pointer it learns at run time, so ``intrinsic`` functions emit the
indirect calls in LLVM IR; the loop is compiled once (``cache=True``) for any system, since every FMU's
functions, instances and buffers are passed as addresses in arrays.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from orchestrator import interrupt

_P8 = ir.IntType(8).as_pointer()


@intrinsic
def _do_step2(typingctx: Any, fn: Any, comp: Any, t: Any, h: Any) -> Any:
    sig = types.int32(types.int64, types.int64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.IntType(32), [_P8, ir.DoubleType(), ir.DoubleType(), ir.IntType(32)])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], _P8), args[2], args[3], ir.Constant(ir.IntType(32), 1)])
    return sig, codegen


@intrinsic
def _real2(typingctx: Any, fn: Any, comp: Any, vr: Any, n: Any, buf: Any) -> Any:
    sig = types.int32(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.IntType(32), [_P8, ir.IntType(32).as_pointer(), ir.IntType(64),
                                                ir.DoubleType().as_pointer()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], _P8), builder.inttoptr(args[2], ir.IntType(32).as_pointer()),
                                args[3], builder.inttoptr(args[4], ir.DoubleType().as_pointer())])
    return sig, codegen


@intrinsic
def _call_int(typingctx: Any, fn: Any) -> Any:
    sig = types.int32(types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        f = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), []).as_pointer())
        return builder.call(f, [])
    return sig, codegen


@intrinsic
def _call_size(typingctx: Any, fn: Any, arg: Any) -> Any:
    sig = types.int64(types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        f = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(64), [_P8]).as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], _P8)])
    return sig, codegen


# comp columns: instance, do_step, get, get_vr, n_get, get_dst (address), set, set_vr, n_set, first input, scaled,
# set_buf (address)
@njit(cache=True)
def _write(c: Any, bus: Any, buf: Any, src: Any, gain: Any, offset: Any) -> int:
    if c[6] == 0:
        return 0
    s, n = c[9], c[8]
    for i in range(n):
        buf[s + i] = bus[src[s + i]]
    if c[10]:
        for i in range(n):
            buf[s + i] = buf[s + i] * gain[s + i]
        for i in range(n):
            buf[s + i] = buf[s + i] + offset[s + i]
    return _real2(c[6], c[0], c[7], n, c[11])


@njit(cache=True)
def _read(c: Any) -> int:
    if c[2] == 0:
        return 0
    return _real2(c[2], c[0], c[3], c[4], c[5])


@njit(cache=True)
def _run(comp: Any, bus: Any, buf: Any, src: Any, gain: Any, offset: Any, record_index: Any, rows: Any,
         k_begin: int, k_end: int, n_steps: int, t0: float, h: float, gauss_seidel: bool, record_after: int,
         api: Any, state: Any) -> int:
    n_comp = comp.shape[0]
    for k in range(k_begin, k_end):
        t = t0 + k * h
        state[0] = k
        if gauss_seidel:
            for i in range(record_after):
                if _write(comp[i], bus, buf, src, gain, offset) > 1 or _do_step2(comp[i, 1], comp[i, 0], t, h) > 1 \
                        or _read(comp[i]) > 1:
                    return 5
            for j in range(record_index.shape[0]):
                rows[k, j] = bus[record_index[j]]
            state[1] = k + 1
            for i in range(record_after, n_comp):
                if _write(comp[i], bus, buf, src, gain, offset) > 1 or _do_step2(comp[i, 1], comp[i, 0], t, h) > 1 \
                        or _read(comp[i]) > 1:
                    return 5
        else:
            for j in range(record_index.shape[0]):
                rows[k, j] = bus[record_index[j]]
            state[1] = k + 1
            for i in range(n_comp):
                if _write(comp[i], bus, buf, src, gain, offset) > 1:
                    return 5
            for i in range(n_comp):
                if _do_step2(comp[i, 1], comp[i, 0], t, h) > 1 or _read(comp[i]) > 1:
                    return 5
        for j in range(record_index.shape[0]):
            if not np.isfinite(rows[k, j]):
                return 2
        if _call_int(api[0]) < 0:
            return 6
        if _call_size(api[1], api[2]) > 0:
            return 4
    if k_end < n_steps:
        return 0
    if not gauss_seidel:
        for i in range(n_comp):
            if _write(comp[i], bus, buf, src, gain, offset) > 1:
                return 5
    for j in range(record_index.shape[0]):
        rows[n_steps, j] = bus[record_index[j]]
    state[1] = n_steps + 1
    return 1


def _address(fn: Any) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


class NumbaLoop:
    """:class:`orchestrator.cosim.compiled_loop.CompiledLoop`'s constructor and ``run``, in numba (FMI 2.0 CS)."""

    def __init__(self, fmus: Mapping[str, Any], order: Sequence[str], reads: Mapping[str, Sequence[str]],
                 feeds: Mapping[str, Sequence[Any]], index: Mapping[tuple[str, str], int], bus: np.ndarray,
                 record_index: np.ndarray, rows: np.ndarray, n_steps: int, t0: float, h: float, gauss_seidel: bool,
                 record_after: int, stop: Any = None) -> None:
        assert stop is None, "the numba prototype has no stop condition"
        self.fmus, self.order, self.bus, self.rows = fmus, list(order), bus, rows
        self.n_steps, self.t0, self.h, self.gs, self.record_after = n_steps, t0, h, gauss_seidel, record_after
        self.record_index = np.ascontiguousarray(record_index, dtype=np.int64)
        self.keep: list[Any] = []
        n_in = sum(len(feeds.get(n, ())) for n in self.order)
        self.buf = np.zeros(max(n_in, 1))
        self.src = np.zeros(max(n_in, 1), dtype=np.int64)
        self.gain, self.offset = np.ones(max(n_in, 1)), np.zeros(max(n_in, 1))
        self.comp = np.zeros((len(self.order), 12), dtype=np.int64)
        s = 0
        for i, name in enumerate(self.order):
            f, calls = fmus[name], fmus[name].loop_calls()
            assert calls.fmi == 2, "the numba prototype steps FMI 2.0 co-simulation FMUs only"
            row = self.comp[i]
            row[0], row[1] = calls.instance, calls.do_step
            names = reads.get(name, [])
            if names:
                vr = np.array([f.variable(v).valueReference for v in names], dtype=np.uint32)
                self.keep.append(vr)
                row[2], row[3], row[4] = calls.get_real, vr.ctypes.data, len(names)
                row[5] = bus.ctypes.data + 8 * index[(name, names[0])]
            conns = feeds.get(name, [])
            if conns:
                vr = np.array([f.variable(c.dst_var).valueReference for c in conns], dtype=np.uint32)
                self.keep.append(vr)
                row[6], row[7], row[8], row[9] = calls.set_real, vr.ctypes.data, len(conns), s
                for j, c in enumerate(conns):
                    self.src[s + j] = index[(c.src, c.src_var)]
                    self.gain[s + j], self.offset[s + j] = c.gain, c.offset
                g, o = self.gain[s:s + len(conns)], self.offset[s:s + len(conns)]
                row[10] = int(not (np.all(g == 1.0) and np.all(o == 0.0)))
                row[11] = self.buf.ctypes.data + 8 * s
                s += len(conns)
        self.api = np.array([_address(ctypes.pythonapi.PyErr_CheckSignals), _address(ctypes.pythonapi.PyList_Size),
                             id(interrupt.PENDING)], dtype=np.int64)
        self.state = np.zeros(2, dtype=np.int64)
        self.k = self.recorded = 0

    def run(self, progress: Callable[[float, float], None] | None = None) -> tuple[int, str, int | None]:
        """Step to the end (chunks of 1024 steps); returns (rows recorded, why, signal)."""
        k = 0
        while True:
            end = min(self.n_steps, 1 if k == 0 else k + 1024)
            code = _run(self.comp, self.bus, self.buf, self.src, self.gain, self.offset, self.record_index, self.rows,
                        k, end, self.n_steps, self.t0, self.h, self.gs, self.record_after, self.api, self.state)
            self.k, self.recorded = int(self.state[0]), int(self.state[1])
            if code == 0:
                k = end
                continue
            if code == 1:
                return self.recorded, "completed", None
            if code == 2:
                return self.recorded, "diverged", None
            if code == 4:
                return self.recorded, "interrupted", interrupt.PENDING[0]
            raise RuntimeError(f"the numba loop stopped with code {code} at step {self.k}")
