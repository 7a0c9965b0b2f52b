"""Shared pieces of the paper report: the paper's rows, finding a run, number formatting, ratios."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ...paper.data import paper_results
from ..cases import INDICES


def paper_rows() -> dict[tuple[str, str, str], dict[str, Any]]:
    """The paper's Tables 2-4 rows by (vehicle, controller, trajectory)."""
    return {(r["vehicle"], r["controller"], r["trajectory"]): r for r in paper_results()["runs"]}


def run_of(results: Mapping[str, Any], tag: str, vehicle: str, ctrl: str, traj: str) -> dict[str, Any] | None:
    """The run ``tag/vehicle-ctrl-traj`` if it exists and has metrics."""
    r = results.get(f"{tag}/{vehicle}-{ctrl}-{traj}")
    return r if r and r.get("metrics") else None


def fmt(v: Any, digits: int = 4) -> str:
    """A number to ``digits`` significant digits; ``–`` for a missing or non-finite one."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def ratio_of(ours: float | None, paper: float | None) -> float | None:
    """ours / paper, or None when either is missing or the paper's is 0."""
    if ours is None or paper is None or paper == 0:
        return None
    return ours / paper


def distance(m: Mapping[str, Any], pr: Mapping[str, Any]) -> float:
    """Mean |log(ours / paper)| over the six indices (0 = identical)."""
    vals = [abs(math.log(m[k] / pr[k])) for k in INDICES if m.get(k) and pr.get(k) and m[k] > 0]
    return float(np.mean(vals)) if vals else math.nan

