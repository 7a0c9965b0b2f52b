"""``iqv-sweep``: run a campaign (placeholder until the campaign engine lands)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("iqv-sweep: error: the campaign engine is not built yet", file=sys.stderr)
    return 2


def entry() -> None:
    sys.exit(main())
