"""The paper's published numbers as data: Tables 2-5, the mean energies, chi and N_hat.

``orchestrator/paper/data/paper_results.json`` holds them (Herman 2025, Sections 6-7 and Appendix B);
this module is the one place that reads them.  The gains are not here: they are inputs of the
controllers and live in ``controller_fmu/data/gains.json``.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

PAPER_RESULTS_FILE = Path(__file__).resolve().parent / "data" / "paper_results.json"


@cache
def paper_results() -> dict[str, Any]:
    """The whole data file (``runs``, ``chi``, ``N_hat``, ``table5_verdicts``, ``notes``)."""
    with open(PAPER_RESULTS_FILE, encoding="utf-8") as fh:
        return json.load(fh)


def paper_row(vehicle: str | None, law: str | None, trajectory: str | None) -> dict[str, Any] | None:
    """The paper's row of Tables 2-4 for one case, or None if the paper has no such case."""
    for row in paper_results()["runs"]:
        if (row["vehicle"], row["controller"], row["trajectory"]) == (vehicle, law, trajectory):
            return row
    return None
