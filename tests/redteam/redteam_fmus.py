"""Hostile FMUs for the red-team tests, built with gcc like tests/assets/c_fmus.py.

``hostile_vessel_fmu(dest)``: an FMI 2.0 Model Exchange FMU with our plant's variable names and no
identity (a third-party plant: run it with ``--vehicle cranger``), whose model can turn NaN
(``t_nan``), spin forever (``t_spin``), flip its event indicator at every call (``flip``) or crash its
process (``t_crash``); see
``redteam_assets/model_hostile_vessel.h``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from assets.c_build import ASSETS, compile_shared
from assets.c_fmus import fmi_headers

HERE = Path(__file__).resolve().parent
GUID = "{iqv-redteam-hostile-vessel}"
IDENT = "hostile_vessel"
STATES = ("x", "y", "psi", "u", "v", "r")
STATE_START = {"x": 0.7, "y": 0.7, "psi": 0.0, "u": 0.0, "v": 0.0, "r": 0.0}
INPUTS = ("tau_u", "tau_r", "f_u", "f_v", "f_r")
PARAMETERS = {"t_nan": 1e300, "t_spin": 1e300, "flip": 0.0, "t_crash": 1e300, "m": 100.0, "Iz": 50.0, "d": 20.0}


def _a(**kw: object) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _variables() -> list[tuple[str, int, str, str, str | None, float | None, int | None]]:
    """(name, vr, causality, variability, initial, start, derivative-of index) in value-reference order."""
    out: list = [("time", 0, "independent", "continuous", None, None, None)]
    vr = 1
    for s in STATES:
        out.append((s, vr, "output", "continuous", "exact", STATE_START[s], None))
        out.append((f"der({s})", vr + 1, "local", "continuous", "calculated", None, len(out)))  # index of s (1-based)
        vr += 2
    for name in INPUTS:
        out.append((name, vr, "input", "continuous", None, 0.0, None))
        vr += 1
    for name, start in PARAMETERS.items():
        out.append((name, vr, "parameter", "fixed", "exact", start, None))
        vr += 1
    out.append(("z", vr, "local", "continuous", "calculated", None, None))
    out.append(("indicator_calls", vr + 1, "local", "continuous", "calculated", None, None))
    return out


def description(interface: str = "ModelExchange") -> str:
    """The model description; ``interface`` ``CoSimulation``: the same model as a co-simulation FMU (the
    wrapper integrates it inside fmi2DoStep), which the master steps in its compiled loop."""
    vs = _variables()
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription{_a(fmiVersion="2.0", modelName="hostile_vessel", guid=GUID)}'
             f'{_a(generationTool="some other tool", numberOfEventIndicators=1)}>',
             f'  <ModelExchange{_a(modelIdentifier=IDENT, completedIntegratorStepNotNeeded="true")}/>'
             if interface == "ModelExchange" else f'  <CoSimulation{_a(modelIdentifier=IDENT)}/>',
             "  <ModelVariables>"]
    for name, vr, caus, var, init, start, der in vs:
        real = _a(start=repr(float(start)) if start is not None else None, derivative=der)
        lines.append(f'    <ScalarVariable{_a(name=name, valueReference=vr, causality=caus, variability=var)}'
                     f'{_a(initial=init if caus not in ("independent", "input") else None)}>'
                     f'<Real{real}/></ScalarVariable>')
    lines.append("  </ModelVariables>")
    index = {v[0]: i + 1 for i, v in enumerate(vs)}
    lines.append("  <ModelStructure>")
    lines.append("    <Outputs>" + "".join(f'<Unknown index="{index[s]}"/>' for s in STATES) + "</Outputs>")
    lines.append("    <Derivatives>" + "".join(f'<Unknown index="{index[f"der({s})"]}"/>' for s in STATES)
                 + "</Derivatives>")
    lines.append("    <InitialUnknowns>" + "".join(f'<Unknown index="{index[f"der({s})"]}"/>' for s in STATES)
                 + "</InitialUnknowns>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def hostile_vessel_fmu(dest: Path, interface: str = "ModelExchange") -> Path:
    """Build (once per ``dest``) and return ``dest/hostile_vessel.fmu`` (``hostile_vessel_cs.fmu`` for
    ``interface="CoSimulation"``)."""
    fmu = dest / ("hostile_vessel.fmu" if interface == "ModelExchange" else "hostile_vessel_cs.fmu")
    if fmu.exists():
        return fmu
    lib = compile_shared([ASSETS / "fmi2_wrapper.c"], dest / "build" / "hostile_vessel.so",
                         include=[fmi_headers(), HERE / "redteam_assets", ASSETS],
                         defines=['MODEL_FILE="model_hostile_vessel.h"', f'MODEL_GUID="{GUID}"'])
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", description(interface))
        z.write(lib, f"binaries/linux64/{IDENT}.so")
    tmp.rename(fmu)
    return fmu


def many_variables_fmu(dest: Path, n: int) -> Path:
    """The hostile vessel with ``n`` more (local, Real) variables declared: a small zip, a description just
    under the default 64 MiB limit at n = 850,000 (77 bytes a variable)."""
    fmu = dest / f"many_variables_{n}.fmu"
    if fmu.exists():
        return fmu
    hostile_vessel_fmu(dest)
    head, tail = description().split("  </ModelVariables>")
    base = len(_variables())
    extra = "".join(f'<ScalarVariable name="v{i}" valueReference="{base + i}"><Real/></ScalarVariable>'
                    for i in range(n))
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(dest / "hostile_vessel.fmu") as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", head + extra + "\n  </ModelVariables>" + tail)
        z.writestr(f"binaries/linux64/{IDENT}.so", src.read(f"binaries/linux64/{IDENT}.so"))
    tmp.rename(fmu)
    return fmu
