"""Factors of a campaign: what varies from case to case, and the values it takes.

A factor's *name* says what it changes in the base :class:`~orchestrator.model.scenario.Scenario`:

``plant.X``, ``controller.X``, ``reference.X``, ``disturbance.X``
    any parameter (or input start value) of that component, set to the value (``--set comp.X=v``);
    a plant model parameter changed this way is also the controller's nominal value (the plan copies
    the plant), unless the ``nominal_model`` factor or setting is ``keeps``;
``x0.x``, ``x0.y``, ``x0.psi``, ``x0.u``, ``x0.v``, ``x0.r``
    one component of the initial state [m, m, rad, m/s, m/s, rad/s];
``model_error``
    the controller's nominal inertia and drag = the plant's x (1 + value);
``error.X``
    the relative error of one nominal parameter: the controller's X = the plant's X x (1 + model_error)
    x (1 + value) (independent per-parameter model errors);
``scale:plant.A,plant.B,...`` (or a named factor with ``scale = [...]`` in a campaign file)
    coupled: every listed plant parameter = the plant FMU's start value x value (e.g. a centre-of-mass
    shift that scales m13 and m23 together);
``h``, ``t_final``
    the communication step and the horizon [s];
``plant``, ``controller``, ``trajectory``, ``ordering``
    categorical: an FMU file (bare names are looked up in fmus/), a path (linear/complex), the master's
    ordering;
``nominal_model``
    categorical ``follows`` (the controller's nominal model follows the plant's changed parameters, the
    default) or ``keeps`` (it keeps the plant FMU's nominal values of the parameters that factors change).

Values are either *levels* (a full-grid factor: a list, or ``a:b:n`` = n points from a to b inclusive,
``pi`` allowed) or a *distribution* (a random-design factor: ``uniform(a, b)``, ``normal(mu, sigma)``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ScenarioError
from ..model.mapping import number
from ..model.roles import ROLES

STATE_COMPONENTS = ("x", "y", "psi", "u", "v", "r")
NUMERIC_SCENARIO = ("model_error", "h", "t_final")
CATEGORICAL = ("plant", "controller", "trajectory", "ordering", "nominal_model")
NOMINAL_MODELS = ("follows", "keeps")
DISTRIBUTIONS = ("uniform", "normal")
#: the default limit on the number of cases of a campaign (``iqv-sweep --max-cases N`` raises it); a single
#: factor may not have more levels either, so that ``a:b:n`` with a huge n is refused before it is built
DEFAULT_MAX_CASES = 1_000_000
#: every factor name (a pattern for the open families: plant.X, ...), in the order ``--help`` and the
#: refusal of an unknown name list them; :func:`classify` takes exactly these
KNOWN_FACTOR_NAMES = (*(f"{r}.X" for r in ROLES), *(f"x0.{s}" for s in STATE_COMPONENTS), *NUMERIC_SCENARIO,
                      "error.X", "scale:plant.A,plant.B", *CATEGORICAL)


class CampaignError(ScenarioError):
    """A bad campaign file, factor, design or cluster setting (one line, raised before anything runs)."""


class CampaignWarning(UserWarning):
    """A campaign that runs but not as well as it could (one line; ``iqv-sweep`` prints it as a warning)."""


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A random factor's law: ``uniform`` on [a, b] or ``normal`` with mean a and standard deviation b."""

    kind: str
    a: float
    b: float

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map points of (0, 1) to the distribution (inverse CDF): for Latin hypercube and Sobol designs."""
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        from scipy.stats import norm

        return norm.ppf(u, loc=self.a, scale=self.b)

    def draw(self, rng: np.random.Generator) -> float:
        """One independent draw (Monte-Carlo designs)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))

    def __str__(self) -> str:
        return f"{self.kind}({self.a:g}, {self.b:g})"


