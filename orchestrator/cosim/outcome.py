"""What a run leaves in memory: :class:`RunOutcome` (the run folder is :mod:`orchestrator.cosim.outputs`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from .master import SimulationResult


@dataclasses.dataclass
class RunOutcome:
    """A finished (or stopped) run: the raw result, the plant-view data, metrics and files."""

    result: SimulationResult
    data: dict[str, np.ndarray]
    metrics: dict[str, Any]
    info: dict[str, Any]
    out_dir: Path | None

    @property
    def complete(self) -> bool:
        return self.result.complete
