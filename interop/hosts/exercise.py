"""What every host does with one FMU (the same in each): start values, steps, the outputs compared.

An :class:`Exercise` is read from the FMU's own model description: its FMI version, our identity's kind
(plant, controller, reference, disturbance; a foreign FMU has none), the start values of that kind that
the FMU has (constant thrust and a start velocity for a plant, a measured state and a reference for a
controller, nothing for the sources, which move by themselves), and every Real (FMI 3.0: Float64)
output.  A native build of a law (of the same kind) therefore gets the same exercise as its PythonFMU
twin, and so a row in the hosts table with no extra code.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from interop.chost.run import xml_attr
from orchestrator.fmu.identity import read_identity

#: start values by kind, set before initialisation (those the FMU has): inputs stay constant over the run
START_VALUES: dict[str, dict[str, float]] = {
    "plant": {"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0, "u0": 0.3, "r0": 0.05},
    "controller": {"x": 0.9, "y": 0.5, "psi": 0.6, "u": 0.2, "v": -0.05, "r": 0.02,
                   "x_d": 1.0, "y_d": 0.8, "xd_dot": 0.1, "yd_dot": 0.05},
}
#: communication step [s] and number of steps of every exercise (2 s)
H = 0.05
STEPS = 40


@dataclasses.dataclass(frozen=True)
class Exercise:
    """One FMU's run in every host."""

    fmu: Path
    fmi: int                            #: 2 or 3
    kind: str                           #: identity kind, or "foreign"
    pythonfmu: bool                     #: a PythonFMU/pythonfmu3 FMU (needs a Python at run time)
    shimmed: bool                       #: its binary is our loader shim (resources/pythonfmu_shim.cfg)
    start: dict[str, float]             #: start values set before initialisation
    integers: frozenset[str]            #: the names among ``start`` that are Integer (Int32)
    outputs: tuple[str, ...]            #: every Real output, in the description's order
    vrs: dict[str, int]                 #: value references of ``start`` and ``outputs``
    steps: int = STEPS
    h: float = H

    @property
    def t_final(self) -> float:
        return self.steps * self.h


def exercise(fmu: Path) -> Exercise:
    """The exercise of ``fmu`` (FMI 2.0 or 3.0 co-simulation)."""
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
        names = set(z.namelist())
    fmi = 3 if root.get("fmiVersion", "").startswith("3") else 2
    identity = read_identity(root)
    kind = identity.kind if identity else "foreign"
    # name -> (value reference, causality, type)
    variables: dict[str, tuple[int, str, str]] = {}
    if fmi == 3:
        types = {"Float64": "Real", "Int32": "Integer"}
        for v in root.find("ModelVariables") or ():
            variables[xml_attr(v, "name", v.tag)] = (int(xml_attr(v, "valueReference", v.tag)),
                                                     v.get("causality", "local"), types.get(v.tag, v.tag))
    else:
        for sv in root.iter("ScalarVariable"):
            variables[xml_attr(sv, "name", sv.tag)] = (int(xml_attr(sv, "valueReference", sv.tag)),
                                                       sv.get("causality", "local"), next(iter(sv)).tag)
    start = {n: v for n, v in START_VALUES.get(kind, {}).items()
             if n in variables and variables[n][1] in ("input", "parameter")}
    outputs = tuple(n for n, (_, c, t) in variables.items() if c == "output" and t == "Real")
    return Exercise(fmu, fmi, kind, "resources/slavemodule.txt" in names,
                    "resources/pythonfmu_shim.cfg" in names, start,
                    frozenset(n for n in start if variables[n][2] == "Integer"), outputs,
                    {n: variables[n][0] for n in (*start, *outputs)})
