"""The paper's closed loop as a co-simulation scenario: plant + controller + reference + disturbance.

A :class:`Scenario` holds everything a run needs; :func:`build_cosimulation`
turns it into a :class:`~orchestrator.master.CoSimulation`:

* the controller's nominal model is copied from the plant FMU's parameter start
  values (our plants carry every model parameter), optionally scaled by
  ``1 + model_error`` (inertia and drag terms; thrust limits unchanged);
* the gains default to the paper's preset for the plant's vehicle and the
  trajectory (``controller_fmu/data/paper_results.json``); the vehicle is
  recognised by comparing the plant's inertia parameters with the shipped data
  files (a third-party plant needs ``vehicle=...``);
* any variable can be overridden with ``set`` entries ``component.variable=value``
  or ``variable=value`` (the component is then the single one that has it).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from controller_fmu.laws import gain_preset
from controller_fmu.reference import FINAL_TIME, TRAJECTORIES
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.vehicles import DRAG_NAMES, INERTIA_NAMES, MODEL_PARAMETER_NAMES, load_vehicle, vehicle_names

from .build import ensure_fmu, fmu_dir
from .errors import FmuError, ScenarioError
from .fmu import inspect_fmu
from .mapping import load_mapping, parse_mapping
from .master import CoSimulation

ROLES = ("controller", "plant", "reference", "disturbance")
STATE0_NAMES = ("x0", "y0", "psi0", "u0", "v0", "r0")


@dataclasses.dataclass
class Scenario:
    """One closed-loop run (defaults: the paper's C-Ranger / BS-IQV / linear case)."""

    plant: str = "cranger.fmu"
    controller: str = "bsiqv.fmu"
    reference: str = "reference.fmu"
    disturbance: str = "disturbance.fmu"
    trajectory: str = "linear"
    t_final: float | None = None           # default: 80 s linear, 120 s complex
    h: float = 0.05
    x0: tuple[float, ...] = PAPER_INITIAL_STATE
    disturbance_on: bool = True
    model_error: float = 0.0
    ordering: str = "gauss-seidel"
    vehicle: str | None = None             # gain preset; default: recognised from the plant
    controller_law: str | None = None      # gain preset; default: recognised from the controller
    sets: list[str] = dataclasses.field(default_factory=list)
    mapping: str | None = None             # mapping file for third-party FMUs (orchestrator.mapping)
    alias_lines: list[str] = dataclasses.field(default_factory=list)  # more mapping lines

    @property
    def final_time(self) -> float:
        return self.t_final if self.t_final is not None else FINAL_TIME[self.trajectory]

    @classmethod
    def from_file(cls, path: str | Path, **overrides: Any) -> Scenario:
        """Read a JSON scenario file (keys = field names); ``overrides`` win."""
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ScenarioError(f"scenario file {path}: {exc}") from None
        if not isinstance(data, dict):
            raise ScenarioError(f"scenario file {path}: expected a JSON object with scenario fields")
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - fields)
        if unknown:
            raise ScenarioError(f"scenario file {path}: unknown key(s) {', '.join(unknown)}")
        if isinstance(data.get("x0"), list):
            data["x0"] = tuple(data["x0"])
        data.update({k: v for k, v in overrides.items() if v is not None})
        sc = cls(**data)
        sc.check(f"scenario file {path}")
        return sc

    def check(self, where: str = "scenario") -> None:
        """Raise :class:`ScenarioError` naming the first field of the wrong type or out of range."""
        num = (int, float)
        for name in ("plant", "controller", "reference", "disturbance", "trajectory", "ordering"):
            if not isinstance(getattr(self, name), str):
                raise ScenarioError(f"{where}: {name} must be a string, not {getattr(self, name)!r}")
        for name in ("vehicle", "controller_law", "mapping"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise ScenarioError(f"{where}: {name} must be a string, not {getattr(self, name)!r}")
        for name in ("h", "model_error") + (("t_final",) if self.t_final is not None else ()):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, num) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {name} must be a finite number, not {v!r}")
        if self.t_final is not None and self.t_final <= 0:
            raise ScenarioError(f"{where}: t_final must be > 0, not {self.t_final!r}")
        if not isinstance(self.disturbance_on, bool):
            raise ScenarioError(f"{where}: disturbance_on must be true or false, not {self.disturbance_on!r}")
        if not (isinstance(self.x0, tuple) and len(self.x0) == 6 and
                all(isinstance(v, num) and not isinstance(v, bool) and math.isfinite(v) for v in self.x0)):
            raise ScenarioError(f"{where}: x0 must be six finite numbers x, y, psi, u, v, r; got {self.x0!r}")
        for name in ("sets", "alias_lines"):
            v = getattr(self, name)
            if not (isinstance(v, list) and all(isinstance(e, str) for e in v)):
                raise ScenarioError(f"{where}: {name} must be a list of strings like \"controller.k=1.2\", not {v!r}")


