"""What a run leaves in memory: :class:`RunOutcome` (the run folder is :mod:`orchestrator.cosim.outputs`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from .master import SimulationResult


@dataclasses.dataclass
class RunOutcome:
    """A finished (or stopped) run: the raw result, the plant-view data, metrics and files.

    Attributes
    ----------
    result : SimulationResult
        What the master recorded, by ``component.variable``.
    data : dict of str to ndarray
        The plain-named columns for metrics and plots (``time``, ``x``, ``psi``, ``x_d``, ``tau_u``, ...),
        in SI units [s, m, rad, m/s, N, N m].
    metrics : dict
        ``metrics.json``: the :class:`~orchestrator.results.metrics.TrackingMetrics` indices, ``complete``,
        ``error``, ``t_end`` [s], warnings and the paper comparison.
    info : dict
        What ``manifest.json`` records of the plan and the run (FMUs, parameters, times).
    out_dir : Path or None
        The run folder, if the run wrote one.
    """

    result: SimulationResult
    data: dict[str, np.ndarray]
    metrics: dict[str, Any]
    info: dict[str, Any]
    out_dir: Path | None

    @property
    def complete(self) -> bool:
        return self.result.complete
