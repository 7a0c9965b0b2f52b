"""Native test FMUs: the C models of tests/assets built as FMI 2.0 or 3.0 FMUs (Model Exchange and/or CS).

``model_<name>.h`` holds the equations; ``fmi2_wrapper.c`` / ``fmi3_wrapper.c`` the FMI functions;
this module writes the model description from :data:`MODELS` (value references as in the C enums),
compiles with gcc against the FMI headers that FMPy ships (``fmpy/c-code``) and zips the FMU.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .c_build import compile_shared

# name, value reference, causality, variability, initial, start, derivative-of, description
Var = tuple[str, int, str, str, "str | None", "float | None", "str | None", str]

MODELS: dict[str, dict] = {
    "ball": {
        "description": "Bouncing ball: a state event at every bounce",
        "vars": [
            ("time", 0, "independent", "continuous", None, None, None, "Simulation time"),
            ("h", 1, "output", "continuous", "exact", 1.0, None, "Height"),
            ("der(h)", 2, "local", "continuous", "calculated", None, "h", "Vertical speed (derivative of h)"),
            ("v", 3, "output", "continuous", "exact", 0.0, None, "Vertical speed"),
            ("der(v)", 4, "local", "continuous", "calculated", None, "v", "Acceleration (derivative of v)"),
            ("g", 5, "parameter", "fixed", "exact", 9.81, None, "Gravity"),
            ("e", 6, "parameter", "fixed", "exact", 0.7, None, "Coefficient of restitution"),
            ("v_min", 7, "parameter", "fixed", "exact", 1.0, None, "Rebound speed below which the ball rests"),
            ("t_bounce", 8, "output", "discrete", "exact", -1.0, None, "Time of the last bounce (-1: none)"),
            ("bounces", 9, "output", "discrete", "exact", 0.0, None, "Number of bounces"),
            ("resting", 10, "local", "discrete", "exact", 0.0, None, "1 once the ball has come to rest"),
            ("z", 11, "local", "continuous", "calculated", None, None, "Event indicator (h in flight)"),
        ],
        "indicators": ["z"],
    },
    "lag": {
        "description": "First-order lag T x' = k u + w - x with a time event at t_on (w: 0 -> a)",
        "vars": [
            ("time", 0, "independent", "continuous", None, None, None, "Simulation time"),
            ("x", 1, "local", "continuous", "exact", 0.0, None, "State"),
            ("der(x)", 2, "local", "continuous", "calculated", None, "x", "Derivative of x"),
            ("u", 3, "input", "continuous", None, 0.0, None, "Input"),
            ("w", 4, "output", "discrete", "calculated", None, None, "Internal set-point (0, a after t_on)"),
            ("T", 5, "parameter", "fixed", "exact", 0.5, None, "Time constant"),
            ("k", 6, "parameter", "fixed", "exact", 1.0, None, "Input gain"),
            ("t_on", 7, "parameter", "fixed", "exact", 0.33, None, "Time of the set-point step"),
            ("a", 8, "parameter", "fixed", "exact", 1.0, None, "Set-point after t_on"),
            ("y", 9, "output", "continuous", "calculated", None, None, "Output y = x"),
        ],
        "indicators": [],
    },
    "switch": {
        "description": "T x' = w - x; a step event (from CompletedIntegratorStep) drops w from 1 to 0 at x_switch",
        "vars": [
            ("time", 0, "independent", "continuous", None, None, None, "Simulation time"),
            ("x", 1, "local", "continuous", "exact", 0.0, None, "State"),
            ("der(x)", 2, "local", "continuous", "calculated", None, "x", "Derivative of x"),
            ("w", 3, "output", "discrete", "exact", 1.0, None, "Set-point (1, then 0 after the switch)"),
            ("T", 4, "parameter", "fixed", "exact", 0.5, None, "Time constant"),
            ("x_switch", 5, "parameter", "fixed", "exact", 0.5, None, "Level at which the set-point drops"),
            ("t_switch", 6, "output", "discrete", "exact", -1.0, None, "Time of the switch (-1: none yet)"),
            ("y", 7, "output", "continuous", "calculated", None, None, "Output y = x"),
        ],
        "indicators": [],
    },
    "gain": {
        "description": "Proportional controller u = Kp (r - y)",
        "vars": [
            ("time", 0, "independent", "continuous", None, None, None, "Simulation time"),
            ("y", 1, "input", "continuous", None, 0.0, None, "Measurement"),
            ("u", 2, "output", "continuous", "calculated", None, None, "Command"),
            ("Kp", 3, "parameter", "fixed", "exact", 2.0, None, "Gain"),
            ("r", 4, "parameter", "fixed", "exact", 1.0, None, "Set-point"),
        ],
        "indicators": [],
    },
}

ME, CS = "ModelExchange", "CoSimulation"
#: every model gets the wrappers' counter of CompletedIntegratorStep calls (value reference = number of variables)
COUNTER = ("completed_steps", "local", "discrete", "calculated", None, None, "Calls of CompletedIntegratorStep")
#: the models whose Model Exchange interface asks for CompletedIntegratorStep (the others say it is not needed)
NEEDS_COMPLETED_STEP = {"ball", "switch"}


def variables(model: str) -> list:
    """The model's variables and the wrappers' counter after them."""
    spec = MODELS[model]["vars"]
    name, caus, var, init, start, der, desc = COUNTER
    return [*spec, (name, len(spec), caus, var, init, start, der, desc)]


def guid(model: str, fmi: int) -> str:
    return f"{{iqv-test-{model}-fmi{fmi}}}"


def identifier(model: str, fmi: int) -> str:
    return f"{model}{fmi}"


def _attrs(**kw: object) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _num(x: float | None) -> str | None:
    return None if x is None else repr(float(x))


def description_fmi2(model: str, interfaces: tuple[str, ...]) -> str:
    spec = MODELS[model]
    variables_ = variables(model)
    index = {v[0]: i + 1 for i, v in enumerate(variables_)}
    flags = dict(canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription{_attrs(fmiVersion="2.0", modelName=model, guid=guid(model, 2))}'
           f'{_attrs(description=spec["description"], generationTool="iqv-cosim tests")}'
           f'{_attrs(variableNamingConvention="structured")}'
           f'{_attrs(numberOfEventIndicators=len(spec["indicators"]))}>']
    if ME in interfaces:
        out.append(f'  <ModelExchange{_attrs(modelIdentifier=identifier(model, 2), **flags)}'
                   f'{_attrs(completedIntegratorStepNotNeeded=str(model not in NEEDS_COMPLETED_STEP).lower())}/>')
    if CS in interfaces:
        out.append(f'  <CoSimulation{_attrs(modelIdentifier=identifier(model, 2), **flags)}'
                   f'{_attrs(canHandleVariableCommunicationStepSize="true")}/>')
    out.append("  <ModelVariables>")
    for name, vr, caus, var, init, start, der, desc in variables_:
        real = _attrs(start=_num(start) if init in ("exact", "approx") or caus == "input" else None,
                      derivative=index[der] if der else None)
        init_attr = init if caus not in ("independent", "input") else None
        out.append(f'    <ScalarVariable{_attrs(name=name, valueReference=vr, description=desc, causality=caus)}'
                   f'{_attrs(variability=var, initial=init_attr)}><Real{real}/></ScalarVariable>')
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    outputs = [v for v in variables_ if v[2] == "output"]
    derivs = [v for v in variables_ if v[6]]
    if outputs:
        out.append("    <Outputs>" + "".join(f'<Unknown index="{index[v[0]]}"/>' for v in outputs) + "</Outputs>")
    if derivs:
        out.append("    <Derivatives>" + "".join(f'<Unknown index="{index[v[0]]}"/>' for v in derivs)
                   + "</Derivatives>")
    unknowns = [v for v in variables_ if (v[2] == "output" or v[6]) and v[4] in ("calculated", "approx")]
    if unknowns:
        out.append("    <InitialUnknowns>" + "".join(f'<Unknown index="{index[v[0]]}"/>' for v in unknowns)
                   + "</InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def description_fmi3(model: str, interfaces: tuple[str, ...]) -> str:
    spec = MODELS[model]
    variables_ = variables(model)
    vrs = {v[0]: v[1] for v in variables_}
    flags = dict(canGetAndSetFMUState="true", canSerializeFMUState="true")
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription{_attrs(fmiVersion="3.0", modelName=model, instantiationToken=guid(model, 3))}'
           f'{_attrs(description=spec["description"], generationTool="iqv-cosim tests")}'
           f'{_attrs(variableNamingConvention="structured")}>']
    if ME in interfaces:
        out.append(f'  <ModelExchange{_attrs(modelIdentifier=identifier(model, 3), **flags)}'
                   f'{_attrs(needsCompletedIntegratorStep=str(model in NEEDS_COMPLETED_STEP).lower())}/>')
    if CS in interfaces:
        out.append(f'  <CoSimulation{_attrs(modelIdentifier=identifier(model, 3), **flags)}'
                   f'{_attrs(canHandleVariableCommunicationStepSize="true", hasEventMode="false")}/>')
    out.append("  <ModelVariables>")
    for name, vr, caus, var, init, start, der, desc in variables_:
        init_attr = init if caus not in ("independent", "input") else None
        start_attr = _num(start) if init in ("exact", "approx") or caus == "input" else None
        out.append(f'    <Float64{_attrs(name=name, valueReference=vr, description=desc, causality=caus)}'
                   f'{_attrs(variability=var, initial=init_attr, start=start_attr)}'
                   f'{_attrs(derivative=vrs[der] if der else None)}/>')
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    for v in variables_:
        if v[2] == "output":
            out.append(f'    <Output valueReference="{v[1]}"/>')
    for v in variables_:
        if v[6]:
            out.append(f'    <ContinuousStateDerivative valueReference="{v[1]}"/>')
    for v in variables_:
        if (v[2] == "output" or v[6]) and v[4] in ("calculated", "approx"):
            out.append(f'    <InitialUnknown valueReference="{v[1]}"/>')
    for name in spec["indicators"]:
        out.append(f'    <EventIndicator valueReference="{vrs[name]}"/>')
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def build_test_fmu(model: str, fmi: int, interfaces: tuple[str, ...], out_dir: Path) -> Path:
    """Compile and zip the test model ``model`` as an FMI ``fmi`` (2 or 3) FMU offering ``interfaces``."""
    kinds = "".join(sorted("me" if i == ME else "cs" for i in interfaces))
    fmu = out_dir / f"{model}_fmi{fmi}_{kinds}.fmu"
    if fmu.exists():
        return fmu
    lib = compile_shared([f"fmi{fmi}_wrapper.c"], out_dir / "build" / f"{model}{fmi}_{kinds}" / "model.so",
                         include=[fmi_headers(), Path(__file__).parent],
                         defines=[f'MODEL_FILE="model_{model}.h"', f'MODEL_GUID="{guid(model, fmi)}"'])
    xml = description_fmi2(model, interfaces) if fmi == 2 else description_fmi3(model, interfaces)
    platform = "linux64" if fmi == 2 else "x86_64-linux"
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(lib, f"binaries/{platform}/{identifier(model, fmi)}.so")
    tmp.rename(fmu)
    return fmu
