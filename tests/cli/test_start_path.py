"""One start path for every command: ``python -m orchestrator.cli CMD``, one error tail, --debug, subcommands."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers import REPO, run_cli

PLANTED_BUG = """
import sys
import orchestrator.cli.cosim as cosim
def broken(*args, **kwargs):
    raise KeyError("a bug of ours")
cosim._main = broken
from orchestrator.cli import launch
launch("cosim")
"""


def _planted(*args: str, **env: str) -> subprocess.CompletedProcess:
    """iqv-cosim's real start path with a programming error planted in its body."""
    return subprocess.run([sys.executable, "-c", PLANTED_BUG, *args], capture_output=True, text=True, cwd=REPO,
                          env=dict(os.environ, PYTHONPATH=str(REPO), **env), timeout=120)


def test_an_unexpected_error_is_one_line_naming_it_and_debug_shows_its_traceback():
    res = _planted("--t-final", "1")
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1 and len(lines) == 1, res.stderr
    assert lines[0].startswith("iqv-cosim: internal error: KeyError: 'a bug of ours'") and "--debug" in lines[0]
    for res in (_planted("--t-final", "1", "--debug"), _planted("--t-final", "1", IQV_DEBUG="1")):
        assert res.returncode == 1 and "Traceback (most recent call last)" in res.stderr, res.stderr
        assert "in broken" in res.stderr and res.stderr.strip().splitlines()[-1].startswith("iqv-cosim: internal")


def test_python_m_orchestrator_cli_needs_a_command():
    res = run_cli("-m", "orchestrator.cli")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "cosim, build, paper, sweep" in res.stderr


@pytest.mark.parametrize("command, args, status", [
    ("cosim", ["--t-final", "-1"], 1),        # a value that cannot be used
    ("build", ["titanic"], 1),                # (iqv-build used to exit 2 here)
    ("sweep", ["--vary", "x0.psi=0,1", "--t-final", "5", "--out", "D", "--bogus"], 2),   # a malformed line
    ("paper", ["--workers", "0"], 1),
    ("cosim", ["--bogus"], 2),
])
def test_every_command_has_the_same_exit_status_policy(tmp_path, command, args, status):
    res = run_cli("-m", "orchestrator.cli", command, *args, cwd=tmp_path)
    assert res.returncode == status, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"iqv-{command}: error: "), res.stderr


def test_a_subcommand_and_its_flag_are_the_same_mode(fmus):
    for words in (["explain"], ["--explain"]):
        res = run_cli("-m", "orchestrator.cli", "cosim", *words)
        assert res.returncode == 0 and res.stdout.startswith("Glossary of the summary"), res.stderr
    a = run_cli("-m", "orchestrator.cli", "cosim", "list-params", "reference.fmu")
    b = run_cli("-m", "orchestrator.cli", "cosim", "--list-params", "reference.fmu")
    assert a.returncode == b.returncode == 0 and a.stdout == b.stdout and "trajectory" in a.stdout
    missing = run_cli("-m", "orchestrator.cli", "cosim", "list-params")
    assert missing.returncode == 2 and "--list-params: expected one argument" in missing.stderr


def test_iqv_paper_report_subcommand_is_report_only(tmp_path):
    res = run_cli("-m", "orchestrator.cli", "paper", "report", "--out", str(tmp_path / "none"))
    assert res.returncode == 1 and "does not exist; run without --report-only first" in res.stderr, res.stderr
