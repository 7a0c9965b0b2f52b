"""Files a user hands us (scenario JSON, mapping, campaign TOML, system structure): read bounded and strictly.

Every reader here turns what can go wrong with such a file into one :class:`~orchestrator.errors.ScenarioError`
line that names the file: it does not exist or is not a regular file, it is larger than the limit (a FIFO or
``/dev/zero`` would otherwise be read until the memory runs out; ``stat`` reports 0 bytes for both), it is not
UTF-8, it nests deeper than the parser's recursion allows, or a JSON object repeats a key (``json`` would keep
the last one silently).
"""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any

from .errors import ScenarioError

#: the largest scenario, mapping or campaign file we read [bytes]; real ones are a few kB
MAX_USER_FILE_BYTES = 4 * 2**20


def read_user_bytes(path: str | Path, what: str, max_bytes: int = MAX_USER_FILE_BYTES) -> bytes:
    """The bytes of ``path`` (``what`` names it in messages), at most ``max_bytes`` of them.

    Raises
    ------
    ScenarioError
        No such file, not a regular file, unreadable, or larger than ``max_bytes``.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError as exc:
        raise ScenarioError(f"{what} {p}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise ScenarioError(f"{what} {p}: is a folder, not a file")
    if not stat.S_ISREG(mode):
        raise ScenarioError(f"{what} {p}: not a regular file (a device, FIFO or socket is not read)")
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ScenarioError(f"{what} {p}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise ScenarioError(f"{what} {p}: larger than the {max_bytes / 2**20:g} MiB such a file may have")
    return data


def read_user_text(path: str | Path, what: str, max_bytes: int = MAX_USER_FILE_BYTES) -> str:
    """:func:`read_user_bytes` decoded as UTF-8 (a leading BOM is dropped)."""
    data = read_user_bytes(path, what, max_bytes)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{what} {path}: not UTF-8 text (byte {exc.start}: {data[exc.start:exc.start + 1]!r})") \
            from None


def _no_duplicate_keys(where: str):
    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise ScenarioError(f"{where}: key {key!r} given twice")
            out[key] = value
        return out
    return hook


def parse_user_json(text: str, where: str) -> Any:
    """JSON with repeated keys refused and ``NaN``/``Infinity`` refused (they are not JSON)."""
    def constant(name: str) -> Any:
        raise ScenarioError(f"{where}: {name} is not a JSON number; give a finite number")
    try:
        return json.loads(text, object_pairs_hook=_no_duplicate_keys(where), parse_constant=constant)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise ScenarioError(f"{where}: nested too deeply to be a scenario") from None


def load_user_json(path: str | Path, what: str) -> Any:
    """Read and parse a JSON file a user gives (:func:`read_user_text`, :func:`parse_user_json`)."""
    return parse_user_json(read_user_text(path, what), f"{what} {path}")
