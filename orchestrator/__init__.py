"""iqv-cosim's host side: build the FMUs, plan and run co-simulations, measure and report.

This module is the front door: the public API by name, each loaded on first use (so that
``import orchestrator`` stays cheap and a console script can defer signals before numpy and FMPy
load).  The packages behind it, from the bottom layer up (an import only ever points down this
list; ``docs/design.md``, "Architecture"):

=================  ===========================================================================
``errors``,        the error hierarchy, deferred signals, "did you mean", bounded reading of the
``interrupt``,     files a user hands us, the package version (modules, not packages)
``suggest``,
``user_files``,
``version``
``fmu``            the FMPy layer: read a description once, open the right participant (FMI 2/3,
                   CS/ME), integrate ME between communication points, identity, listing
``model``          the vocabulary of a run: scenario, roles and variable names, connections,
                   mappings, overrides
``build``          building our FMUs: the targets, PythonFMU, pythonfmu3, native C
``paper``          what the paper says, as data: its tables, the calibrated start, its cases
``results``        what a run's numbers say: metrics, summary and warnings, heading, figures
``cosim``          running: plan a scenario, the master, the run folder, the in-process twin
``systems``        system-structure files: OSP/SSP read and written, libcosim and ecos runs
``campaign``       the generic sweep engine on Dask (no paper in it)
``suite``          on top: reproducing the paper (cases, suite, studies, calibration, report)
``cli``            one start path for every console script
=================  ===========================================================================

Example
-------
>>> from orchestrator import Scenario, run_scenario           # doctest: +SKIP
>>> outcome = run_scenario(Scenario(trajectory="complex"))    # doctest: +SKIP
>>> outcome.metrics["RMS_e"]                                  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the module that defines it
_PUBLIC = {
    "IqvError": "orchestrator.errors",
    "FmuError": "orchestrator.errors",
    "PlanError": "orchestrator.errors",
    "ScenarioError": "orchestrator.errors",
    "ModelValueError": "orchestrator.errors",
    "OutputError": "orchestrator.errors",
    "package_version": "orchestrator.version",
    "__version__": "orchestrator.version",
    "describe_fmu": "orchestrator.fmu",
    "open_fmu": "orchestrator.fmu",
    "Scenario": "orchestrator.model.scenario",
    "build_fmus": "orchestrator.build",
    "ensure_fmu": "orchestrator.build",
    "fmu_dir": "orchestrator.build",
    "tracking_metrics": "orchestrator.results.metrics",
    "TrackingMetrics": "orchestrator.results.metrics",
    "Plan": "orchestrator.cosim.plan",
    "plan_scenario": "orchestrator.cosim.plan",
    "native_scenario": "orchestrator.cosim.native",
    "CoSimulation": "orchestrator.cosim.master",
    "SimulationResult": "orchestrator.cosim.master",
    "RunOutcome": "orchestrator.cosim.outcome",
    "run_scenario": "orchestrator.cosim.run",
    "run_plan": "orchestrator.cosim.run",
    "simulate_inprocess": "orchestrator.cosim.inprocess",
    "run_system": "orchestrator.systems.run",
    "run_fmu": "orchestrator.systems.run",
    "read_system": "orchestrator.systems.structure",
    "Campaign": "orchestrator.campaign",
    "run_campaign": "orchestrator.campaign",
    "load_campaign": "orchestrator.campaign",
    "read_table": "orchestrator.campaign",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
