"""Every committed figure was drawn by the current plotting code (the hash of its modules in the PNG's metadata).

A figure drawn before a change of ``orchestrator/results/plots.py`` (or of the module that drew it) fails here:
regenerate with ``iqv-paper regenerate`` (``--report-only`` redraws from the stored data in a minute).
"""

from __future__ import annotations

import pytest
from helpers import REPO

from orchestrator.results.stamp import CODE_KEY, MODULES_KEY, code_hash, read_stamp, save_figure

COMMITTED = sorted(p for p in (REPO / "docs").rglob("*.png"))


def test_there_are_committed_figures():
    assert len(COMMITTED) > 50 and REPO / "docs" / "overview.png" in COMMITTED


@pytest.mark.parametrize("png", COMMITTED, ids=lambda p: str(p.relative_to(REPO)))
def test_a_committed_figure_carries_the_hash_of_the_current_plot_code(png):
    stamp = read_stamp(png)
    assert stamp, f"{png} has no plot-code stamp: drawn by older code; run iqv-paper regenerate"
    modules = stamp[MODULES_KEY].split(",")
    assert stamp[CODE_KEY] == code_hash(modules), f"{png} was drawn by other code than {modules}: regenerate"


def test_the_stamp_changes_with_the_source_and_is_read_back(tmp_path):
    from matplotlib.figure import Figure

    fig = Figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    path = save_figure(fig, tmp_path / "f.png", ("orchestrator.results.compare",))
    stamp = read_stamp(path)
    assert "orchestrator.results.compare" in stamp[MODULES_KEY].split(",")
    assert "orchestrator.results.plots" in stamp[MODULES_KEY].split(",")  # the shared style is always in
    assert stamp[CODE_KEY] == code_hash(stamp[MODULES_KEY].split(","))
    assert code_hash(["orchestrator.results.compare"]) != code_hash(["orchestrator.results.plots"])
    save_figure(fig, tmp_path / "f.svg")  # other formats carry no stamp, and that is fine
    assert read_stamp(path) == stamp
