"""Load possibly hostile FMUs in a fresh interpreter (tests/helpers.py::probe), so that a crash stays here.

Usage: echo '[<function>, {...kwargs}]' | python hostile_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import traceback
from pathlib import Path

from orchestrator.cosim.master import CoSimulation
from orchestrator.errors import IqvError


def load(components: dict, tmp: str, env: dict | None = None) -> dict:
    """Build a CoSimulation of ``components`` with extraction folders under ``tmp``/extract.

    Returns what a user would see (the error's class and text) and what was left behind: the working
    directory, the folders left in ``tmp``/extract, and every library from ``tmp`` still mapped.
    """
    extract = Path(tmp) / "extract"
    extract.mkdir(parents=True, exist_ok=True)
    tempfile.tempdir = str(extract)
    os.environ.update(env or {})
    cwd = os.getcwd()
    kind, message = "", ""
    try:
        cosim = CoSimulation(components, connections=[])  # loading is what is tested, not the wiring
    except IqvError as exc:
        kind, message = "IqvError", str(exc)
    except Exception as exc:  # noqa: BLE001  (what today's code lets through)
        kind, message = type(exc).__name__, traceback.format_exc()
    else:
        cosim.close()
    with open("/proc/self/maps") as f:
        mapped = sorted({line.split()[-1] for line in f if tmp in line})
    return {"kind": kind, "message": message, "cwd_unchanged": os.getcwd() == cwd, "cwd": os.getcwd(),
            "left_in_tmp": sorted(os.listdir(extract)), "mapped": mapped}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)  # see orchestrator.interrupt.exit_process
