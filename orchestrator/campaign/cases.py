"""From design points to cases: each case is a complete :class:`~orchestrator.model.scenario.Scenario`.

A case is exactly what ``iqv-cosim --scenario case.json`` accepts (its ``scenario`` dict), so any case
of a campaign can be re-run on its own.  Factor values become scenario fields and overrides (``--set``)
here, on the client, with the plant FMU's start values read once per plant:

* ``scale:plant.A,...`` -> ``plant.A = start(A) x value``;
* ``nominal_model = keeps`` -> ``controller.A = start(A) (x (1 + model_error) for inertia and drag)`` for
  every plant parameter A that a factor changes (without it the plan copies the changed plant value);
* ``error.A`` -> ``controller.A = plant's A x (1 + model_error) x (1 + value)`` (plant's A as the case sets it);
* a base without ``x0`` -> the paper's start of the case's controller (its calibrated psi0,
  :mod:`orchestrator.paper.start`), written into the case as numbers.

Values enter the overrides as floats (``--set`` texts write them as ``repr``, which reads back to the same
double).  Each case is
keyed by a hash of its scenario, the engine and the build identities of its FMUs (:func:`case_key`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from plant_fmu.vehicles import DRAG_NAMES, INERTIA_NAMES

from ..model.overrides import format_override
from ..model.scenario import Scenario
from ..suggest import near_names
from .design import DesignPoint
from .factors import STATE_COMPONENTS, CampaignError, Factor

SCALED_BY_MODEL_ERROR = INERTIA_NAMES + DRAG_NAMES
_FIELDS = dataclasses.fields(Scenario)


@dataclasses.dataclass(frozen=True)
class CampaignCase:
    """One run of a campaign (small and picklable: it travels to a Dask worker)."""

    key: str                     #: hash of scenario + engine + FMU builds (resume, folder names)
    index: int                   #: position in the campaign
    label: str                   #: folder name of kept outputs (default: the key)
    scenario: dict[str, Any]     #: the Scenario's fields (JSON-able)
    factors: dict[str, Any]      #: factor -> value, as in the design
    draw: int | None = None
    seed: int | None = None
    keep: str = "none"           #: none | timeseries (a run folder like iqv-cosim's) | figures (also the PNGs)

    def to_scenario(self) -> Scenario:
        """The :class:`Scenario` of this case."""
        data = dict(self.scenario)
        data["x0"] = tuple(data["x0"])
        data["overrides"] = dict(data["overrides"])
        data["alias_lines"] = list(data["alias_lines"])
        return Scenario(**data)


def explicit_x0(sc: Scenario, law_of: Callable[[str], str | None] | None = None) -> Any:
    """The scenario's x0, or the paper's start of its controller's law when it gives none (an InitialState).

    A case always carries its x0 as numbers, so that its key changes with the calibration of psi0.
    ``law_of(controller)``: the law of a controller FMU (default :func:`orchestrator.cosim.plan.controller_law`,
    which checks that our FMU is built and fresh: an expansion passes one that asks once per campaign).
    """
    from ..cosim.plan import controller_law
    from ..paper.start import resolve_x0

    if sc.x0 is not None:
        return resolve_x0(sc.x0, None)
    return resolve_x0(None, (law_of or controller_law)(sc.controller))


def scenario_dict(sc: Scenario) -> dict[str, Any]:
    """The JSON-able fields of a scenario (x0 as a list; the paper's start of its law if it gives none)."""
    if sc.x0 is None:
        sc = dataclasses.replace(sc, x0=explicit_x0(sc).x0)
    # dataclasses.asdict's deep copy, by hand: the fields are numbers, text, x0, overrides and alias lines
    data = {f.name: getattr(sc, f.name) for f in _FIELDS}
    data["x0"] = list(data["x0"])
    data["overrides"] = dict(data["overrides"])
    data["alias_lines"] = list(data["alias_lines"])
    return data


def _values_of(overrides: Mapping[str, Any], comp: str) -> dict[str, float]:
    """The numbers ``overrides`` set on component ``comp`` (``comp.var`` entries)."""
    prefix = comp + "."
    return {k[len(prefix):]: v for k, v in overrides.items() if k.startswith(prefix) and isinstance(v, float)}


def flatten(factors: Sequence[Factor], values: Mapping[str, Any]) -> dict[str, Any]:
    """Factor values with each linked factor replaced by the values it sets."""
    linked = {f.name for f in factors if f.kind == "linked"}
    out: dict[str, Any] = {}
    for name, value in values.items():
        if name in linked:
            out.update(value)
        else:
            out[name] = value
    return out


def apply_factors(base: Scenario, factors: Sequence[Factor], values: Mapping[str, Any], nominal_model: str,
                  plant_starts: Callable[[str], Mapping[str, float]],
                  law_of: Callable[[str], str | None] | None = None) -> Scenario:
    """The scenario of one design point (``values``: factor name -> value; see the module docstring).

    ``law_of``: as for :func:`explicit_x0`.
    """
    by_name = {f.name: f for f in factors}
    # -0.0 is 0.0 (one scenario, one key: json would write the two apart)
    values = {k: (0.0 if isinstance(v, float) and v == 0.0 else v) for k, v in flatten(factors, values).items()}
    by_name.update({m.name: m for f in factors for m in f.members})
    fields: dict[str, Any] = {}
    overrides = dict(base.overrides)  # a factor's value replaces the base's override of the same name
    nominal_model = values.get("nominal_model", nominal_model)
    for name, value in values.items():
        f = by_name[name]
        if f.kind == "categorical" and name != "nominal_model":
            fields[name] = value
        elif f.kind == "scenario":
            fields[name] = float(value)
    plant = fields.get("plant", base.plant)
    x0 = list(explicit_x0(base if "controller" not in fields else dataclasses.replace(base, **fields), law_of).x0)
    for name, value in values.items():
        if by_name[name].kind == "x0":
            x0[STATE_COMPONENTS.index(by_name[name].targets[0])] = float(value)
    starts = plant_starts(plant)
    changed: list[str] = []
    for name, value in values.items():
        f = by_name[name]
        if f.kind == "set":
            overrides[f.targets[0]] = float(value)
        elif f.kind == "scale":
            for target in f.targets:
                var = target.split(".", 1)[1]
                _has_parameter(f.name, var, starts, plant)
                overrides[target] = starts[var] * float(value)
        changed += [p for p in f.plant_parameters if p not in changed]
    scale = 1.0 + fields.get("model_error", base.model_error)
    if nominal_model == "keeps":
        for p in changed:
            if p in starts:
                overrides[f"controller.{p}"] = starts[p] * scale if p in SCALED_BY_MODEL_ERROR else starts[p]
    plant_now = {**starts, **_values_of(overrides, "plant")}
    for name, value in values.items():
        f = by_name[name]
        if f.kind == "error":
            p = f.targets[0]
            _has_parameter(f.name, p, starts, plant)
            used = starts[p] if (nominal_model == "keeps" and p in changed) else plant_now.get(p, float("nan"))
            nominal = used * scale if p in SCALED_BY_MODEL_ERROR else used
            overrides[f"controller.{p}"] = nominal * (1.0 + float(value))
    return dataclasses.replace(base, **fields, x0=tuple(x0), overrides=overrides)


def _has_parameter(factor: str, var: str, starts: Mapping[str, float], plant: str) -> None:
    """A scale or error factor needs the plant parameter it scales; one line naming it (and near names) if not."""
    if var in starts:
        return

    near = near_names(var, starts)
    hint = f" (did you mean {', '.join(near)}?)" if near else ""
    raise CampaignError(f"factor {factor!r}: the plant {Path(plant).name} has no parameter {var!r} with a start "
                        f"value{hint}")


@lru_cache(maxsize=64)
def build_identity(path: str) -> str:
    """Our FMU's build hash (its sources), else the SHA-256 of the file (a third-party FMU)."""
    from ..fmu import describe_fmu

    ident = describe_fmu(path).identity
    if ident is not None and ident.build:
        return f"iqv:{ident.build}"
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def case_key(scenario: Mapping[str, Any], engine: str, builds: Mapping[str, str]) -> str:
    """A 16-hex-digit hash of everything that determines the case's result."""
    text = json.dumps({"scenario": scenario, "engine": engine, "builds": dict(builds)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_case(index: int, sc: Scenario, engine: str, builds: Mapping[str, str], factors: Mapping[str, Any],
              point: DesignPoint | None = None, label: str | None = None, keep: str = "none") -> CampaignCase:
    """A :class:`CampaignCase` with its key."""
    data = scenario_dict(sc)
    key = case_key(data, engine, builds)
    return CampaignCase(key, index, label or key, data, dict(factors), point.draw if point else None,
                        point.seed if point else None, keep)


def cosim_command(case: CampaignCase) -> list[str]:
    """The ``iqv-cosim`` options that run this case on its own (values as ``repr``, exact doubles)."""
    sc = case.scenario
    args = ["--plant", sc["plant"], "--controller", sc["controller"], "--reference", sc["reference"],
            "--disturbance", sc["disturbance"], "--trajectory", sc["trajectory"], "--step", repr(sc["h"]),
            "--x0", ",".join(repr(float(v)) for v in sc["x0"]), "--model-error", repr(sc["model_error"]),
            "--ordering", sc["ordering"]]
    if sc["t_final"] is not None:
        args += ["--t-final", repr(sc["t_final"])]
    if not sc["disturbance_on"]:
        args.append("--no-disturbance")
    if sc["vehicle"]:
        args += ["--vehicle", sc["vehicle"]]
    if sc["mapping"]:
        args += ["--map", sc["mapping"]]
    for name, value in sc["overrides"].items():
        args += ["--set", format_override(name, value)]
    for line in sc["alias_lines"]:
        args += ["--alias", line]
    return args