def resolve_fmu(name: str, build_missing: bool = True) -> Path:
    """The FMU file for ``name``.

    A path to an existing file outside ``fmus/`` is used as is (a third-party
    FMU).  A bare name or a path in ``fmus/`` that is one of our build targets
    (``cranger.fmu``, ``bsiqv.fmu``, ...) is built first if it is missing or
    stale.  Other bare names are looked up in ``fmus/``.
    """
    from .build import TARGETS

    p = Path(name)
    in_fmu_dir = p.parent == Path(".") or p.parent.resolve() == fmu_dir().resolve()
    if p.is_file() and not in_fmu_dir:
        return p
    stem = p.name.removesuffix(".fmu")
    if in_fmu_dir and stem in TARGETS and build_missing:
        return ensure_fmu(stem)
    for candidate in (p, fmu_dir() / p.name):
        if candidate.is_file():
            return candidate
    raise FmuError(f"{name}: no such FMU file (looked in . and {fmu_dir()})")


def recognise_vehicle(plant_params: dict[str, float]) -> str | None:
    """The shipped vehicle whose inertia terms equal the plant's (None if none does)."""
    for name in vehicle_names():
        p = load_vehicle(name)
        if all(plant_params.get(k) == getattr(p, k) for k in INERTIA_NAMES):
            return name
    return None


def parse_sets(sets: list[str], components: dict[str, Any]) -> dict[str, dict[str, float]]:
    """``comp.var=value`` / ``var=value`` entries -> {component: {var: value}}."""
    out: dict[str, dict[str, float]] = {}
    for item in sets:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected name=value")
        key, val = item.split("=", 1)
        try:
            value = float(val)
        except ValueError:
            raise ScenarioError(f"--set {item!r}: value {val!r} is not a number") from None
        if "." in key and key.split(".", 1)[0] in components:
            comp, var = key.split(".", 1)
            if var not in components[comp].variables:
                raise ScenarioError(f"--set {item!r}: component '{comp}' has no variable '{var}'")
        else:
            owners = [c for c, md in components.items() if key in md.variables
                      and md.variables[key].causality in ("parameter", "input")]
            if not owners:
                raise ScenarioError(f"--set {item!r}: no component has a parameter or input named '{key}' "
                               f"(components: {', '.join(components)})")
            if len(owners) > 1:
                raise ScenarioError(f"--set {item!r}: '{key}' exists in {', '.join(owners)}; "
                               f"write e.g. {owners[0]}.{key}={val}")
            comp, var = owners[0], key
        out.setdefault(comp, {})[var] = value
    return out


class _Description:
    """Variables of an FMU by name (from its model description), aliases applied."""

    def __init__(self, path: Path, aliases: dict[str, tuple[str, float, float]] | None = None) -> None:
        self.path = path
        self.md = inspect_fmu(path)
        real = {v.name: v for v in self.md.modelVariables}
        self.aliases = aliases or {}
        for ours, (theirs, _f, _o) in self.aliases.items():
            if theirs not in real:
                raise ScenarioError(f"mapping {ours} = {theirs}: {path.name} has no variable '{theirs}'")
        self.variables = dict(real)
        self.variables.update({ours: real[theirs] for ours, (theirs, _f, _o) in self.aliases.items()})

    def starts(self, names: tuple[str, ...]) -> dict[str, float]:
        """Start values under our names, in our units (our = factor * their + offset)."""
        out = {}
        for n in names:
            v = self.variables.get(n)
            if v is not None and v.start is not None:
                _, f, o = self.aliases.get(n, (n, 1.0, 0.0))
                out[n] = f * float(v.start) + o
        return out

    def has(self, names: tuple[str, ...], causality: str) -> bool:
        return all(n in self.variables and self.variables[n].causality == causality for n in names)


