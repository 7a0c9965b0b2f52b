"""A fixed-step co-simulation master over FMPy for any number of FMUs.

Layers (FMPy style): :func:`orchestrator.fmu.describe_fmu` reads a description,
:class:`orchestrator.fmu.Fmu` instantiates and steps one FMU, and
:class:`CoSimulation` wires several by signal name and runs them:

1. load every FMU (one clear line if one is missing or unusable);
2. connect: an explicit list of :class:`Connection` or, by default, every input
   to the single output of the same name in another component
   (:mod:`orchestrator.model.connections`); the plan is checked before anything runs and
   unconnected inputs are reported (:attr:`CoSimulation.unconnected`);
3. instantiate, set parameters, initialise (exchanging the initial outputs);
4. step at h with t_k = t0 + k h, in one of two orderings:

   ``gauss-seidel`` (default)
       components step one after the other in ``order``; each reads its inputs
       just before its own step.  The default order is controllers, plant,
       sources: the controller acts on the current sample (plant state and
       reference at t_k) and the plant integrates [t_k, t_k + h] with that
       command, with no extra delay.  Row k is recorded after the components
       ahead of the plant have stepped: controller outputs = the command for
       t_k, everything else at t_k.
   ``jacobi``
       all components read the values exchanged at t_k, then all step (the
       scheme of libcosim and most masters): the plant gets the command one
       step later.  Row k is recorded right after the exchange at t_k.
       In both orderings no step is taken at t_final, so in the last row the
       controller's outputs are still the ones of its last step (t_(N-1));

5. terminate and free every instance, also on error (never after fmi2Fatal).

The data path of a step is lean (:class:`_Bus`): each component's outputs are read once, right after
it stepped, into one float64 array that feeds both the connections and a preallocated recorder.

A failure at any step (an error status, a NaN or infinite output, SIGINT/SIGTERM inside
:func:`orchestrator.interrupt.deferred_signals`) stops the run with one line naming the component,
variable and time; the rows recorded so far are kept in the result, which is marked incomplete.

A :class:`CoSimulation` can be run again: the next :meth:`CoSimulation.run` resets every instance
(``fmi2Reset``), sets the parameters again (change them with :meth:`CoSimulation.set_parameters`) and
re-initialises, so that a campaign worker loads each FMU once.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import interrupt
from ..errors import FmuError, PlanError
from ..fmu import FmuDescription, FmuParticipant, open_fmu
from ..fmu.archive import ArchiveLimits
from ..fmu.solvers import SolverOptions
from ..model.connections import Connection, check_connections, match_by_name
from ..model.mapping import ComponentView
from ..model.scenario import ORDERINGS

__all__ = ["ORDERINGS", "Connection", "CoSimulation", "RecorderLimitError", "SimulationResult", "StopReason",
           "check_recorder", "step_count"]

#: the recorder is preallocated: (steps + 1) x columns x 8 bytes must stay below this [bytes]
MAX_RECORD_BYTES = 2 * 1024 ** 3


class RecorderLimitError(PlanError):
    """The run's recorder would need more memory than :data:`MAX_RECORD_BYTES` (raised before it starts)."""


def step_count(t_final: float, h: float, t0: float = 0.0) -> int:
    """The number of steps from ``t0`` to ``t_final`` [s]; :class:`PlanError` unless h > 0 divides the horizon.

    The one rule of every engine (the master, the in-process twin): a run ends exactly at t_final.
    """
    if not (h > 0 and math.isfinite(h)):
        raise PlanError(f"step size h = {h!r} must be a positive number")
    if not (math.isfinite(t_final) and math.isfinite(t0)):
        raise PlanError(f"start and final time must be finite numbers (t0 = {t0!r}, t_final = {t_final!r})")
    n_steps = int(round((t_final - t0) / h))
    if n_steps < 1 or abs(t0 + n_steps * h - t_final) > 1e-9 * max(1.0, abs(t_final)):
        raise PlanError(f"t_final - t0 = {t_final - t0:g} s must be a positive multiple of h = {h:g} s")
    return n_steps


