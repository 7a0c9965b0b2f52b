"""Build the native (C) 3-DOF vessel FMU: ``python -m interop.native_vessel.build [vehicle ...]``.

The FMU is an independent C implementation of the iqv-cosim plant model
(``vessel3dof.c``), packaged as an FMI 2.0 co-simulation FMU with an
OSP-style interface (``position[1..3]``, ``velocity[1..3]``, ``force[1..3]``,
``disturbance[1..3]``; heading and yaw rate in degrees).  One binary per
vehicle: the parameter start values are read from ``plant_fmu/data/<vehicle>.json``
through :func:`plant_fmu.vehicles.load_vehicle` (the single source of truth)
and compiled into the binary via a generated header, so the values the binary
starts with and the ``start`` attributes of ``modelDescription.xml`` are the
same decimal strings.

Value references and variable names are defined once, in ``vessel3dof.c``
(``enum RealRef`` / ``REAL_NAME``); this module parses them from the C source
and refuses to build if its metadata table and the C tables disagree.

Steps of :func:`build_native_fmu`: generate ``vessel3dof_config.h`` (GUID,
start values) -> ``gcc -O2 -shared -fPIC -std=c99 -Wall -Wextra -Werror
-fvisibility=hidden`` against FMPy's bundled FMI 2 headers, ``-lm`` -> write
``modelDescription.xml`` -> zip ``modelDescription.xml``,
``binaries/linux64/<modelIdentifier>.so`` and ``sources/``.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.vehicles import (
    MODEL_PARAMETER_NAMES,
    PARAMETER_DESCRIPTIONS,
    PARAMETER_UNITS,
    ParameterError,
    load_vehicle,
    vehicle_names,
)

HERE = Path(__file__).resolve().parent
C_SOURCE = HERE / "vessel3dof.c"
INTEROP = HERE.parent
DEFAULT_DEST = INTEROP / "build"
MODEL_NAME = "Vessel3DOF"
CFLAGS = ["-O2", "-shared", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden"]
DEFAULT_N_SUBSTEPS = 10
DEFAULT_S23 = 1
DEFAULT_EXPERIMENT = {"startTime": "0.0", "stopTime": "80.0", "stepSize": "0.05"}

DEG = math.pi / 180.0
#: unit name -> (SI base-unit exponents, factor); FMI 2.0 sec. 2.2.2
UNITS: dict[str, tuple[dict[str, int], float | None]] = {
    "m": ({"m": 1}, None),
    "deg": ({"rad": 1}, DEG),
    "m/s": ({"m": 1, "s": -1}, None),
    "deg/s": ({"rad": 1, "s": -1}, DEG),
    "N": ({"kg": 1, "m": 1, "s": -2}, None),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, None),
    "kg": ({"kg": 1}, None),
    "kg.m": ({"kg": 1, "m": 1}, None),
    "kg.m2": ({"kg": 1, "m": 2}, None),
    "kg/s": ({"kg": 1, "s": -1}, None),
    "kg/m": ({"kg": 1, "m": -1}, None),
    "kg.m/s": ({"kg": 1, "m": 1, "s": -1}, None),
    "kg.m2/s": ({"kg": 1, "m": 2, "s": -1}, None),
}

#: name -> (causality, unit, description) for the interface variables (model parameters: see below)
INTERFACE: dict[str, tuple[str, str, str]] = {
    "position[1]": ("output", "m", "north position (earth-fixed x)"),
    "position[2]": ("output", "m", "east position (earth-fixed y)"),
    "position[3]": ("output", "deg", "heading (not wrapped)"),
    "velocity[1]": ("output", "m/s", "surge velocity u (body-fixed)"),
    "velocity[2]": ("output", "m/s", "sway velocity v (body-fixed)"),
    "velocity[3]": ("output", "deg/s", "yaw rate r"),
    "appliedForce[1]": ("output", "N", "surge thrust applied over the last step (force[1] saturated "
                        "to +-tau_u_max; 0 before the first step)"),
    "appliedForce[3]": ("output", "N.m", "yaw moment applied over the last step (force[3] saturated "
                        "to +-tau_r_max; 0 before the first step)"),
    "force[1]": ("input", "N", "commanded surge thrust (saturated to +-tau_u_max)"),
    "force[2]": ("input", "N", "commanded sway thrust: IGNORED, the vessel has no sway actuator "
                 "(a warning is logged once if non-zero); use disturbance[2]"),
    "force[3]": ("input", "N.m", "commanded yaw moment (saturated to +-tau_r_max)"),
    "disturbance[1]": ("input", "N", "external surge force, added after saturation"),
    "disturbance[2]": ("input", "N", "external sway force"),
    "disturbance[3]": ("input", "N.m", "external yaw moment, added after saturation"),
    "initialPosition[1]": ("parameter", "m", "initial north position"),
    "initialPosition[2]": ("parameter", "m", "initial east position"),
    "initialPosition[3]": ("parameter", "deg", "initial heading"),
    "initialVelocity[1]": ("parameter", "m/s", "initial surge velocity"),
    "initialVelocity[2]": ("parameter", "m/s", "initial sway velocity"),
    "initialVelocity[3]": ("parameter", "deg/s", "initial yaw rate"),
}
INTEGER_META = {
    "n_substeps": (DEFAULT_N_SUBSTEPS, "1", None, "RK4 substeps per communication step (>= 1)"),
    "s23": (DEFAULT_S23, "-1", "1", "sign of m13 in c23 = m11 u + s23 m13 r: +1 Fossen (default), -1 paper print"),
}
LOG_CATEGORIES = {
    "logAll": "informational messages (only when logging is on)",
    "logStatusWarning": "warnings (always reported)",
    "logStatusError": "errors, with the offending variable named (always reported)",
}


class BuildError(RuntimeError):
    """The native FMU could not be built (message says why)."""


def fmi2_header_dir() -> Path:
    """FMPy's bundled FMI 2.0 headers (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise BuildError(f"FMPy's FMI 2 headers not found in {d} (is FMPy installed?)")
    return d


