"""A fixed-step co-simulation master over FMPy for any number of FMI 2.0 CS FMUs.

Layers (FMPy style): :func:`orchestrator.fmu.inspect_fmu` reads a description,
:class:`orchestrator.fmu.Fmu` instantiates and steps one FMU, and
:class:`CoSimulation` wires several by signal name and runs them:

1. load every FMU (one clear line if one is missing or unusable);
2. connect: an explicit list of :class:`Connection` or, by default, every input
   to the single output of the same name in another component; the plan is
   checked before anything runs (every connected variable exists, an output
   feeds an input, types fit, no input is fed twice) and unconnected inputs are
   reported (:attr:`CoSimulation.unconnected`);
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

A failure at any step (an error status, a NaN or infinite output) stops the run
with one line naming the component, variable and time; the rows recorded so far
are kept in the result, which is marked incomplete.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FmuError, IqvError, PlanError
from .fmu import Fmu

ORDERINGS = ("gauss-seidel", "jacobi")
#: every step's outputs are kept in memory: 2e6 rows (a 27-hour run at 0.05 s) of ~60 columns is ~1 GB
MAX_STEPS = 2_000_000


@dataclasses.dataclass(frozen=True)
class Connection:
    """``dst.dst_var := gain * src.src_var + offset`` at every exchange."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0

    def __str__(self) -> str:
        lin = "" if (self.gain, self.offset) == (1.0, 0.0) else f" (x{self.gain:g} {self.offset:+g})"
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}{lin}"


