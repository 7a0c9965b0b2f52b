""""Did you mean ...?": the known names nearest to a misspelt one, a difference of case first."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def near_names(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` names of ``known`` close to ``name``: case-insensitive equals first (``K`` -> ``k``), then
    :func:`difflib.get_close_matches` on the lower-cased names."""
    known = list(dict.fromkeys(known))
    same = [k for k in known if k.lower() == name.lower() and k != name]
    lower: dict[str, str] = {}
    for k in known:
        lower.setdefault(k.lower(), k)
    close = [lower[m] for m in difflib.get_close_matches(name.lower(), list(lower), n=n)]
    return list(dict.fromkeys(same + close))[:n]
