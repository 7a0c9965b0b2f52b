"""What every participant of our master shares, whatever its FMI version and interface.

:class:`FmuParticipant` holds the description, the variables by name, the FMU's log and the
fatal-status bookkeeping; it extracts the FMU safely (:mod:`orchestrator.fmu.archive`) and loads its
shared library with :func:`load_binary`, which turns every way a binary can be broken into one
:class:`~orchestrator.errors.FmuError` line, unloads a library that turned out unusable, and leaves the
working directory as it was (FMPy changes into ``binaries/<platform>`` to load a library and does not
change back when the load fails).

The subclasses (:class:`orchestrator.fmu.Fmu` for FMI 2.0 co-simulation,
:class:`orchestrator.fmu.model_exchange.Fmu2ModelExchange`, :class:`orchestrator.fmu.fmi3.Fmu3CoSimulation` and
:class:`orchestrator.fmu.fmi3.Fmu3ModelExchange`) add the FMI calls; to the master they all look alike.
"""

from __future__ import annotations

import ctypes
import os
import platform as _platform
import shutil
import struct
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from plant_fmu import DIVERGED_LOG_CATEGORY

from ..errors import FmuError
from ..suggest import near_names
from .values import INT_RANGES, FmiType, coerce, enumeration_value, fmi_type, shape_of, size_of

if TYPE_CHECKING:
    from .archive import ArchiveLimits
    from .description import FmuDescription

STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")

#: ELF e_machine of the platforms FMPy loads binaries for (binaries/linux64, binaries/x86_64-linux, ...)
_ELF_MACHINES = {"x86_64": 62, "amd64": 62, "aarch64": 183, "arm64": 183}


def _guarded(cls: Any) -> type:  # an FMPy class (FMPy has no type hints)
    """``cls`` (an FMPy FMU class) that unloads its library when a required FMI function is missing.

    FMPy loads the library, then looks up every function and raises ``AttributeError`` at the first
    missing one, leaving the library loaded with no handle left to unload it.  FMPy derives the FMI
    prefix of the functions from the class name, so the subclass keeps the ``FMU2``/``FMU3`` start.
    """

    def _loadFunctions(self: Any) -> None:  # noqa: N802  (FMPy's name)
        try:
            cls._loadFunctions(self)
        except BaseException:
            self.freeLibrary()
            raise

    return type(cls.__name__ + "Guarded", (cls,), {"_loadFunctions": _loadFunctions})


_GUARDED: dict[type, type] = {}

#: every open participant by its unique instance name (FMI 2 log messages are routed by that name)
INSTANCES: weakref.WeakValueDictionary[str, FmuParticipant] = weakref.WeakValueDictionary()


def register(participant: FmuParticipant) -> str:
    """Register ``participant`` under a process-unique name (``name``, ``name#2``, ...); returns that name."""
    name, n = participant.name, 1
    while name in INSTANCES:
        n += 1
        name = f"{participant.name}#{n}"
    INSTANCES[name] = participant
    return name


def check_elf(fmu: Path, library: Path, rel: str) -> None:
    """Refuse ``library`` unless it is a whole ELF shared object for this machine (read before anything loads it).

    Beyond the header (64-bit, this machine, ET_DYN), every table and every loadable segment must lie
    inside the file: ``dlopen`` maps a truncated library without complaint and the process then dies
    of SIGBUS when the loader touches a page past the end of the file, with no message at all.
    """
    try:
        size = library.stat().st_size
        with open(library, "rb") as f:
            head = f.read(64)
            ph = _program_headers(f, head, size) if len(head) == 64 and head[:4] == b"\x7fELF" and head[4] == 2 else []
    except OSError as exc:
        raise FmuError(f"{fmu}: cannot read {rel}: {exc.strerror}") from None
    machine = _ELF_MACHINES.get(_platform.machine().lower())
    if len(head) < 20 or head[:4] != b"\x7fELF":
        raise FmuError(f"{fmu}: {rel} is not an ELF shared library (corrupt or not built for Linux)")
    if head[4] != 2 or (machine is not None and int.from_bytes(head[18:20], "little") != machine):
        raise FmuError(f"{fmu}: {rel} is an ELF file for another machine than this {_platform.machine()}")
    if int.from_bytes(head[16:18], "little") != 3:  # ET_DYN
        raise FmuError(f"{fmu}: {rel} is not an ELF shared library (ELF type {int.from_bytes(head[16:18], 'little')})")
    shoff, shentsize, shnum = int.from_bytes(head[40:48], "little"), *struct.unpack_from("<HH", head, 58)
    if len(head) < 64 or ph is None or shoff + shentsize * shnum > size:
        raise FmuError(f"{fmu}: {rel} is truncated or corrupt ({size} bytes; its ELF tables reach past the end)")
    for offset, filesz in ph:
        if offset + filesz > size:
            raise FmuError(f"{fmu}: {rel} is truncated ({size} bytes; a loadable segment ends at byte "
                           f"{offset + filesz})")