@dataclasses.dataclass
class SimulationResult:
    """What a run produced.

    Attributes
    ----------
    time : ndarray
        t_0 .. t_k of the recorded rows.
    columns : list of str
        ``component.variable`` names of the recorded values.
    values : ndarray, shape (rows, columns)
    complete : bool
        False if the run stopped early; then ``error`` says why.
    error : str or None
    connections, unconnected : what was wired and what was left open.
    wall_time : float
        Seconds spent stepping (load, init and free excluded).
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
        combined linear transformation.
    connections : list of Connection, optional
        Default: match every input to the one output of the same name elsewhere.
    parameters : mapping name -> {variable: value}, optional
        Values set before initialisation (parameters or input start values).
    order : list of names, optional
        Gauss-Seidel stepping order; default: the order of ``components``.
    record_after : int, optional
        Gauss-Seidel: row k is recorded after the first ``record_after``
        components of ``order`` have stepped (default: those ahead of ``plant``).
    plant : str, optional
        The plant's name (for the default ``record_after``).
    echo : callable, optional
        Receives every FMU log line.
    """

    def __init__(self, components: Mapping[str, str | Path], connections: Sequence[Connection] | None = None,
                 parameters: Mapping[str, Mapping[str, float]] | None = None,
                 order: Sequence[str] | None = None, plant: str | None = None,
                 record_after: int | None = None, echo: Callable[[str], None] | None = None,
                 aliases: Mapping[str, Mapping[str, tuple[str, float, float]]] | None = None) -> None:
        self.fmus: dict[str, Fmu] = {}
        self.aliases = {c: dict(a) for c, a in (aliases or {}).items()}
        try:
            for name, path in components.items():
                self.fmus[name] = Fmu(path, name=name, echo=echo)
        except IqvError:
            self.close()
            raise
        self.order = list(order or components)
        try:
            self._check_aliases()
            self.parameters = {k: self._translate_values(k, v) for k, v in (parameters or {}).items()}
            self._check_names()
            self.connections = list(connections) if connections is not None else self.match_by_name()
            self.check_connections()
        except IqvError:
            self.close()
            raise
        if record_after is None:
            record_after = self.order.index(plant) if plant in self.order else 0
        self.record_after = record_after

    # -- planning ----------------------------------------------------------------
    def _check_names(self) -> None:
        if sorted(self.order) != sorted(self.fmus):
            raise PlanError(f"order {self.order} must list each component once: {list(self.fmus)}")
        for comp, values in self.parameters.items():
            if comp not in self.fmus:
                raise PlanError(f"parameters given for unknown component '{comp}' "
                                       f"(components: {', '.join(self.fmus)})")
            for var in values:
                v = self.fmus[comp].variable(var)
                if v.causality not in ("parameter", "input") or v.variability == "constant":
                    raise PlanError(f"{comp}.{var} is {_a(v.causality)} ({v.variability}); "
                                           "only parameters and inputs can be set")

    def _check_aliases(self) -> None:
        for comp, table in self.aliases.items():
            if comp not in self.fmus:
                raise PlanError(f"mapping given for unknown component '{comp}' "
                                       f"(components: {', '.join(self.fmus)})")
            for ours, (theirs, factor, offset) in table.items():
                self.fmus[comp].variable(theirs)
                if not (math.isfinite(factor) and math.isfinite(offset)) or factor == 0.0:
                    raise PlanError(f"mapping {comp}.{ours} = {theirs}: factor must be finite and "
                                           f"non-zero, offset finite")

    def our_names(self, comp: str, causality: str) -> dict[str, str]:
        """{our name: real name} of one causality, aliases applied (unaliased names as they are)."""
        real = self.fmus[comp].names(causality)
        table = self.aliases.get(comp, {})
        renamed = {theirs: ours for ours, (theirs, _, _) in table.items()}
        return {renamed.get(n, n): n for n in real}

    def _transform(self, comp: str, real: str) -> tuple[float, float]:
        for theirs, f, o in self.aliases.get(comp, {}).values():
            if theirs == real:
                return f, o
        return 1.0, 0.0

    def _translate_values(self, comp: str, values: Mapping[str, float]) -> dict[str, float]:
        """Parameter/start values given under our names -> real names and units (their = (our - o) / f)."""
        table = self.aliases.get(comp, {})
        out = {}
        for name, val in values.items():
            if name in table:
                theirs, f, o = table[name]
                out[theirs] = (val - o) / f
            else:
                out[name] = val
        return out

    def match_by_name(self) -> list[Connection]:
        """Every input fed by the single output of the same name (our names) in another component."""
        outputs: dict[str, list[tuple[str, str]]] = {}
        for name in self.fmus:
            for ours, real in self.our_names(name, "output").items():
                outputs.setdefault(ours, []).append((name, real))
        conns = []
        for name in self.fmus:
            for ours, real in self.our_names(name, "input").items():
                src = [s for s in outputs.get(ours, []) if s[0] != name]
                if len(src) > 1:
                    raise PlanError(f"input {name}.{ours} matches outputs of several components "
                                           f"({', '.join(s for s, _ in src)}); declare the connection explicitly")
                if src:
                    (sc, sv), (fs, os_), (fd, od) = src[0], self._transform(src[0][0], src[0][1]), \
                        self._transform(name, real)
                    # dst_real = (our - od) / fd with our = fs * src_real + os
                    conns.append(Connection(sc, sv, name, real, fs / fd, (os_ - od) / fd))
        return conns

    def check_connections(self) -> None:
        """Raise :class:`PlanError` with one line for the first impossible connection."""
        fed: dict[tuple[str, str], Connection] = {}
        for c in self.connections:
            for comp in (c.src, c.dst):
                if comp not in self.fmus:
                    raise PlanError(f"connection {c}: no component named '{comp}' "
                                           f"(components: {', '.join(self.fmus)})")
            if c.src == c.dst:
                raise PlanError(f"connection {c}: a component cannot feed itself")
            sv, dv = self.fmus[c.src].variable(c.src_var), self.fmus[c.dst].variable(c.dst_var)
            if sv.causality != "output":
                raise PlanError(f"connection {c}: {c.src}.{c.src_var} is {_a(sv.causality)}, not an output")
            if dv.causality != "input":
                raise PlanError(f"connection {c}: {c.dst}.{c.dst_var} is {_a(dv.causality)}, not an input")
            if sv.type != "Real" or dv.type != "Real":
                raise PlanError(f"connection {c}: only Real-to-Real connections are supported "
                                       f"({sv.type} -> {dv.type})")
            if not (math.isfinite(c.gain) and math.isfinite(c.offset)):
                raise PlanError(f"connection {c}: gain and offset must be finite")
            key = (c.dst, c.dst_var)
            if key in fed:
                raise PlanError(f"input {c.dst}.{c.dst_var} is connected twice ({fed[key]} and {c})")
            fed[key] = c
        self.unconnected = [f"{n}.{v}" for n, f in self.fmus.items() for v in f.names("input")
                            if (n, v) not in fed]

    # -- running -----------------------------------------------------------------
    def _build_exchange(self) -> dict[str, Callable[[], None]]:
        """Per destination component: a function that reads its sources and sets its inputs."""
        exchange = {}
        for dst in self.fmus:
            conns = [c for c in self.connections if c.dst == dst]
            if not conns:
                exchange[dst] = lambda: None
                continue
            put, buf = self.fmus[dst].real_setter([c.dst_var for c in conns])
            groups = []
            for src in dict.fromkeys(c.src for c in conns):
                mine = [(i, c) for i, c in enumerate(conns) if c.src == src]
                get = self.fmus[src].real_getter([c.src_var for _, c in mine])
                maps = tuple((j, i, c.gain, c.offset) for j, (i, c) in enumerate(mine))
                groups.append((get, maps))

            def run(groups: list = groups, put: Callable[[], None] = put, buf: Any = buf) -> None:
                for get, maps in groups:
                    vals = get()
                    for j, i, g, o in maps:
                        buf[i] = g * vals[j] + o
                put()
            exchange[dst] = run
        return exchange

    def run(self, t_final: float, h: float = 0.05, t0: float = 0.0, ordering: str = "gauss-seidel",
            record: Mapping[str, Sequence[str]] | None = None,
            progress: Callable[[float, float], None] | None = None) -> SimulationResult:
        """Initialise and step to ``t_final``; always returns a result (``complete`` says if it got there).

        ``record`` maps component -> variables to record (default: all outputs).
        Setup errors (bad step size, unknown variables, failing initialisation)
        raise :class:`FmuError`; failures while stepping end the run early.
        """
        if ordering not in ORDERINGS:
            raise FmuError(f"ordering must be one of {', '.join(ORDERINGS)}, not {ordering!r}")
        if not (h > 0 and math.isfinite(h)):
            raise FmuError(f"step size h = {h!r} must be a positive number")
        if not (math.isfinite(t_final) and math.isfinite(t0)):
            raise FmuError(f"start and final time must be finite numbers (t0 = {t0!r}, t_final = {t_final!r})")
        n_steps = int(round((t_final - t0) / h))
        if n_steps > MAX_STEPS:
            raise FmuError(f"(t_final - t0) / h = {n_steps:.3g} steps is more than the {MAX_STEPS:,} this master "
                           "records in memory; use a larger step or a shorter run")
        if n_steps < 1 or abs(t0 + n_steps * h - t_final) > 1e-9 * max(1.0, abs(t_final)):
            raise FmuError(f"t_final - t0 = {t_final - t0:g} s must be a positive multiple of h = {h:g} s")
        if record is None:
            record = {n: f.names("output") for n, f in self.fmus.items()}
        else:
            record = {n: list(vs) for n, vs in record.items()}
            for n, vs in record.items():
                if n not in self.fmus:
                    raise FmuError(f"cannot record from unknown component '{n}'")
                for v in vs:
                    self.fmus[n].variable(v)
        columns = [f"{n}.{v}" for n, vs in record.items() for v in vs]
        settings = {"t0": t0, "t_final": t_final, "h": h, "ordering": ordering, "order": self.order,
                    "record_after": self.record_after, "parameters": self.parameters}
        rows: list[list[float]] = []
        times: list[float] = []
        error = None

        def snapshot(t: float) -> None:
            row: list[float] = []
            for get, _ in getters:
                row.extend(get())
            for i, val in enumerate(row):
                if not math.isfinite(val):
                    raise FmuError(f"{columns[i]} = {val} at t = {t:.6g} s (non-finite output)")
            rows.append(row)
            times.append(t)

        self._initialise(t0, t_final)
        getters = [(self.fmus[n].real_getter(vs), len(vs)) for n, vs in record.items() if vs]
        exchange = self._build_exchange()
        fmus = [self.fmus[n] for n in self.order]
        ex_in_order = [exchange[n] for n in self.order]
        n_pre = self.record_after
        gauss_seidel = ordering == "gauss-seidel"
        for ex in ex_in_order:  # inputs consistent with the initial outputs
            ex()
        wall0 = _time.perf_counter()
        t = t0
        try:
            for k in range(n_steps):
                t = t0 + k * h
                if gauss_seidel:
                    for i, (f, ex) in enumerate(zip(fmus, ex_in_order)):
                        if i == n_pre:
                            snapshot(t)
                        ex()
                        f.do_step(t, h)
                    if n_pre >= len(fmus):
                        snapshot(t)
                else:
                    for ex in ex_in_order:
                        ex()
                    snapshot(t)
                    for f in fmus:
                        f.do_step(t, h)
                if progress is not None:
                    progress(t + h, t_final)
            t = t0 + n_steps * h
            if not gauss_seidel:
                for ex in ex_in_order:
                    ex()
            snapshot(t)
        except FmuError as exc:
            error = str(exc)
        wall = _time.perf_counter() - wall0
        values = np.array(rows) if rows else np.zeros((0, len(columns)))
        columns, values = self._alias_columns(columns, values)
        return SimulationResult(np.array(times), columns, values, error is None, error,
                                list(self.connections), list(self.unconnected), settings, wall)

    def _alias_columns(self, columns: list[str], values: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Append ``comp.our`` = factor * ``comp.their`` + offset for every aliased recorded output."""
        extra_names, extra = [], []
        for comp, table in self.aliases.items():
            for ours, (theirs, f, o) in table.items():
                col = f"{comp}.{theirs}"
                if col in columns and f"{comp}.{ours}" not in columns:
                    extra_names.append(f"{comp}.{ours}")
                    extra.append(f * values[:, columns.index(col)] + o)
        if not extra:
            return columns, values
        return columns + extra_names, np.column_stack([values, *extra])

    def _initialise(self, t0: float, t_final: float) -> None:
        for name in self.order:
            self.fmus[name].instantiate(t0, t_final)
        for name, values in self.parameters.items():
            self.fmus[name].set(values)
        for name in self.order:
            self.fmus[name].enter_initialization()
        exchange = self._build_exchange()
        for name in self.order:
            exchange[name]()
        for name in self.order:
            self.fmus[name].exit_initialization()

    def close(self) -> None:
        """Terminate and free every instance (skipping any that reported fmi2Fatal)."""
        for f in self.fmus.values():
            f.close()

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word
