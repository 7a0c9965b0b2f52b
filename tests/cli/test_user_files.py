"""Files a user hands ``iqv-cosim`` (scenario, mapping, system structure): bounded, strict, one line each.

Each case failed on the old code: /dev/zero was read until the memory ran out (``stat`` says 0 bytes), a FIFO
blocked forever, deep nesting was a RecursionError traceback, non-UTF-8 a UnicodeDecodeError traceback not
naming the file, and a repeated key or ``NaN`` was taken silently.
"""

from __future__ import annotations

import os

import pytest
from helpers import run_cli

from orchestrator.errors import ScenarioError
from orchestrator.user_files import MAX_USER_FILE_BYTES, load_user_json, read_user_text


def one_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


@pytest.mark.parametrize("content, words", [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    (b'{"t_final": 5, "h": 0.05}\xff'.decode("latin-1"), "not UTF-8"),
    ('{"t_final": 5, "t_final": 7}', "key 't_final' given twice"),
    ('{"t_final": NaN}', "NaN is not a JSON number"),
    ('{"t_final": 5,', "not valid JSON"),
])
def test_bad_scenario_files_are_one_line_naming_the_file(tmp_path, content, words):
    path = tmp_path / "sc.json"
    path.write_bytes(content.encode("latin-1") if "not UTF-8" == words else content.encode())
    line = one_line(run_cli("-m", "orchestrator.cli", "cosim", "--scenario", str(path), "--out", str(tmp_path / "o")))
    assert words in line and str(path) in line, line
    assert not (tmp_path / "o").exists()


def test_devices_fifos_and_huge_files_are_refused_without_reading_them(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)                       # opening it would block until a writer comes: never opened
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.truncate(MAX_USER_FILE_BYTES + 1)
    for path, words in ((fifo, "not a regular file"), ("/dev/zero", "not a regular file"),
                        (big, "larger than the 4 MiB"), (tmp_path, "is a folder"),
                        (tmp_path / "missing.json", "No such file")):
        line = one_line(run_cli("-m", "orchestrator.cli", "cosim", "--scenario", str(path),
                                "--out", str(tmp_path / "o"),
                                timeout=60))
        assert words in line, (path, line)
    for flag in ("--map", "--system"):
        line = one_line(run_cli("-m", "orchestrator.cli", "cosim", flag, "/dev/zero", "--out", str(tmp_path / "o"),
                                timeout=60))
        assert "not a regular file" in line, (flag, line)


def test_the_readers_accept_what_they_should(tmp_path):
    path = tmp_path / "ok.json"
    path.write_bytes(b'\xef\xbb\xbf{"t_final": 5, "x0": [0.7, 0.7, 0.5, 0, 0, 0], "nested": {"a": 1}}')  # with BOM
    assert load_user_json(path, "scenario file") == {"t_final": 5, "x0": [0.7, 0.7, 0.5, 0, 0, 0],
                                                     "nested": {"a": 1}}
    assert read_user_text(path, "f", max_bytes=path.stat().st_size).startswith("{")
    with pytest.raises(ScenarioError, match="larger than"):
        read_user_text(path, "f", max_bytes=path.stat().st_size - 1)


def test_campaign_files_are_read_the_same_way(tmp_path):
    fifo = tmp_path / "c.toml"
    os.mkfifo(fifo)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'x = "\xff"\n')
    for path, words in ((fifo, "not a regular file"), (deep, "nested too deeply"), (bad, "not UTF-8")):
        res = run_cli("-m", "orchestrator.cli", "sweep", str(path), "--dry-run", "--out", str(tmp_path / "o"),
                      timeout=60)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.returncode == 1 and len(lines) == 1 and words in lines[0] and str(path) in lines[0], res.stderr
