"""The paper's start of a run: (0.7, 0.7, psi0, 0, 0, 0) with one calibrated psi0 for every control law.

Herman (2025, §5.4) states only "p_d0 = [0.7, 0.7]"; we read it as the vehicle's initial position,
at rest (docs/design.md A14).  The initial heading psi0 is not stated at all, and it decides several of
the largest differences from the paper's tables.  The paper's experiments share one start state, so psi0
is *calibrated* once for all three controllers from the initial-heading campaign
(``campaigns/heading.toml``; criterion and out-of-sample figures: :mod:`orchestrator.suite.calibration`).

A calibration file holds the result, with its criterion, the campaign it came from, the distance figures
and the per-controller fit (``sensitivity``); this module is the one place that reads it.  The committed
one is ``orchestrator/paper/data/paper_case.json``; ``iqv-paper calibrate DIR`` writes a user file
``DIR/paper_case.json`` instead, never the package's, and :func:`use_paper_case` (``--paper-case FILE`` of
every command, or the environment variable ``IQV_PAPER_CASE``) points this process and the worker processes
it starts at such a file.  It lives with the orchestrator, not in ``controller_fmu/data/gains.json``: psi0 is
a property of the paper's experiment (the plant's start), not an input of the controller FMU, and the gains
file goes into the controller FMUs' build hash, which every campaign key depends on.

A scenario that gives no ``x0`` starts at :func:`paper_start` of its law when the controller is one of
ours (its FMU identity names the law); a third-party controller, whose law we have not calibrated,
starts at :data:`plant_fmu.initial_state.PAPER_INITIAL_STATE` (psi0 = pi/4, also the plant FMU's own
start values: an FMU does not know which controller it will meet).  A given ``x0`` always wins.
"""

from __future__ import annotations

import math
import os
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple

from plant_fmu.initial_state import PAPER_INITIAL_STATE

from ..errors import ScenarioError
from ..user_files import load_user_json

PAPER_CASE_FILE = Path(__file__).resolve().parent / "data" / "paper_case.json"
#: the environment variable that points a process (and the workers it starts) at another calibration file
PAPER_CASE_ENV = "IQV_PAPER_CASE"
#: where an x0 came from (Plan.info()["x0_source"])
SOURCE_GIVEN = "given (--x0, a scenario file or a campaign)"
SOURCE_DEFAULT = "default (PAPER_INITIAL_STATE, psi0 = pi/4: the controller's law has no calibrated psi0)"


class InitialState(NamedTuple):
    """An initial state [x, y, psi, u, v, r] (m, m, rad, m/s, m/s, rad/s) and where it came from."""

    x0: tuple[float, ...]
    source: str


def paper_case_file() -> Path:
    """The calibration file in use: ``$IQV_PAPER_CASE`` when set, else the committed package data."""
    given = os.environ.get(PAPER_CASE_ENV, "").strip()
    return Path(given) if given else PAPER_CASE_FILE


@cache
def _load(path: Path) -> dict[str, Any]:
    data = load_user_json(path, "calibration file")
    entries = data.get("psi0") if isinstance(data, dict) else None
    if not isinstance(entries, dict) or not entries or not all(
            isinstance(e, dict) and isinstance(e.get("psi0"), (int, float)) and math.isfinite(e["psi0"])
            for e in entries.values()):
        raise ScenarioError(f"{path}: not a calibration file (it needs \"psi0\": {{law: {{\"psi0\": rad}}}}; "
                            "iqv-paper calibrate DIR writes one)")
    return data


def paper_case_data() -> dict[str, Any]:
    """The calibration file in use (``psi0`` per law, ``shared``, ``sensitivity``, ``criterion``, ``campaign``)."""
    return _load(paper_case_file().resolve())


paper_case_data.cache_clear = _load.cache_clear  # type: ignore[attr-defined]


def use_paper_case(path: str | Path | None) -> Path:
    """Point this process, and the processes it starts, at the calibration file ``path`` (None: the package's).

    The file is read and checked at once (a :class:`~orchestrator.errors.ScenarioError` names it); returns
    the file in use.
    """
    if path is None:
        os.environ.pop(PAPER_CASE_ENV, None)
        return PAPER_CASE_FILE
    resolved = Path(path).resolve()
    _load(resolved)
    os.environ[PAPER_CASE_ENV] = str(resolved)
    return resolved


def calibrated_psi0(law: str | None) -> float | None:
    """The calibrated initial heading of ``law`` [rad], or None if the law has none."""
    entry = paper_case_data()["psi0"].get(law) if law else None
    return float(entry["psi0"]) if entry else None


def sensitivity_psi0(law: str) -> float | None:
    """The per-controller fit of ``law`` (the calibration's sensitivity, not the default start) [rad], or None."""
    entry = paper_case_data().get("sensitivity", {}).get("per_law", {}).get(law)
    return float(entry["psi0"]) if entry else None


def source_of(law: str) -> str:
    """The x0 source text of a calibrated law ("calibrated psi0 of bsiqv", and the file when not the package's)."""
    path = paper_case_file()
    return f"calibrated psi0 of {law}" + ("" if path == PAPER_CASE_FILE else f" (from {path})")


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
