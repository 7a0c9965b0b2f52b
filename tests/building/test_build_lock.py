"""Two builds into one folder at once: the second waits for the first and finds the FMU up to date
(was: both found it missing and both built it, e.g. two iqv-cosim runs started together on a fresh clone)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.build.lock import LOCK_NAME, build_lock
from orchestrator.errors import OutputError

REPO = Path(__file__).resolve().parents[2]
DEADLINE = 300.0  # s: a bound for a stuck test, not a wait (every wait below is for an observable state)


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")


def _blocked_on(lock: Path) -> int:
    """How many lock requests wait on ``lock`` (the ``->`` lines of /proc/locks with its inode)."""
    inode = f":{lock.stat().st_ino} "
    with open("/proc/locks") as fh:
        return sum(1 for line in fh if "->" in line and inode in line)


@pytest.mark.skipif(not Path("/proc/locks").is_file(), reason="needs /proc/locks to see a waiting build")
def test_builds_started_together_build_once(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from pathlib import Path; from orchestrator.build.lock import build_lock\n"
         f"with build_lock(Path({str(tmp_path)!r})):\n    print('held', flush=True); sys.stdin.readline()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=_env(), cwd=REPO)
    builders: list[subprocess.Popen] = []
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        builders = [subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "build", "cranger_sym", "--dest",
                                      str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=_env(), cwd=REPO) for _ in range(2)]
        t0 = time.monotonic()
        while _blocked_on(tmp_path / LOCK_NAME) < 2:  # both builders are waiting for the lock
            assert all(b.poll() is None for b in builders), [b.communicate() for b in builders]
            assert time.monotonic() - t0 < DEADLINE, "the builders never waited for the lock"
            time.sleep(0.05)
        assert not (tmp_path / "cranger_sym.fmu").exists()
        assert holder.stdin is not None
        holder.stdin.write("\n")
        holder.stdin.flush()
        outs = [b.communicate(timeout=DEADLINE) for b in builders]
    finally:
        for p in (holder, *builders):
            if p.poll() is None:
                p.kill()
            p.wait()
    assert [b.returncode for b in builders] == [0, 0], outs
    lines = sorted(out.strip().splitlines()[-1].split(": ", 1)[1] for out, _ in outs)
    assert lines[0].startswith("built in") and lines[1] == "up to date", outs


def test_the_lock_refuses_a_link(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / LOCK_NAME).symlink_to(tmp_path / "elsewhere")
    with pytest.raises(OutputError, match="symbolic link"):
        with build_lock(other):
            pass
    assert not (tmp_path / "elsewhere").exists()


def test_the_lock_is_reentrant_also_under_another_name_of_the_folder(tmp_path):
    # a nested build (one that builds what it needs first), also through another spelling of the folder (a
    # link to it), re-enters; it does not wait for itself.  In a child process, so that a regression fails by
    # its timeout instead of hanging the suite
    real = tmp_path / "fmus"
    real.mkdir()
    (tmp_path / "link").symlink_to(real, target_is_directory=True)
    code = ("from pathlib import Path; from orchestrator.build.lock import build_lock\n"
            f"with build_lock(Path({str(real)!r})), build_lock(Path({str(real)!r})):\n"
            f"    with build_lock(Path({str(tmp_path / 'link')!r})):\n"
            "        print('re-entered')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), cwd=REPO,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "re-entered", res.stderr