def check_recorder(n_steps: int, n_columns: int) -> None:
    """:class:`RecorderLimitError` if ``n_steps`` + 1 rows of ``n_columns`` float64 (time included) would need
    more than :data:`MAX_RECORD_BYTES`; checked before anything is allocated."""
    need = (n_steps + 1) * n_columns * 8
    if need > MAX_RECORD_BYTES:
        raise RecorderLimitError(f"the run would record {n_steps + 1:,} rows x {n_columns} columns = "
                                 f"{need / 2**30:.2f} GiB, more than the {MAX_RECORD_BYTES / 2**30:.0f} GiB this "
                                 "master keeps in memory; use a larger step, a shorter run or record fewer variables")


class StopReason(str, enum.Enum):
    """Why a run ended where it did (a campaign's failure reason reads this, never the error's words)."""

    COMPLETED = "completed"      #: it reached t_final
    INTERRUPTED = "interrupted"  #: SIGINT or SIGTERM (``interrupted_by`` says which)
    DIVERGED = "diverged"        #: a recorded value became non-finite, or an FMU said it diverged
    FMU_ERROR = "fmu-error"      #: an FMU returned an error status while stepping
    TIMEOUT = "timeout"          #: the run went on longer than its wall-time limit (a campaign's --case-timeout)