def _program_headers(f: Any, head: bytes, size: int) -> list[tuple[int, int]] | None:
    """(offset, file size) of every PT_LOAD segment of a 64-bit little-endian ELF file; None if the table is outside."""
    phoff = int.from_bytes(head[32:40], "little")
    phentsize, phnum = struct.unpack_from("<HH", head, 54)
    if phentsize < 56 or phoff + phentsize * phnum > size:
        return None
    f.seek(phoff)
    table = f.read(phentsize * phnum)
    out = []
    for i in range(phnum):
        p_type, _flags, p_offset, _vaddr, _paddr, p_filesz = struct.unpack_from("<IIQQQQ", table, i * phentsize)
        if p_type == 1:  # PT_LOAD
            out.append((p_offset, p_filesz))
    return out


def load_binary(cls: type, fmu: Path, unzipdir: Path, platform_dir: str, identifier: str, guid: str,
                instance_name: str, interface: str) -> Any:
    """An instance of the FMPy class ``cls`` on ``binaries/<platform_dir>/<identifier>.so`` of ``unzipdir``.

    Every failure is one :class:`FmuError` line; the working directory is restored whatever happens;
    a library that loads but lacks an FMI function is unloaded again.
    """
    rel = f"binaries/{platform_dir}/{identifier}.so"
    library = unzipdir / "binaries" / platform_dir / f"{identifier}.so"
    if library.resolve().parent != (unzipdir / "binaries" / platform_dir).resolve():  # guard; identifiers are checked
        raise FmuError(f"{fmu}: {rel} is outside the FMU's binaries folder, refused")
    if not library.is_file():
        raise FmuError(f"{fmu}: no binary {rel} in the FMU")
    check_elf(fmu, library, rel)
    guarded = _GUARDED.setdefault(cls, _guarded(cls))
    cwd = os.getcwd()
    try:
        return guarded(guid=guid, unzipDirectory=str(unzipdir), modelIdentifier=identifier,
                       instanceName=instance_name, libraryPath=str(library))
    except AttributeError as exc:
        missing = str(exc).rsplit("undefined symbol:", 1)[-1].strip() if "undefined symbol" in str(exc) else str(exc)
        raise FmuError(f"{fmu}: {rel} does not export {missing}, which {interface} needs") from None
    except Exception as exc:  # noqa: BLE001  (FMPy and ctypes raise plain Exception / OSError)
        text = str(exc).splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise FmuError(f"{fmu}: cannot load {rel}: {text.replace(str(library), rel)}") from None
    finally:
        if os.getcwd() != cwd:
            os.chdir(cwd)


class SimulationEnded(Exception):  # noqa: N818  (not an error: the FMU's own end of the simulation)
    """An FMU asked to end the simulation (FMI 2: ``fmi2Terminated`` after ``fmi2Discard`` or
    ``terminateSimulation``; FMI 3: ``terminateSimulation``) at ``time`` [s]; its values there can be read.

    Not an :class:`~orchestrator.errors.FmuError`: the master ends the run cleanly at that time.
    """

    def __init__(self, who: str, time: float, how: str) -> None:
        super().__init__(f"{who} ended the simulation at t = {time:.10g} s ({how})")
        self.who, self.time, self.how = who, time, how


