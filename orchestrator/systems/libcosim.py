"""Run a system-structure file under libcosim (the Open Simulation Platform's master, via libcosimpy).

libcosim steps all simulators on the values exchanged at t_k and then transfers
the connections (a Jacobi scheme), so its result is compared with our master's
``jacobi`` ordering.  It reads the FMUs, connections, initial values and step
size from the ``OspSystemStructure.xml`` or ``SystemStructure.ssd`` that
:mod:`orchestrator.systems.structure` writes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..fmu import FmuError


def run_libcosim(system_file: str | Path, n_steps: int,
                 record: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
    """Step the system ``n_steps`` times; return ``{"time": ..., "comp.var": ...}`` after each step.

    The rows are the values after steps 1..n (libcosim's observers hold no value
    before the first step).
    """
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:  # pragma: no cover - libcosimpy is a test dependency
        raise FmuError(f"libcosimpy is not installed ({exc}); pip install libcosimpy") from None
    log_output_level(CosimLogLevel.ERROR)
    path = Path(system_file).resolve()
    if path.name.endswith(".ssd"):
        ex = CosimExecution.from_ssp_file(str(path.parent))
    else:
        ex = CosimExecution.from_osp_config_file(str(path.parent))
    if ex is None:
        raise FmuError(f"libcosim could not load {path}")
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    slaves = {(i.name.decode() if isinstance(i.name, bytes) else i.name): i.index for i in ex.slave_infos()}
    refs = {}
    for comp, names in record.items():
        if comp not in slaves:
            raise FmuError(f"libcosim has no simulator named {comp!r} (has {', '.join(slaves)})")
        by_name = {v.name.decode(): v.reference for v in ex.slave_variables(slaves[comp])}
        refs[comp] = [by_name[n] for n in names]
    rows: list[list[float]] = []
    times: list[float] = []
    for _ in range(n_steps):
        if not ex.step(1):
            raise FmuError(f"libcosim step failed at step {len(rows)}")
        row = []
        for comp in record:
            row.extend(obs.last_real_values(slaves[comp], refs[comp]))
        rows.append(row)
        times.append(ex.status().current_time * 1e-9)
    cols = [f"{c}.{n}" for c, vs in record.items() for n in vs]
    data = np.array(rows)
    out = {"time": np.array(times)}
    out.update({c: data[:, i] for i, c in enumerate(cols)})
    return out
