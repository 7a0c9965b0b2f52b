"""The design record: every citation of docs/design.md resolves, and nothing points outside the repository.

The code, the data files and the documentation cite the design record as ``docs/design.md §4.4``,
``docs/design.md (§§1-4)``, ``docs/design.md section 8``, ``docs/design.md A14`` or
``docs/design.md, trap F6``.  The anchors are the headings of docs/design.md: ``## 4``,
``### 4.4 ...``, ``### A14 ...``, ``### F6 ...``.  These tests scan every text file of the
repository (not the virtual environment, git's data, build outputs, or the generated
docs/paper/results.json) and fail when

* a cited section, ambiguity (An) or trap (Fn) has no heading in docs/design.md, or a citation
  uses a kind of anchor the record does not have (e.g. "D2");
* a file refers to the background notes that are not part of the repository (the ``shared``
  folder or the names of its files; its Reference FMUs, which the test suite reads, excepted);
* docs/design.md itself refers to one of its own anchors that does not exist, or its
  numbering or the parts of an entry are incomplete.

The scanner is exercised on a small synthetic tree first, so that each kind of failure is shown
to be caught.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple

import pytest

REPO = Path(__file__).resolve().parents[2]
DESIGN = "docs/design" + ".md"  # in pieces: this file's own text must not look like a citation
D = DESIGN

#: folder names never scanned (virtual environment, git data, caches, build outputs)
SKIP_DIRS = frozenset({".venv", ".git", "__pycache__", ".pytest_cache", ".ruff_cache", "build", "runs", "fmus"})
#: files never scanned (repository-relative): generated run data
SKIP_FILES = frozenset({"docs/paper/results.json"})
#: suffixes of binary files
BINARY_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".gif", ".pdf", ".fmu", ".zip", ".so", ".dll", ".pyc",
                             ".gz", ".whl"})

CITE = re.compile(r"docs/design\.md")
# written in pieces so that this file does not match itself
# (the one exception: the Reference FMUs, a third-party test fixture that tests/reference_fmus reads where it is)
OUTSIDE = re.compile("|".join([r"(?<![\w-])shared" + "/(?!third_party/reference-fmus)"]
                              + [re.escape(stem + ".md") for stem in
                                 ("control_laws", "fmi_hands_on", "fmi_ecosystem", "style_anchors")]))
NUMBER = r"\d+(?:\.\d+)*"
RANGE_END = rf"(?:\s*[-–]\s*§?({NUMBER}))?"
SECTION_SIGN = re.compile(rf"§§?\s*({NUMBER}){RANGE_END}")
SECTION_WORD = re.compile(rf"\b(?:sections?\s+|sec\.\s*)({NUMBER}){RANGE_END}", re.I)
BARE_SECTION = re.compile(rf"^({NUMBER})\b")
AMBIGUITY = re.compile(r"\bA(\d+)(?:\s*[-–]\s*A(\d+))?\b")
TRAP = re.compile(r"\bF(\d+)(?:\s*[-–]\s*F(\d+))?\b")
OTHER_KIND = re.compile(r"\b([B-EG-Z]\d+)\b")
HEADING = re.compile(r"^#{2,6}[ \t]+(.+?)[ \t]*$", re.M)


class Anchors(NamedTuple):
    """The anchors of a design record: section numbers, ambiguity numbers, trap numbers."""

    sections: frozenset[str]
    ambiguities: frozenset[int]
    traps: frozenset[int]


class Problem(NamedTuple):
    """One unresolved or forbidden reference."""

    path: str
    line: int
    reason: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.reason}"


def anchors_of(text: str) -> Anchors:
    """The anchors defined by the headings of a design record."""
    sections, ambiguities, traps = set(), set(), set()
    for title in HEADING.findall(text):
        if m := re.match(rf"({NUMBER})\s", title + " "):
            sections.add(m.group(1))
        elif m := re.match(r"([AF])(\d+)\s", title + " "):
            (ambiguities if m.group(1) == "A" else traps).add(int(m.group(2)))
    return Anchors(frozenset(sections), frozenset(ambiguities), frozenset(traps))


def _section_range(first: str, last: str | None) -> list[str]:
    """'1', '4' -> 1..4; '4.1', '4.3' -> 4.1..4.3; anything else: both ends."""
    if last is None:
        return [first]
    a, b = first.split("."), last.split(".")
    if len(a) == len(b) and a[:-1] == b[:-1] and int(a[-1]) <= int(b[-1]):
        return [".".join(a[:-1] + [str(i)]) for i in range(int(a[-1]), int(b[-1]) + 1)]
    return [first, last]


def _number_range(first: str, last: str | None) -> list[int]:
    return list(range(int(first), int(last) + 1)) if last else [int(first)]


def citation_text(text: str, end: int) -> str:
    """What follows a mention of docs/design.md up to the end of its clause (or its parentheses)."""
    rest = text[end:end + 200].lstrip("`'\"*, :")
    if rest.startswith("("):
        close = rest.find(")")
        return rest[1:close] if close >= 0 else rest[1:]
    stop = re.search(r"[()\n;]|\.(?:\s|$)", rest)
    return rest[:stop.start()] if stop else rest


def unresolved(cited: str, anchors: Anchors, internal: bool = False) -> list[str]:
    """The reasons why the anchors named in ``cited`` do not all exist ([] if they do).

    ``internal``: ``cited`` is text of the record itself, where only §, An and Fn are anchors
    ("Sec. 5.4" is a section of the paper there, and names such as N1 or B3 are symbols).
    """
    reasons = []
    found_sections = [m.groups() for m in SECTION_SIGN.finditer(cited)]
    if not internal:
        found_sections += [m.groups() for m in SECTION_WORD.finditer(cited)]
        if not found_sections and (m := BARE_SECTION.match(cited.strip())):
            found_sections = [(m.group(1), None)]
    for first, last in found_sections:
        reasons += [f"section §{s} does not exist" for s in _section_range(first, last) if s not in anchors.sections]
    for first, last in AMBIGUITY.findall(cited):
        reasons += [f"ambiguity A{n} does not exist" for n in _number_range(first, last)
                    if n not in anchors.ambiguities]
    for first, last in TRAP.findall(cited):
        reasons += [f"trap F{n} does not exist" for n in _number_range(first, last) if n not in anchors.traps]
    if not internal:
        reasons += [f"'{name}' is not a kind of anchor of the design record (§x.y, An or trap Fn)"
                    for name in OTHER_KIND.findall(cited)]
    return reasons


def text_files(root: Path) -> list[tuple[str, str]]:
    """(repository-relative path, text) of every scanned text file under ``root``."""
    out = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info"))
        for name in sorted(files):
            path = Path(folder) / name
            rel = path.relative_to(root).as_posix()
            if name in SKIP_DIRS or rel in SKIP_FILES or path.suffix.lower() in BINARY_SUFFIXES:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                continue
            if "\x00" not in text:
                out.append((rel, text))
    return out


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def scan(root: Path) -> tuple[list[Problem], int]:
    """Every problem under ``root`` and the number of citations of the design record checked."""
    design_path = root / DESIGN
    if not design_path.is_file():
        return [Problem(DESIGN, 0, "the design record is missing")], 0
    design = design_path.read_text(encoding="utf-8")
    anchors = anchors_of(design)
    problems, n_citations = [], 0
    for rel, text in text_files(root):
        for m in OUTSIDE.finditer(text):
            problems.append(Problem(rel, _line_of(text, m.start()),
                                    f"refers to '{m.group(0)}', which is not part of the repository"))
        for m in CITE.finditer(text):
            n_citations += 1
            cited = citation_text(text, m.end())
            for reason in unresolved(cited, anchors):
                problems.append(Problem(rel, _line_of(text, m.start()), f"{DESIGN} {cited.strip()!r}: {reason}"))
        if rel == DESIGN:  # the record's references to itself
            for lineno, line in enumerate(text.splitlines(), 1):
                if line.lstrip().startswith("#"):
                    continue
                for reason in unresolved(line, anchors, internal=True):
                    problems.append(Problem(rel, lineno, reason))
    return problems, n_citations


def entries(design: str, letter: str) -> dict[int, str]:
    """The body of each ``### A<n>`` (or ``F<n>``) entry, by number."""
    heads = [(int(m.group(1)), m.start(), m.end())
             for m in re.finditer(rf"^###[ \t]+{letter}(\d+)\b.*$", design, re.M)]
    bodies = {}
    for i, (n, _, end) in enumerate(heads):
        stop = heads[i + 1][1] if i + 1 < len(heads) else len(design)
        nxt = re.search(r"^#{1,3}[ \t]", design[end:stop], re.M)
        bodies[n] = design[end:end + nxt.start()] if nxt else design[end:stop]
    return bodies


