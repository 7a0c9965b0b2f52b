"""The Modelica Association's Reference FMUs (FMI 2.0 and 3.0, CS and ME) through our master: equal to FMPy's
``simulate_fmu`` at the same settings and to the known answers (tests/reference_fmus/refsuite.py); the README's
tables of what the master hosts are this suite's measurements (tests/reference_fmus/make_table.py).

Read from ``../shared/third_party/reference-fmus`` beside the repository or ``$IQV_REFERENCE_FMUS``; the
module is skipped, saying so, only where that folder is absent.
"""

from __future__ import annotations

import pytest
import refsuite
from helpers import NO_REFERENCE_FMUS

FOLDER = refsuite.reference_folder()
pytestmark = pytest.mark.skipif(FOLDER is None, reason=NO_REFERENCE_FMUS)

#: the largest scaled difference allowed from the known answer, by model and interface (cs, cvode, rk4)
ANSWER = {("Dahlquist", "cs"): 1e-15, ("Dahlquist", "cvode"): 1e-7, ("BouncingBall", "cvode"): 2e-6,
          ("BouncingBall", "rk4"): 1e-10, ("VanDerPol", "cvode"): 1e-6, ("StateSpace", "cs"): 1e-12,
          ("StateSpace", "cvode"): 3e-6}


@pytest.fixture(scope="module")
def measured() -> dict:
    return refsuite.measure(FOLDER)


@pytest.fixture(scope="module")
def figures(measured) -> dict:
    return refsuite.compare(measured, FOLDER)


@pytest.mark.parametrize("case", refsuite.cases(), ids=lambda c: c.key)
def test_a_reference_fmu_equals_fmpy_and_its_known_answer(figures, case):
    if case.key not in figures:
        pytest.skip(f"{case.model}.fmu is not in {FOLDER / ('fmi' + case.fmi)}")
    f = figures[case.key]
    assert f.ok, f          # types, the FMU's own end, the events, the run complete
    kind = case.solver or "cs"
    if kind == "cs" or case.table:   # co-simulation (and an FMU with inputs): bit for bit FMPy's
        assert f.identical, f
    elif kind == "cvode":            # FMPy's CVode at the same rtol; its last event row excluded (Stair)
        assert f.vs_fmpy is not None and f.vs_fmpy < 1e-5, f
    if f.vs_answer is not None:
        assert f.vs_answer <= ANSWER.get((case.model, kind), 0.0), f


def test_every_type_is_set_connected_and_recorded_and_a_clock_is_refused(measured):
    chains = measured["ours"]["_types"]
    assert {name: rows for name, rows in chains["types"].items() if not all(r["ok"] for r in rows.values())} == {}
    assert len(chains["types"]) == 15 and all(chains["types"][n] for n in chains["types"])
    assert chains["conversions"]["int_to_real"] == "yes"
    assert "the types differ; state the conversion" in chains["conversions"]["refused"]
    assert "Clock" in chains["clock"] and "not supported" in chains["clock"]


def test_the_readme_tables_are_the_measured_ones(measured):
    readme = (refsuite.REPO / "README.md").read_text()
    section = refsuite.readme_section(readme)
    assert section is not None, "README.md has no generated tables (python tests/reference_fmus/make_table.py --write)"
    assert section == refsuite.tables(measured, FOLDER), \
        "README.md's tables differ from a fresh measurement: python tests/reference_fmus/make_table.py --write"