class LoopCalls(NamedTuple):
    """What the compiled stepping loop (:mod:`orchestrator.cosim.compiled_loop`) calls on one co-simulation
    participant: its FMI version (2 or 3), the instance pointer and the addresses of its doStep and of the
    getter and setter of its Real (FMI 3: Float64) variables."""

    fmi: int
    instance: int
    do_step: int
    get_real: int
    set_real: int


class LogEntry(NamedTuple):
    """One message an FMU logged: its status (0 ok .. 4 fatal), its text and its FMI log category."""

    status: int
    text: str
    category: str = ""


class FmuParticipant:
    """The common part of every participant: description, variables, log, errors, extraction, close.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str, optional
        Instance name (default: the file stem); used in every message.
    echo : callable, optional
        Called with each log line of the FMU (default: collected only).
    description : FmuDescription, optional
        The FMU's description if already read (:func:`orchestrator.fmu.describe_fmu`); read here otherwise.
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the file (default: from the environment).
    """

    #: the FMI status that makes an instance unusable (fmi2Fatal = fmi3Fatal = 4)
    FATAL = 4
    #: "CoSimulation" or "ModelExchange", set by the subclasses
    interface = ""
    #: the solver settings of a Model Exchange participant (None for co-simulation)
    integration: dict[str, Any] | None = None

    def __init__(self, path: str | Path, name: str | None = None, echo: Callable[[str], None] | None = None,
                 description: FmuDescription | None = None, limits: ArchiveLimits | None = None) -> None:
        from .archive import FmuArchive
        from .description import describe_fmu

        self.path = Path(path)
        self.name = name or self.path.stem
        self.description = description if description is not None else describe_fmu(self.path, limits)
        self.md = self.description.md
        self.variables = self.description.variables
        self.log: list[LogEntry] = []
        self.echo = echo
        self.fatal = False
        self.instantiated = False
        #: how many times this participant was instantiated (what a master built on its instance can check)
        self.instantiations = 0
        self.initialised = False
        self.slave: Any = None
        self._setters: dict[tuple[str, ...], Callable[[Sequence[Any]], None]] = {}
        #: each variable's FMI type and shape, found once (the description does not change)
        self._types: dict[str, FmiType] = {}
        self._shapes: dict[str, tuple[int, ...]] = {}
        self._unzipdir = FmuArchive(self.path, limits).extract(platform_dir=self.description.platform_dir)

    def _discard_extraction(self) -> None:
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    # -- logging and errors ----------------------------------------------------
    def on_log(self, status: int, text: str, category: str = "") -> None:
        """Receive one log message of this instance (its FMI log category, if the FMU gave one)."""
        self.log.append(LogEntry(status, text, category))
        if self.echo is not None:
            self.echo(f"[{self.name}] {STATUS_LABELS[status] if 0 <= status < 6 else status}: {text}")

    def last_error(self) -> str:
        """The last message the FMU logged with status error or fatal ('' if none)."""
        entry = self._last_error_entry()
        return " ".join(entry.text.split()) if entry is not None else ""

    def _last_error_entry(self) -> LogEntry | None:
        for entry in reversed(self.log):
            if entry.status >= 3:
                return entry
        return None

    def _fail(self, what: str, exc: BaseException) -> FmuError:
        return self._status_error(what, getattr(exc, "status", None))

    def _status_error(self, what: str, status: int | None) -> FmuError:
        if status == self.FATAL:
            self.fatal = True
        label = STATUS_LABELS[status] if isinstance(status, int) and 0 <= status < 6 else "failed"
        reason = self.last_error()
        entry = self._last_error_entry()
        return FmuError(f"{self.name} ({self.path.name}): {what} returned {label}"
                        + (f": {reason}" if reason else ""),
                        diverged=entry is not None and entry.category == DIVERGED_LOG_CATEGORY)

    def _refuse_if_fatal(self, what: str) -> None:
        if self.fatal:
            raise FmuError(f"{self.name} ({self.path.name}): {what} refused: the FMU reported a fatal error earlier")

    # -- variables -------------------------------------------------------------
    def variable(self, name: str) -> Any:
        """The model variable ``name``; unknown names fail with the closest matches."""
        try:
            return self.variables[name]
        except KeyError:
            near = near_names(name, self.variables)
            hint = f"; did you mean {', '.join(near)}?" if near else ""
            raise FmuError(f"{self.name} ({self.path.name}): no variable named '{name}'{hint}") from None

    def names(self, causality: str | None = None) -> list[str]:
        """Variable names, optionally of one causality ('input', 'output', 'parameter', ...)."""
        return [n for n, v in self.variables.items() if causality is None or v.causality == causality]

    def start_values(self, causality: str | None = "parameter") -> dict[str, float]:
        """Start values from the model description (Real and Integer variables)."""
        out: dict[str, float] = {}
        for n in self.names(causality):
            v = self.variables[n]
            if v.start is not None and v.type in ("Real", "Integer"):
                out[n] = float(v.start) if v.type == "Real" else int(v.start)
        return out

    def initialise(self, values: dict[str, float] | None = None) -> None:
        """Enter initialisation, set ``values`` by name, exit initialisation."""
        self.enter_initialization()
        if values:
            self.set(values)
        self.exit_initialization()

    def _real_vr(self, name: str) -> int:
        if not self.instantiated:  # the fast paths bind the component pointer: never a NULL one
            raise FmuError(f"{self.name}: not instantiated yet")
        v = self.variable(name)
        if v.type != "Real":
            raise FmuError(f"{self.name}: {name} is {v.type}, not Real")
        return v.valueReference

    # -- variables of every type ----------------------------------------------------
    #: the FMI function prefix of the version ("fmi2", "fmi3"), set by the version classes
    FMI_PREFIX = ""

    def value_type(self, name: str) -> FmiType:
        """The FMI type of ``name`` (:mod:`orchestrator.fmu.values`); a Clock is refused with one line."""
        t = self._types.get(name)
        if t is None:
            try:
                t = self._types[name] = fmi_type(self.variable(name), self.description.fmi_version)
            except ValueError as exc:
                raise FmuError(f"{self.name} ({self.path.name}): {exc}") from None
        return t

    def value_shape(self, name: str) -> tuple[int, ...]:
        """``()`` for a scalar, an FMI 3 array's dimensions otherwise."""
        shape = self._shapes.get(name)
        if shape is None:
            shape = self._shapes[name] = shape_of(self.variable(name))
        return shape

    def _type_phrase(self, t: FmiType, shape: tuple[int, ...]) -> str:
        if shape:
            return f"an array {t.name}[{','.join(map(str, shape))}]"
        if t.name == "Integer":
            return "a 32-bit Integer"
        if t.name in INT_RANGES:
            lo, hi = INT_RANGES[t.name]
            return f"{t.name} ({lo} .. {hi - 1})"
        return ("an " if t.name[0] in "AEIOU" else "a ") + t.name

    def _c_call(self, t: FmiType, setter: bool) -> Callable[..., int]:
        """The library's fmi<N>Get/Set<type> function (argument types are FMPy's)."""
        return getattr(self.slave.dll, f"{self.FMI_PREFIX}{'Set' if setter else 'Get'}{t.call}")

    def _accessor(self, names: Sequence[str], setter: bool) -> tuple[FmiType, Any, Any, int]:
        """(type, value-reference array, value buffer, number of values) of variables of one type."""
        if not self.instantiated:  # the fast paths bind the instance pointer: never a NULL one
            raise FmuError(f"{self.name}: not instantiated yet")
        types = {self.value_type(n) for n in names}
        if len(types) != 1:
            raise FmuError(f"{self.name}: variables {', '.join(names)} are of several types")
        t = types.pop()
        vrs = [self.variable(n).valueReference for n in names]
        n_values = sum(size_of(self.value_shape(n)) for n in names)
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        buf = (t.ctype * n_values)()
        return t, vr, buf, n_values

    def _invoke(self, t: FmiType, fn: Callable[..., int], vr: Any, buf: Any, n_values: int,
                sizes: Any = None) -> int:
        comp = self.slave.component
        if self.FMI_PREFIX == "fmi2":
            return fn(comp, vr, len(vr), buf)
        if t.kind == "bytes":
            return fn(comp, vr, len(vr), sizes, buf, n_values)
        return fn(comp, vr, len(vr), buf, n_values)

    def typed_getter(self, names: Sequence[str]) -> Callable[[], Any]:
        """A reader of variables of one FMI type (arrays flattened, row-major), for the master's typed channels.

        ``get()`` returns a numpy view of its own buffer for numbers and Booleans (the same array at
        every call), a list of ``str`` for String and of ``bytes`` for Binary.
        """
        t, vr, buf, n_values = self._accessor(names, setter=False)
        fn = self._c_call(t, setter=False)
        what = f"{self.FMI_PREFIX}Get{t.call}"
        if t.kind == "str":
            def get_str() -> list[str]:
                status = self._invoke(t, fn, vr, buf, n_values)
                if status > 1:
                    raise self._status_error(what, status)
                return [b.decode("utf-8", "replace") if b is not None else "" for b in buf]
            return get_str
        if t.kind == "bytes":
            sizes = (ctypes.c_size_t * n_values)()

            def get_bytes() -> list[bytes]:
                status = self._invoke(t, fn, vr, buf, n_values, sizes)
                if status > 1:
                    raise self._status_error(what, status)
                return [ctypes.string_at(p, sizes[i]) if p else b"" for i, p in enumerate(buf)]
            return get_bytes
        view = np.frombuffer(buf, dtype=np.dtype(t.ctype))

        def get() -> np.ndarray:
            status = self._invoke(t, fn, vr, buf, n_values)
            if status > 1:
                raise self._status_error(what, status)
            return view
        return get

    def typed_setter(self, names: Sequence[str]) -> Callable[[Sequence[Any]], None]:
        """A writer of variables of one FMI type: ``put(values)`` sets them (arrays flattened, row-major).

        The values must already fit the type (:func:`orchestrator.fmu.values.coerce`).
        """
        return FmuParticipant._raw_typed_setter(self, names)

    def _raw_typed_setter(self, names: Sequence[str]) -> Callable[[Sequence[Any]], None]:
        t, vr, buf, n_values = self._accessor(names, setter=True)
        fn = self._c_call(t, setter=True)
        what = f"{self.FMI_PREFIX}Set{t.call}({', '.join(names)})"
        if t.kind in ("str", "bytes"):
            sizes = (ctypes.c_size_t * n_values)()

            def put_objects(values: Sequence[Any]) -> None:
                keep = []
                for i, value in enumerate(values):
                    if t.kind == "str":
                        buf[i] = value.encode("utf-8")
                    else:
                        data = (ctypes.c_uint8 * max(len(value), 1)).from_buffer_copy(value or b"\0")
                        keep.append(data)
                        buf[i] = ctypes.cast(data, t.ctype)
                        sizes[i] = len(value)
                status = self._invoke(t, fn, vr, buf, n_values, sizes)
                if status > 1:
                    raise self._status_error(what, status)
            return put_objects
        view = np.frombuffer(buf, dtype=np.dtype(t.ctype))

        def put(values: Sequence[Any]) -> None:
            view[:] = values
            status = self._invoke(t, fn, vr, buf, n_values)
            if status > 1:
                raise self._status_error(what, status)
        return put

    def checked_value(self, name: str, value: Any) -> Any:
        """``value`` as ``name`` takes it (:func:`~orchestrator.fmu.values.coerce`); one line naming both if not."""
        t, shape = self.value_type(name), self.value_shape(name)
        try:
            return coerce(t, shape, enumeration_value(self.variable(name), value))
        except ValueError as exc:
            raise FmuError(f"{self.name}: {name} is {self._type_phrase(t, shape)}; got {value!r} ({exc})") from None

    def _set_values(self, values: Mapping[str, Any]) -> None:
        """Set variables of any type by name (initialisation, parameters), in the order given: one FMI call per
        run of variables of one type, its value references and buffers kept for the next call with the same
        names (a warm worker's next case).  Every value is checked against its type before any is set.

        A call that fails raises one error naming the call's variables and what the FMU logged; it is not
        made again one variable at a time: an FMU in its error state refuses every later call, which would
        hide that reason.
        """
        runs: list[tuple[FmiType, list[str], list[Any]]] = []
        for name, value in values.items():
            checked = self.checked_value(name, value)
            t = self.value_type(name)
            if not runs or runs[-1][0] != t:
                runs.append((t, [], []))
            _, names, flat = runs[-1]
            names.append(name)
            if isinstance(checked, list):
                flat.extend(checked)
            else:
                flat.append(checked)
        for _, names, flat in runs:
            self._cached_setter(tuple(names))(flat)

    def _cached_setter(self, names: tuple[str, ...]) -> Callable[[Sequence[Any]], None]:
        """:meth:`_raw_typed_setter` of ``names``, made once per instance (refused when not instantiated)."""
        if not self.instantiated:
            raise FmuError(f"{self.name}: not instantiated yet")
        put = self._setters.get(names)
        if put is None:
            put = self._setters[names] = FmuParticipant._raw_typed_setter(self, names)
        return put

    def get_values(self, names: Sequence[str]) -> list[Any]:
        """Values of variables of any type by name: a number, bool, str or bytes each; a list for an array."""
        out: list[Any] = []
        for n in names:
            got = self.typed_getter([n])()
            values = got.tolist() if isinstance(got, np.ndarray) else list(got)
            if self.value_type(n).kind == "bool":
                values = [bool(x) for x in values]
            out.append(values if self.value_shape(n) else values[0])
        return out

    # -- life cycle (the FMI calls are the subclasses') ---------------------------
    def _load(self, fmpy_class: type) -> None:
        raise NotImplementedError

    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        raise NotImplementedError

    def enter_initialization(self) -> None:
        raise NotImplementedError

    def exit_initialization(self) -> None:
        raise NotImplementedError

    def do_step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        raise NotImplementedError

    def set(self, values: dict[str, float]) -> None:
        raise NotImplementedError

    def get(self, names: Sequence[str]) -> list[float]:
        raise NotImplementedError

    def real_getter(self, names: Sequence[str]) -> Callable[[], ctypes.Array]:
        raise NotImplementedError

    def real_setter(self, names: Sequence[str]) -> tuple[Callable[[], None], ctypes.Array]:
        raise NotImplementedError

    # -- the compiled stepping loop (co-simulation participants that offer it) ------------------
    def loop_calls(self) -> LoopCalls | None:
        """The C calls of :meth:`do_step` and the Real fast paths, for the compiled loop; None: this
        participant steps in Python only (Model Exchange: the master integrates it)."""
        return None

    def step_failed(self, t: float, h: float, status: int, terminate: bool = False, last: float = 0.0) -> None:
        """Raise what :meth:`do_step` raises when the step from ``t`` returned ``status`` (and, FMI 3, asked to
        ``terminate`` at ``last``): :class:`SimulationEnded` or :class:`~orchestrator.errors.FmuError`."""
        raise self._status_error(f"doStep at t = {t:.6g} s", status)

    def call_failed(self, setter: bool, status: int) -> FmuError:
        """The error :meth:`real_setter`'s (``setter``) or :meth:`real_getter`'s call raises for ``status``."""
        return self._status_error("set" if setter else "get", status)

    def _terminate_and_free(self) -> None:
        """Terminate (if initialised) and free the instance, and unload the library."""
        raise NotImplementedError

    def close(self) -> None:
        """Terminate and free the instance and unload the library; after a fatal error only the folder goes."""
        if self.slave is not None and not self.fatal:
            if self.instantiated:
                self._terminate_and_free()
            else:
                self.slave.freeLibrary()
        self.slave = None
        self.instantiated = False
        if INSTANCES.get(self.name) is self:
            INSTANCES.pop(self.name, None)
        self._discard_extraction()

    def __enter__(self) -> FmuParticipant:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