@dataclasses.dataclass(frozen=True)
class Factor:
    """One factor: its name, what it changes and its levels (grid) or distribution (random designs).

    Attributes
    ----------
    name : str
        The column name in the results table.
    kind : str
        ``set`` (component variable), ``x0``, ``scenario`` (model_error, h, t_final), ``error``,
        ``scale``, ``categorical``, ``linked`` (levels are tables of other factors' values, e.g.
        ``{plant = "cranger.fmu", controller = "bsiqv.fmu"}``: the factors move together).
    targets : tuple of str
        ``comp.var`` for ``set``; the state component for ``x0``; the field for ``scenario`` and
        ``categorical``; the nominal parameter for ``error``; the ``plant.X`` list for ``scale``.
    levels : tuple or None
        Grid values (floats, or strings for categorical factors).
    distribution : Distribution or None
    """

    name: str
    kind: str
    targets: tuple[str, ...]
    levels: tuple[Any, ...] | None = None
    distribution: Distribution | None = None
    members: tuple[Factor, ...] = ()   #: the factors a ``linked`` factor sets together


    @property
    def random(self) -> bool:
        return self.distribution is not None

    @property
    def plant_parameters(self) -> tuple[str, ...]:
        """The plant parameters this factor changes (for ``nominal_model = keeps``)."""
        if self.kind == "scale":
            return tuple(t.split(".", 1)[1] for t in self.targets)
        if self.kind == "set" and self.targets[0].startswith("plant."):
            return (self.targets[0].split(".", 1)[1],)
        return ()


def _num(text: Any, where: str) -> float:
    if isinstance(text, bool) or not isinstance(text, (int, float, str)):
        raise CampaignError(f"{where}: expected a number, not {text!r} ({_toml_type(text)})")
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        try:
            value = number(str(text))
        except (ValueError, SyntaxError, ArithmeticError, RecursionError):
            raise CampaignError(f"{where}: {text!r} is not a number (pi allowed, e.g. -pi/2)") from None
    if not math.isfinite(value):
        raise CampaignError(f"{where}: {text!r} is not a finite number")
    return value


def linspace_levels(start: Any, stop: Any, num: Any, where: str, endpoint: bool = True,
                    max_levels: int = DEFAULT_MAX_CASES) -> tuple[float, ...]:
    """``num`` points from ``start`` to ``stop`` (inclusive unless ``endpoint`` is false), as floats.

    ``num`` is an integer (a string of digits from the command line); more than ``max_levels`` points are
    refused before any is made.
    """
    a, b = _num(start, where), _num(stop, where)
    if isinstance(num, bool) or not (isinstance(num, int) or (isinstance(num, str) and num.strip().isdigit())):
        raise CampaignError(f"{where}: the number of points {num!r} must be a positive integer")
    n = int(num)
    if n > max_levels:
        raise CampaignError(f"{where}: {n:,} points, more than the limit of {max_levels:,} cases "
                            "(--max-cases N raises it)")
    if n < 1 or (n == 1 and a != b and endpoint):
        raise CampaignError(f"{where}: {n} point(s) from {a:g} to {b:g}: give n >= 2 (or a single value)")
    return tuple(float(v) for v in np.linspace(a, b, n, endpoint=endpoint))


def parse_values(spec: Any, where: str, categorical: bool,
                 max_levels: int = DEFAULT_MAX_CASES) -> tuple[tuple[Any, ...] | None, Distribution | None]:
    """Levels or a distribution from a campaign-file value or a command-line string."""
    if isinstance(spec, bool):
        raise CampaignError(f"{where}: expected numbers (a number, a list, \"a:b:n\" or a table), not {spec!r}")
    if isinstance(spec, Mapping):
        return _parse_table(spec, where, categorical, max_levels)
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise CampaignError(f"{where}: an empty list of values")
        if categorical:
            return tuple(_category(v, where) for v in spec), None
        return tuple(_num(v, where) for v in spec), None
    if not isinstance(spec, str):
        if categorical:
            raise CampaignError(f"{where}: expected a list of names (strings), not {spec!r} ({_toml_type(spec)})")
        return (_num(spec, where),), None
    text = spec.strip()
    m = re.fullmatch(r"(uniform|normal)\s*\((.*),(.*)\)", text)
    if m:
        if categorical:
            raise CampaignError(f"{where}: a categorical factor takes a list of names, not a distribution")
        return None, _distribution(m.group(1), m.group(2), m.group(3), where)
    if categorical:
        return tuple(_category(v, where) for v in text.split(",")), None
    if text.count(":") == 2:
        a, b, n = text.split(":")
        return linspace_levels(a, b, n.strip(), where, max_levels=max_levels), None
    if ":" in text:
        raise CampaignError(f"{where}: {text!r}: expected a:b:n (n points from a to b inclusive), "
                            "a list a,b,c, uniform(a,b) or normal(mu,sigma)")
    return tuple(_num(v, where) for v in text.split(",")), None


