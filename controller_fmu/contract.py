"""The control-law contract: what a tracking law of :mod:`controller_fmu` is, typed.

A law is a class ``Law`` in a module ``controller_fmu/<name>.py`` whose ``<name>`` is a key of
``controller_fmu/data/gains.json`` (:mod:`controller_fmu.laws`).  The one FMU wrapper
(:mod:`controller_fmu.controller_slave`), the in-process twin (:mod:`orchestrator.cosim.inprocess`) and
the build serve any class that follows :class:`ControlLaw`:

inputs       :data:`INPUTS`, the same twelve for every law: the measurement (x, y, psi, u, v, r)
             and the reference (x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot), sampled at t_k
outputs      ``tau_u`` [N], ``tau_r`` [N m] (the law saturates them to the nominal limits) and the
             law's ``MONITORS`` (with ``MONITOR_UNITS``, ``MONITOR_DOC``)
parameters   the law's ``GAINS`` (``GAIN_UNITS``, ``GAIN_DOC``), its integer ``OPTIONS``
             (``{name: (default, description)}``), ``W`` (relative model-inaccuracy bound), ``s23``
             (c23 sign, A3) and the nominal model (a ``VehicleParams``: the plant's parameter names)
state        ``STATES``: the law's internal states (integrals, adaptive estimates, filters), floats;
             the FMU saves and restores them with its FMU state (:meth:`ControlLaw.state_from`)
``reset()``  the state at t = 0
``step(meas, ref, state, h) -> LawStep``
             the command for [t_k, t_k + h] from the sample at t_k, the state advanced to t_k + h
             (explicit Euler of the law's own ODEs: the zero-order-hold discretisation of a sampled
             controller, docs/design.md A18) and the monitors at t_k; ``h = 0`` returns the state
             unchanged (initialisation).  ``LawStep.state`` and ``LawStep.monitors`` are
             NamedTuples with the fields ``STATES`` and ``MONITORS``.

Laws are pure: ``step`` reads nothing but its arguments and the constants fixed at construction,
so the FMU and the in-process loop give identical numbers.

:class:`LawBase` is the shared scaffolding: the constructor preamble (gains, W, s23 and options
checked by :func:`check_setup`), ``reset``, ``state_from``, and ``step``/``terms`` through a *kernel*.
A law may implement ``step`` itself (plain Python, nothing else needed), or supply the compiled-path
form: ``setup()`` returns its constants as a NamedTuple ``Constants``, and the class names two
functions of :mod:`plant_fmu.compiled` style (``kernel = staticmethod(step_kernel)``,
``evaluate = staticmethod(evaluate)``)::

    evaluate(c, meas, ref, state) -> Terms          every intermediate quantity, by name
    step_kernel(c, meas, ref, state, h) -> (tau_u, tau_r, new_state, monitors)   plain tuples

where ``c`` holds the numbers of ``Constants`` (:func:`plant_fmu.compiled.kernel_constants`), which a kernel
reads by name: ``c[CI.k]`` with ``CI = field_index(Constants)`` (:func:`plant_fmu.compiled.field_index`).
Kernels take and return plain tuples because that is what crosses the boundary to compiled code
quickly; :meth:`LawBase.step` names them.
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

from ._plant import kernel_constants
from .common import MEAS_NAMES, REF_NAMES

#: the inputs of every law, in the order of ``step``'s ``meas`` and ``ref``
INPUTS = MEAS_NAMES + REF_NAMES
#: the commands every law outputs before its monitors
COMMANDS = ("tau_u", "tau_r")
#: parameters every law has besides its gains, options and the nominal model
COMMON_PARAMETERS = ("W", "s23")


class LawStep(NamedTuple):
    """What :meth:`ControlLaw.step` returns."""

    tau_u: float                   #: surge force for [t_k, t_k + h] [N] (saturated)
    tau_r: float                   #: yaw moment for [t_k, t_k + h] [N m] (saturated)
    state: tuple[float, ...]       #: the law's state at t_k + h (a NamedTuple with fields ``STATES``)
    monitors: tuple[float, ...]    #: the monitors at t_k (a NamedTuple with fields ``MONITORS``)


@runtime_checkable
class ControlLaw(Protocol):
    """The interface of a tracking law (see the module docstring)."""

    TITLE: ClassVar[str]
    GAINS: ClassVar[tuple[str, ...]]
    GAIN_UNITS: ClassVar[Mapping[str, str]]
    GAIN_DOC: ClassVar[Mapping[str, str]]
    OPTIONS: ClassVar[Mapping[str, tuple[int, str]]]
    STATES: ClassVar[tuple[str, ...]]
    MONITORS: ClassVar[tuple[str, ...]]
    MONITOR_UNITS: ClassVar[Mapping[str, str]]
    MONITOR_DOC: ClassVar[Mapping[str, str]]

    nominal: Any
    gains: dict[str, float]
    W: float
    s23: int
    options: dict[str, int]

    def __init__(self, nominal: Any, gains: Mapping[str, float], W: float = 0.2, s23: int = 1,
                 **options: int) -> None: ...

    def reset(self) -> tuple[float, ...]:
        """The state at t = 0."""

    def step(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float], h: float) -> LawStep:
        """The command for [t_k, t_k + h], the state at t_k + h and the monitors at t_k."""

    def state_from(self, values: Sequence[float]) -> tuple[float, ...]:
        """A state from saved numbers (FMU set state); ``ValueError`` if they do not fit."""


def check_gains(names: tuple[str, ...], gains: Mapping[str, float], law: str) -> dict[str, float]:
    """All ``names`` present and finite; returns them as floats (``ValueError`` names the culprit)."""
    out = {}
    for n in names:
        if n not in gains:
            raise ValueError(f"{law}: gain {n} missing")
        val = float(gains[n])
        if not math.isfinite(val):
            raise ValueError(f"{law}: gain {n} = {val!r} is not finite")
        out[n] = val
    return out


def check_setup(law: Any, gains: Mapping[str, float], W: float, s23: int, options: Mapping[str, int],
                positive: tuple[str, ...], nonnegative: tuple[str, ...],
                allowed: Mapping[str, Any] | None = None) -> tuple[dict[str, float], float, int, dict[str, int]]:
    """Validate what every law's constructor receives; ``ValueError`` names the culprit.

    ``positive``/``nonnegative`` list gains that must be > 0 / >= 0.  ``allowed`` maps an
    option to its admissible integers (a tuple, or a ``range``); options not listed take 0 or 1.
    Returns (gains as floats, W, s23, options with defaults filled in).
    """
    title = law.TITLE
    g = check_gains(law.GAINS, gains, title)
    for name in positive:
        if not g[name] > 0.0:
            raise ValueError(f"{title}: gain {name} = {g[name]!r} must be > 0")
    for name in nonnegative:
        if not g[name] >= 0.0:
            raise ValueError(f"{title}: gain {name} = {g[name]!r} must be >= 0")
    W = float(W)
    if not (math.isfinite(W) and W >= 0.0):
        raise ValueError(f"{title}: W = {W!r} must be a finite number >= 0")
    if s23 not in (1, -1):
        raise ValueError(f"{title}: s23 = {s23!r} must be +1 or -1")
    opts = {name: default for name, (default, _doc) in law.OPTIONS.items()}
    for name, val in options.items():
        if name not in law.OPTIONS:
            have = ", ".join(law.OPTIONS) or "none"
            raise ValueError(f"{title}: unknown option {name!r} (have {have})")
        opts[name] = val
    for name, val in opts.items():
        vals = (allowed or {}).get(name, (0, 1))
        ok = not isinstance(val, bool) and isinstance(val, (int, float)) and int(val) == val and int(val) in vals
        if not ok:
            what = (f"an integer in {vals.start}..{vals.stop - 1}" if isinstance(vals, range)
                    else f"one of {', '.join(map(str, vals))}")
            raise ValueError(f"{title}: option {name} = {val!r} must be {what}")
        opts[name] = int(val)
    return g, W, int(s23), opts


class LawBase:
    """Scaffolding of a law: declarations with defaults, the constructor preamble, reset, step via a kernel.

    A subclass declares ``TITLE``, ``GAINS`` (+ units, docs), ``OPTIONS``, ``STATES``, ``MONITORS``
    (+ units, docs) and the gain checks ``POSITIVE``, ``NONNEGATIVE``, ``ALLOWED`` (option values,
    see :func:`check_setup`); then either overrides :meth:`step` or provides ``setup``/``kernel``/
    ``evaluate`` (module docstring).  ``State`` and ``Monitors`` (NamedTuple classes with the fields
    ``STATES`` and ``MONITORS``) are made for each subclass.
    """

    TITLE: ClassVar[str] = ""
    GAINS: ClassVar[tuple[str, ...]] = ()
    GAIN_UNITS: ClassVar[Mapping[str, str]] = {}
    GAIN_DOC: ClassVar[Mapping[str, str]] = {}
    OPTIONS: ClassVar[Mapping[str, tuple[int, str]]] = {}
    STATES: ClassVar[tuple[str, ...]] = ()
    MONITORS: ClassVar[tuple[str, ...]] = ()
    MONITOR_UNITS: ClassVar[Mapping[str, str]] = {}
    MONITOR_DOC: ClassVar[Mapping[str, str]] = {}
    #: gains that must be > 0 / >= 0, and admissible option values (default 0/1)
    POSITIVE: ClassVar[tuple[str, ...]] = ()
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ()
    ALLOWED: ClassVar[Mapping[str, Any]] = {}
    #: compiled-path functions (module docstring); None for a law that overrides ``step``
    kernel: ClassVar[Any] = None
    evaluate: ClassVar[Any] = None

    #: NamedTuple classes made by ``__init_subclass__`` from ``STATES`` and ``MONITORS``
    State: ClassVar[Any]
    Monitors: ClassVar[Any]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for attr, fields in (("State", cls.STATES), ("Monitors", cls.MONITORS)):
            # made at run time from the subclass's field names, which mypy's static namedtuple() cannot follow
            nt = namedtuple(attr, fields, module=cls.__module__)  # type: ignore[misc]
            nt.__qualname__ = f"{cls.__qualname__}.{attr}"    # picklable as <module>.Law.State
            setattr(cls, attr, nt)

    def __init__(self, nominal: Any, gains: Mapping[str, float], W: float = 0.2, s23: int = 1,
                 **options: int) -> None:
        g, W, s23, opts = check_setup(self, gains, W, s23, options, self.POSITIVE, self.NONNEGATIVE,
                                      self.ALLOWED)
        self.nominal = nominal
        self.gains = g
        self.W = W
        self.s23 = s23
        self.options = opts
        #: the kernel's constants by name (None for a law without kernel)
        self.constants = self.setup()
        #: the same numbers as the kernels take them (:func:`plant_fmu.compiled.kernel_constants`)
        self.kernel_constants = kernel_constants(self.constants) if self.constants is not None else None

    def setup(self) -> Any:
        """Precompute what is constant (may raise ``ValueError``); return the kernel's ``Constants`` or None."""
        return None

    def reset(self) -> tuple[float, ...]:
        """The state at t = 0: every state 0 (override for another start)."""
        return self.State._make((0.0,) * len(self.STATES))

    def state_from(self, values: Sequence[float]) -> tuple[float, ...]:
        """The state of saved numbers (FMU set state): as many finite floats as ``STATES``."""
        vals = tuple(float(v) for v in values)
        if len(vals) != len(self.STATES):
            raise ValueError(f"{self.TITLE}: a state has {len(self.STATES)} values "
                             f"({', '.join(self.STATES) or 'none'}), not {len(vals)}")
        for n, v in zip(self.STATES, vals):
            if not math.isfinite(v):
                raise ValueError(f"{self.TITLE}: state {n} is not finite")
        return self.State._make(vals)

    def step(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float], h: float) -> LawStep:
        """The command for [t_k, t_k + h] from the sample at t_k, the state at t_k + h, the monitors at t_k.

        Parameters
        ----------
        meas : (x, y, psi, u, v, r) [m, m, rad, m/s, m/s, rad/s], floats
        ref : (x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot), earth frame, floats
        state : the values of ``STATES`` at t_k
        h : step [s]; 0 returns the state unchanged (initialisation)
        """
        tau_u, tau_r, new_state, monitors = self.kernel(self.kernel_constants, tuple(meas), tuple(ref),
                                                        tuple(state), float(h))
        return LawStep(tau_u, tau_r, self.State._make(new_state), self.Monitors._make(monitors))

    def terms(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float]) -> dict[str, float]:
        """Every intermediate quantity of one evaluation, by name (the law's ``Terms``; diagnostics, tests)."""
        if self.evaluate is None:
            raise NotImplementedError(f"{self.TITLE} has no evaluate kernel")
        return self.evaluate(self.kernel_constants, tuple(meas), tuple(ref), tuple(state))._asdict()
