"""The paper's cases as scenarios, and what makes a run differ from one.

A run is "the paper's case" only when nothing that shapes its indices differs from the case the
paper reports (Herman 2025, Tables 2-4): our FMUs of that vehicle and law (or their native twins, which
give the same numbers bit for bit), the paper's gain
preset, the disturbance on, no model error, the Gauss-Seidel ordering, the step h = 0.05 s, the
paper's horizon (80 s linear, 120 s complex), the paper's start for the law
(:func:`orchestrator.paper.start.paper_start`: (0.7, 0.7) at rest with the law's calibrated psi0, since
the paper states no heading), no ``--set`` overrides and no variable mapping.  Only then do the paper's
numbers belong next to ours.

:func:`paper_scenario` is the one definition of that case; :func:`paper_differences` compares a
run (its :class:`~orchestrator.model.context.RunContext`) against it and says, in one short phrase each,
what differs.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

from ..build.native_twins import NATIVE_FOLDER
from ..build.targets import fmu_dir
from ..model.context import RunContext
from ..model.overrides import format_override
from ..model.roles import ROLES, STATE0_NAMES
from ..model.scenario import Scenario
from .data import paper_row
from .start import paper_start

#: x0 entries closer than this to the paper's are the same (values typed as decimals, pi/4 ...)
X0_TOLERANCE = 1e-12
_X0_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")


def paper_scenario(vehicle: str, law: str, trajectory: str) -> Scenario:
    """The scenario of the paper's case (vehicle, law, trajectory): the one reference for comparisons.

    Its ``x0`` is explicit: (0.7, 0.7, psi0, 0, 0, 0) with the calibrated psi0 of ``law``
    (``orchestrator/paper/data/paper_case.json``).
    """
    return Scenario(plant=f"{vehicle}.fmu", controller=f"{law}.fmu", trajectory=trajectory,
                    x0=paper_start(law).x0)


def _same_fmu(used: str | Path, ours: str) -> bool:
    """``used`` is our FMU ``ours`` of ``fmus/`` or its native twin (``fmus/native/``: the same numbers)."""
    try:
        return _same_resolved(str(used), ours, str(fmu_dir()), os.getcwd())
    except OSError:  # e.g. the working folder was removed, or a path does not resolve
        return False


@functools.lru_cache(maxsize=256)
def _same_resolved(used: str, ours: str, home: str, cwd: str) -> bool:
    """:func:`_same_fmu` with the folders it depends on as arguments (a warm worker asks the same question
    for every case: the path resolution, a few lstat calls a name, is done once); an OSError reaches
    :func:`_same_fmu` and is not kept."""
    ours_or_twin = {(Path(home) / folder / Path(ours).name).resolve() for folder in ("", NATIVE_FOLDER)}
    return Path(cwd, used).resolve() in ours_or_twin


def _fmt_x0(i: int, value: float) -> str:
    if _X0_UNITS[i] == "rad":
        return f"{value:g} rad ({math.degrees(value):g} deg)"
    return f"{value:g} {_X0_UNITS[i]}"


def paper_differences(run: RunContext) -> list[str]:
    """What differs between a run (its :class:`~orchestrator.model.context.RunContext`) and the paper's case.

    An empty list means the run is the paper's case unchanged.  A system file run as written is never it.
    """
    sc = run.scenario
    if sc is None:
        return [f"a system file ({run.system_file or '?'}), not a scenario"]
    vehicle, law = run.vehicle, run.law
    if vehicle is None or law is None:
        return ["the plant or controller is not one of ours (vehicle or law not recognised)"]
    if paper_row(vehicle, law, sc.trajectory) is None:
        return [f"the paper has no {vehicle} / {law} / {sc.trajectory} case"]
    ref = paper_scenario(vehicle, law, sc.trajectory)
    out: list[str] = []
    for role in ROLES:
        used = run.paths.get(role, getattr(sc, role))
        if not _same_fmu(used, getattr(ref, role)):
            out.append(f"{role} FMU {used} (paper: {fmu_dir() / getattr(ref, role)})")
    expected_preset = f"{law} / {vehicle} / {sc.trajectory}"
    if run.gain_preset and run.gain_preset != expected_preset:
        out.append(f"gains {run.gain_preset} (paper: {expected_preset})")
    if sc.final_time != ref.final_time:
        out.append(f"t_final {sc.final_time:g} s (paper: {ref.final_time:g} s)")
    if sc.h != ref.h:
        out.append(f"step h {sc.h:g} s (paper: {ref.h:g} s)")
    if sc.ordering != ref.ordering:
        out.append(f"ordering {sc.ordering} (paper: {ref.ordering})")
    if sc.disturbance_on != ref.disturbance_on:
        out.append("disturbance off (paper: on)" if not sc.disturbance_on else "disturbance on (paper: off)")
    if sc.model_error != ref.model_error:
        out.append(f"model error {sc.model_error:+g} (paper: {ref.model_error:g})")
    assert ref.x0 is not None  # paper_scenario states x0
    for i, (a, b) in enumerate(zip(run.x0, ref.x0)):  # the start the run used, as the plan resolved it
        if not math.isclose(a, b, rel_tol=X0_TOLERANCE, abs_tol=X0_TOLERANCE):
            note = ", calibrated: the paper states no heading" if STATE0_NAMES[i] == "psi0" else ""
            out.append(f"{STATE0_NAMES[i]} = {_fmt_x0(i, a)} (paper: {_fmt_x0(i, b)}{note})")
    out.extend(f"--set {format_override(n, v)}" for n, v in sc.overrides.items())
    if sc.mapping:
        out.append(f"--map {sc.mapping}")
    out.extend(f"--alias {a}" for a in sc.alias_lines)
    return out