@dataclasses.dataclass
class SimulationResult:
    """What a run produced.

    Attributes
    ----------
    time : ndarray
        t_0 .. t_k of the recorded rows [s].
    columns : list of str
        ``component.variable`` names of the recorded values.
    values : ndarray, shape (rows, columns)
        The recorded values, in the variables' units (our names and units where a mapping applies).
    complete : bool
        False if the run stopped early; then ``error`` says why.
    error : str or None
        The one line that says why the run stopped early (None if it completed).
    connections : list of Connection
        What was wired.
    unconnected : list of str
        The inputs left open (``component.variable``).
    settings : dict
        The run's settings as the manifest records them (t0, t_final, h, ordering, order, record_after,
        parameters).
    wall_time : float
        Time spent stepping [s] (load, init and free excluded).
    interrupted_by : int or None
        The signal (SIGINT, SIGTERM) that stopped the run, if one did.
    stop_reason : StopReason
        Why it ended: completed, interrupted, diverged or an FMU's error.
    """

    time: np.ndarray
    columns: list[str]
    values: np.ndarray
    complete: bool
    error: str | None
    connections: list[Connection]
    unconnected: list[str]
    settings: dict[str, Any]
    wall_time: float = 0.0
    interrupted_by: int | None = None
    stop_reason: StopReason = StopReason.COMPLETED

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by ``component.variable`` (or ``time``)."""
        if name == "time":
            return self.time
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no recorded column {name!r}") from None

    def component(self, name: str) -> dict[str, np.ndarray]:
        """All columns of one component, keyed by variable name, plus ``time``."""
        out = {"time": self.time}
        prefix = name + "."
        for i, c in enumerate(self.columns):
            if c.startswith(prefix):
                out[c[len(prefix):]] = self.values[:, i]
        return out


class _Bus:
    """The per-step data path: every output a run needs, read once per step into one array.

    ``read[c]()`` copies component c's needed outputs (recorded or feeding a connection) into its slice
    of :attr:`values` (one fmi2GetReal); ``write[c]()`` sets c's connected inputs from the bus (one
    fmi2SetReal); :attr:`record_index` picks the recorded columns.
    """

    def __init__(self, fmus: Mapping[str, FmuParticipant], connections: Sequence[Connection],
                 record: Mapping[str, Sequence[str]]) -> None:
        needed = {n: list(record.get(n, ())) for n in fmus}
        for c in connections:
            if c.src_var not in needed[c.src]:
                needed[c.src].append(c.src_var)
        self.index: dict[tuple[str, str], int] = {}
        for n, names in needed.items():
            for v in names:
                self.index[(n, v)] = len(self.index)
        self.values = np.zeros(len(self.index))
        self.read = {n: self._reader(n, fmus[n], names) for n, names in needed.items()}
        self.write = {n: self._writer(fmus[n], [c for c in connections if c.dst == n]) for n in fmus}
        self.record_index = np.array([self.index[(n, v)] for n, vs in record.items() for v in vs], dtype=np.intp)

    def _reader(self, comp: str, fmu: FmuParticipant, names: list[str]) -> Callable[[], None]:
        if not names:
            return _nothing
        get = fmu.real_getter(names)
        # a view of the getter's own buffer (a ctypes array exports the buffer protocol on every Python;
        # typeshed declares its __buffer__ only from 3.12)
        src = np.frombuffer(get(), dtype=np.float64)  # type: ignore[call-overload]
        a = self.index[(comp, names[0])]
        dst = self.values[a:a + len(names)]

        def read() -> None:
            get()
            dst[:] = src
        return read

    def _writer(self, fmu: FmuParticipant, conns: list[Connection]) -> Callable[[], None]:
        if not conns:
            return _nothing
        put, buf = fmu.real_setter([c.dst_var for c in conns])
        dst = np.frombuffer(buf, dtype=np.float64)  # type: ignore[call-overload]  # (as in _reader)
        idx = np.array([self.index[(c.src, c.src_var)] for c in conns], dtype=np.intp)
        gain = np.array([c.gain for c in conns])
        offset = np.array([c.offset for c in conns])
        bus = self.values
        if np.all(gain == 1.0) and np.all(offset == 0.0):
            def write() -> None:
                np.take(bus, idx, out=dst)
                put()
        else:
            def write() -> None:
                np.take(bus, idx, out=dst)
                np.multiply(dst, gain, out=dst)
                np.add(dst, offset, out=dst)
                put()
        return write


def _nothing() -> None:
    return None


class CoSimulation:
    """Several FMUs wired by signal name and stepped at a fixed communication step.

    Parameters
    ----------
    components : mapping name -> FMU path
        Instance names and files, in the Gauss-Seidel order unless ``order`` is given.
    aliases : mapping component -> {our_name: (their_name, factor, offset)}, optional
        A third-party FMU's variables under our names, with our = factor * their + offset
        (e.g. ``psi: ("position[3]", pi/180, 0)`` for a heading in degrees).  Matching by name,
        ``parameters`` and the recorded columns use our names; connections carry the
        combined linear transformation (:class:`orchestrator.model.mapping.ComponentView`).
    connections : list of Connection, optional
        Default: match every input to the one output of the same name elsewhere.
    parameters : mapping name -> {variable: value}, optional
        Values set before initialisation (parameters or input start values), under our names.
    order : list of names, optional
        Gauss-Seidel stepping order; default: the order of ``components``.
    record_after : int, optional
        Gauss-Seidel: row k is recorded after the first ``record_after``
        components of ``order`` have stepped (default: those ahead of ``plant``).
    plant : str, optional
        The plant's name (for the default ``record_after``).
    echo : callable, optional
        Receives every FMU log line.
    descriptions : mapping name -> FmuDescription, optional
        Descriptions already read (the scenario layer reads each FMU's once per run).
    solver : SolverOptions, optional
        How Model Exchange participants are integrated (:mod:`orchestrator.fmu.solvers`; default
        CVode, rtol 1e-8).  Given, it also makes an FMU with both interfaces run as Model Exchange
        (:func:`orchestrator.fmu.open_fmu`).
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the FMU files (default: from the environment).
    """

    def __init__(self, components: Mapping[str, str | Path], connections: Sequence[Connection] | None = None,
                 parameters: Mapping[str, Mapping[str, float]] | None = None,
                 order: Sequence[str] | None = None, plant: str | None = None,
                 record_after: int | None = None, echo: Callable[[str], None] | None = None,
                 aliases: Mapping[str, Mapping[str, tuple[str, float, float]]] | None = None,
                 descriptions: Mapping[str, FmuDescription] | None = None,
                 solver: SolverOptions | None = None, limits: ArchiveLimits | None = None) -> None:
        self.fmus: dict[str, FmuParticipant] = {}
        self.runs = 0
        self._live: tuple[np.ndarray, list[str], np.ndarray] | None = None  # the stepping run (partial_result)
        self._recorded = 0
        descriptions = descriptions or {}
        # from the first FMU loaded until close(), a signal is only recorded (an exception raised inside a
        # PythonFMU callback, e.g. while it instantiates, would be fmi2Fatal); the stepping loop stops at the next
        # step (5d34c70 added the release but not this hold: a Ctrl-C while an FMU instantiated was "Fatal")
        interrupt.hold()
        self._held = True
        try:
            for name, path in components.items():
                self.fmus[name] = open_fmu(path, name=name, echo=echo, description=descriptions.get(name),
                                           solver=solver, limits=limits)
            self.order = list(order or components)
            if sorted(self.order) != sorted(self.fmus):
                raise PlanError(f"order {self.order} must list each component once: {list(self.fmus)}")
            unknown = sorted(set(aliases or {}) - set(self.fmus))
            if unknown:
                raise PlanError(f"mapping given for unknown component(s) {', '.join(unknown)} "
                                f"(components: {', '.join(self.fmus)})")
            if solver is not None and not any(getattr(f, "interface", None) == "ModelExchange"
                                              for f in self.fmus.values()):
                raise PlanError("the solver options (--solver, --rtol, --atol, --substeps) integrate Model Exchange "
                                f"FMUs, and none of "
                                f"{', '.join(f.path.name for f in self.fmus.values())} runs as one (each is "
                                "co-simulation only); leave them out, or use an FMU with Model Exchange")
            self.views = {n: ComponentView(f.variables, (aliases or {}).get(n), n, f.path.name)
                          for n, f in self.fmus.items()}
            self.connections = list(connections) if connections is not None else match_by_name(self.views)
            self.unconnected = check_connections(self.views, self.connections)
            self.set_parameters(parameters or {})
        except BaseException:  # whatever went wrong, the FMUs loaded so far are closed
            self.close()
            raise
        if record_after is None:
            record_after = self.order.index(plant) if plant in self.order else 0
        self.record_after = record_after

    # -- planning ----------------------------------------------------------------
    @property
    def aliases(self) -> dict[str, dict[str, tuple[str, float, float]]]:
        return {n: dict(v.aliases) for n, v in self.views.items() if v.aliases}

    def our_names(self, comp: str, causality: str) -> dict[str, str]:
        """{our name: real name} of one causality, aliases applied (unaliased names as they are)."""
        return self.views[comp].names(causality)

    def match_by_name(self) -> list[Connection]:
        """Every input fed by the single output of the same name (our names) in another component."""
        return match_by_name(self.views)

    def set_parameters(self, parameters: Mapping[str, Mapping[str, float]]) -> None:
        """Replace the values set before initialisation (under our names); checked here, used by the next run."""
        for comp, values in parameters.items():
            if comp not in self.fmus:
                raise PlanError(f"parameters given for unknown component '{comp}' "
                                f"(components: {', '.join(self.fmus)})")
            for var in values:
                v: Any = self.views[comp].variables.get(var)  # an FMPy ModelVariable under our name
                if v is None:
                    view = self.views[comp]
                    if view.renamed(var):  # the FMU's own name of a variable presented under ours
                        raise PlanError(f"{comp}.{var} is presented as {comp}.{view.ours(var)} by the mapping; "
                                        f"set it under that name")
                    self.fmus[comp].variable(var)  # raises with "did you mean"
                if v.causality not in ("parameter", "input") or v.variability == "constant":
                    raise PlanError(f"{comp}.{var} is {_a(v.causality)} ({v.variability}); "
                                    "only parameters and inputs can be set")
                _check_value_type(f"{comp}.{var}", v.type, values[var])
        self.parameters = {k: self.views[k].to_real(v) for k, v in parameters.items()}
        self._refuse_connected_inputs()

    def _refuse_connected_inputs(self) -> None:
        """A value set for an input that a connection feeds would be overwritten at the first exchange."""
        fed = {(c.dst, c.dst_var): c for c in self.connections}
        for comp, values in self.parameters.items():
            for real in values:
                c = fed.get((comp, real))
                if c is not None:
                    raise PlanError(f"{comp}.{real} is an input fed by {c.src}.{c.src_var} at every step, so a "
                                    f"value set for it would be overwritten; set {c.src}'s parameters instead, "
                                    "or leave it out")

    # -- running -----------------------------------------------------------------
    def _check_run(self, t_final: float, h: float, t0: float, ordering: str) -> int:
        if ordering not in ORDERINGS:
            raise PlanError(f"ordering must be one of {', '.join(ORDERINGS)}, not {ordering!r}")
        return step_count(t_final, h, t0)

    def _record_plan(self, record: Mapping[str, Sequence[str]] | None) -> dict[str, list[str]]:
        if record is None:  # every Real output (the recorder is float64; Integer outputs are discrete states)
            return {n: [v for v in f.names("output") if f.variables[v].type == "Real"] for n, f in self.fmus.items()}
        out = {n: list(vs) for n, vs in record.items()}
        for n, vs in out.items():
            if n not in self.fmus:
                raise PlanError(f"cannot record from unknown component '{n}'")
            for v in vs:
                if self.fmus[n].variable(v).type != "Real":
                    raise PlanError(f"cannot record {n}.{v}: only Real variables are recorded")
        return out

    def record_bytes(self, n_steps: int, record: Mapping[str, Sequence[str]] | None = None) -> int:
        """Memory of the preallocated recorder for ``n_steps`` steps [bytes]: (n_steps + 1) rows of float64."""
        plan = self._record_plan(record)
        return (n_steps + 1) * (1 + sum(len(v) for v in plan.values())) * 8

    def run(self, t_final: float, h: float = 0.05, t0: float = 0.0, ordering: str = "gauss-seidel",
            record: Mapping[str, Sequence[str]] | None = None,
            progress: Callable[[float, float], None] | None = None) -> SimulationResult:
        """Initialise and step to ``t_final``; always returns a result (``complete`` says if it got there).

        ``record`` maps component -> variables to record (default: all outputs).
        Setup errors (bad step size, unknown variables, a recorder beyond :data:`MAX_RECORD_BYTES`,
        failing initialisation) raise an :class:`~orchestrator.errors.IqvError`; failures while
        stepping end the run early.  ``progress(t, t_final)`` is called every 64 steps and at the end.
        """
        n_steps = self._check_run(t_final, h, t0, ordering)
        plan = self._record_plan(record)
        columns = [f"{n}.{v}" for n, vs in plan.items() for v in vs]
        check_recorder(n_steps, len(columns) + 1)
        settings = {"t0": t0, "t_final": t_final, "h": h, "ordering": ordering, "order": self.order,
                    "record_after": self.record_after, "parameters": self.parameters}
        if self.runs:
            for f in self.fmus.values():
                f.reset(t0, t_final)
        self.runs += 1
        self._initialise(t0, t_final)
        bus = _Bus(self.fmus, self.connections, plan)
        rows = np.empty((n_steps + 1, len(columns)))
        times = t0 + h * np.arange(n_steps + 1)
        wall0 = _time.perf_counter()
        self._live = (times, columns, rows)
        self._recorded = 0
        try:
            k, error, signum, reason = self._step_loop(bus, rows, n_steps, t0, h, ordering == "gauss-seidel",
                                                       progress)
        finally:
            self._live = None
        wall = _time.perf_counter() - wall0
        values = rows[:k]
        bad = ~np.isfinite(values)
        if bad.any():  # the loop stops at the first non-finite row; name the first bad value
            row, col = np.argwhere(bad)[0]
            error = f"{columns[col]} = {values[row, col]} at t = {times[row]:.6g} s (non-finite output)"
            values = values[:row]
            k, reason = row, StopReason.DIVERGED
        columns, values = self._alias_columns(columns, values)
        return SimulationResult(times[:k], columns, values, error is None, error, list(self.connections),
                                list(self.unconnected), settings, wall, signum, reason)

    def partial_result(self) -> SimulationResult | None:
        """While :meth:`run` steps (from another thread: the escalation of a second signal), the rows recorded
        so far, finite ones only, as an incomplete result; None when no run is stepping."""
        live = self._live
        if live is None:
            return None
        times, columns, rows = live
        values = rows[:self._recorded].copy()
        finite = np.isfinite(values).all(axis=1)
        k = len(values) if finite.all() else int(np.argmin(finite))
        cols, values = self._alias_columns(list(columns), values[:k])
        return SimulationResult(times[:k], cols, values, False, "stopped while an FMU did not return",
                                list(self.connections), list(self.unconnected), {}, 0.0, None,
                                StopReason.INTERRUPTED)

    def _step_loop(self, bus: _Bus, rows: np.ndarray, n_steps: int, t0: float, h: float, gauss_seidel: bool,
                   progress: Callable[[float, float], None] | None
                   ) -> tuple[int, str | None, int | None, StopReason]:
        """Step ``n_steps`` times, recording rows; returns (rows recorded, error, signal, why it stopped).

        A non-finite recorded value ends the loop too (without an error here: :meth:`run` finds and
        names it in the rows).
        """
        steps = [(bus.write[n], self.fmus[n].do_step, bus.read[n]) for n in self.order]
        for _, _, read in steps:
            read()
        pre, post = steps[:self.record_after], steps[self.record_after:]
        values, index, finite = bus.values, bus.record_index, np.isfinite
        pending = interrupt.PENDING
        t_final = t0 + n_steps * h
        recorded = 0
        try:
            for k in range(n_steps):
                t = t0 + k * h
                if gauss_seidel:
                    for write, step, read in pre:
                        write()
                        step(t, h)
                        read()
                    np.take(values, index, out=rows[k])
                    recorded = self._recorded = k + 1
                    for write, step, read in post:
                        write()
                        step(t, h)
                        read()
                else:
                    np.take(values, index, out=rows[k])
                    recorded = self._recorded = k + 1
                    for write, _, _ in steps:
                        write()
                    for _, step, read in steps:
                        step(t, h)
                        read()
                if not finite(rows[k]).all():
                    return recorded, None, None, StopReason.DIVERGED
                if pending:  # end at t_(k+1) as a run ends at t_final: the last row closes the step
                    if not gauss_seidel:
                        for write, _, _ in steps:
                            write()
                    np.take(values, index, out=rows[k + 1])
                    return (k + 2, f"interrupted by {interrupt.describe(pending[0])} at t = {t + h:.6g} s", pending[0],
                            StopReason.INTERRUPTED)
                if progress is not None and not k & 63:
                    progress(t + h, t_final)
            if not gauss_seidel:
                for write, _, _ in steps:
                    write()
            np.take(values, index, out=rows[n_steps])
            if progress is not None:
                progress(t_final, t_final)
        except FmuError as exc:
            return recorded, str(exc), None, StopReason.DIVERGED if exc.diverged else StopReason.FMU_ERROR
        return n_steps + 1, None, None, StopReason.COMPLETED

    def _alias_columns(self, columns: list[str], values: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Append ``comp.our`` = factor * ``comp.their`` + offset for every aliased recorded output."""
        extra_names, extra = [], []
        for comp, view in self.views.items():
            for ours, (theirs, f, o) in view.aliases.items():
                col = f"{comp}.{theirs}"
                if col in columns and f"{comp}.{ours}" not in columns:
                    extra_names.append(f"{comp}.{ours}")
                    extra.append(f * values[:, columns.index(col)] + o)
        if not extra:
            return columns, values
        return columns + extra_names, np.column_stack([values, *extra])

    def _initialise(self, t0: float, t_final: float) -> None:
        for name in self.order:
            if not self.fmus[name].instantiated:
                self.fmus[name].instantiate(t0, t_final)
        for name, values in self.parameters.items():
            self.fmus[name].set(values)
        for name in self.order:
            self.fmus[name].enter_initialization()
        for name in self.order:  # each input from its source's current (initial) output
            conns = [c for c in self.connections if c.dst == name]
            if conns:
                vals = {c.dst_var: c.gain * self.fmus[c.src].get([c.src_var])[0] + c.offset for c in conns}
                self.fmus[name].set(vals)
        for name in self.order:
            self.fmus[name].exit_initialization()

    def close(self) -> None:
        """Terminate and free every instance (skipping any that reported fmi2Fatal)."""
        for f in self.fmus.values():
            f.close()
        if getattr(self, "_held", False):
            self._held = False
            interrupt.release()

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _check_value_type(where: str, vtype: str, value: object) -> None:
    """A value fits the variable's FMI type: no Boolean for a Real, an integral number for an Integer."""
    given = "Boolean" if isinstance(value, bool) else ("Integer" if isinstance(value, int) else "Real")
    if isinstance(value, bool):
        ok = vtype == "Boolean"
    elif vtype == "Real":
        ok = isinstance(value, (int, float))
    elif vtype in ("Integer", "Enumeration"):
        ok = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    elif vtype == "Boolean":
        ok = value in (0, 1)
    else:
        ok = False
    if not ok:
        raise PlanError(f"{where} is {vtype}; the value given is a {given} ({value!r})")


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word
