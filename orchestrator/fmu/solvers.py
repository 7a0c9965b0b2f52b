"""The integrators that advance a Model Exchange FMU between communication points, with state-event location.

A Model Exchange FMU has no solver of its own: the importer integrates dx/dt = f(t, x, u) and watches
the event indicators z(t, x, u) for sign changes (FMI 2.0 section 3.1, FMI 3.0 section 3.1).  The
participants of :mod:`orchestrator.fmu.model_exchange` and :mod:`orchestrator.fmu.fmi3` call one of these integrators
for every stretch between two events or communication points, as FMPy's own ``simulate_fmu`` does.

``cvode`` (default)
    SUNDIALS CVODE (BDF, dense direct linear solver) as shipped with FMPy (``fmpy.sundials``), with
    its root finding on the event indicators and a stop time at every target, so that the model is
    never evaluated past a communication point or a time event.  Relative tolerance ``rtol``
    (default 1e-8); absolute tolerance per state ``atol * nominal`` (default ``atol = rtol``: the rule
    of FMPy's ``simulate_fmu``; nominal = 1 unless the FMU declares one).  Why 1e-8 and not FMPy's
    1e-5: in a sampled loop every step starts with new inputs, so CVODE restarts every step, and in
    the paper's closed loop (C-Ranger, BS-IQV, 80 s) the native plant's states stayed within
    2.2e-3 of the co-simulation plant at rtol 1e-6, 1.6e-5 at 1e-8 and 2.5e-7 at 1e-10, for about
    2.5 times the stepping time of 1e-6 at 1e-8.
``rk4``, ``euler``
    Fixed steps: each communication step h is cut into ``substeps`` equal internal steps
    (default 10, dt = h / 10), and a time event shortens the internal step that contains it.  A sign
    change of an event indicator over an internal step is located by bisection on the step length:
    the step is redone from its start with length theta * dt until the crossing is bracketed to
    1e-12 s (at most 60 halvings), and the integration stops just past it.

State events are sign changes of any indicator from <0 to >=0 or from >0 to <=0 (FMPy's rule).

Every derivative the FMU returns and every state an integrator computes is checked: the first NaN or
infinity raises :class:`NonFiniteModel` where it appears (which derivative or state, at which time), and
the participant reports it as its own divergence (:mod:`orchestrator.fmu.model_exchange`), before a
controller reads a NaN output or CVODE spends its steps on it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_void_p
from typing import Any

import numpy as np

from ..errors import FmuError, ScenarioError

__all__ = ["METHODS", "ModelAccess", "NonFiniteModel", "SolverOptions", "StepEnd", "make_integrator"]

METHODS = ("cvode", "rk4", "euler")
DEFAULT_RTOL = 1e-8
DEFAULT_SUBSTEPS = 10
#: CVODE's internal steps allowed for one target (one communication step or the stretch to an event)
CVODE_MAX_STEPS = 20_000
#: halvings of the internal step when a fixed-step integrator locates a state event
MAX_BISECTIONS = 60

Pointer = Any  # a ctypes POINTER(c_double)


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """How Model Exchange participants are integrated (see the module docstring).

    Attributes
    ----------
    method : {"cvode", "rk4", "euler"}
    rtol, atol : float, optional
        CVODE's tolerances (default 1e-8 and ``rtol``); refused with a fixed-step method.
    substeps : int, optional
        Internal steps per communication step of ``rk4`` and ``euler`` (default 10); refused with cvode.
    """

    method: str = "cvode"
    rtol: float | None = None
    atol: float | None = None
    substeps: int | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ScenarioError(f"solver must be one of {', '.join(METHODS)}, not {self.method!r}")
        fixed = self.method != "cvode"
        for label, value in (("rtol", self.rtol), ("atol", self.atol)):
            if value is None:
                continue
            if fixed:
                raise ScenarioError(f"{label} applies to the cvode solver only; {self.method} takes fixed steps "
                                    "(see substeps)")
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value < 1):
                raise ScenarioError(f"{label} must be a number between 0 and 1 (exclusive), not {value!r}")
        if self.substeps is not None:
            if not fixed:
                raise ScenarioError("substeps applies to the rk4 and euler solvers only; cvode chooses its steps")
            if not (isinstance(self.substeps, int) and not isinstance(self.substeps, bool)
                    and 1 <= self.substeps <= 100_000):
                raise ScenarioError(f"substeps must be an integer from 1 to 100000, not {self.substeps!r}")

    def settings(self) -> dict[str, Any]:
        """The values in force, defaults filled in (for a run's manifest)."""
        if self.method == "cvode":
            rtol = self.rtol if self.rtol is not None else DEFAULT_RTOL
            return {"solver": "cvode", "rtol": rtol, "atol": self.atol if self.atol is not None else rtol}
        return {"solver": self.method, "substeps": self.substeps or DEFAULT_SUBSTEPS}


@dataclasses.dataclass(frozen=True)
class ModelAccess:
    """The FMU calls an integrator needs; pointers are ``POINTER(c_double)``, each call raises on an error."""

    nx: int
    nz: int
    set_time: Callable[[float], None]
    get_x: Callable[[Pointer, int], None]
    set_x: Callable[[Pointer, int], None]
    get_dx: Callable[[Pointer, int], None]
    get_z: Callable[[Pointer, int], None]
    get_nominals: Callable[[Pointer, int], None]


class NonFiniteModel(Exception):
    """A derivative the FMU returned, or a state an integrator computed, is NaN or infinite."""

    def __init__(self, what: str, index: int, value: float, t: float) -> None:
        super().__init__(f"non-finite {what} {index} = {value} at t = {t:.9g} s")
        self.what, self.index, self.value, self.t = what, index, value, t


def _check_finite(values: np.ndarray, what: str, t: float) -> None:
    if not np.isfinite(values).all():
        i = int(np.argmin(np.isfinite(values)))
        raise NonFiniteModel(what, i, float(values[i]), t)


class StepEnd:
    """Where one ``advance`` ended: the time reached and whether a state event stopped it there."""

    __slots__ = ("t", "state_event")

    def __init__(self, t: float, state_event: bool) -> None:
        self.t = t
        self.state_event = state_event


def _crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
    return bool(np.any(((z0 < 0) & (z1 >= 0)) | ((z0 > 0) & (z1 <= 0))))


class FixedStepIntegrator:
    """Explicit RK4 or forward Euler on a fixed grid of ``substeps`` internal steps per communication step.

    The FMU is only told what changed: the time when it changes, the states of each stage; the
    derivative at the start of a step is reused by the bisection that locates a state event.
    """

    def __init__(self, model: ModelAccess, method: str, substeps: int) -> None:
        self.m, self.method, self.substeps = model, method, substeps
        nx, nz = model.nx, model.nz
        self.x0, self.x, self.xt, self.tmp = np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nx)
        self.k = [np.zeros(nx) for _ in range(4)]
        self.z0, self.z = np.zeros(nz), np.zeros(nz)
        p = lambda a: a.ctypes.data_as(POINTER(c_double))  # noqa: E731
        self.px0, self.px, self.pxt, self.pz0, self.pz = p(self.x0), p(self.x), p(self.xt), p(self.z0), p(self.z)
        self.pk = [p(k) for k in self.k]
        self.grid = (0.0, 1.0)
        self.fmu_t: float | None = None  # the time last given to the FMU (None: unknown)
        self.synced = False              # x0 holds the FMU's states at the start of the next step
        self.fmu_has_x0 = False          # the FMU holds x0 (not a stage's or a trial's states)
        self.k1_valid = False            # k[0] is the derivative at (t, x0)

    def reset(self, t: float) -> None:
        """Restart at ``t`` from the FMU's current states (after an event or a change of inputs)."""
        self.synced = self.k1_valid = False
        self.fmu_t = None
        if self.m.nz:
            self.m.get_z(self.pz0, self.m.nz)

    def set_grid(self, t_start: float, h: float) -> None:
        """The internal grid of the communication step [t_start, t_start + h]."""
        self.grid = (t_start, h / self.substeps)

    def next_stop(self, t: float, t_end: float) -> float:
        t_start, dt = self.grid
        i = math.floor((t - t_start) / dt * (1 + 1e-12) + 1e-9) + 1
        return min(t_start + i * dt, t_end)

    def _time(self, t: float) -> None:
        if t != self.fmu_t:
            self.m.set_time(t)
            self.fmu_t = t

    def _stage(self, t: float, c: float, k: np.ndarray, out: int) -> None:
        """k[out] := f(t, x0 + c k) (the FMU keeps the stage's states)."""
        np.multiply(k, c, out=self.xt)
        self.xt += self.x0
        self._time(t)
        self.m.set_x(self.pxt, self.m.nx)
        self.m.get_dx(self.pk[out], self.m.nx)
        _check_finite(self.k[out], "derivative", t)

    def _step(self, t: float, dt: float) -> None:
        """x := one step of length dt from x0 at t; the FMU is left at t + dt with x."""
        m, k = self.m, self.k
        if m.nx:
            if not self.k1_valid:
                if not self.fmu_has_x0:
                    m.set_x(self.px0, m.nx)
                    self.fmu_has_x0 = True
                self._time(t)
                m.get_dx(self.pk[0], m.nx)
                _check_finite(k[0], "derivative", t)
                self.k1_valid = True
            if self.method == "euler":
                np.multiply(k[0], dt, out=self.x)
            else:
                self._stage(t + 0.5 * dt, 0.5 * dt, k[0], 1)
                self._stage(t + 0.5 * dt, 0.5 * dt, k[1], 2)
                self._stage(t + dt, dt, k[2], 3)
                np.add(k[1], k[2], out=self.tmp)
                self.tmp *= 2.0
                self.tmp += k[0]
                self.tmp += k[3]
                np.multiply(self.tmp, dt / 6.0, out=self.x)
            self.x += self.x0
            _check_finite(self.x, "state", t + dt)
            m.set_x(self.px, m.nx)
            self.fmu_has_x0 = False
        self._time(t + dt)
        if m.nz:
            m.get_z(self.pz, m.nz)

    def _accept(self) -> None:
        """The step just taken is the new start: x0 := x (which the FMU holds)."""
        self.x0[:] = self.x
        self.fmu_has_x0 = self.m.nx > 0
        self.k1_valid = False
        self.z0[:] = self.z

    def advance(self, t: float, t_stop: float) -> StepEnd:
        """One internal step from ``t`` to ``t_stop``, or to just past the first state event inside it."""
        m = self.m
        if not self.synced:
            if m.nx:
                m.get_x(self.px0, m.nx)
            self.synced = self.fmu_has_x0 = True
        dt = t_stop - t
        self._step(t, dt)
        if not (m.nz and _crossed(self.z0, self.z)):
            self._accept()
            return StepEnd(t_stop, False)
        lo, hi = 0.0, 1.0
        tol = 1e-12 * max(1.0, abs(t)) / dt
        for _ in range(MAX_BISECTIONS):
            if hi - lo <= tol:
                break
            mid = 0.5 * (lo + hi)
            self._step(t, mid * dt)
            if _crossed(self.z0, self.z):
                hi = mid
            else:
                lo = mid
        self._step(t, hi * dt)  # the FMU is left just past the crossing
        self._accept()
        return StepEnd(t + hi * dt, True)

    def close(self) -> None:
        pass