# -- the scanner itself, on a synthetic repository ---------------------------------------------

SYNTHETIC_DESIGN = """# Design record
## 1 Signs
## 2 Plant
### 2.1 Equations
### 2.2 Parameters
## 7 Ambiguities
### A1 One
### A2 Two
## 8 Traps
### F1 First
See §2.1 and A2.
"""


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")


def test_the_scanner_accepts_resolving_citations_in_every_form(tmp_path):
    _write(tmp_path, {
        DESIGN: SYNTHETIC_DESIGN + "The paper's Sec. 5.4 is not ours.\n",
        "pkg/mod.py": (f'"""Signs per {D} §2.1 and ambiguity A2 (x = y).\n'
                       f"Recovered in ``{D}`` (§§1-2) and {D} §2.1-2.2.\n"
                       f"(``{D}``, section 8); {D}, trap F1; ({D} A1, A2)\n"
                       f'See {D} A1-A2.  Odd but unambiguous: ({D} 7)."""\n'),
        "data/v.json": f'{{"source": "split as recorded in {D} (§2.2)"}}\n',
        ".venv/lib/x.py": f"# {D} §99 is not scanned\n",
        "docs/paper/results.json": f'{{"note": "{D} A99, not scanned"}}\n',
    })
    problems, n = scan(tmp_path)
    assert problems == []
    assert n == 9


