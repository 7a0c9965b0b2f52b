"""Run a system-structure file (``OspSystemStructure.xml``, ``SystemStructure.ssd``, ``.ssp``) through our master."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..cosim.master import CoSimulation
from ..cosim.outcome import RunOutcome
from ..cosim.outputs import RunFolder
from ..cosim.run import Stepping, roles, run_cosimulation, thrust_limits
from ..fmu.solvers import SolverOptions
from ..model.context import RunContext
from .structure import read_system

if TYPE_CHECKING:
    from ..results.plots import FigureOptions

#: how long a system file without a stop time runs (OspSystemStructure.xml has none) [s]
SYSTEM_DURATION = 80.0


def run_system(path: str | Path, out_dir: Path | None = None, t_final: float | None = None,
               h: float | None = None, ordering: str = "gauss-seidel", plots: bool | FigureOptions = True,
               overwrite: bool = False, progress: Callable[[float, float], None] | None = None,
               command: list[str] | None = None, solver: SolverOptions | None = None,
               fmu_dirs: Sequence[str | Path] = (), archive: str | None = None) -> RunOutcome:
    """Run an ``OspSystemStructure.xml`` or ``SystemStructure.ssd`` as written (connections, values, step).

    ``solver`` integrates the Model Exchange FMUs among the components (:mod:`orchestrator.fmu.solvers`).
    ``fmu_dirs``: folders the user allows the file's FMUs to come from, besides its own folder and our
    built FMUs (an ``.ssp``: besides its own members only; :func:`orchestrator.systems.structure.read_system`).

    The Gauss-Seidel order puts the controller(s) first, then the plant, then the
    rest, as for a scenario; components are recognised by their variable names.  An ``.ssp`` archive
    is unpacked into a temporary folder for the run (size and path checks: :func:`orchestrator.systems.ssp.unpack_ssp`).

    Parameters
    ----------
    path : str or Path
        The system file, its folder, or an ``.ssp`` archive.
    out_dir : Path, optional
        The run folder (None: write nothing).
    t_final : float, optional
        Final time [s] (default: the file's stop time, else t0 + 80 s).
    h : float, optional
        Communication step [s] (default: the file's).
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
    solver : SolverOptions, optional
        How the Model Exchange FMUs are integrated (default: CVode).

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
                              command, solver, fmu_dirs, archive=str(path))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    spec = read_system(path, fmu_dirs, own_fmus=archive is None, archive=archive)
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
    t_end = t_final if t_final is not None else (spec.t_final if spec.t_final is not None
                                                 else spec.t0 + SYSTEM_DURATION)
    paths = {n: str(p) for n, p in spec.components.items()}
    limits = thrust_limits(cosim, parts)
    info = {"paths": paths, "parameters": spec.parameters, "system_file": str(path), "roles": parts,
            "title": f"{Path(path).name}", "limits": limits,
            "builds": {n: {"version": f.md.version, "generation_tool": f.md.generationTool}
                       for n, f in cosim.fmus.items()}}
    run = RunContext(None, paths, limits=limits, system_file=str(path))
    stepping = Stepping(spec.t0, t_end, h if h is not None else spec.h, ordering)
    return run_cosimulation(cosim, run, info, stepping, folder, plots, progress, command)


