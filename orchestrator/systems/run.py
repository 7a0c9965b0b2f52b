"""Run a system-structure file (``OspSystemStructure.xml``, ``SystemStructure.ssd``, ``.ssp``), or one FMU alone,
through our master.

:func:`run_system` runs a file as written; :func:`run_fmu` runs a single FMU with its default experiment
and, optionally, its inputs from a CSV table (:mod:`orchestrator.cosim.signals`), as ``fmpy simulate``
does.  What a file or an FMU leaves open is taken from the FMUs' ``DefaultExperiment``
(:func:`system_timing`) and said in :attr:`Timing.notes`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ..cosim.master import CoSimulation
from ..cosim.outcome import RunOutcome
from ..cosim.outputs import RunFolder
from ..cosim.run import Stepping, roles, run_cosimulation, thrust_limits
from ..errors import ScenarioError
from ..fmu import describe_fmu
from ..fmu.solvers import SolverOptions
from ..model.context import RunContext
from ..model.stop import StopCondition
from .structure import SystemSpec, read_system

if TYPE_CHECKING:
    from ..results.plots import FigureOptions

#: how long a system file without a stop time runs when no FMU states one (OspSystemStructure.xml has none) [s]
SYSTEM_DURATION = 80.0
#: the step of a system that states none and whose FMUs state none [s]
DEFAULT_STEP = 0.05

#: a solver for all Model Exchange candidates, or one per component
Solvers = SolverOptions | Mapping[str, SolverOptions] | None


class Timing(NamedTuple):
    """When a system runs: start, stop and step [s], and a note for each value the file did not state."""

    t0: float
    t_final: float
    h: float
    notes: tuple[str, ...] = ()


def _nice_step(duration: float) -> float:
    """A round step that cuts ``duration`` into 500 to 1000 steps or so (FMPy's rule for an FMU that states none)."""
    h = 10.0 ** (round(math.log10(duration)) - 3)
    n = duration / h
    if n >= 2500:
        h *= 5
    elif n >= 2000:
        h *= 4
    elif n >= 1000:
        h *= 2
    elif n <= 200:
        h /= 5
    elif n <= 250:
        h /= 4
    elif n <= 500:
        h /= 2
    return h


def system_timing(spec: SystemSpec, t_final: float | None = None, h: float | None = None) -> Timing:
    """Start, stop and step of a system run: the command line, else the file, else the FMUs' DefaultExperiment.

    The step: the smallest ``stepSize`` an FMU states (a co-simulation FMU without one: its
    ``fixedInternalStepSize``), else a round step of 500-1000 per run (FMPy's rule), else
    :data:`DEFAULT_STEP`.  The stop time: the largest ``stopTime`` an FMU states, else start + 1 s for a
    single FMU (FMPy's rule) or :data:`SYSTEM_DURATION`.
    """
    notes: list[str] = []
    experiments = {}
    for name, path in spec.components.items():
        md = describe_fmu(path).md
        experiments[name] = (md.defaultExperiment, getattr(md.coSimulation, "fixedInternalStepSize", None)
                             if md.coSimulation is not None else None)
    t0 = spec.t0
    stop = t_final if t_final is not None else spec.t_final
    if stop is None:
        stops = {n: float(de.stopTime) for n, (de, _) in experiments.items() if de is not None and de.stopTime}
        if stops:
            who = max(stops, key=lambda n: stops[n])
            stop = stops[who]
            notes.append(f"no stop time in the file: {stop:g} s, from {who}'s DefaultExperiment"
                         + (f" (the FMUs state {', '.join(f'{n} {v:g} s' for n, v in stops.items())})"
                            if len(set(stops.values())) > 1 else ""))
        else:
            stop = t0 + (1.0 if len(spec.components) == 1 else SYSTEM_DURATION)
            notes.append(f"no stop time in the file or its FMUs: {stop - t0:g} s")
    step = h if h is not None else (spec.h if spec.h_given else None)
    if step is None:
        steps = {n: float(de.stepSize) for n, (de, _) in experiments.items() if de is not None and de.stepSize}
        steps.update({n: float(fixed) for n, (de, fixed) in experiments.items()
                      if n not in steps and fixed})
        if steps:
            who = min(steps, key=lambda n: steps[n])
            step = steps[who]
            notes.append(f"no step size in the file: h = {step:g} s, from {who}'s DefaultExperiment")
        elif stop > t0:
            step = _nice_step(stop - t0)
            notes.append(f"no step size in the file or its FMUs: h = {step:g} s ({round((stop - t0) / step)} steps)")
        else:
            step = DEFAULT_STEP
    return Timing(t0, float(stop), float(step), tuple(notes))


def run_system(path: str | Path, out_dir: Path | None = None, t_final: float | None = None,
               h: float | None = None, ordering: str = "gauss-seidel", plots: bool | FigureOptions = True,
               overwrite: bool = False, progress: Callable[[float, float], None] | None = None,
               command: list[str] | None = None, solver: Solvers = None,
               notes: Callable[[str], None] | None = None, stop_on: StopCondition | None = None,
               fmu_dirs: Sequence[str | Path] = (), archive: str | None = None) -> RunOutcome:
    """Run an ``OspSystemStructure.xml`` or ``SystemStructure.ssd`` as written (connections, values, step).

    The Gauss-Seidel order puts the controller(s) first, then the plant, then the
    rest, as for a scenario; components are recognised by their variable names.  An ``.ssp`` archive
    is unpacked into a temporary folder for the run (size and path checks: :func:`orchestrator.systems.ssp.unpack_ssp`).
    What the file leaves open comes from the FMUs' DefaultExperiment (:func:`system_timing`).

    Parameters
    ----------
    path : str or Path
        The system file, its folder, or an ``.ssp`` archive.
    out_dir : Path, optional
        The run folder (None: write nothing).
    t_final : float, optional
        Final time [s] (default: the file's stop time, else the largest the FMUs state, else t0 + 80 s).
    h : float, optional
        Communication step [s] (default: the file's, else the smallest the FMUs state).
    ordering : {"gauss-seidel", "jacobi"}
        The master's algorithm.
    plots : bool or FigureOptions, optional
        Draw the figures into ``out_dir`` (default True), or how.
    overwrite : bool, optional
        Replace an earlier run's files in ``out_dir`` (otherwise refused).
    progress : callable, optional
        ``progress(t, t_final)`` [s, s], every 64 steps and at the end.
    command : list of str, optional
        The command line the manifest records (default: ``sys.argv``).
    solver : SolverOptions or mapping of str to SolverOptions, optional
        How the Model Exchange FMUs are integrated (:mod:`orchestrator.fmu.solvers`; default: CVode): one
        ``SolverOptions`` for every FMU that has Model Exchange, or component -> options for those it names.
    notes : callable, optional
        Receives one line for each value the file leaves to the FMUs (``note:`` lines of ``iqv-cosim``).
    stop_on : StopCondition, optional
        End the run cleanly where its condition holds (:mod:`orchestrator.model.stop`; ``--stop-on``).
    fmu_dirs : sequence of str or Path, optional
        Folders the file's FMUs may also come from (``--fmu-dir``; by default only the file's own folder and
        iqv-cosim's built FMUs, an ``.ssp`` only its own members).
    archive : str, optional
        Set internally for the unpacked folder of an ``.ssp``: the archive's path (its FMUs must be members).

    Returns
    -------
    RunOutcome
        The result, data, metrics and (with ``out_dir``) where they were written.
    """
    if Path(path).suffix == ".ssp":
        import shutil
        import tempfile

        from .ssp import unpack_ssp

        tmp = tempfile.mkdtemp(prefix="iqv_ssp_")
        try:
            return run_system(unpack_ssp(path, tmp), out_dir, t_final, h, ordering, plots, overwrite, progress,
                              command, solver, notes, stop_on, fmu_dirs, archive=str(path))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    spec = read_system(path, fmu_dirs, own_fmus=archive is None, archive=archive)
    timing = system_timing(spec, t_final, h)
    for line in timing.notes:
        if notes is not None:
            notes(f"{Path(path).name}: {line}")
    folder = RunFolder(out_dir, overwrite).claim() if out_dir is not None else None
    try:
        cosim = CoSimulation(spec.components, spec.connections, spec.parameters, solver=solver)
    except BaseException:
        if folder is not None:
            folder.abandon()
        raise
    parts = roles(cosim)
    first = [parts[r] for r in ("controller", "plant") if r in parts]
    cosim.order = first + [n for n in spec.components if n not in first]
    cosim.record_after = cosim.order.index(parts["plant"]) if "plant" in parts else 0
    paths = {n: str(p) for n, p in spec.components.items()}
    limits = thrust_limits(cosim, parts)
    info = {"paths": paths, "parameters": spec.parameters, "system_file": str(path), "roles": parts,
            "title": f"{Path(path).name}", "limits": limits, "timing_notes": list(timing.notes),
            "builds": {n: {"version": f.md.version, "generation_tool": f.md.generationTool}
                       for n, f in cosim.fmus.items()}}
    run = RunContext(None, paths, limits=limits, system_file=str(path))
    stepping = Stepping(timing.t0, timing.t_final, timing.h, ordering)
    return run_cosimulation(cosim, run, info, stepping, folder, plots, progress, command, stop_on)


def run_fmu(path: str | Path, out_dir: Path | None = None, input_file: str | Path | None = None,
            t_final: float | None = None, h: float | None = None, parameters: Mapping[str, Any] | None = None,
            plots: bool | FigureOptions = True, overwrite: bool = False,
            progress: Callable[[float, float], None] | None = None, command: list[str] | None = None,
            solver: SolverOptions | None = None, notes: Callable[[str], None] | None = None,
            stop_on: StopCondition | None = None) -> RunOutcome:
    """Run one FMU alone, as ``fmpy simulate`` does: its DefaultExperiment, its inputs from a CSV table.

    The run folder is a scenario's: ``timeseries.csv`` (the FMU's outputs and the inputs fed, ``input.*``),
    ``metrics.json`` (each signal's first, last, min and max), ``manifest.json``, ``overview.png``.

    Parameters
    ----------
    path : str or Path
        The FMU (FMI 2.0 or 3.0, co-simulation or Model Exchange).
    out_dir : Path, optional
        The run folder (None: write nothing).
    input_file : str or Path, optional
        The inputs over time, FMPy's CSV format (:class:`orchestrator.cosim.signals.InputTable`); without
        one they keep their start values.
    t_final : float, optional
        Final time [s] (default: the DefaultExperiment's stop time, else start + 1 s).
    h : float, optional
        Communication step [s] (default: the DefaultExperiment's step, else the co-simulation's fixed
        internal step, else a round step of 500-1000 per run; :func:`system_timing`).
    parameters : mapping of str to value, optional
        Values set before initialisation (any type: numbers, Booleans, text, hexadecimal bytes, arrays).
    plots : bool or FigureOptions, optional
        Draw the figure into ``out_dir`` (default True), or how.
    overwrite : bool, optional
        Replace an earlier run's files in ``out_dir`` (otherwise refused).
    progress : callable, optional
        ``progress(t, t_final)`` [s, s], every 64 steps and at the end.
    command : list of str, optional
        The command line the manifest records (default: ``sys.argv``).
    solver : SolverOptions, optional
        Run it as Model Exchange with this integrator (it must have that interface); without, co-simulation
        where it has it.
    notes : callable, optional
        Receives one line for each value taken from the DefaultExperiment.
    stop_on : StopCondition, optional
        End the run cleanly where its condition holds (its component ``fmu`` names this FMU).

    Returns
    -------
    RunOutcome
        The result, data, metrics and (with ``out_dir``) where they were written.
    """
    from ..cosim.signals import InputTable

    fmu = Path(path)
    desc = describe_fmu(fmu)
    name = desc.md.modelName if str(desc.md.modelName).isidentifier() else "fmu"
    de = desc.md.defaultExperiment
    t0 = float(de.startTime) if de is not None and de.startTime is not None else 0.0
    spec = SystemSpec({name: fmu}, [], {}, t0=t0, h_given=False)
    timing = system_timing(spec, t_final, h)
    for line in timing.notes:
        if notes is not None:
            notes(f"{fmu.name}: {line.replace(' in the file', '').replace(' or its FMUs', '')}")
    if stop_on is not None and stop_on.component == "fmu":  # run-fmu's name for its one FMU
        stop_on = dataclasses.replace(stop_on, component=name)
    components: dict[str, Any] = {name: fmu}
    if input_file is not None:
        inputs = {n: v for n, v in desc.variables.items() if v.causality == "input"}
        table = InputTable(input_file, inputs, desc.fmi_version, name="input")
        if not table.variables:
            raise ScenarioError(f"{input_file}: no column names an input of {fmu.name} "
                                f"(its inputs: {', '.join(inputs) or 'none'})")
        components["input"] = table
    folder = RunFolder(out_dir, overwrite).claim() if out_dir is not None else None
    try:
        cosim = CoSimulation(components, parameters={name: dict(parameters)} if parameters else None,
                             solver={name: solver} if solver is not None else None)
    except BaseException:
        if folder is not None:
            folder.abandon()
        raise
    cosim.order, cosim.record_after = list(components), 0  # the FMU steps on the inputs at t_k, then the table
    paths = {n: str(p if not hasattr(p, "path") else p.path) for n, p in components.items()}
    info = {"paths": paths, "parameters": dict(parameters or {}), "fmu_file": str(fmu),
            "input_file": str(input_file) if input_file is not None else None, "roles": {},
            "title": fmu.name, "limits": {"tau_u_max": None, "tau_r_max": None},
            "timing_notes": list(timing.notes),
            "builds": {n: {"version": f.md.version, "generation_tool": f.md.generationTool}
                       for n, f in cosim.fmus.items()}}
    run = RunContext(None, paths, system_file=str(fmu))
    stepping = Stepping(timing.t0, timing.t_final, timing.h, "gauss-seidel")
    return run_cosimulation(cosim, run, info, stepping, folder, plots, progress, command, stop_on)
