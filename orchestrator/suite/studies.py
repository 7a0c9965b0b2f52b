"""The campaigns the paper report reads, in the order they must run: run them, calibrate psi0, read them back.

==================  ==========================  ===================================================
study               campaign file               what the report takes from it
==================  ==========================  ===================================================
``heading``         campaigns/heading.toml      the calibration of psi0 per law, the sensitivity
                                                table and curves, stern-/bow-first per heading
``windup_heading``  campaigns/windup_heading    BS-IQV windup or start: anti_windup off/on x psi0
``com_shift``       campaigns/com_shift.toml    the MCSR verdict of Table 5 (the CoM-shift maps)
``model_error``     campaigns/model_error.toml  the spread of the other Table 5 verdicts
==================  ==========================  ===================================================

The heading study gives every x0 explicitly, so it does not depend on the calibration; the calibration
(:mod:`orchestrator.suite.calibration`) is written to ``<dir>/paper_case.json`` (a user file: the package's
``orchestrator/paper/data/paper_case.json`` is never rewritten) and this process is pointed at it before the
others run, which start every controller from the calibrated psi0.  Results go to ``<dir>/<study>/``
(``results.parquet``, ``campaign.json``, ``plots/``), finished cases are skipped on a re-run, and
:func:`load_studies` reads them back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from ..errors import IqvError

#: the studies in the order they run
STUDIES = ("heading", "windup_heading", "com_shift", "model_error")
CAMPAIGN_DIR = Path(__file__).resolve().parents[2] / "campaigns"
#: the calibration file a study folder gets (iqv-paper calibrate DIR, iqv-paper --run-studies DIR)
CALIBRATION_FILE = "paper_case.json"


class StudyError(IqvError):
    """A study the report needs is missing or cannot run."""


class Studies(NamedTuple):
    """The studies' tables (pandas DataFrames, None when a study has not been run) and their folder."""

    folder: Path
    heading: Any
    windup_heading: Any
    com_shift: Any
    model_error: Any


def campaign_file(name: str) -> Path:
    """``campaigns/<name>.toml`` of the repository."""
    path = CAMPAIGN_DIR / f"{name}.toml"
    if not path.is_file():
        raise StudyError(f"{path}: no such campaign file (the studies need the repository's campaigns/ folder)")
    return path


def load_studies(folder: Path) -> Studies:
    """Read every study found under ``folder`` (a missing one is None)."""
    from ..campaign import read_table

    tables = {}
    for name in STUDIES:
        tables[name] = read_table(folder / name) if (folder / name / "results.parquet").is_file() else None
    return Studies(Path(folder), **tables)


def run_studies(folder: Path, client: Any = None, workers: int = 2, progress: bool = True,
                log: Callable[[str], None] = print, replace: bool = False) -> dict[str, float]:
    """Run the four studies into ``folder`` (heading, calibration, the rest); return the wall time of each [s].

    Writes ``folder/paper_case.json`` from the heading study and points this process at it
    (:func:`orchestrator.paper.start.use_paper_case`) before the others are expanded.  ``replace``: a study
    folder that holds another campaign (an older campaign file) is replaced instead of refused.
    """
    from ..campaign import run_campaign
    from ..campaign.factors import CampaignError
    from ..campaign.plot import plot_campaign
    from ..paper.start import use_paper_case
    from .calibration import calibrate, write_calibration

    times: dict[str, float] = {}
    for name in STUDIES:
        t0 = time.perf_counter()
        out = folder / name
        try:
            table = run_campaign(campaign_file(name), out, workers=workers, client=client, progress=progress)
        except CampaignError as exc:
            if not (replace and "holds another campaign" in str(exc)):
                raise
            log(f"study {name}: {out} holds an older campaign; replacing it")
            table = run_campaign(campaign_file(name), out, workers=workers, client=client, progress=progress,
                                 overwrite=True)
        plot_campaign(out)
        if name == "heading":
            cal = calibrate(table.to_dict("records"))
            path = write_calibration(cal, f"campaigns/{name}.toml", f"{display(folder)}/{name}/results.parquet",
                                     folder / CALIBRATION_FILE)
            use_paper_case(path)
            log(f"calibrated psi0 = {cal.shared.psi0:.6g} rad for every controller (D = {cal.shared.distance:.3f}, "
                f"{cal.shared.n_fit} of {cal.shared.n_cells} cells within x1.5) -> {path}")
        times[name] = time.perf_counter() - t0
        log(f"study {name}: {len(table)} runs in {times[name]:.1f} s -> {out}")
    return times


def display(folder: Path) -> str:
    """``folder`` relative to the repository when it is inside it (for the data file and the report)."""
    try:
        return str(Path(folder).resolve().relative_to(CAMPAIGN_DIR.parent.resolve()))
    except ValueError:
        return str(folder)
