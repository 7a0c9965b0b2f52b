"""Helpers of the red-team tests: run the real console tools in subprocesses, read their one line."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from helpers import REPO

PY = sys.executable


def env(tmp: Path, **extra: str) -> dict[str, str]:
    """The tools' environment: our package on the path, a private TMPDIR (``tmp/tmp``) to check for leftovers."""
    (tmp / "tmp").mkdir(parents=True, exist_ok=True)
    return dict(os.environ, PYTHONPATH=f"{REPO / 'tests'}:{REPO}", MPLBACKEND="Agg", TMPDIR=str(tmp / "tmp"),
                **extra)


def sweep_cmd(*args: str) -> list[str]:
    return [PY, "-m", "orchestrator.cli", "sweep", *args]


def cosim_cmd(*args: str) -> list[str]:
    return [PY, "-m", "orchestrator.cli", "cosim", *args]


def entry_cmd(tool: str, hook: str, *args: str) -> list[str]:
    """``tool`` (iqv_sweep, iqv_cosim) through its console-script entry (orchestrator/cli/__init__.py), with ``hook``
    (Python code) run first in the main process: it may patch a function to send a signal at a chosen phase."""
    code = ("import sys\nif __name__ == '__main__':\n"
            + "".join(f"    {line}\n" for line in hook.splitlines())
            + f"    sys.argv = ['{tool.replace('_', '-')}'] + sys.argv[1:]\n"
            + f"    from orchestrator.cli import {tool}\n    {tool}()\n")
    return [PY, "-c", code, *args]


def run(cmd: Sequence[str], tmp: Path, timeout: float = 120, preexec: Callable[[], None] | None = None,
        **extra_env: str) -> subprocess.CompletedProcess:
    """Run ``cmd``; a process still running after ``timeout`` is killed and reported as rc None."""
    proc = subprocess.Popen(list(cmd), env=env(tmp, **extra_env), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp, preexec_fn=preexec, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        rc = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        rc = None
        err += f"\n[red-team: still running after {timeout} s, killed]"
    return subprocess.CompletedProcess(list(cmd), rc, out, err)


def lines(res: subprocess.CompletedProcess) -> list[str]:
    return res.stderr.strip().splitlines()


def assert_one_line(res: subprocess.CompletedProcess, rc: int, prefix: str, *says: str,
                    hide: Path | None = None) -> str:
    """Exit status ``rc`` and exactly one stderr line, starting with ``prefix`` and holding every ``says``
    (looked for with the path ``hide`` taken out: a test's tmp_path holds the words of its name)."""
    got = lines(res)
    assert res.returncode == rc and len(got) == 1, \
        f"rc {res.returncode} (want {rc}), {len(got)} stderr line(s) (want 1):\n{res.stderr[-3000:]}"
    assert got[0].startswith(prefix), got[0]
    text = got[0].replace(str(hide), "") if hide is not None else got[0]
    for s in says:
        assert s.lower() in text.lower(), f"{s!r} not in: {got[0]}"
    return got[0]


def limit_file_size(nbytes: int) -> Callable[[], None]:
    """A preexec function: files beyond ``nbytes`` fail with EFBIG, as on a full disk."""
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return apply


def limit_address_space(nbytes: int) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (nbytes, nbytes))
    return apply


def wait_for(cond: Callable[[], bool], timeout: float, proc: subprocess.Popen | None = None,
             what: str = "the condition") -> None:
    """Poll ``cond`` (every 50 ms) until it holds; fail after ``timeout`` s or when ``proc`` has ended."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended (rc {proc.returncode}) before {what}")
        time.sleep(0.05)
    raise AssertionError(f"{what} did not happen within {timeout} s")


def tree(path: Path) -> list[str]:
    """Every entry under ``path`` (relative), sorted: what a leftover check compares."""
    return sorted(str(p.relative_to(path)) for p in path.rglob("*")) if path.exists() else []
