"""From a :class:`~orchestrator.model.scenario.Scenario` to everything a run needs, worked out once.

:func:`plan_scenario` resolves the four FMUs (building ours when missing or stale), reads each model
description once, and computes every parameter value:

* the components play fixed roles (controller, plant, reference, disturbance); our FMUs state what
  they are (:mod:`orchestrator.fmu.identity`), so the vehicle (gain preset, paper case) and the law come
  from the plant's and the controller's identity, or from ``vehicle=``/``controller_law=`` for a
  third-party FMU, which otherwise keeps the controller FMU's default gains;
* the controller's nominal model is copied from the plant's parameters as the run uses them
  (start values and ``--set plant.*``), optionally scaled by ``1 + model_error`` (inertia and drag
  terms; thrust limits unchanged), when the plant exposes our parameter names;
* the gains are the paper's preset for the vehicle and the trajectory
  (``controller_fmu/data/gains.json``);
* the plant's start x0..r0 is the scenario's ``x0`` or, when it gives none, the paper's start for the
  controller's law with its calibrated psi0 (:mod:`orchestrator.paper.start`); the plan records which;
* any variable can be overridden with ``set`` entries ``component.variable=value`` or
  ``variable=value`` (the component is then the single one that has it), last.

The resulting :class:`Plan` carries what later stages need (paths, descriptions, aliases, the
plant's thrust limits, vehicle, law), so nothing downstream reads a description again.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import os
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from controller_fmu.laws import gain_preset
from controller_fmu.reference import TRAJECTORIES
from plant_fmu.vehicles import DRAG_NAMES, INERTIA_NAMES, LIMIT_NAMES, MODEL_PARAMETER_NAMES, ParameterError, validate

from ..build.native_twins import NATIVE_FOLDER
from ..build.targets import TARGETS, TWIN_TARGETS, ensure_fmu, fmu_dir
from ..errors import FmuError, ModelValueError, ScenarioError
from ..fmu import FmuDescription, describe_fmu
from ..model.context import RunContext
from ..model.mapping import Aliases, ComponentView, load_mapping, merge_aliases, parse_mapping
from ..model.overrides import OverrideError, OverrideValue, format_override, format_value
from ..model.roles import PLANT_INPUTS, PLANT_OUTPUTS, ROLES, STATE0_NAMES
from ..model.scenario import Scenario
from ..paper.start import resolve_x0
from ..suggest import near_names
from .master import CoSimulation


@dataclasses.dataclass
class Plan:
    """A scenario worked out: the FMUs, their descriptions and every value set before the run.

    Attributes
    ----------
    scenario : Scenario
        What was asked.
    paths : dict of str to Path
        Role (plant, controller, reference, disturbance) -> FMU file.
    descriptions : dict of str to FmuDescription
        Role -> the FMU's description (read once).
    views : dict of str to ComponentView
        Role -> the FMU's variables under our names (mappings applied).
    aliases : dict
        Role -> {our name: (the FMU's name, factor, offset)}, from the mapping file and alias lines.
    parameters : dict of str to dict of str to float
        Role -> {our variable: value} set before initialisation (in the variables' units).
    vehicle, law : str or None
        The plant's vehicle data file and the controller's law (their identity, or the scenario's
        ``vehicle`` / ``controller_law``); None for a third-party FMU that states none.
    gain_preset : str
        Which gains the controller runs (``bsiqv / cranger / linear``, or its FMU's defaults).
    nominal_model : str
        Where the controller's nominal model came from (``plant parameters x (1 + 0)``).
    limits : tuple of 2 floats or None
        The plant's tau_u_max [N] and tau_r_max [N m] as the run uses them (None: not stated).
    x0 : tuple of 6 floats
        The initial state (x, y, psi, u, v, r) [m, m, rad, m/s, m/s, rad/s] the run uses.
    x0_source : str
        Where x0 came from (given, or the paper's start: :mod:`orchestrator.paper.start`).
    """

    scenario: Scenario
    paths: dict[str, Path]                       #: role -> FMU file
    descriptions: dict[str, FmuDescription]      #: role -> description (read once)
    views: dict[str, ComponentView]              #: role -> variables under our names
    aliases: Aliases
    parameters: dict[str, dict[str, float]]      #: role -> {our variable: value}
    vehicle: str | None                          #: vehicle data file of the plant (identity or --vehicle)
    law: str | None                              #: control law of the controller (identity or controller_law)
    gain_preset: str
    nominal_model: str
    limits: tuple[float | None, float | None]    #: the plant's tau_u_max [N], tau_r_max [N m] as used
    x0: tuple[float, ...] = ()                   #: the initial state the run uses (given or the paper's start)
    x0_source: str = ""                          #: where x0 came from (orchestrator.paper.start)

    def info(self) -> dict[str, Any]:
        """What the plan derived, for the manifest (``derived``) and the summary."""
        return {"aliases": self.aliases, "vehicle": self.vehicle, "law": self.law,
                "gain_preset": self.gain_preset, "nominal_model": self.nominal_model,
                "x0": list(self.x0), "x0_source": self.x0_source,
                "parameters": self.parameters, "paths": {k: str(v) for k, v in self.paths.items()},
                "limits": {"tau_u_max": self.limits[0], "tau_r_max": self.limits[1]},
                "builds": {k: {"version": d.md.version, "generation_tool": d.md.generationTool}
                           for k, d in self.descriptions.items()},
                "identities": {k: dataclasses.asdict(d.identity) if d.identity else None
                               for k, d in self.descriptions.items()}}

    def context(self) -> RunContext:
        """What the run of this plan is, for the summary and the paper comparison."""
        ident = self.descriptions["plant"].identity
        return RunContext(self.scenario, {k: str(v) for k, v in self.paths.items()}, self.vehicle, self.law,
                          self.gain_preset, tuple(self.x0), {"tau_u_max": self.limits[0], "tau_r_max": self.limits[1]},
                          ident.name if ident is not None and ident.kind == "plant" else None)

    def cosimulation(self, echo: Any = None) -> CoSimulation:
        """The :class:`CoSimulation` of the plan (Gauss-Seidel order controller, plant, sources)."""
        return CoSimulation({r: self.paths[r] for r in ROLES}, parameters=self.parameters, plant="plant",
                            echo=echo, aliases=self.aliases, descriptions=self.descriptions,
                            solver=self.scenario.solver_options())


def _target_name(p: Path, home: Path) -> str | None:
    """The build target a name refers to: bare names, ``fmi3/<name>`` and ``native/<name>`` are in ``fmus/``,
    paths as they are."""
    bare = not p.is_absolute() and (p.parent == Path(".") or p.parts[0] in ("fmi3", NATIVE_FOLDER))
    where = (home / p) if bare else p.resolve()
    try:
        return str(where.relative_to(home)).removesuffix(".fmu")
    except ValueError:
        return None


@functools.lru_cache(maxsize=16)
def _resolved_folder(folder: str, cwd: str) -> Path:
    """``folder`` resolved (from ``cwd`` if relative; ``cwd`` is "" for an absolute one): once per folder and
    working folder, as a warm worker plans every case with the same ``fmus/`` (a resolution is a few lstat calls
    a path component; a link in it repointed while the process runs is not seen)."""
    return Path(cwd, folder).resolve()


def resolve_fmu(name: str, build_missing: bool = True) -> Path:
    """The FMU file for ``name``.

    A bare name (``cranger.fmu``, ``bsiqv.fmu``, ``fmi3/cranger.fmu``, ``native/bsiqv.fmu``) or a path into
    ``fmus/`` that names one of our build targets is built first if it is missing or stale.  Any other existing
    file is used as is (a third-party FMU); other bare names are looked up in ``fmus/``.
    """
    from ..build.fmi3 import FMI3_TARGETS

    folder = fmu_dir()
    p, home = Path(name), _resolved_folder(str(folder), "" if folder.is_absolute() else os.getcwd())
    stem = _target_name(p, home)
    if stem in TARGETS or stem in FMI3_TARGETS or stem in TWIN_TARGETS:
        return ensure_fmu(stem) if build_missing else home / f"{stem}.fmu"
    for candidate in (p, home / p.name):
        if candidate.is_file():
            return candidate
    near = difflib.get_close_matches(p.name.removesuffix(".fmu"), [*TARGETS, *FMI3_TARGETS], n=3)
    hint = f"; did you mean {', '.join(n + '.fmu' for n in near)}?" if near else ""
    raise FmuError(f"{name}: no such FMU file (looked in . and {fmu_dir()}){hint}")


def resolve_overrides(overrides: Mapping[str, OverrideValue],
                      views: dict[str, ComponentView]) -> dict[str, dict[str, Any]]:
    """``{"comp.var" or "var": value}`` -> ``{component: {var: value}}`` (our names); one line if one cannot be.

    A bare ``var`` goes to the one component with a parameter or input of that name.  A value that is
    text (not a number) goes only to a variable that takes text (String, Boolean, Enumeration, Binary, an
    array), and is refused for a number.  The error is an
    :class:`~orchestrator.model.overrides.OverrideError` naming the entry.
    """
    out: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        item = format_override(key, value)
        if "." in key and key.split(".", 1)[0] in views:
            comp, var = key.split(".", 1)
            if var not in views[comp].variables:
                near = near_names(var, views[comp].variables)
                hint = f"; did you mean {', '.join(near)}?" if near else ""
                raise OverrideError(key, item, f"component '{comp}' has no variable '{var}'{hint}")
        else:
            comp, var = _owner(key, item, value, views), key
        v = views[comp].variables[var]
        if isinstance(value, str) and _takes_numbers(v):
            if not value.strip().lstrip("+-").isdigit():
                raise OverrideError(key, item, f"value {value!r} is not a number")
            if v.type not in ("Int64", "UInt64"):  # only a 64-bit integer keeps the digits (parse_value)
                value = float(value)
        if var in out.get(comp, {}) and out[comp][var] != value:
            raise OverrideError(key, item, f"{comp}.{var} is set twice (to {format_value(out[comp][var])} and "
                                f"{format_value(value)}); give it once")
        out.setdefault(comp, {})[var] = value
    return out


def _takes_numbers(v: Any) -> bool:
    """A scalar Real or integer variable (text is no value for it; a 64-bit integer's digits are)."""
    return v.type in ("Real", "Integer", "Float32", "Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32",
                      "UInt64") and not getattr(v, "shape", ())


def _owner(key: str, item: str, value: float | str, views: dict[str, ComponentView]) -> str:
    """The one component with a parameter or input ``key`` (a bare ``--set`` name)."""
    owners = [c for c, view in views.items() if key in view.variables
              and view.variables[key].causality in ("parameter", "input")]
    if not owners:
        known = [v for view in views.values() for v in view.variables]
        near = near_names(key.split(".")[-1], known)
        comp, _, var = key.partition(".")
        near_comp = difflib.get_close_matches(comp, list(views), n=1) if var else []
        if near_comp:  # a misspelt component: suggest the whole corrected name
            near = [f"{near_comp[0]}.{var}"]
        hint = f"; did you mean {', '.join(near)}?" if near else ""
        raise OverrideError(key, item, f"no component has a parameter or input named '{key}' "
                            f"(components: {', '.join(views)}){hint}")
    if len(owners) > 1:
        raise OverrideError(key, item, f"'{key}' exists in {', '.join(owners)}; "
                            f"write e.g. {owners[0]}.{format_override(key, value)}")
    return owners[0]


def _aliases(sc: Scenario) -> Aliases:
    aliases = merge_aliases(load_mapping(sc.mapping) if sc.mapping else {},
                            parse_mapping("\n".join(sc.alias_lines), "--alias"))
    unknown = sorted(set(aliases) - set(ROLES))
    if unknown:
        raise ScenarioError(f"mapping {sc.mapping or '--alias'}: unknown component(s) {', '.join(unknown)} "
                            f"(use {', '.join(ROLES)})")
    return aliases


def _check_roles(paths: dict[str, Path], views: dict[str, ComponentView]) -> None:
    plant, ctrl = views["plant"], views["controller"]
    if not plant.has(PLANT_INPUTS, "input") or not plant.has(PLANT_OUTPUTS, "output"):
        hint = " (it looks like a controller FMU)" if plant.has(PLANT_INPUTS, "output") else ""
        raise FmuError(f"--plant {paths['plant']}: not a plant FMU: it needs inputs tau_u, tau_r and "
                       f"outputs x, y, psi, u, v, r{hint}")
    if not ctrl.has(PLANT_INPUTS, "output") or not ctrl.has(("x", "y", "psi"), "input"):
        hint = " (it looks like a plant FMU)" if ctrl.has(PLANT_INPUTS, "input") else ""
        raise FmuError(f"--controller {paths['controller']}: not a controller FMU: it needs outputs "
                       f"tau_u, tau_r and inputs x, y, psi, ...{hint}")


def _identity_name(desc: FmuDescription, kind: str) -> str | None:
    ident = desc.identity
    return ident.name if ident is not None and ident.kind == kind else None


def _nominal_model(sc: Scenario, plant: ComponentView, ctrl: ComponentView,
                   user_plant: dict[str, float]) -> tuple[dict[str, float], str]:
    """The controller's nominal model: the plant's parameters as the run uses them, x (1 + model_error)."""
    plant_model = plant.starts(MODEL_PARAMETER_NAMES)
    plant_model.update({k: v for k, v in user_plant.items() if k in MODEL_PARAMETER_NAMES})
    if set(plant_model) != set(MODEL_PARAMETER_NAMES):
        return {}, "controller FMU defaults (the plant does not expose our parameter names)"
    _check_plant_sets(plant, plant_model, user_plant)
    scale = 1.0 + sc.model_error
    nominal = {k: (v * scale if k in INERTIA_NAMES + DRAG_NAMES else v) for k, v in plant_model.items()}
    return {k: v for k, v in nominal.items() if k in ctrl.variables}, f"plant parameters x (1 + {sc.model_error:g})"


def _check_plant_sets(plant: ComponentView, plant_model: dict[str, float], user_plant: dict[str, float]) -> None:
    """``--set plant.m11=-5`` is the plant's error, said as such (the controller, which copies the value into its
    nominal model, initialises first and would be blamed)."""
    given = {k: v for k, v in user_plant.items() if k in (*MODEL_PARAMETER_NAMES, *LIMIT_NAMES)}
    if not given:
        return
    values = {**plant_model, **plant.starts(LIMIT_NAMES), **given}
    if set(LIMIT_NAMES) - set(values):
        return
    try:
        validate(types.SimpleNamespace(name="plant", **values))
    except ParameterError as exc:
        sets = ", ".join(f"--set plant.{k}={v:g}" for k, v in given.items())
        raise ModelValueError(f"{sets}: {str(exc).split(': ', 1)[-1]}") from None


def _limits(plant: ComponentView, user_plant: dict[str, float]) -> tuple[float | None, float | None]:
    starts = plant.starts(("tau_u_max", "tau_r_max"))
    starts.update({k: v for k, v in user_plant.items() if k in ("tau_u_max", "tau_r_max")})
    return starts.get("tau_u_max"), starts.get("tau_r_max")


def plan_scenario(sc: Scenario, build_missing: bool = True) -> Plan:
    """Resolve the FMUs of ``sc``, read each description once and compute every parameter value.

    Parameters
    ----------
    sc : Scenario
        The run asked for (checked here).
    build_missing : bool, optional
        Build our FMUs that are missing or stale in ``fmus/`` (default True).

    Returns
    -------
    Plan
        Everything the run needs, nothing run yet.

    Raises
    ------
    ScenarioError, PlanError, FmuError
        One line: a bad value, an impossible plan, an unusable FMU.
    """
    sc.check()  # types, ranges, the path and the ordering
    paths = {role: resolve_fmu(getattr(sc, role), build_missing) for role in ROLES}
    aliases = _aliases(sc)
    descriptions = {role: describe_fmu(p) for role, p in paths.items()}
    views = {role: ComponentView(d.variables, aliases.get(role), role, d.path.name) for role, d in descriptions.items()}
    _check_roles(paths, views)
    plant, ctrl = views["plant"], views["controller"]
    params: dict[str, dict[str, float]] = {r: {} for r in ROLES}
    start = resolve_x0(sc.x0, _identity_name(descriptions["controller"], "controller"))  # None: the paper's start
    if plant.has(STATE0_NAMES, "parameter"):
        params["plant"].update(dict(zip(STATE0_NAMES, start.x0)))
    else:
        start = start._replace(x0=(), source="not applied: the plant has no parameters x0, y0, psi0, u0, v0, r0")
    user = resolve_overrides(sc.overrides, views)
    if "trajectory" in user.get("reference", {}):
        raise ScenarioError("set the path with --trajectory (linear/complex), not reference.trajectory: the gain "
                            "preset, the final time and the paper comparison follow --trajectory")
    user_plant = user.get("plant", {})
    start = _start_with_sets(sc, start, user_plant)
    nominal, nominal_doc = _nominal_model(sc, plant, ctrl, user_plant)
    params["controller"].update(nominal)
    if "s23" in plant.variables and "s23" in ctrl.variables:
        params["controller"]["s23"] = user_plant.get("s23", plant.starts(("s23",)).get("s23", 1.0))
    vehicle = sc.vehicle or _identity_name(descriptions["plant"], "plant")
    law = sc.controller_law or _identity_name(descriptions["controller"], "controller")
    if vehicle is not None and law is not None:
        try:
            gains = gain_preset(law, vehicle, sc.trajectory)
        except KeyError as exc:
            raise ScenarioError(str(exc.args[0])) from None
        params["controller"].update({k: v for k, v in gains.items() if k in ctrl.variables})
        preset = f"{law} / {vehicle} / {sc.trajectory}"
    else:
        missing = " and ".join(w for w, v in (("--vehicle", vehicle), ("the law", law)) if v is None)
        preset = f"controller FMU defaults ({missing} not known: a third-party FMU states no identity)"
    if "trajectory" in views["reference"].variables:
        params["reference"]["trajectory"] = float(TRAJECTORIES.index(sc.trajectory))
    if "enabled" in views["disturbance"].variables:
        params["disturbance"]["enabled"] = 1.0 if sc.disturbance_on else 0.0
    for comp, values in user.items():  # user overrides last
        params[comp].update(values)
    return Plan(sc, paths, descriptions, views, aliases, {k: v for k, v in params.items() if v}, vehicle, law,
                preset, nominal_doc, _limits(plant, user_plant), start.x0, start.source)


def _start_with_sets(sc: Scenario, start: Any, user_plant: dict[str, float]) -> Any:
    """The start after ``--set plant.psi0=...`` (recorded as such); with an explicit x0 as well, an error."""
    given = [n for n in STATE0_NAMES if n in user_plant]
    if not given or not start.x0:
        return start
    if sc.x0 is not None:
        raise ScenarioError(f"both --x0 and --set plant.{given[0]} give the start; use one of them")
    x0 = tuple(user_plant.get(n, v) for n, v in zip(STATE0_NAMES, start.x0))
    return start._replace(x0=x0, source=f"{start.source}, with {', '.join(given)} from --set")


def build_cosimulation(sc: Scenario, echo: Any = None, build_missing: bool = True) -> tuple[CoSimulation, dict]:
    """The :class:`CoSimulation` of a scenario and what its plan derived (:meth:`Plan.info`)."""
    p = plan_scenario(sc, build_missing)
    return p.cosimulation(echo), p.info()


def controller_law(controller: str) -> str | None:
    """The law of a controller FMU named as in a scenario (our FMUs' identity), None for a third-party one."""
    ident = describe_fmu(resolve_fmu(controller)).identity
    return ident.name if ident is not None and ident.kind == "controller" else None