def test_the_scanner_reports_each_broken_reference_with_its_line(tmp_path):
    _write(tmp_path, {
        DESIGN: SYNTHETIC_DESIGN + "Also §3 and A7, which do not exist.\n",
        "pkg/mod.py": ("x = 1\n"
                       f"# {D} §2.3\n"
                       f"# {D} (§§1-3)\n"
                       f"# ({D} A3) and {D}, trap F2\n"
                       f"# as recorded in ``{D}``, D2\n"
                       "# see /work/" + "shared" + "/spec/x.md and " + "control_laws" + ".md\n"),
        "data/v.json": f'{{"source": "{D} (D4)"}}\n',
    })
    problems, _ = scan(tmp_path)
    got = sorted((p.path, p.line, p.reason.split(": ")[-1]) for p in problems)
    assert got == sorted([
        (DESIGN, 12, "section §3 does not exist"),
        (DESIGN, 12, "ambiguity A7 does not exist"),
        ("data/v.json", 1, "'D4' is not a kind of anchor of the design record (§x.y, An or trap Fn)"),
        ("pkg/mod.py", 2, "section §2.3 does not exist"),
        ("pkg/mod.py", 3, "section §3 does not exist"),
        ("pkg/mod.py", 4, "ambiguity A3 does not exist"),
        ("pkg/mod.py", 4, "trap F2 does not exist"),
        ("pkg/mod.py", 5, "'D2' is not a kind of anchor of the design record (§x.y, An or trap Fn)"),
        ("pkg/mod.py", 6, "refers to '" + "shared" + "/', which is not part of the repository"),
        ("pkg/mod.py", 6, "refers to '" + "control_laws" + ".md', which is not part of the repository"),
    ])


def test_a_missing_design_record_is_reported(tmp_path):
    _write(tmp_path, {"pkg/mod.py": f"# {D} §1\n"})
    problems, _ = scan(tmp_path)
    assert [p.reason for p in problems] == ["the design record is missing"]


# -- the repository ------------------------------------------------------------------------------

def test_every_citation_of_the_design_record_resolves_and_nothing_points_outside_the_repository():
    problems, n_citations = scan(REPO)
    assert not problems, "\n" + "\n".join(map(str, problems))
    assert n_citations >= 40  # the code cites the record about 50 times; a scan that finds none is broken


def test_the_design_record_is_numbered_without_gaps():
    design = (REPO / DESIGN).read_text(encoding="utf-8")
    a = anchors_of(design)
    assert a.ambiguities == frozenset(range(1, 21))
    assert a.traps == frozenset(range(1, max(a.traps) + 1))
    for s in a.sections:
        if "." in s:
            assert s.rsplit(".", 1)[0] in a.sections, f"§{s} has no parent section"
    assert {str(n) for n in range(1, 9)} <= a.sections


@pytest.mark.parametrize("letter, parts", [
    ("A", ("**Paper", "**Choice", "Why", "lternative")),
    ("F", ("**What happens", "**What we do")),
])
def test_every_entry_of_the_design_record_has_its_parts(letter, parts):
    bodies = entries((REPO / DESIGN).read_text(encoding="utf-8"), letter)
    assert bodies, f"no {letter} entries"
    missing = {f"{letter}{n}": [p for p in parts if p not in body] for n, body in bodies.items()}
    assert not {k: v for k, v in missing.items() if v}
