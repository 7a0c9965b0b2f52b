"""Test helpers: run FMU code in a fresh interpreter, so that a crash or a module clash stays there."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

REPO = Path(__file__).resolve().parents[1]
PROBES = Path(__file__).resolve().parent / "probes"
PAPER = json.loads((REPO / "orchestrator" / "paper" / "data" / "paper_results.json").read_text())


def reference_fmus() -> Path | None:
    """The Modelica Association's Reference FMUs (``fmi2/``, ``fmi3/``): ``$IQV_REFERENCE_FMUS`` or
    ``../shared/third_party/reference-fmus`` beside the repository; None where they are absent."""
    env = os.environ.get("IQV_REFERENCE_FMUS")
    folder = Path(env) if env else REPO.parent / "shared" / "third_party" / "reference-fmus"
    return folder if (folder / "fmi2").is_dir() or (folder / "fmi3").is_dir() else None


#: the reason of a test skipped because the Reference FMUs are absent
NO_REFERENCE_FMUS = "the Reference FMUs are not in ../shared/third_party/reference-fmus beside the repository " \
                    "(or $IQV_REFERENCE_FMUS)"


def probe(script: str, *args: Any, timeout: float = 600) -> Any:
    """Run ``tests/probes/<script>.py`` with JSON arguments on stdin; return what it printed as JSON.

    The probe prints one line ``@@RESULT@@<json>``; a non-zero exit or a missing
    result fails with the probe's stderr.
    """
    cmd = [sys.executable, str(PROBES / f"{script}.py")]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    res = subprocess.run(cmd, input=json.dumps(list(args)), capture_output=True, text=True,
                         timeout=timeout, env=env, cwd=REPO)
    for line in res.stdout.splitlines():
        if line.startswith("@@RESULT@@"):
            if res.returncode != 0:
                raise AssertionError(f"probe {script} exited {res.returncode}:\n{res.stderr[-3000:]}")
            return json.loads(line[len("@@RESULT@@"):])
    raise AssertionError(f"probe {script} gave no result (rc {res.returncode}):\n"
                         f"{res.stdout[-2000:]}\n{res.stderr[-3000:]}")


def assert_valid_with_units(path: Path) -> Any:
    """``fmpy validate`` finds nothing; every variable has a description, every Real a defined unit.

    Returns the parsed model description (an ElementTree root).
    """
    import zipfile
    from xml.etree import ElementTree

    from fmpy.validation import validate_fmu

    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    defined = {u.get("name") for u in root.iter("Unit")}
    for sv in root.iter("ScalarVariable"):
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in defined, sv.get("name")
    return root


def run_cli(*args: str, timeout: float = 600, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run a console entry point module (``python -m ...``) in a subprocess."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=cwd or REPO)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A ``timeseries.csv`` as columns of floats."""
    import csv

    import numpy as np

    with open(path) as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {h: data[:, i] for i, h in enumerate(rows[0])}


def crosscheck(task: str, **kwargs) -> dict:
    """``interop.crosscheck.<task>`` in a fresh interpreter (the FMU runs there, not in pytest)."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-m", "interop.crosscheck"], input=json.dumps({"task": task, **kwargs}),
                         capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    for line in res.stdout.splitlines():
        if line.startswith("@@RESULT@@"):
            assert res.returncode == 0, res.stderr[-3000:]
            return json.loads(line[len("@@RESULT@@"):])
    raise AssertionError(f"crosscheck {task}: no result (rc {res.returncode}):\n{res.stderr[-3000:]}")


#: the longest any test waits for a state it observes (a safety net against a hang, never a delay)
WAIT_CAP_S = 600.0


def wait_for(predicate: Any, proc: subprocess.Popen | None = None, what: str = "the expected state",
             poll_s: float = 0.02) -> None:
    """Poll ``predicate()`` until it is true, however long a loaded machine takes (capped at WAIT_CAP_S).

    With ``proc``, a process that exits first fails the wait with its stderr (the state can no longer come).
    """
    import time

    deadline = time.monotonic() + WAIT_CAP_S
    while not predicate():
        if proc is not None and proc.poll() is not None:
            err = proc.stderr.read() if proc.stderr is not None else ""
            raise AssertionError(f"the process ended (rc {proc.returncode}) before {what}:\n{err[-3000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not come within {WAIT_CAP_S:g} s")
        time.sleep(poll_s)


def descendants(pid: int) -> list[int]:
    """The process ids of every descendant of ``pid`` (none if it is gone)."""
    import psutil

    try:
        return [p.pid for p in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def wait_gone(pids: list[int]) -> list[int]:
    """Wait until the processes ``pids`` have exited (zombies count as gone); return those still running."""
    import psutil

    def running(pid: int) -> bool:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    procs = []
    for pid in pids:
        try:
            procs.append(psutil.Process(pid))
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(procs, timeout=WAIT_CAP_S)
    return [pid for pid in pids if running(pid)]


class Terminal:
    """A command whose stderr (and stdout, unless given) is a pseudo-terminal, as a shell gives it; read in a thread.

    ``iqv-cosim`` shows its progress line only on a terminal, so ``wait_text("t = ")`` observes that the
    run is stepping.  ``lines()`` are the output's lines without the progress line's carriage-return updates.
    """

    def __init__(self, cmd: list[str], **popen: Any) -> None:
        import pty
        import threading

        master, slave = pty.openpty()
        stdout = popen.pop("stdout", slave)  # e.g. DEVNULL: only stderr on the terminal
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=stdout, stderr=slave, **popen)
        os.close(slave)
        self._fd, self._chunks = master, []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self._fd, 4096)
            except OSError:  # EIO: the other side is closed
                break
            if not chunk:
                break
            self._chunks.append(chunk)

    @property
    def text(self) -> str:
        return b"".join(self._chunks).decode(errors="replace")

    def wait_text(self, needle: str) -> None:
        """Wait until the output contains ``needle`` (the process exiting first fails)."""
        wait_for(lambda: needle in self.text, self.proc, f"{needle!r} on the terminal")

    def finish(self) -> tuple[int, list[str]]:
        """Wait for the exit; the status and the output's lines (progress updates left out)."""
        status = self.proc.wait(timeout=WAIT_CAP_S)
        self._reader.join(timeout=WAIT_CAP_S)
        os.close(self._fd)
        lines = [ln.rsplit("\r", 1)[-1] for ln in self.text.replace("\r\n", "\n").split("\n")]
        return status, [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("t = ")]
