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

The data path of a step is lean (:class:`_Bus`): each component's Real outputs are read once, right
after it stepped, into one float64 array that feeds both the connections and a preallocated recorder.
Every other FMI type (Integer, Boolean, String, Enumeration, FMI 3's Float32, integer types, Binary
and arrays) travels beside it, one array per kind (:mod:`orchestrator.cosim.channels`); a run of Real
signals only never touches that part.

An FMU that ends the simulation itself (FMI 2: ``fmi2Discard`` with ``fmi2Terminated``; FMI 3 or Model
Exchange: ``terminateSimulation``) ends the run cleanly at the time it says, that row kept
(:attr:`StopReason.ENDED_BY_FMU`; the components after it in the order take the step up to that time).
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
from ..fmu.base import SimulationEnded
from ..fmu.solvers import SolverOptions
from ..fmu.values import coerce, enumeration_value, fmi_type, shape_of
from ..model.connections import Connection, check_connections, match_by_name
from ..model.mapping import ComponentView
from ..model.scenario import ORDERINGS
from ..model.stop import StopCondition
from .channels import TypedChannels, convert_value, on_real_bus
from .compiled_loop import CompiledLoop, fallback_reason, participant_reason, requested_loop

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
    ENDED_BY_FMU = "ended-by-fmu"  #: an FMU ended the simulation itself (``ended`` says which and when)
    STOP_CONDITION = "stop-condition"  #: the user's stop condition held (``--stop-on``; ``ended`` says when)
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
        Why it ended: completed, ended by an FMU, interrupted, diverged or an FMU's error.
    typed : dict of str to ndarray
        The recorded columns that are not Real (Integer, Boolean, String, FMI 3 types, array elements),
        by ``component.variable``: int64, uint64, float32, float64, bool or object (str, bytes) arrays.
    order : list of str
        Every recorded column (Real and typed) in the order of the FMUs' descriptions; empty when only
        Real columns were recorded (then ``columns`` is the order).
    ended : dict or None
        For a run an FMU ended: ``{"by": component, "t": time [s], "how": the FMI status}``.
    loop : str
        Which stepping loop ran: ``compiled``, or ``python: <why>`` (:meth:`CoSimulation.run`).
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
    typed: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    order: list[str] = dataclasses.field(default_factory=list)
    ended: dict[str, Any] | None = None
    loop: str = "python"

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by ``component.variable`` (or ``time``), Real or typed."""
        if name == "time":
            return self.time
        if name in self.typed:
            return self.typed[name]
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no recorded column {name!r}") from None

    @property
    def all_columns(self) -> list[str]:
        """Every recorded column, Real and typed, in the order they are written."""
        return self.order or list(self.columns)

    def component(self, name: str) -> dict[str, np.ndarray]:
        """All columns of one component, keyed by variable name, plus ``time``."""
        out = {"time": self.time}
        prefix = name + "."
        for i, c in enumerate(self.columns):
            if c.startswith(prefix):
                out[c[len(prefix):]] = self.values[:, i]
        for c, v in self.typed.items():
            if c.startswith(prefix):
                out[c[len(prefix):]] = v
        return out


class _Bus:
    """The per-step data path: every output a run needs, read once per step into one array.

    ``read[c]()`` copies component c's needed outputs (recorded or feeding a connection) into its slice
    of :attr:`values` (one fmi2GetReal); ``write[c]()`` sets c's connected inputs from the bus (one
    fmi2SetReal); :attr:`record_index` picks the recorded columns.
    """

    def __init__(self, fmus: Mapping[str, FmuParticipant], connections: Sequence[Connection],
                 record: Mapping[str, Sequence[str]], sources: Sequence[Connection] = ()) -> None:
        needed = {n: list(record.get(n, ())) for n in fmus}
        for c in [*connections, *sources]:  # ``sources``: typed connections whose source is a Real
            if c.src_var not in needed[c.src]:
                needed[c.src].append(c.src_var)
        self.index: dict[tuple[str, str], int] = {}
        for n, names in needed.items():
            for v in names:
                self.index[(n, v)] = len(self.index)
        self.values = np.zeros(len(self.index))
        #: what each component reads (its slice of :attr:`values`, in this order) and which connections feed it
        self.reads = needed
        self.feeds = {n: [c for c in connections if c.dst == n] for n in fmus}
        self.read = {n: self._reader(n, fmus[n], names) for n, names in needed.items()}
        self.write = {n: self._writer(fmus[n], self.feeds[n]) for n in fmus}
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
    components : mapping name -> FMU path or participant
        Instance names and files (or participants already open, e.g. an input table,
        :class:`orchestrator.cosim.signals.InputTable`), in the Gauss-Seidel order unless ``order`` is given.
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
    solver : SolverOptions or mapping name -> SolverOptions, optional
        How Model Exchange participants are integrated (:mod:`orchestrator.fmu.solvers`; default
        CVode, rtol 1e-8).  One ``SolverOptions`` makes every FMU with both interfaces run as Model
        Exchange (:func:`orchestrator.fmu.open_fmu`); a mapping chooses per component: the components
        it names run as Model Exchange with their solver, the others as co-simulation where they can.
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the FMU files (default: from the environment).
    """

    def __init__(self, components: Mapping[str, str | Path], connections: Sequence[Connection] | None = None,
                 parameters: Mapping[str, Mapping[str, float]] | None = None,
                 order: Sequence[str] | None = None, plant: str | None = None,
                 record_after: int | None = None, echo: Callable[[str], None] | None = None,
                 aliases: Mapping[str, Mapping[str, tuple[str, float, float]]] | None = None,
                 descriptions: Mapping[str, FmuDescription] | None = None,
                 solver: SolverOptions | Mapping[str, SolverOptions] | None = None,
                 limits: ArchiveLimits | None = None) -> None:
        self.fmus: dict[str, FmuParticipant] = {}
        self.runs = 0
        # the stepping run (partial_result): times, columns, rows, and how many rows are recorded so far
        self._live: tuple[np.ndarray, list[str], np.ndarray, Callable[[], int]] | None = None
        #: the last run's bus and compiled loop, with what they were built for (reused by the next run)
        self._kept_bus: tuple[tuple[Any, ...], _Bus] | None = None
        self._kept_loop: tuple[tuple[Any, ...], CompiledLoop] | None = None
        self._recorded = 0
        descriptions = descriptions or {}
        # from the first FMU loaded until close(), a signal is only recorded (an exception raised inside a
        # PythonFMU callback, e.g. while it instantiates, would be fmi2Fatal); the stepping loop stops at the next
        # step (5d34c70 added the release but not this hold: a Ctrl-C while an FMU instantiated was "Fatal")
        interrupt.hold()
        self._held = True
        try:
            per_component = solver if isinstance(solver, Mapping) else None
            unknown_solvers = sorted(set(per_component or {}) - set(components))
            if unknown_solvers:
                raise PlanError(f"solver given for unknown component(s) {', '.join(unknown_solvers)} "
                                f"(components: {', '.join(components)})")
            for name, path in components.items():
                if isinstance(path, FmuParticipant) or hasattr(path, "do_step"):
                    self.fmus[name] = path  # type: ignore[assignment]
                    continue
                if per_component is not None:
                    own = per_component.get(name)
                    self.fmus[name] = open_fmu(path, name=name, echo=echo, description=descriptions.get(name),
                                               solver=own, interface="ModelExchange" if own else "auto",
                                               limits=limits)
                else:
                    self.fmus[name] = open_fmu(path, name=name, echo=echo, description=descriptions.get(name),
                                               solver=solver if isinstance(solver, SolverOptions) else None,
                                               limits=limits)
            self.order = list(order or components)
            if sorted(self.order) != sorted(self.fmus):
                raise PlanError(f"order {self.order} must list each component once: {list(self.fmus)}")
            unknown = sorted(set(aliases or {}) - set(self.fmus))
            if unknown:
                raise PlanError(f"mapping given for unknown component(s) {', '.join(unknown)} "
                                f"(components: {', '.join(self.fmus)})")
            if isinstance(solver, SolverOptions) and not any(getattr(f, "interface", None) == "ModelExchange"
                                                             for f in self.fmus.values()):
                raise PlanError("the solver options (--solver, --rtol, --atol, --substeps) integrate Model Exchange "
                                f"FMUs, and none of "
                                f"{', '.join(f.path.name for f in self.fmus.values())} runs as one (each is "
                                "co-simulation only); leave them out, or use an FMU with Model Exchange")
            self.views = {n: ComponentView(f.variables, (aliases or {}).get(n), n, f.path.name,
                                           getattr(f.description, "units", None))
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
                _check_value_type(f"{comp}.{var}", v, self.fmus[comp].description.fmi_version, values[var])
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

    def _record_plans(self, record: Mapping[str, Sequence[str]] | None
                      ) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
        """(Real, typed) variables to record per component: by default every output of every type."""
        if record is None:
            wanted = {n: f.names("output") for n, f in self.fmus.items()}
        else:
            wanted = {n: list(vs) for n, vs in record.items()}
            for n, vs in wanted.items():
                if n not in self.fmus:
                    raise PlanError(f"cannot record from unknown component '{n}'")
                for v in vs:
                    self.fmus[n].variable(v)  # raises with "did you mean"
        real = {n: [v for v in vs if on_real_bus(self.fmus[n], v)] for n, vs in wanted.items()}
        typed = {n: [v for v in vs if not on_real_bus(self.fmus[n], v)] for n, vs in wanted.items()}
        return real, {n: vs for n, vs in typed.items() if vs}

    def _record_plan(self, record: Mapping[str, Sequence[str]] | None) -> dict[str, list[str]]:
        return self._record_plans(record)[0]

    def record_bytes(self, n_steps: int, record: Mapping[str, Sequence[str]] | None = None) -> int:
        """Memory of the preallocated recorder for ``n_steps`` steps [bytes]: (n_steps + 1) rows of 8 bytes a value."""
        real, typed = self._record_plans(record)
        n = sum(len(v) for v in real.values()) + sum(self._n_typed_columns(typed).values())
        return (n_steps + 1) * (1 + n) * 8

    def _n_typed_columns(self, typed: Mapping[str, Sequence[str]]) -> dict[str, int]:
        from ..fmu.values import size_of

        return {n: sum(size_of(self.fmus[n].value_shape(v)) for v in vs) for n, vs in typed.items()}

    def run(self, t_final: float, h: float = 0.05, t0: float = 0.0, ordering: str = "gauss-seidel",
            record: Mapping[str, Sequence[str]] | None = None,
            progress: Callable[[float, float], None] | None = None,
            stop_on: StopCondition | None = None, loop: str | None = None) -> SimulationResult:
        """Initialise and step to ``t_final``; always returns a result (``complete`` says if it got there).

        ``stop_on`` ends the run cleanly after the first step at whose end its condition holds
        (:mod:`orchestrator.model.stop`; that row kept, :attr:`StopReason.STOP_CONDITION`).

        ``loop`` chooses the stepping loop (default ``$IQV_LOOP``, else ``auto``): ``compiled``
        (:mod:`orchestrator.cosim.compiled_loop`; a PlanError where it cannot run), ``python``, or ``auto``,
        the compiled loop wherever it can run, the Python loop otherwise; both give the same bits.
        :attr:`SimulationResult.loop` says which ran and, for the Python loop, why.

        ``record`` maps component -> variables to record (default: all outputs, of every type).
        Setup errors (bad step size, unknown variables, a recorder beyond :data:`MAX_RECORD_BYTES`,
        failing initialisation) raise an :class:`~orchestrator.errors.IqvError`; failures while
        stepping end the run early; an FMU that ends the simulation ends the run there, complete.
        ``progress(t, t_final)`` is called every 64 steps and at the end.
        """
        n_steps = self._check_run(t_final, h, t0, ordering)
        plan, typed_plan = self._record_plans(record)
        if stop_on is not None:
            plan, typed_plan = self._with_stop_variable(stop_on, plan, typed_plan)
        columns = [f"{n}.{v}" for n, vs in plan.items() for v in vs]
        n_typed = sum(self._n_typed_columns(typed_plan).values())
        check_recorder(n_steps, len(columns) + n_typed + 1)
        settings = {"t0": t0, "t_final": t_final, "h": h, "ordering": ordering, "order": self.order,
                    "record_after": self.record_after, "parameters": self.parameters}
        if self.runs:
            for f in self.fmus.values():
                f.reset(t0, t_final)
        self.runs += 1
        real_conns, typed_conns = self._split_connections()
        self._initialise(t0, t_final, real_conns, typed_conns)
        bus = self._bus(real_conns, plan, [c for c in typed_conns if on_real_bus(self.fmus[c.src], c.src_var)])
        typed = None
        if typed_conns or typed_plan:
            typed = TypedChannels(self.fmus, typed_conns, typed_plan, bus.values, bus.index)
            typed.allocate(n_steps + 1)
        rows = np.empty((n_steps + 1, len(columns)))
        times = t0 + h * np.arange(n_steps + 1)
        compiled, loop_used = self._compiled_loop(requested_loop(loop), bus, typed, rows, n_steps, t0, h,
                                                  ordering == "gauss-seidel", stop_on)
        wall0 = _time.perf_counter()
        stop = self._stop_check(stop_on, bus, typed) if stop_on is not None else None
        self._recorded = 0
        # the compiled loop counts its rows in its own struct; the Python loop in self._recorded
        recorded_now = (lambda: int(compiled.loop.recorded)) if compiled is not None else (lambda: self._recorded)
        self._live = (times, columns, rows, recorded_now)
        try:
            k, error, signum, reason, ended = self._step_loop(bus, typed, rows, times, n_steps, t0, h,
                                                              ordering == "gauss-seidel", progress, stop,
                                                              compiled)
        finally:
            self._live = None
        if reason is StopReason.STOP_CONDITION and ended is not None:
            ended = {**ended, "how": f"--stop-on {stop_on}"}
        wall = _time.perf_counter() - wall0
        values = rows[:k]
        bad = ~np.isfinite(values)
        if bad.any():  # the loop stops at the first non-finite row; name the first bad value
            row, col = np.argwhere(bad)[0]
            error = f"{columns[col]} = {values[row, col]} at t = {times[row]:.6g} s (non-finite output)"
            values = values[:row]
            k, reason, ended = row, StopReason.DIVERGED, None
        columns, values = self._alias_columns(columns, values)
        typed_columns = typed.result(k) if typed is not None else {}
        order = self._column_order(columns, typed_columns) if typed_columns else []
        return SimulationResult(times[:k], columns, values, error is None, error, list(self.connections),
                                list(self.unconnected), settings, wall, signum, reason, typed_columns, order, ended,
                                loop_used)

    def _compiled_loop(self, choice: str, bus: _Bus, typed: TypedChannels | None, rows: np.ndarray, n_steps: int,
                       t0: float, h: float, gauss_seidel: bool, stop_on: StopCondition | None
                       ) -> tuple[CompiledLoop | None, str]:
        """The run's compiled loop (None: the Python loop steps) and what :attr:`SimulationResult.loop` says."""
        if choice == "python":
            return None, "python: asked for (IQV_LOOP=python or loop='python')"
        why = fallback_reason(self.fmus, typed)
        if why is not None:
            if choice == "compiled":
                raise PlanError(f"the compiled stepping loop cannot run this: {why}")
            return None, f"python: {why}"
        stop = None
        if stop_on is not None:
            real = self.views[stop_on.component].real(stop_on.variable)
            factor, offset = self.views[stop_on.component].transform(real)
            stop = (stop_on.op, bus.index[(stop_on.component, real)], float(factor), float(offset),
                    float(stop_on.value or 0.0))
        key = (id(bus), tuple(self.order))
        if self._kept_loop is not None and self._kept_loop[0] == key:  # a warm run: only the run's own values change
            compiled = self._kept_loop[1]
            compiled.arm(rows, n_steps, t0, h, gauss_seidel, self.record_after, stop)
            return compiled, "compiled"
        compiled = CompiledLoop(self.fmus, self.order, bus.reads, bus.feeds, bus.index, bus.values, bus.record_index,
                                rows, n_steps, t0, h, gauss_seidel, self.record_after, stop)
        self._kept_loop = (key, compiled)
        return compiled, "compiled"

    def _bus(self, connections: list[Connection], record: Mapping[str, Sequence[str]],
             sources: list[Connection]) -> _Bus:
        """The run's :class:`_Bus`: made once for what the runs record and connect on these instances, and kept
        for the next run (a campaign worker's next case on warm instances); a new instance (closed and
        instantiated again) or another record plan or set of connections makes a new one.

        Kept only where every participant is one the compiled loop can step (co-simulation FMUs): their
        readers and writers hold nothing of a run.  A Model Exchange participant's writer remembers the last
        inputs it set (an input change is an event), which a new run must not inherit.
        """
        key = (tuple((n, tuple(vs)) for n, vs in record.items()), tuple(connections), tuple(sources),
               tuple((id(f), getattr(f, "instantiations", 0)) for f in self.fmus.values()))
        if self._kept_bus is not None and self._kept_bus[0] == key:
            bus = self._kept_bus[1]
            bus.values[:] = 0.0  # as a new bus starts (every value is read before it is used)
            return bus
        bus = _Bus(self.fmus, connections, record, sources)
        keep = participant_reason(self.fmus) is None  # (the loop's library is not needed for that)
        self._kept_bus, self._kept_loop = ((key, bus) if keep else None), None
        return bus

    def partial_result(self) -> SimulationResult | None:
        """While :meth:`run` steps (from another thread: the escalation of a second signal), the rows recorded
        so far, finite ones only, as an incomplete result; None when no run is stepping."""
        live = self._live
        if live is None:
            return None
        times, columns, rows, recorded_now = live
        values = rows[:recorded_now()].copy()
        finite = np.isfinite(values).all(axis=1)
        k = len(values) if finite.all() else int(np.argmin(finite))
        cols, values = self._alias_columns(list(columns), values[:k])
        return SimulationResult(times[:k], cols, values, False, "stopped while an FMU did not return",
                                list(self.connections), list(self.unconnected), {}, 0.0, None,
                                StopReason.INTERRUPTED)

    def _with_stop_variable(self, cond: StopCondition, plan: dict[str, list[str]], typed: dict[str, list[str]]
                            ) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
        """The plans with the stop condition's output recorded (its value is read where it is recorded)."""
        if cond.component not in self.fmus:
            raise PlanError(f"--stop-on {cond}: no component named '{cond.component}' "
                            f"(components: {', '.join(self.fmus)})")
        f = self.fmus[cond.component]
        real = self.views[cond.component].real(cond.variable)
        v = f.variable(real)
        if v.causality != "output" or f.value_shape(real):
            raise PlanError(f"--stop-on {cond}: {cond.component}.{real} is {_a(v.causality)}; the condition "
                            "reads a scalar output")
        if cond.op is not None and f.value_type(real).kind not in ("float64", "float32", "int64", "uint64"):
            raise PlanError(f"--stop-on {cond}: {cond.component}.{real} is not a number; give it alone (true stops)")
        comp = cond.component
        if on_real_bus(f, real):
            if real not in plan.get(comp, []):
                plan = {**plan, comp: [*plan.get(comp, []), real]}
        elif real not in typed.get(comp, []):
            typed = {**typed, comp: [*typed.get(comp, []), real]}
        return plan, typed

    def _stop_check(self, cond: StopCondition, bus: _Bus, typed: TypedChannels | None) -> Callable[[], bool]:
        f = self.fmus[cond.component]
        real = self.views[cond.component].real(cond.variable)
        factor, offset = self.views[cond.component].transform(real)
        if on_real_bus(f, real):
            i, values = bus.index[(cond.component, real)], bus.values
            return lambda: cond.holds(factor * values[i] + offset)
        assert typed is not None
        slot = typed.slots[(cond.component, real)]
        arr = typed.values[slot.kind]
        return lambda: cond.holds(arr[slot.start])

    def _split_connections(self) -> tuple[list[Connection], list[Connection]]:
        """(Real -> Real connections, the others): the first go through :class:`_Bus` as ever."""
        real: list[Connection] = []
        typed: list[Connection] = []
        for c in self.connections:
            both = on_real_bus(self.fmus[c.src], c.src_var) and on_real_bus(self.fmus[c.dst], c.dst_var)
            (real if both else typed).append(c)
        return real, typed

    def _column_order(self, columns: list[str], typed: Mapping[str, np.ndarray]) -> list[str]:
        """Real and typed columns per component in the FMU's description order (aliases after)."""
        out: list[str] = []
        placed: set[str] = set()
        for n, f in self.fmus.items():
            for v in f.variables:
                for col in (f"{n}.{v}",) if f"{n}.{v}" in columns else \
                        [c for c in typed if c == f"{n}.{v}" or c.startswith(f"{n}.{v}[")]:
                    if col not in placed:
                        out.append(col)
                        placed.add(col)
        out += [c for c in [*columns, *typed] if c not in placed]
        return out

    def _step_loop(self, bus: _Bus, typed: TypedChannels | None, rows: np.ndarray, times: np.ndarray, n_steps: int,
                   t0: float, h: float, gauss_seidel: bool, progress: Callable[[float, float], None] | None,
                   stop: Callable[[], bool] | None = None, compiled: CompiledLoop | None = None
                   ) -> tuple[int, str | None, int | None, StopReason, dict[str, Any] | None]:
        """Step ``n_steps`` times, recording rows; returns (rows recorded, error, signal, why it stopped, end).

        A non-finite recorded value ends the loop too (without an error here: :meth:`run` finds and
        names it in the rows).  With ``compiled`` the steps run in C (:mod:`orchestrator.cosim.compiled_loop`),
        and what ends them is handled here as for the Python steps.
        """
        steps = [(_both(bus.write[n], typed.write[n] if typed else None), self.fmus[n].do_step,
                  _both(bus.read[n], typed.read[n] if typed else None)) for n in self.order]
        for _, _, read in steps:
            read()
        pre, post = steps[:self.record_after], steps[self.record_after:]
        values, index, finite = bus.values, bus.record_index, np.isfinite
        record_typed = typed.record if typed is not None else None
        pending = interrupt.PENDING
        t_final = t0 + n_steps * h
        recorded = 0
        k = 0
        try:
            if compiled is not None:
                try:
                    n, why, signum = compiled.run(progress)
                except (SimulationEnded, FmuError):
                    k, recorded = compiled.k, compiled.recorded
                    raise
                k = compiled.k
                if why == "diverged":
                    return n, None, None, StopReason.DIVERGED, None
                if why == "stopped":
                    return n, None, None, StopReason.STOP_CONDITION, {"by": "--stop-on", "t": float(times[k + 1])}
                if why == "interrupted":
                    assert signum is not None
                    return (n, f"interrupted by {interrupt.describe(signum)} at t = {t0 + k * h + h:.6g} s", signum,
                            StopReason.INTERRUPTED, None)
                return n, None, None, StopReason.COMPLETED, None
            for k in range(n_steps):
                t = t0 + k * h
                if gauss_seidel:
                    for write, step, read in pre:
                        write()
                        step(t, h)
                        read()
                    np.take(values, index, out=rows[k])
                    if record_typed is not None:
                        record_typed(k)
                    recorded = self._recorded = k + 1
                    for write, step, read in post:
                        write()
                        step(t, h)
                        read()
                else:
                    np.take(values, index, out=rows[k])
                    if record_typed is not None:
                        record_typed(k)
                    recorded = self._recorded = k + 1
                    for write, _, _ in steps:
                        write()
                    for _, step, read in steps:
                        step(t, h)
                        read()
                if not finite(rows[k]).all():
                    return recorded, None, None, StopReason.DIVERGED, None
                if stop is not None and stop():  # the user's condition: end at t_(k+1) as an interruption does
                    if not gauss_seidel:
                        for write, _, _ in steps:
                            write()
                    np.take(values, index, out=rows[k + 1])
                    if record_typed is not None:
                        record_typed(k + 1)
                    return k + 2, None, None, StopReason.STOP_CONDITION, {"by": "--stop-on", "t": float(times[k + 1])}
                if pending:  # end at t_(k+1) as a run ends at t_final: the last row closes the step
                    if not gauss_seidel:
                        for write, _, _ in steps:
                            write()
                    np.take(values, index, out=rows[k + 1])
                    if record_typed is not None:
                        record_typed(k + 1)
                    return (k + 2, f"interrupted by {interrupt.describe(pending[0])} at t = {t + h:.6g} s", pending[0],
                            StopReason.INTERRUPTED, None)
                if progress is not None and not k & 63:
                    progress(t + h, t_final)
            if not gauss_seidel:
                for write, _, _ in steps:
                    write()
            np.take(values, index, out=rows[n_steps])
            if record_typed is not None:
                record_typed(n_steps)
            if progress is not None:
                progress(t_final, t_final)
        except SimulationEnded as end:
            try:
                n = self._finish_ended(end, steps, bus, record_typed, rows, times, k, t0, h, gauss_seidel, recorded)
            except FmuError as exc:
                return recorded, str(exc), None, StopReason.DIVERGED if exc.diverged else StopReason.FMU_ERROR, None
            if progress is not None:
                progress(float(times[n - 1]), float(times[n - 1]))
            return n, None, None, StopReason.ENDED_BY_FMU, {"by": end.who, "t": float(times[n - 1]), "how": end.how}
        except FmuError as exc:
            return recorded, str(exc), None, StopReason.DIVERGED if exc.diverged else StopReason.FMU_ERROR, None
        return n_steps + 1, None, None, StopReason.COMPLETED, None

    def _finish_ended(self, end: SimulationEnded, steps: Sequence[tuple[Callable[[], None],
                                                                          Callable[[float, float], None],
                                                                          Callable[[], None]]],
                      bus: _Bus, record_typed: Callable[[int], None] | None, rows: np.ndarray, times: np.ndarray,
                      k: int, t0: float, h: float, gauss_seidel: bool, recorded: int) -> int:
        """An FMU ended the run inside step ``k`` at ``end.time``: finish the step there and record the last row.

        The ended FMU's values at its end are read; the components after it in the order (which have not
        taken step k yet) step from t_k to the end time (a shorter step, none if it ended at t_k); those
        ahead of it have already taken the whole step.  The last row is at the end time; a Gauss-Seidel
        run that ended before row k was recorded records row k first, as every step does.  Returns the
        number of rows.
        """
        t = t0 + k * h
        eps = 1e-9 * max(1.0, abs(t))
        t_end = min(max(end.time, t), t + h)
        h_end = t_end - t
        names = [n for n in self.order]
        pos = names.index(end.who) if end.who in names else len(names) - 1
        steps[pos][2]()  # the ended FMU's values at its end
        values, index = bus.values, bus.record_index

        def take(row: int) -> None:
            np.take(values, index, out=rows[row])
            if record_typed is not None:
                record_typed(row)

        def finish(which: list[int]) -> None:
            if h_end <= eps:
                return
            for i in which:
                write, step, read = steps[i]
                write()
                try:
                    step(t, h_end)
                except SimulationEnded:  # it ends too, at the same time: its values are read below
                    pass
                read()

        rest = list(range(pos + 1, len(steps)))
        if gauss_seidel and recorded <= k:  # it ended among the components ahead of the recorded row
            finish([i for i in rest if i < self.record_after])
            take(k)
            finish([i for i in rest if i >= self.record_after])
        else:
            finish(rest)
        if not gauss_seidel:
            for write, _, _ in steps:
                write()
        last = k if h_end <= eps else k + 1
        times[last] = t_end if h_end > eps else t
        take(last)
        return last + 1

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

    def _initialise(self, t0: float, t_final: float, real_conns: Sequence[Connection] | None = None,
                    typed_conns: Sequence[Connection] = ()) -> None:
        if real_conns is None:
            real_conns, typed_conns = self._split_connections()
        for name in self.order:
            if not self.fmus[name].instantiated:
                self.fmus[name].instantiate(t0, t_final)
        for name, values in self.parameters.items():
            self.fmus[name].set(values)
        for name in self.order:
            self.fmus[name].enter_initialization()
        for name in self.order:  # each input from its source's current (initial) output
            conns = [c for c in real_conns if c.dst == name]
            if conns:
                sources: dict[str, list[str]] = {}
                for c in conns:
                    sources.setdefault(c.src, []).append(c.src_var)
                got = {(src, var): x for src, names in sources.items()  # one get per source
                       for var, x in zip(names, self.fmus[src].get(names), strict=True)}
                self.fmus[name].set({c.dst_var: c.gain * got[(c.src, c.src_var)] + c.offset for c in conns})
            typed = [c for c in typed_conns if c.dst == name]
            if typed:
                dst = self.fmus[name]
                out: dict[str, Any] = {}
                for c in typed:
                    value = self.fmus[c.src].get_values([c.src_var])[0]
                    t = dst.value_type(c.dst_var)
                    out[c.dst_var] = [convert_value(x, t, c.gain, c.offset, str(c)) for x in value] \
                        if isinstance(value, list) else convert_value(value, t, c.gain, c.offset, str(c))
                dst.set(out)
        for name in self.order:
            self.fmus[name].exit_initialization()

    def close(self) -> None:
        """Terminate and free every instance (skipping any that reported fmi2Fatal)."""
        self._kept_bus = self._kept_loop = None  # they point into the instances
        for f in self.fmus.values():
            f.close()
        if getattr(self, "_held", False):
            self._held = False
            interrupt.release()

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _check_value_type(where: str, v: Any, fmi_version: str, value: object) -> None:
    """A value fits the variable's FMI type: no Boolean for a Real, an integral number for an Integer, text
    for a String, ... (:func:`orchestrator.fmu.values.coerce`)."""
    vtype = v.type
    value = enumeration_value(v, value)
    if vtype in ("Real", "Integer", "Enumeration", "Boolean") and not shape_of(v):
        given = "Boolean" if isinstance(value, bool) else ("Integer" if isinstance(value, int) else
                                                          "text" if isinstance(value, str) else "Real")
        if isinstance(value, bool):
            ok = vtype == "Boolean"
        elif vtype == "Real":
            ok = isinstance(value, (int, float)) or (isinstance(value, str) and _is_number(value))
        elif vtype in ("Integer", "Enumeration"):
            ok = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
        else:
            ok = value in (0, 1) or (isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"))
        if not ok:
            raise PlanError(f"{where} is {vtype}; the value given is a {given} ({value!r})")
        return
    try:
        coerce(fmi_type(v, fmi_version), shape_of(v), enumeration_value(v, value))
    except ValueError as exc:
        raise PlanError(f"{where} is {getattr(v, 'fmi3_type', vtype)}"
                        f"{'[' + ','.join(map(str, shape_of(v))) + ']' if shape_of(v) else ''}; {exc}") from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _both(a: Callable[[], None], b: Callable[[], None] | None) -> Callable[[], None]:
    """``a`` then ``b`` (just ``a`` when there is no ``b``: the Real-only path stays one call)."""
    if b is None:
        return a

    def both() -> None:
        a()
        b()
    return both


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word