def c_tables(source: str | None = None) -> tuple[dict[str, int], dict[str, int]]:
    """(Real name -> value reference, Integer name -> value reference) as defined in ``vessel3dof.c``."""
    src = source if source is not None else C_SOURCE.read_text()
    enums = {m.group(1): int(m.group(2)) for m in re.finditer(r"\b(VR_\w+|NUM_\w+)\s*=\s*(\d+)", src)}

    def names(table: str, count: str) -> dict[str, int]:
        m = re.search(rf"{table}\[{count}\]\s*=\s*\{{(.*?)\}};", src, re.S)
        if m is None:
            raise BuildError(f"{C_SOURCE.name}: table {table} not found")
        out = {}
        for sym, name in re.findall(r"\[(VR_\w+)\]\s*=\s*\"([^\"]+)\"", m.group(1)):
            out[name] = enums[sym]
        if sorted(out.values()) != list(range(enums[count])):
            raise BuildError(f"{C_SOURCE.name}: {table} does not name every value reference 0..{enums[count] - 1}")
        return out

    return names("REAL_NAME", "NUM_REALS"), names("INTEGER_NAME", "NUM_INTEGERS")


def _fmt(value: float) -> str:
    """Shortest round-trip decimal of a float (valid as C and XML literal)."""
    s = repr(float(value))
    if not math.isfinite(float(value)):
        raise BuildError(f"non-finite start value {s}")
    return s


def start_values(vehicle: str) -> dict[str, float]:
    """Start values of every Real parameter and input, from the vehicle data file."""
    p = load_vehicle(vehicle)
    x0, y0, psi0, u0, v0, r0 = PAPER_INITIAL_STATE
    out = {
        "initialPosition[1]": x0, "initialPosition[2]": y0, "initialPosition[3]": math.degrees(psi0),
        "initialVelocity[1]": u0, "initialVelocity[2]": v0, "initialVelocity[3]": math.degrees(r0),
    }
    out.update({n: 0.0 for n, (c, _, _) in INTERFACE.items() if c == "input"})
    out.update(p.numeric())
    return out


