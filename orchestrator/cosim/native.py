"""Choosing the native builds: a scenario whose FMUs of ours are their native C twins (``fmus/native/``).

``iqv-cosim --native``, ``iqv-sweep --native`` (or ``native = true`` in a campaign's ``[campaign]`` table) and
the API all go through :func:`native_scenario`: each FMU of the scenario that is one of our PythonFMU
targets (``cranger.fmu``, ``bsiqv.fmu``, ``fmus/reference.fmu``, ...) becomes ``native/<name>.fmu``, its twin
translated from the same Python (:mod:`orchestrator.build.native_twins`), built by the plan like any of our
FMUs when it is missing or stale.  The twins have the same variables, start values and identity, so the plan
sets the same parameters and the run gives the same numbers, bit for bit.  A third-party FMU and our
native ``*_me`` plants stay as they are; an FMI 3.0 plant (``fmi3/*``) has no twin and is refused.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..build.fmi3 import FMI3_TARGETS
from ..build.native_twins import NATIVE_FOLDER
from ..build.targets import TARGETS, fmu_dir
from ..errors import ScenarioError
from ..model.scenario import Scenario
from .plan import _target_name


def native_fmu(name: str) -> str:
    """The scenario name of the native twin of the FMU ``name`` (``native/<target>.fmu``), else ``name``.

    Raises
    ------
    ScenarioError
        For an FMI 3.0 plant of ours (``fmi3/<vehicle>.fmu``): its native counterpart is an FMI 2.0 FMU.
    """
    stem = _target_name(Path(name), fmu_dir().resolve())
    if stem in FMI3_TARGETS:
        vehicle = FMI3_TARGETS[stem].vehicle
        raise ScenarioError(f"{name}: the FMI 3.0 plants have no native twin; for a native plant use "
                            f"{vehicle}.fmu (its twin native/{vehicle}.fmu, FMI 2.0 CS) or {vehicle}_me.fmu")
    if stem in TARGETS and TARGETS[stem].builder == "pythonfmu":
        return f"{NATIVE_FOLDER}/{stem}.fmu"
    return name


def native_scenario(sc: Scenario) -> Scenario:
    """``sc`` with each of its FMUs replaced by its native twin where it has one (:func:`native_fmu`).

    Parameters
    ----------
    sc : Scenario
        A scenario; its plant, controller, reference and disturbance may be ours or third-party FMUs.

    Returns
    -------
    Scenario
        The same scenario with ``native/<name>.fmu`` for each of our PythonFMU FMUs (built when first planned).

    Raises
    ------
    ScenarioError
        For an FMI 3.0 plant of ours: it has no native twin.
    """
    return dataclasses.replace(sc, plant=native_fmu(sc.plant), controller=native_fmu(sc.controller),
                               reference=native_fmu(sc.reference), disturbance=native_fmu(sc.disturbance))
