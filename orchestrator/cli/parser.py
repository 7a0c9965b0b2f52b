"""The command-line parser of every console script: a usage error is one line, and no option is abbreviated."""

from __future__ import annotations

import argparse
from typing import Any, NoReturn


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