def plan(sc: Scenario, build_missing: bool = True) -> tuple[dict[str, Path], dict[str, dict[str, float]], dict]:
    """Resolve the FMUs and compute every parameter value of a scenario.

    Returns (components, parameters, info) where ``info`` records what was
    derived (vehicle, gain preset, nominal model source) for the manifest.
    """
    sc.check()
    if sc.trajectory not in TRAJECTORIES:
        raise ScenarioError(f"trajectory must be one of {', '.join(TRAJECTORIES)}, not {sc.trajectory!r}")
    if sc.model_error <= -1.0:
        raise ScenarioError(f"model error {sc.model_error!r} must be a fraction > -1 (e.g. 0.2 for +20 %)")
    paths = {"controller": resolve_fmu(sc.controller, build_missing), "plant": resolve_fmu(sc.plant, build_missing),
             "reference": resolve_fmu(sc.reference, build_missing),
             "disturbance": resolve_fmu(sc.disturbance, build_missing)}
    aliases = load_mapping(sc.mapping) if sc.mapping else {}
    for comp, table in parse_mapping("\n".join(sc.alias_lines), "--alias").items():
        for ours, entry in table.items():
            aliases.setdefault(comp, {})[ours] = entry
    unknown = sorted(set(aliases) - set(ROLES))
    if unknown:
        raise ScenarioError(f"mapping {sc.mapping}: unknown component(s) {', '.join(unknown)} (use {', '.join(ROLES)})")
    desc = {role: _Description(p, aliases.get(role)) for role, p in paths.items()}
    plant, ctrl = desc["plant"], desc["controller"]
    if not plant.has(("tau_u", "tau_r"), "input") or not plant.has(("x", "y", "psi", "u", "v", "r"), "output"):
        hint = " (it looks like a controller FMU)" if plant.has(("tau_u", "tau_r"), "output") else ""
        raise FmuError(f"--plant {paths['plant']}: not a plant FMU: it needs inputs tau_u, tau_r and "
                       f"outputs x, y, psi, u, v, r{hint}")
    if not ctrl.has(("tau_u", "tau_r"), "output") or not ctrl.has(("x", "y", "psi"), "input"):
        hint = " (it looks like a plant FMU)" if ctrl.has(("tau_u", "tau_r"), "input") else ""
        raise FmuError(f"--controller {paths['controller']}: not a controller FMU: it needs outputs "
                       f"tau_u, tau_r and inputs x, y, psi, ...{hint}")
    info: dict[str, Any] = {"aliases": aliases}
    params: dict[str, dict[str, float]] = {r: {} for r in ROLES}

    # the plant: initial state
    if plant.has(STATE0_NAMES, "parameter"):
        params["plant"].update(dict(zip(STATE0_NAMES, sc.x0)))
    user = parse_sets(sc.sets, desc)
    if "trajectory" in user.get("reference", {}):
        raise ScenarioError("set the path with --trajectory (linear/complex), not reference.trajectory: the gain "
                       "preset, the final time and the paper comparison follow --trajectory")
    # the controller's nominal model: the plant's parameters as the run uses them, optionally perturbed
    fmu_model = plant.starts(MODEL_PARAMETER_NAMES)
    plant_model = dict(fmu_model)
    plant_model.update({k: v for k, v in user.get("plant", {}).items() if k in MODEL_PARAMETER_NAMES})
    if set(plant_model) == set(MODEL_PARAMETER_NAMES):
        scale = 1.0 + sc.model_error
        nominal = {k: (v * scale if k in INERTIA_NAMES + DRAG_NAMES else v) for k, v in plant_model.items()}
        params["controller"].update({k: v for k, v in nominal.items() if k in ctrl.variables})
        info["nominal_model"] = f"plant parameters x (1 + {sc.model_error:g})"
    else:
        info["nominal_model"] = "controller FMU defaults (the plant does not expose our parameter names)"
    if "s23" in plant.variables and "s23" in ctrl.variables:
        params["controller"]["s23"] = user.get("plant", {}).get("s23", plant.starts(("s23",))["s23"])
    # gains: the paper's preset for vehicle x trajectory
    vehicle = sc.vehicle or recognise_vehicle(fmu_model)  # the FMU's own vehicle, before any --set
    law = sc.controller_law or _recognise_law(ctrl)
    info.update(vehicle=vehicle, law=law)
    if vehicle is not None and law is not None:
        try:
            gains = gain_preset(law, vehicle, sc.trajectory)
        except KeyError as exc:
            raise ScenarioError(str(exc.args[0])) from None
        params["controller"].update({k: v for k, v in gains.items() if k in ctrl.variables})
        info["gain_preset"] = f"{law} / {vehicle} / {sc.trajectory}"
    else:
        info["gain_preset"] = "controller FMU defaults (vehicle or law not recognised)"
    # sources
    if "trajectory" in desc["reference"].variables:
        params["reference"]["trajectory"] = float(TRAJECTORIES.index(sc.trajectory))
    if "enabled" in desc["disturbance"].variables:
        params["disturbance"]["enabled"] = 1.0 if sc.disturbance_on else 0.0
    # user overrides last
    for comp, values in user.items():
        params[comp].update(values)
    return paths, {k: v for k, v in params.items() if v}, info


def _recognise_law(ctrl: _Description) -> str | None:
    name = ctrl.md.coSimulation.modelIdentifier.lower()
    for law in ("bsiqv", "gismc", "adsmc"):
        if name.startswith(law):
            return law
    return None


def build_cosimulation(sc: Scenario, echo: Any = None,
                       build_missing: bool = True) -> tuple[CoSimulation, dict[str, Any]]:
    """The :class:`CoSimulation` of a scenario (Gauss-Seidel order controller, plant, sources)."""
    paths, params, info = plan(sc, build_missing)
    cosim = CoSimulation({r: paths[r] for r in ROLES}, parameters=params, plant="plant", echo=echo,
                         aliases=info["aliases"])
    info["parameters"] = params
    info["paths"] = {k: str(v) for k, v in paths.items()}
    return cosim, info
