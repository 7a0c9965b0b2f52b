"""The paper's start of a run: (0.7, 0.7, psi0, 0, 0, 0) with psi0 calibrated per control law.

Herman (2025, §5.4) states only "p_d0 = [0.7, 0.7]"; we read it as the vehicle's initial position,
at rest (docs/design.md A14).  The initial heading psi0 is not stated at all, and it decides several of
the largest differences from the paper's tables.  It is therefore *calibrated*, once per law and the
same for all six of its paper cases, from the initial-heading campaign (``campaigns/heading.toml``):
the heading with the smallest mean |log(ours / paper)| over the six indices of Tables 2-4 and the six
cases (:mod:`orchestrator.suite.calibration` computes it and writes the data file).

``orchestrator/paper/data/paper_case.json`` holds the result, with its criterion, the campaign it came from
and the distance figures; this module is the one place that reads it.  It lives with the orchestrator,
not in ``controller_fmu/data/gains.json``: psi0 is a property of the paper's experiment (the plant's
start), not an input of the controller FMU, and the gains file goes into the controller FMUs' build
hash, which every campaign key depends on.

A scenario that gives no ``x0`` starts at :func:`paper_start` of its law when the controller is one of
ours (its FMU identity names the law); a third-party controller, whose law we have not calibrated,
starts at :data:`plant_fmu.initial_state.PAPER_INITIAL_STATE` (psi0 = pi/4, also the plant FMU's own
start values: an FMU does not know which controller it will meet).  A given ``x0`` always wins.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple

from plant_fmu.initial_state import PAPER_INITIAL_STATE

PAPER_CASE_FILE = Path(__file__).resolve().parent / "data" / "paper_case.json"
#: where an x0 came from (Plan.info()["x0_source"])
SOURCE_GIVEN = "given (--x0, a scenario file or a campaign)"
SOURCE_DEFAULT = "default (PAPER_INITIAL_STATE, psi0 = pi/4: the controller's law has no calibrated psi0)"


class InitialState(NamedTuple):
    """An initial state [x, y, psi, u, v, r] (m, m, rad, m/s, m/s, rad/s) and where it came from."""

    x0: tuple[float, ...]
    source: str


@cache
def paper_case_data(path: Path = PAPER_CASE_FILE) -> dict[str, Any]:
    """The whole data file (``psi0`` per law with its figures, ``criterion``, ``campaign``)."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def calibrated_psi0(law: str | None) -> float | None:
    """The calibrated initial heading of ``law`` [rad], or None if the law has none."""
    entry = paper_case_data()["psi0"].get(law) if law else None
    return float(entry["psi0"]) if entry else None


def source_of(law: str) -> str:
    """The x0 source text of a calibrated law ("calibrated psi0 of bsiqv")."""
    return f"calibrated psi0 of {law}"


def paper_start(law: str | None) -> InitialState:
    """The paper's start for ``law``: PAPER_INITIAL_STATE with the law's calibrated psi0, if it has one."""
    psi0 = calibrated_psi0(law)
    if psi0 is None or not law:  # (no law has no calibrated psi0: the second test only tells the type checker)
        return InitialState(tuple(PAPER_INITIAL_STATE), SOURCE_DEFAULT)
    x0 = list(PAPER_INITIAL_STATE)
    x0[2] = psi0
    return InitialState(tuple(x0), source_of(law))


def resolve_x0(x0: tuple[float, ...] | None, law: str | None) -> InitialState:
    """The x0 a run uses: ``x0`` when given, else :func:`paper_start` of ``law``."""
    if x0 is not None:
        return InitialState(tuple(float(v) for v in x0), SOURCE_GIVEN)
    return paper_start(law)
