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