def _variables() -> list[tuple[str, str, int, str, str | None, str]]:
    """(name, type, vr, causality, unit, description) in value-reference order (Reals, then Integers)."""
    reals, integers = c_tables()
    meta: dict[str, tuple[str, str, str]] = dict(INTERFACE)
    for n in MODEL_PARAMETER_NAMES:
        meta[n] = ("parameter", PARAMETER_UNITS[n], PARAMETER_DESCRIPTIONS[n])
    if set(reals) != set(meta):
        raise BuildError(f"{C_SOURCE.name} and build.py disagree on the Real variables: only in C: "
                         f"{sorted(set(reals) - set(meta))}, only in build.py: {sorted(set(meta) - set(reals))}")
    if set(integers) != set(INTEGER_META):
        raise BuildError(f"{C_SOURCE.name} and build.py disagree on the Integer variables: {sorted(integers)}")
    rows: list[tuple[str, str, int, str, str | None, str]] = [
        (n, "Real", vr, *meta[n]) for n, vr in sorted(reals.items(), key=lambda kv: kv[1])]
    rows += [(n, "Integer", vr, "parameter", None, INTEGER_META[n][3])
             for n, vr in sorted(integers.items(), key=lambda kv: kv[1])]
    return rows


def _config_header(vehicle: str, guid: str, starts: dict[str, float], reals: dict[str, int]) -> str:
    sym = {v: k for k, v in _vr_symbols().items()}
    lines = [f"    [{sym[reals[n]]}] = {_fmt(val)}, /* {n} */" for n, val in starts.items()]
    return (
        f"/* Generated by interop/native_vessel/build.py from plant_fmu/data/{vehicle}.json; do not edit. */\n"
        "#ifndef VESSEL3DOF_CONFIG_H\n#define VESSEL3DOF_CONFIG_H\n"
        f'#define VESSEL_GUID "{guid}"\n'
        f'#define VESSEL_VEHICLE "{vehicle}"\n'
        f"#define VESSEL_DEFAULT_N_SUBSTEPS {DEFAULT_N_SUBSTEPS}\n"
        f"#define VESSEL_DEFAULT_S23 {DEFAULT_S23}\n"
        "#define VESSEL_DEFAULT_REALS { \\\n" + " \\\n".join(lines) + " \\\n}\n"
        "#endif\n"
    )


def _vr_symbols() -> dict[str, int]:
    src = C_SOURCE.read_text()
    block = re.search(r"enum RealRef\s*\{(.*?)\};", src, re.S)
    if block is None:
        raise BuildError(f"{C_SOURCE.name}: enum RealRef not found")
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"\b(VR_\w+)\s*=\s*(\d+)", block.group(1))}


def model_identifier(vehicle: str) -> str:
    return f"{MODEL_NAME}_{re.sub(r'[^A-Za-z0-9_]', '_', vehicle)}"


def _model_description(vehicle: str, guid: str, starts: dict[str, float]) -> bytes:
    p = load_vehicle(vehicle)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": MODEL_NAME,
        "guid": guid,
        "description": f"3-DOF horizontal vessel model (native C, independent implementation): {p.title}",
        "author": "iqv-cosim interoperability assets",
        "version": "1.0",
        "license": "MIT",
        "generationTool": "interop/native_vessel/build.py (gcc)",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier(vehicle),
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false",
        "providesDirectionalDerivative": "false",
    })
    src = ET.SubElement(cs, "SourceFiles")
    ET.SubElement(src, "File", {"name": C_SOURCE.name})

    rows = _variables()
    used = sorted({r[4] for r in rows if r[4]})
    ud = ET.SubElement(root, "UnitDefinitions")
    for name in used:
        exps, factor = UNITS[name]
        u = ET.SubElement(ud, "Unit", {"name": name})
        attrs = {k: str(v) for k, v in exps.items()}
        if factor is not None:
            attrs["factor"] = _fmt(factor)
        ET.SubElement(u, "BaseUnit", attrs)
    lc = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES.items():
        ET.SubElement(lc, "Category", {"name": name, "description": desc})
    ET.SubElement(root, "DefaultExperiment", DEFAULT_EXPERIMENT)

    mv = ET.SubElement(root, "ModelVariables")
    index: dict[str, int] = {}
    for i, (name, typ, vr, causality, unit, desc) in enumerate(rows, start=1):
        index[name] = i
        attrs = {"name": name, "valueReference": str(vr), "description": desc, "causality": causality}
        if typ == "Integer":
            start, lo, hi, _ = INTEGER_META[name]
            attrs.update(variability="fixed", initial="exact")
            sv = ET.SubElement(mv, "ScalarVariable", attrs)
            ta = {"start": str(start), "min": lo}
            if hi is not None:
                ta["max"] = hi
            ET.SubElement(sv, "Integer", ta)
            continue
        assert unit is not None  # every Real has a unit (_variables)
        ta = {"unit": unit}
        if causality == "parameter":
            attrs.update(variability="fixed", initial="exact")
            ta["start"] = _fmt(starts[name])
        elif causality == "input":
            attrs["variability"] = "continuous"
            ta["start"] = _fmt(starts[name])
        elif name.startswith("appliedForce"):
            attrs.update(variability="continuous", initial="exact")
            ta["start"] = "0.0"
        else:  # position / velocity: computed from the initial-state parameters
            attrs.update(variability="continuous", initial="calculated")
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        ET.SubElement(sv, "Real", ta)

    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    inits = ET.SubElement(ms, "InitialUnknowns")
    for name, _typ, _vr, causality, _unit, _desc in rows:
        if causality != "output":
            continue
        # no direct feedthrough: outputs change only in fmi2DoStep
        ET.SubElement(outs, "Unknown", {"index": str(index[name]), "dependencies": ""})
        if name.startswith(("position", "velocity")):
            k = name[name.index("["):]
            src_name = ("initialPosition" if name.startswith("position") else "initialVelocity") + k
            ET.SubElement(inits, "Unknown", {"index": str(index[name]), "dependencies": str(index[src_name])})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _guid(vehicle: str, starts: dict[str, float]) -> str:
    h = hashlib.sha256()
    h.update(C_SOURCE.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(vehicle.encode())
    h.update(repr(sorted(starts.items())).encode())
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"iqv-cosim/interop/native_vessel/{h.hexdigest()}")) + "}"