class CVodeIntegrator:
    """SUNDIALS CVODE through FMPy's bindings, with root finding and a stop time at every target."""

    def __init__(self, model: ModelAccess, t0: float, rtol: float, atol: float) -> None:
        from fmpy.sundials import (
            CV_BDF,
            CV_ROOT_RETURN,
            NV_DATA_S,
            CVodeCreate,
            CVodeInit,
            CVodeRootInit,
            CVodeSetMaxNumSteps,
            CVodeSetNoInactiveRootWarn,
            CVodeSVtolerances,
            CVRhsFn,
            CVRootFn,
            N_VNew_Serial,
            SUNContext,
            SUNContext_Create,
            SUNContext_PushErrHandler,
            SUNDenseMatrix,
            SUNErrHandlerFn,
            SUNLinSol_Dense,
        )
        from fmpy.sundials.cvode_ls import CVodeSetLinearSolver
        from fmpy.sundials.libraries import sundials_core, sundials_cvode
        from fmpy.sundials.sundials_types import SUN_COMM_NULL

        self.m, self.rtol, self.atol = model, rtol, atol
        self.CV_ROOT_RETURN = CV_ROOT_RETURN
        self.dummy = model.nx == 0  # CVODE needs a state: a constant one (as FMPy does)
        self.nx = max(model.nx, 1)
        self.error: BaseException | None = None
        self.message = ""
        self._lib = _Sundials(sundials_core, sundials_cvode)
        self.ctx = SUNContext()
        self._check(SUNContext_Create(SUN_COMM_NULL, byref(self.ctx)), "SUNContext_Create")
        self._lib.clear_err_handlers(self.ctx)  # no messages on stderr: ours records them
        self._lib.quiet_warnings(self.ctx)      # nor SUNDIALS's logger lines ("t + h = t on the next step")
        self.ehfun_ = SUNErrHandlerFn(self._on_error)
        SUNContext_PushErrHandler(self.ctx, self.ehfun_, None)
        self.xv = N_VNew_Serial(self.nx, self.ctx)
        self.tolv = N_VNew_Serial(self.nx, self.ctx)
        self.px, self.ptol = NV_DATA_S(self.xv), NV_DATA_S(self.tolv)
        self.x = np.ctypeslib.as_array(self.px, (self.nx,))
        self.tol = np.ctypeslib.as_array(self.ptol, (self.nx,))
        self.NV_DATA_S = NV_DATA_S
        self._read_states()
        self.mem: c_void_p | None = c_void_p(CVodeCreate(CV_BDF, self.ctx))
        self.f_, self.g_ = CVRhsFn(self._rhs), CVRootFn(self._roots)
        self._check(CVodeInit(self.mem, self.f_, t0, self.xv), "CVodeInit")
        self._check(CVodeSVtolerances(self.mem, rtol, self.tolv), "CVodeSVtolerances")
        if model.nz:
            self._check(CVodeRootInit(self.mem, model.nz, self.g_), "CVodeRootInit")
            CVodeSetNoInactiveRootWarn(self.mem)
        self.A = SUNDenseMatrix(self.nx, self.nx, self.ctx)
        self.LS = SUNLinSol_Dense(self.xv, self.A, self.ctx)
        self._check(CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        self._check(CVodeSetMaxNumSteps(self.mem, CVODE_MAX_STEPS), "CVodeSetMaxNumSteps")
        from fmpy.sundials import CVode, CVodeGetRootInfo, CVodeReInit, sunrealtype

        self._cvode, self._rootinfo, self._reinit = CVode, CVodeGetRootInfo, CVodeReInit
        self.tret = sunrealtype(0.0)
        self.roots = (c_int * max(model.nz, 1))()

    def _check(self, flag: int, what: str) -> None:
        if flag < 0:
            raise FmuError(f"CVODE: {what} failed ({self.message or flag})")

    def _on_error(self, line: int, func: bytes, file: bytes, msg: bytes, code: int, udata: Any, ctx: Any) -> None:
        self.message = f"{(func or b'').decode()}: {(msg or b'').decode()}"

    def _read_states(self) -> None:
        if self.dummy:
            self.x[:] = 1.0
            self.tol[:] = 1.0
        else:
            self.m.get_x(self.px, self.nx)
            self.m.get_nominals(self.ptol, self.nx)
            self.tol[:] = np.abs(self.tol) * self.atol
            self.tol[self.tol <= 0] = self.atol

    def _rhs(self, t: float, y: Any, ydot: Any, _user: Any) -> int:
        try:
            self.m.set_time(t)
            if self.dummy:
                np.ctypeslib.as_array(self.NV_DATA_S(ydot), (1,))[:] = 0.0
            else:
                self.m.set_x(self.NV_DATA_S(y), self.nx)
                self.m.get_dx(self.NV_DATA_S(ydot), self.nx)
                _check_finite(np.ctypeslib.as_array(self.NV_DATA_S(y), (self.nx,)), "state", t)
                _check_finite(np.ctypeslib.as_array(self.NV_DATA_S(ydot), (self.nx,)), "derivative", t)
        except BaseException as exc:  # noqa: BLE001  (re-raised after CVode returns)
            self.error = exc
            return -1
        return 0

    def _roots(self, t: float, y: Any, gout: Any, _user: Any) -> int:
        try:
            self.m.set_time(t)
            if not self.dummy:
                self.m.set_x(self.NV_DATA_S(y), self.nx)
            self.m.get_z(gout, self.m.nz)
        except BaseException as exc:  # noqa: BLE001  (re-raised after CVode returns)
            self.error = exc
            return -1
        return 0

    def reset(self, t: float) -> None:
        """Restart at ``t`` from the FMU's current states and nominals (after an event or new inputs)."""
        self._read_states()
        self._check(self._reinit(self.mem, t, self.xv), "CVodeReInit")

    def set_grid(self, t_start: float, h: float) -> None:
        pass

    def next_stop(self, t: float, t_end: float) -> float:
        return t_end

    def advance(self, t: float, t_stop: float) -> StepEnd:
        """Integrate from ``t`` to ``t_stop`` or to the first root; the FMU is left there with its states."""
        self._lib.set_stop_time(self.mem, t_stop)
        self.error = None
        flag = self._cvode(self.mem, t_stop, self.xv, byref(self.tret), 1)  # CV_NORMAL
        if self.error is not None:
            raise self.error
        if flag < 0:
            raise FmuError(f"CVODE failed at t = {self.tret.value:.9g} s ({self.message or f'flag {flag}'})")
        t_reached = self.tret.value
        self.m.set_time(t_reached)
        if not self.dummy:
            self.m.set_x(self.px, self.nx)
        return StepEnd(t_reached, flag == self.CV_ROOT_RETURN)

    def close(self) -> None:
        """Free CVODE's memory, vectors, matrix, linear solver and context."""
        if self.mem is None:
            return
        self._lib.free(self.mem, self.xv, self.tolv, self.A, self.LS, self.ctx)
        self.mem = None


class _Sundials:
    """The few SUNDIALS functions FMPy does not bind (stop time, freeing, error handlers)."""

    def __init__(self, core: Any, cvode: Any) -> None:
        self.core, self.cvode = core, cvode
        self._stop = cvode.CVodeSetStopTime
        self._stop.argtypes, self._stop.restype = [c_void_p, c_double], c_int
        core.SUNContext_ClearErrHandlers.argtypes = [c_void_p]
        core.SUNContext_ClearErrHandlers.restype = c_int
        cvode.CVodeFree.argtypes, cvode.CVodeFree.restype = [POINTER(c_void_p)], None
        core.SUNContext_Free.argtypes, core.SUNContext_Free.restype = [POINTER(c_void_p)], c_int
        # FMPy returns matrices and linear solvers as plain ints (c_void_p): pass them as pointers
        core.N_VDestroy.argtypes, core.N_VDestroy.restype = [c_void_p], None
        core.SUNMatDestroy.argtypes, core.SUNMatDestroy.restype = [c_void_p], None
        core.SUNLinSolFree.argtypes, core.SUNLinSolFree.restype = [c_void_p], c_int

    def set_stop_time(self, mem: c_void_p | None, t: float) -> None:
        self._stop(mem, t)

    def quiet_warnings(self, ctx: Any) -> None:
        """Send the warning lines the context's logger prints on stderr to the null device (SUNDIALS 7)."""
        get = getattr(self.core, "SUNContext_GetLogger", None)
        set_file = getattr(self.core, "SUNLogger_SetWarningFilename", None)
        if get is None or set_file is None:
            return
        get.argtypes, get.restype = [c_void_p, POINTER(c_void_p)], c_int
        set_file.argtypes, set_file.restype = [c_void_p, c_char_p], c_int
        logger = c_void_p()
        if get(ctx, byref(logger)) == 0 and logger.value:  # "" leaves it as it is: the null device takes them
            set_file(logger, os.devnull.encode())

    def clear_err_handlers(self, ctx: Any) -> None:
        self.core.SUNContext_ClearErrHandlers(ctx)

    def free(self, mem: c_void_p, x: Any, tol: Any, A: Any, LS: Any, ctx: Any) -> None:  # noqa: N803
        self.cvode.CVodeFree(byref(mem))
        self.core.N_VDestroy(x)
        self.core.N_VDestroy(tol)
        self.core.SUNMatDestroy(A)
        self.core.SUNLinSolFree(LS)
        self.core.SUNContext_Free(byref(ctx))


def make_integrator(options: SolverOptions, model: ModelAccess, t0: float) -> FixedStepIntegrator | CVodeIntegrator:
    """The integrator ``options`` asks for, started at ``t0`` from the FMU's current states."""
    s = options.settings()
    if s["solver"] == "cvode":
        return CVodeIntegrator(model, t0, s["rtol"], s["atol"])
    integ = FixedStepIntegrator(model, s["solver"], s["substeps"])
    integ.reset(t0)
    return integ
