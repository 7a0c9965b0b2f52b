"""The run folder: what a run leaves on disk, written so that it can be trusted.

Output folder contents:

``timeseries.csv``  every recorded variable (``component.variable``) at every t_k
``metrics.json``    the indices of :mod:`orchestrator.metrics`, ``complete`` and ``error``
``manifest.json``   package versions, the exact command, FMUs (with build hashes),
                    parameters, step size, ordering, start and end time of the run
``fig_*.png``       the paper's panels (a)-(f) and ``overview.png``
``INCOMPLETE``      only when the run stopped early: the reason (the files above then
                    hold the rows up to the failure)

An existing, non-empty output folder is never overwritten unless asked.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ScenarioError

if TYPE_CHECKING:
    from .run import RunOutcome


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("iqv-cosim", "fmpy", "pythonfmu", "numpy", "scipy", "matplotlib", "libcosimpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def prepare_out_dir(out_dir: Path, overwrite: bool) -> bool:
    """Make sure ``out_dir`` can take a run; returns True if this call created it."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(f"output folder {out_dir} is a file; choose another --out")
    if out_dir.exists() and any(out_dir.iterdir()) and not overwrite:
        raise ScenarioError(f"output folder {out_dir} exists and is not empty; "
                            "choose another --out or pass --overwrite")
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(f"cannot create output folder {out_dir}: {exc.strerror or exc}") from None
    (out_dir / "INCOMPLETE").unlink(missing_ok=True)
    return created


def remove_if_empty(out_dir: Path | None, created: bool) -> None:
    """A run that failed before it started leaves no empty folder behind."""
    if out_dir is not None and created and out_dir.is_dir() and not any(out_dir.iterdir()):
        out_dir.rmdir()


def write_outputs(o: RunOutcome, plots: bool, command: list[str] | None) -> None:
    out = o.out_dir
    assert out is not None
    r = o.result
    with open(out / "timeseries.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *r.columns])
        for t, row in zip(r.time, r.values):
            w.writerow([repr(float(t)), *(repr(float(v)) for v in row)])
    (out / "metrics.json").write_text(json.dumps(jsonable(o.metrics), indent=1) + "\n")
    manifest = {
        "command": command if command is not None else sys.argv,
        "scenario": jsonable(o.info.get("scenario")),
        "fmus": {k: {"path": v, "version": o.info.get("builds", {}).get(k)} for k, v in o.info["paths"].items()},
        "connections": [str(c) for c in r.connections],
        "unconnected_inputs": r.unconnected,
        "settings": jsonable(r.settings),
        "derived": jsonable({k: v for k, v in o.info.items() if k not in ("paths", "scenario")}),
        "versions": versions(),
        "complete": r.complete,
        "error": r.error,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    if not r.complete:
        (out / "INCOMPLETE").write_text(f"run stopped at t = {o.metrics['t_end']} s: {r.error}\n")
    if plots and len(r.time) >= 2 and all(k in o.data for k in ("x", "x_d", "tau_u_applied", "u")):
        from .plots import plot_panels

        title = o.info.get("title", "")
        if not r.complete:
            title += " (INCOMPLETE)"
        plot_panels(o.data, out, title, o.info["limits"]["tau_u_max"], o.info["limits"]["tau_r_max"])


def jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj
