"""Checks made before a campaign's first case runs: what the engine can honour, the size, every value.

* :func:`check_inprocess` -- the in-process engine runs our vehicles and laws without FMI: it refuses,
  naming the option, what only the FMU engine honours (solver options, another reference or
  disturbance FMU, a mapping, kept time series);
* :func:`count_cases` / :func:`check_case_count` -- the number of cases is the product of the grid
  factors' level counts times the random designs' ``samples``; it is computed from the factors and
  checked against ``max_cases`` before any case is made;
* :func:`check_workers` -- a LocalCluster takes 1 to :data:`WORKERS_PER_CORE` x cores worker processes;
* :func:`check_values` -- a case's scenario values (:meth:`~orchestrator.model.scenario.Scenario.check`: types,
  h > 0, t_final > 0, model_error > -1, the ordering and the path by name), for every case;
* :func:`check_set_values` -- every override (``--set``) a case sets fits the variable's type (an
  Integer parameter takes an integral value, a Boolean 0 or 1) and its declared min/max;
* :func:`value_warnings` -- the values ``iqv-cosim`` warns about (a heading in degrees, a model error of 1
  or more: :mod:`orchestrator.model.value_warnings`), one line per factor (or the base) that writes them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

from ..errors import IqvError, ScenarioError
from ..model.overrides import OverrideValue
from ..model.scenario import Scenario
from .factors import DEFAULT_MAX_CASES, CampaignError, Factor

#: a case running longer than this is stopped as a failed row with reason ``timeout`` [s] (``--case-timeout``);
#: the paper's cases take 1-3 s, a first case on a fresh worker (FMUs extracted, numba compiling) up to a minute
DEFAULT_CASE_TIMEOUT = 600.0
#: a LocalCluster may have at most this many worker processes per core (more only on a cluster of your own)
WORKERS_PER_CORE = 4
#: Scenario fields that only the FMU engine honours (Model Exchange integration), with their iqv-cosim option
SOLVER_FIELDS = (("solver", "--solver"), ("rtol", "--rtol"), ("atol", "--atol"), ("substeps", "--substeps"))


def _same_fmu(name: str, default: str) -> bool:
    from ..cosim.plan import resolve_fmu

    try:
        return resolve_fmu(name, build_missing=False) == resolve_fmu(default, build_missing=False)
    except IqvError:
        return False


def check_inprocess(sc: Scenario, keep_timeseries: bool = False) -> None:
    """Refuse (one line naming the option) what ``--engine inprocess`` cannot honour for ``sc``."""
    use = "; use --engine fmu"
    for field, opt in SOLVER_FIELDS:
        value = getattr(sc, field)
        if value is not None:
            raise CampaignError(f"--engine inprocess cannot honour {opt} {value} (solver options are for Model "
                                f"Exchange FMUs; the in-process engine steps our own vehicle model){use}")
    defaults = Scenario()
    for role in ("reference", "disturbance"):
        if not _same_fmu(getattr(sc, role), getattr(defaults, role)):
            raise CampaignError(f"--engine inprocess cannot honour --{role} {getattr(sc, role)} (it runs the "
                                f"paper's {role} only, {getattr(defaults, role)}){use}")
    if sc.mapping:
        raise CampaignError(f"--engine inprocess cannot honour --map {sc.mapping} (it runs our own FMUs' "
                            f"models only, without a mapping){use}")
    if sc.alias_lines:
        raise CampaignError(f"--engine inprocess cannot honour --alias {sc.alias_lines[0]} (it runs our own FMUs' "
                            f"models only, without a mapping){use}")
    if keep_timeseries:
        raise CampaignError("--engine inprocess cannot honour --keep-timeseries (it keeps one table row per "
                            f"case, no run folders){use}")


def count_cases(factors: Sequence[Factor], samples: int | None) -> int:
    """The number of cases: the product of the grid factors' level counts (x samples with random factors)."""
    n = math.prod(len(f.levels) for f in factors if not f.random and f.levels is not None)
    if any(f.random for f in factors) and isinstance(samples, int) and not isinstance(samples, bool):
        n *= max(samples, 0)
    return n


def check_case_count(factors: Sequence[Factor], samples: int | None, max_cases: int = DEFAULT_MAX_CASES) -> int:
    """:func:`count_cases`, refused with one line above ``max_cases``; returns the count."""
    if isinstance(max_cases, bool) or not isinstance(max_cases, int) or max_cases < 1:
        raise CampaignError(f"--max-cases {max_cases!r}: a positive number of cases")
    n = count_cases(factors, samples)
    if n > max_cases:
        sizes = [f"{f.name} {len(f.levels)}" for f in factors if not f.random and f.levels is not None]
        if any(f.random for f in factors):
            sizes.append(f"samples {samples}")
        raise CampaignError(f"the campaign has {n:,} cases ({' x '.join(sizes)}), more than the limit of "
                            f"{max_cases:,}; --max-cases N raises it")
    return n


def check_workers(workers: Any, scheduler: str | None) -> None:
    """One line for a number of LocalCluster workers we will not start (None: one per core)."""
    if workers is None:
        return
    if scheduler:
        raise CampaignError(f"--workers {workers} is for the LocalCluster iqv-sweep starts; with --scheduler "
                            "the cluster's own workers run the cases")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise CampaignError(f"--workers {workers!r}: a positive number of worker processes")
    cores = os.cpu_count() or 1
    if workers > WORKERS_PER_CORE * cores:
        raise CampaignError(f"--workers {workers}: more than {WORKERS_PER_CORE} per core ({WORKERS_PER_CORE * cores} "
                            f"on this machine's {cores} core(s)); for more, start a Dask cluster and give "
                            "--scheduler ADDRESS")


def check_values(sc: Scenario, where: str) -> None:
    """A case's scenario values, checked before the first case runs: :meth:`Scenario.check` (types, h > 0,
    t_final > 0, model_error > -1, the ordering and the path by name) and the step dividing the horizon, as
    every engine requires (:func:`orchestrator.cosim.master.step_count`); one line naming the first bad one."""
    from ..cosim.master import step_count

    sc.check(where)
    try:
        step_count(sc.final_time, sc.h)
    except IqvError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def check_set_values(overrides: Mapping[str, OverrideValue], views: Any) -> None:
    """Every override fits its variable (``views``: a plan's component views); one line if not.

    An entry the plan cannot resolve raises :class:`~orchestrator.model.overrides.OverrideError` (it names
    the entry, so that the campaign can name the factor that wrote it); a value that does not fit its
    variable a :class:`CampaignError` naming the variable and the value.
    """
    from ..cosim.plan import resolve_overrides

    for name, raw in overrides.items():
        for comp, values in resolve_overrides({name: raw}, views).items():
            for var, value in values.items():
                v = views[comp].variables[var]
                if v.causality not in ("parameter", "input") or v.variability == "constant":
                    raise CampaignError(f"{comp}.{var} is {v.causality} ({v.variability}): only parameters and "
                                        "inputs can be set, so a case cannot vary it")
                if v.type in ("Integer", "Enumeration") and not (math.isfinite(value) and value.is_integer()):
                    raise CampaignError(f"{comp}.{var} = {value!r}: {comp}.{var} is an {v.type} variable; "
                                        "give a whole number")
                if v.type == "Boolean" and value not in (0.0, 1.0):
                    raise CampaignError(f"{comp}.{var} = {value!r}: {comp}.{var} is a Boolean; give 0 or 1")
                for side, bound in (("min", v.min), ("max", v.max)):
                    try:
                        b = float(bound) if bound is not None else math.nan
                    except ValueError:
                        continue
                    if math.isfinite(value) and (value < b if side == "min" else value > b):
                        raise CampaignError(f"{comp}.{var} = {value!r}: outside the FMU's declared range "
                                            f"({side} = {b:g})")


def value_warnings(cases: Sequence[Any]) -> list[str]:
    """The single-run value warnings over a campaign's cases, one line per factor (or the base) that causes them.

    ``cases``: :class:`~orchestrator.campaign.cases.CampaignCase` objects (their final scenario and the factor
    values that made it).
    """
    from ..model.value_warnings import model_error_warning, psi0_warning

    found: dict[str, list[float]] = {}
    for case in cases:
        sc = case.scenario
        psi0 = float(sc["x0"][2]) if sc.get("x0") is not None else 0.0
        if psi0_warning(psi0) is not None:
            found.setdefault("x0.psi" if "x0.psi" in case.factors else "", []).append(psi0)
        if model_error_warning(float(sc.get("model_error", 0.0))) is not None:
            found.setdefault("model_error" if "model_error" in case.factors else " base-model-error", []).append(
                float(sc["model_error"]))
    out = []
    for source, vals in found.items():
        worst = max(vals, key=abs)
        share = f"{len(vals)} of {len(cases)} cases"
        if source in ("x0.psi", ""):
            where = f"factor 'x0.psi' ({share})" if source else f"base x0 ({share})"
            out.append(psi0_warning(worst, where) or "")
        else:
            where = (f"factor 'model_error' ({share}), e.g." if source == "model_error"
                     else f"base model error ({share})")
            out.append(model_error_warning(worst, where) or "")
    return [w for w in out if w]
def check_case_timeout(seconds: Any) -> float | None:
    """The wall-time limit of one case [s] (None for ``inf``: no limit); one line unless a positive number."""
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds > 0:
        raise CampaignError(f"--case-timeout {seconds!r}: a positive number of seconds (inf: no limit)")
    return None if math.isinf(seconds) else float(seconds)


def check_batch(batch: Any) -> None:
    """One line for a number of cases per task that is not a positive integer (None: the engine's default)."""
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise CampaignError(f"--batch {batch!r}: a positive number of cases per task")