def compile_library(config_dir: Path, out: Path, gcc: str = "gcc") -> None:
    """Compile ``vessel3dof.c`` (with ``config_dir/vessel3dof_config.h``) into the shared library ``out``."""
    if shutil.which(gcc) is None:
        raise BuildError(f"C compiler '{gcc}' not found on PATH (the native FMU is built with gcc)")
    cmd = [gcc, *CFLAGS, f"-I{fmi2_header_dir()}", f"-I{config_dir}", str(C_SOURCE), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0 or res.stderr.strip():
        raise BuildError(f"gcc failed (rc {res.returncode}): {' '.join(cmd)}\n{res.stderr}")


def build_native_fmu(vehicle: str, dest: Path) -> Path:
    """Build the native FMU of ``vehicle`` and return its path.

    ``dest`` is either the ``.fmu`` file to write or a folder, which then gets
    ``Vessel3DOF_<vehicle>.fmu``.
    """
    dest = Path(dest)
    ident = model_identifier(vehicle)
    target = dest if dest.suffix == ".fmu" else dest / f"{ident}.fmu"
    starts = start_values(vehicle)
    guid = _guid(vehicle, starts)
    reals, _ = c_tables()
    with tempfile.TemporaryDirectory(prefix="vessel3dof_") as tmpdir:
        tmp = Path(tmpdir)
        header = _config_header(vehicle, guid, starts, reals)
        (tmp / "vessel3dof_config.h").write_text(header)
        lib = tmp / f"{ident}.so"
        compile_library(tmp, lib)
        files = {
            "modelDescription.xml": _model_description(vehicle, guid, starts),
            f"binaries/linux64/{ident}.so": lib.read_bytes(),
            f"sources/{C_SOURCE.name}": C_SOURCE.read_bytes(),
            "sources/vessel3dof_config.h": header.encode(),
        }
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(target.name + ".part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in files.items():
                info = zipfile.ZipInfo(name, date_time=(2025, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
                z.writestr(info, data)
        partial.replace(target)
    return target


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.native_vessel.build",
                                 description="Build the native C 3-DOF vessel FMU(s).")
    ap.add_argument("vehicles", nargs="*", help=f"vehicle data files (default: all of {', '.join(vehicle_names())})")
    ap.add_argument("--dest", type=Path, default=DEFAULT_DEST, help=f"output folder (default: {DEFAULT_DEST})")
    args = ap.parse_args(argv)
    try:
        for v in args.vehicles or vehicle_names():
            print(build_native_fmu(v, args.dest))
    except (BuildError, ParameterError) as exc:
        print(f"native_vessel.build: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