def _parse_table(spec: Mapping[str, Any], where: str, categorical: bool,
                 max_levels: int = DEFAULT_MAX_CASES) -> tuple[tuple[Any, ...] | None, Distribution | None]:
    keys = set(spec) - {"scale", "name"}
    if keys == {"values"}:
        return parse_values(spec["values"], where, categorical, max_levels)
    if keys and keys <= {"start", "stop", "num", "endpoint"} and {"start", "stop", "num"} <= keys:
        endpoint = spec.get("endpoint", True)
        if not isinstance(endpoint, bool):
            raise CampaignError(f"{where}: endpoint must be true or false, not {endpoint!r}")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int):  # a table is TOML: num = 16, not "16"
            raise CampaignError(f"{where}: num must be an integer (num = 16), not {num!r} "
                                f"({_toml_type(num)})")
        for key in ("start", "stop"):
            if isinstance(spec[key], bool) or not isinstance(spec[key], (int, float, str)):
                raise CampaignError(f"{where}: {key} must be a number or a string like \"-pi\", not {spec[key]!r} "
                                    f"({_toml_type(spec[key])})")
        return linspace_levels(spec["start"], spec["stop"], num, where, endpoint, max_levels), None
    if len(keys) == 1 and next(iter(keys)) in DISTRIBUTIONS and not categorical:
        kind = next(iter(keys))
        pair = spec[kind]
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2):
            raise CampaignError(f"{where}: {kind} = [a, b] expected, not {pair!r}")
        return None, _distribution(kind, pair[0], pair[1], where)
    raise CampaignError(f"{where}: expected values = [...], start/stop/num[/endpoint], uniform = [a, b] or "
                        f"normal = [mu, sigma]; got keys {', '.join(sorted(keys)) or '(none)'}")


