"""The public API has numpydoc docstrings: every function and class of the front door (``orchestrator._PUBLIC``).

Each docstring must have

* a one-line summary (the first line, followed by a blank line or nothing);
* for a function: a ``Parameters`` section that names every parameter of its signature (``a, b : float``
  names two), each entry with a type after `` : ``, and no name that the signature lacks; a ``Returns``
  section when its return annotation is not ``None``;
* for a class: every parameter of its constructor under ``Parameters`` or ``Attributes`` (a dataclass
  documents its fields as attributes); what ``Parameters`` names must be in the constructor.

The checker is exercised on small functions and classes with a missing, a stale and an untyped entry
first, so that each kind of failure is shown to be caught.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import pytest

import orchestrator

#: public names that are data, not functions or classes (no docstring of their own)
DATA_NAMES = {"__version__"}


def sections(doc: str) -> dict[str, list[str]]:
    """The numpydoc sections of a cleaned docstring: title -> the lines under its underline."""
    lines = doc.splitlines()
    out: dict[str, list[str]] = {}
    current: list[str] | None = None
    i = 0
    while i < len(lines):
        title, under = lines[i], lines[i + 1] if i + 1 < len(lines) else ""
        if (title.strip() and not title.startswith(" ") and len(under.strip()) >= 3
                and set(under.strip()) == {"-"} and not under.startswith(" ")):
            current = out.setdefault(title.strip(), [])
            i += 2
            continue
        if current is not None:
            current.append(lines[i])
        i += 1
    return out


def entries(lines: list[str]) -> list[tuple[list[str], str]]:
    """The entries of a Parameters/Attributes/Returns section: (names, type) per unindented line."""
    out = []
    for line in lines:
        if not line.strip() or line.startswith(" "):
            continue
        names, sep, typ = line.partition(" : ")
        out.append(([n.strip().lstrip("*") for n in names.split(",") if n.strip()], typ.strip() if sep else ""))
    return out


def _signature(obj: Any) -> inspect.Signature | None:
    try:
        return inspect.signature(obj)
    except (TypeError, ValueError):  # e.g. an exception class with Exception's constructor
        return None


def _params(sig: inspect.Signature | None) -> list[str]:
    return [] if sig is None else [n for n in sig.parameters if n not in ("self", "cls")]


def problems(obj: Any) -> list[str]:
    """What the docstring of the function or class ``obj`` lacks (an empty list: nothing)."""
    doc = inspect.getdoc(obj)
    if not doc or not doc.strip():
        return ["no docstring"]
    out = []
    lines = doc.splitlines()
    if not lines[0].strip() or (len(lines) > 1 and lines[1].strip()):
        out.append("the summary is not one line followed by a blank line")
    secs = sections(doc)
    sig = _signature(obj)
    params = _params(sig)
    documented = {"Parameters": entries(secs.get("Parameters", [])),
                  "Attributes": entries(secs.get("Attributes", [])),
                  "Returns": entries(secs.get("Returns", []))}
    for title, items in documented.items():
        for names, typ in items:
            if not typ and title != "Returns" or not names:
                out.append(f"{title} entry {', '.join(names) or '?'} has no ' : type'")
    named = {n for names, _ in documented["Parameters"] for n in names}
    stale = sorted(named - set(params))
    if stale:
        out.append(f"Parameters names {', '.join(stale)}, not in the signature")
    if inspect.isclass(obj):
        named |= {n for names, _ in documented["Attributes"] for n in names}
        missing = [p for p in params if p not in named]
        if missing:
            out.append(f"constructor parameter(s) {', '.join(missing)} under neither Parameters nor Attributes")
        return out
    missing = [p for p in params if p not in named]
    if missing:
        out.append(f"parameter(s) {', '.join(missing)} not under Parameters")
    ret = sig.return_annotation if sig is not None else inspect.Signature.empty
    if ret is inspect.Signature.empty:
        out.append("no return annotation")
    elif ret not in (None, "None") and not documented["Returns"]:
        out.append(f"returns {ret} but has no Returns section")
    return out


def public_api() -> list[tuple[str, Any]]:
    """(name, object) of every function and class of the front door."""
    out = []
    for name in sorted(orchestrator._PUBLIC):
        obj = getattr(orchestrator, name)
        if name in DATA_NAMES:
            continue
        assert inspect.isclass(obj) or inspect.isfunction(inspect.unwrap(obj)), (
            f"orchestrator.{name} is neither a function nor a class: list it in DATA_NAMES if it is data")
        out.append((name, obj))
    return out


# -- the checker, on examples that must fail ----------------------------------------------------------

def _good(a: int, b: float = 1.0, *args: Any, **kwargs: Any) -> float:
    """Add.

    Parameters
    ----------
    a, b : float
        The numbers [m].
    *args, **kwargs : Any
        Ignored.

    Returns
    -------
    float
        a + b [m].
    """
    return a + b


def _missing_parameter(a: int, b: float) -> float:
    """Add.

    Parameters
    ----------
    a : int
        A number.

    Returns
    -------
    float
        The sum.
    """
    return a + b


def _stale_parameter(a: int) -> None:
    """Nothing.

    Parameters
    ----------
    a, gone : int
        Numbers.
    """


def _untyped_entry(a: int) -> None:
    """Nothing.

    Parameters
    ----------
    a
        A number.
    """


def _no_returns(a: int) -> int:
    """Twice ``a``.

    Parameters
    ----------
    a : int
        A number.
    """
    return 2 * a


def _two_line_summary() -> None:
    """A summary that goes on
    to a second line."""


def _undocumented() -> None:
    pass


@dataclasses.dataclass
class _GoodRecord:
    """A record.

    Attributes
    ----------
    x, y : float
        Position [m].
    """

    x: float
    y: float


@dataclasses.dataclass
class _RecordMissingField:
    """A record.

    Attributes
    ----------
    x : float
        Position [m].
    """

    x: float
    y: float


@pytest.mark.parametrize("fn, words", [
    (_missing_parameter, "parameter(s) b not under Parameters"),
    (_stale_parameter, "Parameters names gone, not in the signature"),
    (_untyped_entry, "Parameters entry a has no ' : type'"),
    (_no_returns, "returns int but has no Returns section"),
    (_two_line_summary, "the summary is not one line"),
    (_undocumented, "no docstring"),
    (_RecordMissingField, "constructor parameter(s) y under neither Parameters nor Attributes"),
])
def test_the_checker_catches_each_kind_of_gap(fn, words):
    found = problems(fn)
    assert any(words in p for p in found), found


def test_the_checker_passes_complete_docstrings():
    assert problems(_good) == []
    assert problems(_GoodRecord) == []


# -- the public API ---------------------------------------------------------------------------------

def test_the_front_door_lists_functions_and_classes():
    api = dict(public_api())
    assert len(api) >= 25 and {"run_scenario", "Scenario", "CoSimulation", "run_campaign"} <= set(api)


@pytest.mark.parametrize("name, obj", public_api(), ids=[n for n, _ in public_api()])
def test_public_docstring_is_numpydoc(name, obj):
    assert problems(obj) == [], f"orchestrator.{name}: {problems(obj)}"
