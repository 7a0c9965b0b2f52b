"""The command-line parser of every console script: a usage error is one line, no option is abbreviated,
and a mode is a subcommand (its older option spelling kept)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any, NamedTuple, NoReturn


class OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (``prog: error: ... (see prog --help)``), exit status 2.

    Abbreviations are off (``allow_abbrev=False``): ``--h 0`` would otherwise run ``--help`` and ``--overw``
    would be taken for ``--overwrite``.  Every parser with ``--help`` also takes ``--debug``, read by the
    error tail of :func:`orchestrator.cli.guarded` (a parser used only as a parent has neither).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        if self.add_help:
            self.add_argument("--debug", action="store_true",
                              help="print the traceback of an unexpected error (also: IQV_DEBUG=1)")

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Subcommand(NamedTuple):
    """A mode of a command, given as its first word (``iqv-cosim explain``); ``flag`` is its older spelling."""

    name: str
    flag: str
    takes_value: bool
    doc: str


def expand_subcommand(argv: Sequence[str], subcommands: Sequence[Subcommand]) -> list[str]:
    """``["list-params", "cranger.fmu", ...]`` -> ``["--list-params", "cranger.fmu", ...]``.

    A subcommand is the first word of the command line; the rest is parsed as before.  The flag form
    (``--list-params FMU``) stays, so both spellings are one code path.
    """
    argv = list(argv)
    for sub in subcommands:
        if argv[:1] == [sub.name]:
            return [sub.flag, *argv[1:]]  # a missing value is then argparse's one-line refusal
    return argv


def subcommand_help(prog: str, subcommands: Sequence[Subcommand]) -> str:
    """The ``--help`` lines that list a command's subcommands."""
    width = max(len(s.name) + (5 if s.takes_value else 0) for s in subcommands) + 2
    lines = [f"{prog} SUBCOMMAND (the first word; each is also an option of the same name):"]
    for s in subcommands:
        lines.append(f"  {(s.name + (' ARG' if s.takes_value else '')):<{width}} {s.doc} (= {s.flag})")
    return "\n".join(lines)