def _toml_type(value: Any) -> str:
    """The TOML name of a value's type, for messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "an array"
    return f"a {type(value).__name__}"


def _distribution(kind: str, a: Any, b: Any, where: str) -> Distribution:
    lo, hi = _num(a.strip() if isinstance(a, str) else a, where), _num(b.strip() if isinstance(b, str) else b, where)
    if kind == "uniform" and not lo < hi:
        raise CampaignError(f"{where}: uniform({lo:g}, {hi:g}) needs a < b")
    if kind == "normal" and not hi > 0:
        raise CampaignError(f"{where}: normal({lo:g}, {hi:g}) needs a standard deviation > 0")
    return Distribution(kind, lo, hi)


def _category(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise CampaignError(f"{where}: expected a name (a string), not {value!r} ({_toml_type(value)})")
    if not value.strip():
        raise CampaignError(f"{where}: an empty name")
    return value.strip()


def classify(name: str, scale: Sequence[str] | None = None) -> tuple[str, tuple[str, ...]]:
    """(kind, targets) of a factor name (see the module docstring); one line naming the problem otherwise."""
    if scale is not None or name.startswith("scale:"):
        targets = tuple(t.strip() for t in (scale if scale is not None else name[len("scale:"):].split(",")))
        bad = [t for t in targets if not t.startswith("plant.") or len(t) <= len("plant.")]
        if not targets or bad:
            raise CampaignError(f"factor {name!r}: a scale factor lists plant parameters plant.X, "
                                f"not {', '.join(bad) or '(none)'}")
        return "scale", targets
    if name in CATEGORICAL:
        return "categorical", (name,)
    if name in NUMERIC_SCENARIO:
        return "scenario", (name,)
    head, _, var = name.partition(".")
    if head == "x0" and var in STATE_COMPONENTS:
        return "x0", (var,)
    if head == "x0":
        raise CampaignError(f"factor {name!r}: the initial state has components "
                            f"{', '.join('x0.' + s for s in STATE_COMPONENTS)}")
    if head == "error" and var:
        return "error", (var,)
    if head in ROLES and var:
        return "set", (name,)
    known = list(KNOWN_FACTOR_NAMES)
    near = difflib.get_close_matches(name, known, n=2)
    hint = f"; did you mean {', '.join(near)}?" if near else ""
    raise CampaignError(f"unknown factor {name!r}: use {', '.join(known)}{hint}")


def linked_factor(name: str, tables: Sequence[Mapping[str, Any]]) -> Factor:
    """A factor whose levels set several other factors together (a list of tables)."""
    members: dict[str, Factor] = {}
    levels = []
    for i, table in enumerate(tables):
        level = {}
        for key, value in table.items():
            kind, targets = classify(key)
            if kind in ("scale",):
                raise CampaignError(f"factor {name!r}: level {i + 1}: a scale factor cannot be linked")
            vals, dist = parse_values([value], f"factor {name!r}, level {i + 1}, {key}", kind == "categorical")
            if dist is not None or vals is None or len(vals) != 1:
                raise CampaignError(f"factor {name!r}: level {i + 1}: {key} takes one value")
            members.setdefault(key, Factor(key, kind, targets))
            level[key] = vals[0]
        levels.append(level)
    keys = {tuple(sorted(level)) for level in levels}
    if len(keys) != 1:
        raise CampaignError(f"factor {name!r}: every level must set the same factors, got {sorted(keys)}")
    return Factor(name, "linked", tuple(members), tuple(levels), None, tuple(members.values()))


def make_factor(name: str, spec: Any, max_levels: int = DEFAULT_MAX_CASES) -> Factor:
    """A :class:`Factor` from a name and its values (a campaign-file entry or a ``--vary`` string)."""
    if not isinstance(name, str) or not name.strip():
        raise CampaignError(f"factor {name!r}: a factor's name is a non-empty string")
    if isinstance(spec, (list, tuple)) and spec and all(isinstance(v, Mapping) for v in spec):
        return linked_factor(name, spec)
    scale = None
    if isinstance(spec, Mapping) and "scale" in spec:
        scale = spec["scale"]
        if not (isinstance(scale, list) and all(isinstance(s, str) for s in scale)):
            raise CampaignError(f"factor {name!r}: scale = [\"plant.m13\", ...] expected, not {scale!r}")
    kind, targets = classify(name, scale)
    where = f"factor {name!r}"
    levels, dist = parse_values(spec, where, kind == "categorical", max_levels)
    if kind == "categorical" and name == "nominal_model":
        assert levels is not None  # a categorical factor has levels (parse_values refuses a distribution)
        bad = [v for v in levels if v not in NOMINAL_MODELS]
        if bad:
            raise CampaignError(f"{where}: {', '.join(bad)}: use {' or '.join(NOMINAL_MODELS)}")
    if kind == "scenario" and name in ("h", "t_final") and levels is not None and any(v <= 0 for v in levels):
        raise CampaignError(f"{where}: values must be > 0, got {', '.join(f'{v:g}' for v in levels)}")
    if kind == "scenario" and name == "model_error" and levels is not None and any(v <= -1 for v in levels):
        raise CampaignError(f"{where}: a model error must be > -1 (a fraction, e.g. 0.2 for +20 %)")
    if kind == "error" and levels is not None and any(v <= -1 for v in levels):
        raise CampaignError(f"{where}: a relative error must be > -1 (a fraction, e.g. 0.2 for +20 %)")
    if dist is not None and kind in ("scenario",) and name in ("h", "t_final"):
        raise CampaignError(f"{where}: the step and the horizon take levels, not a distribution")
    return Factor(name, kind, targets, levels, dist)


def parse_vary(text: str, max_levels: int = DEFAULT_MAX_CASES) -> Factor:
    """A factor from ``--vary NAME=VALUES`` (``x0.psi=-pi:pi:16``, ``controller=bsiqv.fmu,gismc.fmu``)."""
    if "=" not in text:
        raise CampaignError(f"--vary {text!r}: expected NAME=VALUES, e.g. x0.psi=-pi:pi:16")
    name, values = text.split("=", 1)
    return make_factor(name.strip(), values, max_levels)
