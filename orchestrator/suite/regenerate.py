"""Every committed figure and report from one command: ``iqv-paper regenerate``.

What it writes (paths relative to the repository):

* ``docs/robustness/``: the four studies (``campaigns/*.toml``), their plots, ``paper_case.json`` (the
  calibration of this run of the studies) and ``report.md``;
* ``docs/paper/``: the paper suite's ``report.md``, ``results.json`` and ``figures/``;
* ``docs/overview.png``: the default ``iqv-cosim`` run's overview;
* ``README.md``: the paragraph on the default run between :data:`BEGIN` and :data:`END`, written from that
  run's own data (:func:`orchestrator.results.story.run_story`) and warnings.

``--report-only`` runs nothing but the default run (one second): it rebuilds the reports from the stored
results and redraws every figure from stored data (the studies' plots, the suite's main-run overviews
from their kept time series), so a change of the plotting code costs a minute, not the studies' time.
Every PNG carries the hash of the code that drew it (:mod:`orchestrator.results.stamp`), which a test
compares with the current sources.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import IqvError
from .studies import CAMPAIGN_DIR, STUDIES

REPO = CAMPAIGN_DIR.parent
DOCS = REPO / "docs"
README = REPO / "README.md"
BEGIN = "<!-- the default run: written by iqv-paper regenerate from the run's own data; do not edit by hand -->"
END = "<!-- end of the default run -->"


def redraw_studies(folder: Path, log: Callable[[str], None] = print) -> None:
    """The plots of every study found in ``folder`` and its ``report.md``, from the stored tables."""
    from ..campaign.plot import plot_campaign
    from .robustness import write as write_studies_report

    for name in STUDIES:
        if (folder / name / "results.parquet").is_file():
            plot_campaign(folder / name)
            log(f"redrawn: {folder / name / 'plots'}")
    log(f"studies report: {write_studies_report(folder)}")


def redraw_suite(out: Path, log: Callable[[str], None] = print) -> int:
    """The overviews of the suite's kept main runs (``out/cases/main/*``) from their files; how many."""
    from ..results.redraw import redraw_folder

    n = 0
    for folder in sorted((out / "cases" / "main").glob("*")):
        if (folder / "timeseries.csv").is_file() and (folder / "manifest.json").is_file():
            redraw_folder(folder)
            n += 1
    log(f"redrawn: {n} main-run overviews in {out / 'cases' / 'main'}")
    return n


def default_run(target_png: Path) -> tuple[dict[str, Any], dict[str, Any], dict[str, float]]:
    """Run ``iqv-cosim``'s default scenario, copy its overview to ``target_png``; (data, metrics, limits)."""
    from ..cosim.run import run_scenario
    from ..model.scenario import Scenario

    with tempfile.TemporaryDirectory(prefix="iqv-default-") as tmp:
        outcome = run_scenario(Scenario(), Path(tmp) / "run")
        if not outcome.complete:
            raise IqvError(f"the default run did not complete: {outcome.metrics.get('error')}")
        target_png.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(Path(tmp) / "run" / "overview.png", target_png)
    return outcome.data, outcome.metrics, outcome.info.get("limits", {})


def readme_block(data: Any, metrics: Any, limits: Any) -> str:
    """The README's paragraph on the default run (between :data:`BEGIN` and :data:`END`)."""
    from ..results.story import format_story, run_story

    warnings = [w["message"] for w in metrics.get("warnings", [])]
    said = ("It prints " + ("one warning" if len(warnings) == 1 else f"{len(warnings)} warnings") + ": "
            + "; ".join(f"`{w}`" for w in warnings) + "." if warnings else "It prints no warning.")
    return (f"{BEGIN}\nThat run's `overview.png` (above): {format_story(run_story(data, metrics, limits))} {said} "
            "The inputs panel draws the law's unsaturated demand beside the command and the applied force (the laws "
            "clip their own output, so commanded and applied coincide; the demand shows where the law winds up), "
            f"and the disturbance.\n{END}")


def update_readme(block: str, readme: Path = README) -> bool:
    """Put ``block`` between the markers of ``readme``; True if the file changed (IqvError without markers)."""
    text = readme.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise IqvError(f"{readme}: the markers of the default-run paragraph are missing ({BEGIN!r} ... {END!r})")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    new = head + block + tail
    if new != text:
        readme.write_text(new, encoding="utf-8")
    return new != text


def regenerate_tail(log: Callable[[str], None] = print) -> None:
    """The default run's overview (``docs/overview.png``) and the README paragraph on it."""
    data, metrics, limits = default_run(DOCS / "overview.png")
    log(f"written: {DOCS / 'overview.png'}")
    changed = update_readme(readme_block(data, metrics, limits))
    log(f"README.md: the default-run paragraph {'rewritten' if changed else 'unchanged'}")
