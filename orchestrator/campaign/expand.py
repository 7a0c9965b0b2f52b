"""Expand a :class:`~orchestrator.campaign.spec.Campaign` into cases, checked before anything runs.

Every distinct FMU is resolved (ours built if missing) and described once; every distinct
combination of FMUs, path and settings is planned once with its first case
(:func:`orchestrator.cosim.plan.plan_scenario`), so a bad factor name, an unknown FMU or a variable the
component does not have is one line here, not a thousand failed cases.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping
from functools import lru_cache
from typing import Any

from ..cosim.native import native_scenario
from ..cosim.plan import controller_law, plan_scenario, resolve_fmu
from ..errors import IqvError, ModelValueError
from ..model.overrides import OverrideError
from ..model.roles import ROLES
from ..model.scenario import Scenario
from .cases import CampaignCase, apply_factors, build_identity, flatten, make_case
from .checks import check_case_count, check_inprocess, check_set_values, check_values, value_warnings
from .design import design_points
from .factors import DEFAULT_MAX_CASES, CampaignError, Factor
from .spec import Campaign


@lru_cache(maxsize=64)
def _plant_starts(name: str) -> dict[str, float]:
    from ..fmu import describe_fmu

    desc = describe_fmu(resolve_fmu(name))
    return {n: float(v.start) for n, v in desc.variables.items()
            if v.causality == "parameter" and v.start is not None and v.type in ("Real", "Integer")}


def builds_of(sc: Scenario) -> dict[str, str]:
    """role -> build identity of the scenario's FMUs (resolving and building ours if needed)."""
    return {role: build_identity(str(resolve_fmu(getattr(sc, role)))) for role in ROLES}


def _shape(sc: Scenario) -> tuple[Any, ...]:
    """What the plan's checks depend on: the FMUs, the path, the mapping and the *names* set."""
    names = tuple(sc.overrides)
    return (sc.plant, sc.controller, sc.reference, sc.disturbance, sc.trajectory, sc.mapping,
            tuple(sc.alias_lines), names, sc.ordering)


def set_origins(factors: Iterable[Factor]) -> dict[str, str]:
    """``comp.var`` -> the name of the factor whose values are written as ``--set comp.var=...``."""
    out: dict[str, str] = {}
    for f in factors:
        for m in (f, *f.members):
            if m.kind in ("set", "scale"):
                out.update({t: m.name for t in m.targets})
            elif m.kind == "error":
                out[f"controller.{m.targets[0]}"] = m.name
    return out


def _explain(exc: IqvError, origins: Mapping[str, str]) -> str:
    """The error's line, naming the factor instead of the ``--set`` entry when a factor wrote that entry."""
    if isinstance(exc, OverrideError) and exc.name in origins:
        return f"factor {origins[exc.name]!r}: {exc.reason}"
    return str(exc)


def check_cases(cases: Iterable[CampaignCase], engine: str, origins: Mapping[str, str] | None = None) -> None:
    """Plan the first case of every distinct combination and check every case's ``--set`` values against
    the variables' types (each distinct entry once); raise one line naming the case if one fails.

    ``origins`` (:func:`set_origins`): a failing entry that a factor wrote is named by that factor.
    """
    views: dict[tuple[Any, ...], Any] = {}
    checked: set[tuple[tuple[Any, ...], str, Any]] = set()
    for case in cases:
        sc = case.to_scenario()
        shape = _shape(sc)
        try:
            if shape not in views:
                plan = plan_scenario(sc)
                if engine == "inprocess":
                    from .inprocess_engine import inprocess_inputs

                    check_inprocess(sc)
                    inprocess_inputs(plan)
                views[shape] = plan.views
            todo = {n: v for n, v in sc.overrides.items() if (shape, n, v) not in checked}
            check_set_values(todo, views[shape])
            checked.update((shape, n, v) for n, v in todo.items())
        except ModelValueError:  # a value the model cannot use: that case fails when it runs, the others go on
            continue
        except IqvError as exc:
            raise CampaignError(f"case {case.index} ({_describe(case.factors)}): "
                                f"{_explain(exc, origins or {})}") from None


def _describe(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()) or "base"


def _stderr(line: str) -> None:
    print(f"warning: {line}", file=sys.stderr)


def expand(camp: Campaign, max_cases: int = DEFAULT_MAX_CASES,
           warn: Callable[[str], None] | None = _stderr) -> list[CampaignCase]:
    """Every case of the campaign, in design order, checked (see the module docstring).

    More than ``max_cases`` cases are refused before any is made.  ``warn`` receives the value warnings a
    single run would give (:func:`~orchestrator.campaign.checks.value_warnings`; None: say nothing).
    """
    camp.check()
    check_case_count(camp.factors, camp.samples, max_cases)
    points = design_points(camp.factors, camp.design, camp.samples, camp.seed)
    keep = "timeseries" if camp.keep_timeseries else "none"
    builds: dict[tuple[str, ...], dict[str, str]] = {}
    laws: dict[str, str | None] = {}

    def law_of(controller: str) -> str | None:  # the FMU's freshness is checked once per campaign, not per case
        if controller not in laws:
            laws[controller] = controller_law(controller)
        return laws[controller]

    cases = []
    seen: dict[str, int] = {}
    for i, point in enumerate(points):
        try:
            sc = apply_factors(camp.base, camp.factors, point.values, camp.nominal_model, _plant_starts, law_of)
            if camp.native:
                sc = native_scenario(sc)
            check_values(sc, "scenario")
            fmus = tuple(getattr(sc, r) for r in ROLES)
            if fmus not in builds:
                builds[fmus] = builds_of(sc)
        except IqvError as exc:
            raise CampaignError(f"case {i} ({_describe(flatten(camp.factors, point.values))}): {exc}") from None
        case = make_case(i, sc, camp.engine, builds[fmus], flatten(camp.factors, point.values), point, keep=keep)
        if case.key in seen:
            raise CampaignError(f"two cases are the same scenario (cases {seen[case.key]} and {case.index}: "
                                f"{_describe(case.factors)}); remove the repeated levels")
        seen[case.key] = case.index
        cases.append(case)
    check_cases(cases, camp.engine, set_origins(camp.factors))
    if warn is not None:
        for line in value_warnings(cases):
            warn(line)
    return cases


def explicit_cases(items: Iterable[tuple[str, Scenario, Mapping[str, Any], str]], engine: str = "fmu",
                   check: bool = True) -> list[CampaignCase]:
    """Cases from (label, scenario, factor values, keep) tuples (a suite that is not a design, e.g. iqv-paper).

    ``check=False``: a case whose plan fails is not refused here but becomes a failed row when it runs.
    """
    builds: dict[tuple[str, ...], dict[str, str]] = {}
    cases = []
    for i, (label, sc, factors, keep) in enumerate(items):
        sc.check(f"case {label}")
        fmus = tuple(getattr(sc, r) for r in ROLES)
        if fmus not in builds:
            builds[fmus] = builds_of(sc)
        cases.append(make_case(i, sc, engine, builds[fmus], factors, label=label, keep=keep))
    if check:
        check_cases(cases, engine)
    return cases
