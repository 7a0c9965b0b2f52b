"""What a run without a vessel says at a glance: each recorded signal's first, last, smallest and largest value.

A run of any FMUs (``iqv-cosim run-fmu``, a ``--system`` file of third-party models) has none of the
tracking indices of :mod:`orchestrator.results.metrics`; its ``metrics.json`` gets ``signals`` instead,
one entry per recorded column, and the summary prints them as a table
(:func:`orchestrator.results.summary.summary_lines`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["VESSEL_COLUMNS", "has_vessel", "signal_statistics"]

#: the plant-view columns the tracking indices need (a run without them is not a vessel run)
VESSEL_COLUMNS = ("x", "y", "psi", "x_d", "y_d", "tau_u_applied", "tau_r_applied")


def has_vessel(data: Mapping[str, Any]) -> bool:
    """Whether a run's plant view has what the tracking indices need."""
    return all(k in data for k in VESSEL_COLUMNS)


def _plain(x: Any) -> Any:
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, bytes):
        return "0x" + x.hex()
    return x


def signal_statistics(columns: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per column: ``first``, ``last`` and, for numbers and Booleans, ``min`` and ``max``; for text ``distinct``
    (the number of different values).  Values in their own type (bytes as ``0x`` hex)."""
    out: dict[str, dict[str, Any]] = {}
    for name, v in columns.items():
        v = np.asarray(v)
        if not len(v):
            continue
        entry: dict[str, Any] = {"first": _plain(v[0]), "last": _plain(v[-1])}
        if v.dtype.kind in "biuf":
            finite = v if v.dtype.kind != "f" else v[np.isfinite(v)]
            if len(finite):
                entry.update(min=_plain(finite.min()), max=_plain(finite.max()))
        else:
            entry["distinct"] = len(set(v.tolist()))
        out[name] = entry
    return out
