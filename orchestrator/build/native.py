"""Build the native plant FMUs (``fmus/<vehicle>_me.fmu``): FMI 2.0 Model Exchange + Co-Simulation in C.

One FMU per vehicle data file, compiled at build time with the system C compiler from
``plant_fmu/native/plant.c`` and a header generated here.  It has the PythonFMU plant's interface
(same variable names, units, descriptions, parameters and outputs; read from
:class:`plant_fmu.plant_slave.VesselPlant` itself, in a subprocess) plus the Model Exchange states
x, y, psi, u, v, r and their derivatives ``der(x)`` ... ``der(r)``, and needs no Python at run time.

The single source of truth stays the vehicle data file: its values become the parameters' ``start``
attributes and, through the generated ``plant_config.h``, the values the binary starts with (the same
decimal strings).

The C compiler is ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on ``PATH``;
:class:`NativeBuildError` (an :class:`~orchestrator.errors.FmuError`) says so in one line when there is
none.  The FMI 2.0 headers are FMPy's (``fmpy/c-code``).  Builds are idempotent like the PythonFMU
targets: the model ``version`` is ``<package version>+<hash>`` of every input (C sources, this module,
the plant package, the compiler flags, FMPy's version for its headers).

The helpers :func:`find_compiler`, :func:`compile_shared_library` and :func:`write_fmu` are also used by
the thruster example (``interop/thruster/build.py``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..errors import FmuError
from ..version import package_version
from .paths import BUILD_DIR, REPO_ROOT

NATIVE_DIR = REPO_ROOT / "plant_fmu" / "native"
PLANT_SOURCE = NATIVE_DIR / "plant.c"
SUPPORT_HEADER = NATIVE_DIR / "fmi2_support.h"
#: -ffp-contract=off: no fused multiply-add, so that the C arithmetic rounds like Python's
CFLAGS = ("-O2", "-shared", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden", "-ffp-contract=off")
COMPILERS = ("cc", "gcc", "clang")
#: plant.c's event indicators: tau_u -+ tau_u_max, tau_r -+ tau_r_max (the saturation kinks, Model Exchange)
NUMBER_OF_EVENT_INDICATORS = 4
STATE_NAMES = ("x", "y", "psi", "u", "v", "r")
DERIVATIVE_UNITS = {"x": "m/s", "y": "m/s", "psi": "rad/s", "u": "m/s2", "v": "m/s2", "r": "rad/s2"}
LOG_CATEGORIES = {
    "logAll": "informational messages (only when logging is on)",
    "logStatusWarning": "warnings (always reported)",
    "logStatusError": "errors, with the offending variable named (always reported)",
}
#: appended to the PythonFMU descriptions of the two outputs whose meaning differs between the interfaces
ME_NOTE = {"tau_u_applied": "; Model Exchange: sat(tau_u) now", "tau_r_applied": "; Model Exchange: sat(tau_r) now"}


class NativeBuildError(FmuError):
    """A native FMU could not be built (no C compiler, a compiler error, an unsupported platform)."""


# -- compiler and packaging (shared with interop/thruster) ---------------------------------------
@dataclasses.dataclass(frozen=True)
class Compiler:
    """The C compiler used for native FMUs: its command and the first line of ``--version``."""

    command: tuple[str, ...]
    version: str


def find_compiler() -> Compiler:
    """``$CC`` if set (it must work), else the first of cc, gcc, clang on ``PATH``."""
    env = os.environ.get("CC", "").strip()
    if env:
        command = tuple(shlex.split(env))
        if shutil.which(command[0]) is None:
            raise NativeBuildError(f"CC={env}: no such compiler on PATH (the native FMUs *_me.fmu and native/*.fmu "
                                   "are compiled with the system C compiler at build time)")
    else:
        found = next((c for c in COMPILERS if shutil.which(c)), None)
        if found is None:
            raise NativeBuildError("no C compiler found (looked for $CC, cc, gcc, clang on PATH): the native FMUs "
                                   "*_me.fmu and native/*.fmu are compiled at build time; install one (Debian/Ubuntu: "
                                   "apt-get install gcc) or set CC")
        command = (found,)
    try:
        res = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=60)
    except OSError as exc:
        raise NativeBuildError(f"C compiler {' '.join(command)} does not run: {exc}") from None
    if res.returncode != 0:
        raise NativeBuildError(f"C compiler {' '.join(command)} does not run: --version exited {res.returncode}")
    return Compiler(command, (res.stdout.strip().splitlines() or ["?"])[0])


def fmi2_header_dir() -> Path:
    """FMPy's bundled FMI 2.0 headers (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise NativeBuildError(f"FMPy's FMI 2.0 headers not found in {d} (is FMPy installed?)")
    return d


def platform_folder() -> str:
    """The FMI 2.0 binaries folder of this machine; only linux64 is supported."""
    if sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64"):
        return "linux64"
    raise NativeBuildError(f"native FMUs are built for linux64 only (this is {sys.platform} {platform.machine()})")


def compile_shared_library(compiler: Compiler, source: Path, include_dirs: Sequence[Path], out: Path) -> str:
    """Compile ``source`` into the shared library ``out``; return the compiler's warnings ('' if none)."""
    cmd = [*compiler.command, *CFLAGS, *(f"-I{d}" for d in include_dirs), str(source), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        first = next((ln for ln in res.stderr.splitlines() if "error" in ln), res.stderr.strip()[:300])
        raise NativeBuildError(f"compiling {source.name} failed ({' '.join(compiler.command)}, rc "
                               f"{res.returncode}): {first}")
    return res.stderr.strip()


def write_fmu(target: Path, files: Mapping[str, bytes]) -> Path:
    """Zip ``files`` (archive name -> bytes) into ``target`` atomically, with fixed dates (reproducible)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(target.name + f".{os.getpid()}.part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            info = zipfile.ZipInfo(name, date_time=(2025, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
            z.writestr(info, data)
    os.replace(partial, target)
    return target


def fmt(value: float) -> str:
    """Shortest round-trip decimal of a float (valid as a C literal and an XML double)."""
    if not math.isfinite(float(value)):
        raise NativeBuildError(f"non-finite start value {value!r}")
    return repr(float(value))


def c_symbol(name: str) -> str:
    """``VR_<name>`` with every character that is not a letter, digit or ``_`` dropped: der(x) -> VR_derx."""
    return "VR_" + re.sub(r"[^0-9A-Za-z_]", "", name)


def unit_definitions(parent: ET.Element, units: Mapping[str, Mapping[str, int]]) -> None:
    """``<UnitDefinitions>`` with one ``<Unit><BaseUnit .../></Unit>`` per unit."""
    ud = ET.SubElement(parent, "UnitDefinitions")
    for name in sorted(units):
        unit = ET.SubElement(ud, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in units[name].items()})


def log_categories(parent: ET.Element) -> None:
    lc = ET.SubElement(parent, "LogCategories")
    for name, desc in LOG_CATEGORIES.items():
        ET.SubElement(lc, "Category", name=name, description=desc)


# -- the plant's interface -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Variable:
    """One variable of the native plant, in value-reference order within its type."""

    name: str
    type: str            # Real or Integer
    causality: str       # parameter, input, output, local
    unit: str | None
    description: str
    start: float | None  # parameters and inputs only

    @property
    def start_value(self) -> float:
        """``start`` of a parameter or an input, which always has one."""
        assert self.start is not None, self.name
        return self.start

    @property
    def symbol(self) -> str:
        return c_symbol(self.name)


@dataclasses.dataclass(frozen=True)
class PlantInterface:
    """The PythonFMU plant's interface for one vehicle, as the native FMU exposes it."""

    vehicle: str
    description: str
    default_experiment: dict[str, str]
    reals: tuple[Variable, ...]
    integers: tuple[Variable, ...]
    units: dict[str, dict[str, int]]


def _describe_python_plant(vehicle: str) -> dict[str, Any]:
    """Instantiate :class:`plant_fmu.plant_slave.VesselPlant` for ``vehicle`` and list its variables.

    Runs in the subprocess of :func:`plant_interface` (it imports PythonFMU, which must not end up
    in a host process that loads our PythonFMU FMUs afterwards, docs/design.md trap F1).
    """
    from plant_fmu.plant_slave import VesselPlant
    from plant_fmu.slave_base import UNITS

    cls = type("NativeProbe", (VesselPlant,), {"VEHICLE": vehicle})
    inst = cls(instance_name="nativeProbe")
    variables = []
    for var in inst.vars.values():
        value = getattr(inst, var.name)
        variables.append({"name": var.name, "type": type(var).__name__, "causality": var.causality.name,
                          "variability": var.variability.name, "unit": inst.units.get(var.name),
                          "description": var.description, "start": value})
    de = VesselPlant.default_experiment  # a class attribute (the instance attribute is None)
    return {"description": inst.description, "variables": variables,
            "default_experiment": {"startTime": repr(float(de.start_time)), "stopTime": repr(float(de.stop_time)),
                                   "stepSize": repr(float(de.step_size))},
            "units": UNITS}


def plant_interface(vehicle: str) -> PlantInterface:
    """The native plant's variables for ``vehicle``: the PythonFMU plant's, regrouped, plus der(x) ... der(r).

    Real value references: states x..r, the other outputs, the derivatives, the inputs, the initial
    state x0..r0, the model parameters (inertia, drag, limits, in ``MODEL_PARAMETER_NAMES`` order);
    Integers: n_substeps, s23.
    """
    from plant_fmu.vehicles import DRAG_NAMES, MODEL_PARAMETER_NAMES

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))
    code = (f"import json, sys; from orchestrator.build.native import _describe_python_plant; "
            f"sys.stdout.write(json.dumps(_describe_python_plant({vehicle!r})))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO_ROOT)
    if res.returncode != 0:
        last = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise NativeBuildError(f"reading the plant interface of vehicle {vehicle!r} failed: {last}")
    data = json.loads(res.stdout)
    by_name = {v["name"]: v for v in data["variables"]}

    def var(name: str, causality: str | None = None, description: str | None = None) -> Variable:
        v = by_name[name]
        start = float(v["start"]) if v["causality"] in ("parameter", "input") else None
        return Variable(name, v["type"], causality or v["causality"], v["unit"],
                        description or v["description"] + ME_NOTE.get(name, ""), start)

    outputs = [n for n, v in by_name.items() if v["causality"] == "output"]
    if tuple(outputs[:6]) != STATE_NAMES:
        raise NativeBuildError(f"the PythonFMU plant's first outputs are {outputs[:6]}, expected {STATE_NAMES}")
    inputs = [n for n, v in by_name.items() if v["causality"] == "input"]
    reals = [var(n) for n in outputs]
    for n in STATE_NAMES:
        reals.append(Variable(f"der({n})", "Real", "local", DERIVATIVE_UNITS[n],
                              f"time derivative of {n} (eqs. 1-2; Model Exchange)", None))
    reals += [var(n) for n in inputs]
    reals += [var(n + "0") for n in STATE_NAMES]
    reals += [var(n) for n in MODEL_PARAMETER_NAMES]
    integers = tuple(var(n) for n, v in by_name.items() if v["type"] == "Integer")
    names = [r.name for r in reals] + [i.name for i in integers]
    missing = sorted(set(by_name) - set(names))
    if missing or len(names) != len(set(names)):
        raise NativeBuildError(f"the native plant does not cover the PythonFMU plant's variables {missing}")
    drag = [r.name for r in reals if r.name in DRAG_NAMES]
    if drag != list(DRAG_NAMES):
        raise NativeBuildError("the drag coefficients must be contiguous in value-reference order")
    used = {r.unit for r in reals if r.unit}
    return PlantInterface(vehicle, data["description"], data["default_experiment"], tuple(reals), integers,
                          {u: data["units"][u] for u in used})


# -- generated files -----------------------------------------------------------------------------
def config_header(iface: PlantInterface, guid: str, state_tag: str) -> str:
    """``plant_config.h``: GUID, value references, names and start values for ``plant.c``."""
    from plant_fmu.vehicles import DRAG_NAMES

    reals, ints = iface.reals, iface.integers
    first = {c: next(i for i, r in enumerate(reals) if r.causality == c) for c in ("local", "input", "parameter")}
    last_input = max(i for i, r in enumerate(reals) if r.causality == "input")
    drag = [i for i, r in enumerate(reals) if r.name in DRAG_NAMES]
    lines = [f"/* Generated by orchestrator/build/native.py from plant_fmu/data/{iface.vehicle}.json and the "
             "PythonFMU plant's interface; do not edit. */",
             "#ifndef PLANT_CONFIG_H", "#define PLANT_CONFIG_H",
             f'#define PLANT_GUID "{guid}"', f'#define PLANT_VEHICLE "{iface.vehicle}"',
             f'#define PLANT_STATE_TAG "{state_tag}"', "", "enum RealRef {"]
    lines += [f"    {r.symbol} = {i}," for i, r in enumerate(reals)]
    lines += [f"    NUM_REALS = {len(reals)}", "};", "enum IntegerRef {"]
    lines += [f"    {v.symbol} = {i}," for i, v in enumerate(ints)]
    lines += [f"    NUM_INTEGERS = {len(ints)}", "};",
              f"#define FIRST_DERIVATIVE {first['local']}", f"#define FIRST_INPUT {first['input']}",
              f"#define LAST_INPUT {last_input}", f"#define FIRST_PARAMETER {first['parameter']}",
              f"#define FIRST_DRAG {drag[0]}", f"#define LAST_DRAG {drag[-1]}", ""]
    lines.append("#define PLANT_REAL_NAMES { " + ", ".join(f'"{r.name}"' for r in reals) + " }")
    lines.append("#define PLANT_INTEGER_NAMES { " + ", ".join(f'"{v.name}"' for v in ints) + " }")
    lines.append("#define PLANT_DEFAULT_REALS { \\")
    lines += [f"    {fmt(r.start if r.start is not None else 0.0)}, /* {r.name} */ \\" for r in reals]
    lines.append("}")
    lines.append("#define PLANT_DEFAULT_INTEGERS { " + ", ".join(str(int(v.start_value)) for v in ints) + " }")
    lines += ["#endif", ""]
    return "\n".join(lines)


def model_description(iface: PlantInterface, ident: str, name: str, guid: str, version: str,
                      identity: Mapping[str, str], compiler: Compiler) -> bytes:
    """``modelDescription.xml`` with ``<ModelExchange>`` and ``<CoSimulation>`` on one binary."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": guid,
        "description": f"{iface.description} (native C: Model Exchange and Co-Simulation, no Python at run time)",
        "author": "iqv-cosim developers", "version": version, "license": "MIT",
        "generationTool": f"iqv-cosim {identity['version']} with orchestrator/build/native.py ({compiler.version})",
        "variableNamingConvention": "flat", "numberOfEventIndicators": str(NUMBER_OF_EVENT_INDICATORS)})
    common = {"modelIdentifier": ident, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
              "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
              "providesDirectionalDerivative": "false"}
    me = ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    ET.SubElement(ET.SubElement(me, "SourceFiles"), "File", name=PLANT_SOURCE.name)
    cs = ET.SubElement(root, "CoSimulation", {
        **common, "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false"})
    ET.SubElement(ET.SubElement(cs, "SourceFiles"), "File", name=PLANT_SOURCE.name)
    unit_definitions(root, iface.units)
    log_categories(root)
    ET.SubElement(root, "DefaultExperiment", iface.default_experiment)
    va = ET.SubElement(root, "VendorAnnotations")
    ET.SubElement(ET.SubElement(va, "Tool", name="iqv-cosim"), "Identity", dict(identity))

    mv = ET.SubElement(root, "ModelVariables")
    index: dict[str, int] = {}
    rows = [(v, i) for i, v in enumerate(iface.reals)] + [(v, i) for i, v in enumerate(iface.integers)]
    for k, (v, vr) in enumerate(rows, start=1):
        index[v.name] = k
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description, "causality": v.causality}
        typed: dict[str, str] = {}
        if v.causality == "parameter":
            attrs.update(variability="fixed", initial="exact")
            typed["start"] = fmt(v.start_value) if v.type == "Real" else str(int(v.start_value))
        elif v.causality == "input":
            attrs["variability"] = "continuous"
            typed["start"] = fmt(v.start_value)
        else:
            attrs.update(variability="continuous", initial="calculated")
        if v.type == "Real":
            typed = {"unit": v.unit, **typed} if v.unit else typed
            if v.name.startswith("der("):
                typed["derivative"] = str(index[v.name[4:-1]])
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        ET.SubElement(sv, v.type, typed)

    def deps(*names: str) -> str:
        return " ".join(str(i) for i in sorted(index[n] for n in names))

    nu, forces = ("u", "v", "r"), ("tau_u", "tau_r", "f_u", "f_v", "f_r")
    output_deps = {n: deps(n) for n in STATE_NAMES}
    output_deps.update(tau_u_applied=deps("tau_u"), tau_r_applied=deps("tau_r"), zeta1=deps("u", "r"),
                       zeta2=deps("v", "r"), zeta3=deps("r"), delta_zeta1=deps("r"), delta_zeta2=deps("r"),
                       K=deps(*nu), K1=deps("u", "r"), K2=deps("v", "r"), K3=deps("r"))
    derivative_deps = {"x": deps("psi", "u", "v"), "y": deps("psi", "u", "v"), "psi": deps("r")}
    derivative_deps.update({n: deps(*nu, *forces) for n in nu})
    outputs = [v.name for v in iface.reals if v.causality == "output"]
    if set(outputs) != set(output_deps):
        raise NativeBuildError(f"no output dependencies written for {sorted(set(outputs) ^ set(output_deps))}")
    ms = ET.SubElement(root, "ModelStructure")
    el = ET.SubElement(ms, "Outputs")
    for n in outputs:
        ET.SubElement(el, "Unknown", index=str(index[n]), dependencies=output_deps[n])
    el = ET.SubElement(ms, "Derivatives")
    for n in STATE_NAMES:
        ET.SubElement(el, "Unknown", index=str(index[f"der({n})"]), dependencies=derivative_deps[n])
    el = ET.SubElement(ms, "InitialUnknowns")
    for v in sorted((v for v in iface.reals if v.causality in ("output", "local")), key=lambda v: index[v.name]):
        attrs = {"index": str(index[v.name])}
        if v.name in STATE_NAMES:
            attrs["dependencies"] = deps(v.name + "0")
        ET.SubElement(el, "Unknown", attrs)  # no dependencies attribute: may depend on every known
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


# -- the build -----------------------------------------------------------------------------------
def model_identifier(vehicle: str) -> str:
    """The C identifier of ``<vehicle>_me.fmu``: ``CrangerMe``, ``RoposC1SymMe``, ..."""
    return "".join(part[:1].upper() + part[1:].lower() for part in re.split(r"[^0-9A-Za-z]+", vehicle) if part) + "Me"


def native_input_files() -> list[Path]:
    """Every file whose content goes into a native plant FMU: the C sources, this generator,
    ``orchestrator/build/targets.py`` (the targets) and the ``plant_fmu`` package (the interface and the data)."""
    files = [Path(__file__), BUILD_DIR / "targets.py", PLANT_SOURCE, SUPPORT_HEADER]  # (not the twins' runtime)
    files += sorted(f for f in (REPO_ROOT / "plant_fmu").rglob("*") if f.is_file() and f.suffix in (".py", ".json")
                    and "__pycache__" not in f.parts and "native" not in f.relative_to(REPO_ROOT / "plant_fmu").parts)
    return files


def source_hash(target: Any) -> str:
    """Digest of everything that goes into a native FMU: the input files, the compiler flags, FMPy's
    version (its FMI headers) and the target.  The compiler itself is not part of it (it is recorded
    in ``generationTool``), so checking that a built FMU is current needs no compiler."""
    import fmpy

    h = hashlib.sha256()
    h.update(f"{package_version()}|fmpy {fmpy.__version__}|{target!r}|{CFLAGS}".encode())
    for f in native_input_files():
        h.update(str(f.relative_to(REPO_ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:10]


@dataclasses.dataclass(frozen=True)
class NativeBuild:
    """What :func:`build_native_plant` produced."""

    path: Path
    guid: str
    warnings: str   #: the compiler's warnings ('' for a clean build)


def build_native_plant(vehicle: str, dest: Path, name: str | None = None, digest: str | None = None,
                       kind: str = "plant") -> NativeBuild:
    """Build the native plant FMU of ``vehicle`` into ``dest`` (a folder; file ``<name>.fmu``).

    Parameters
    ----------
    vehicle : str
        A vehicle data file of ``plant_fmu/data`` (without ``.json``).
    dest : Path
        Output folder.
    name : str, optional
        Target name (default ``<vehicle>_me``).
    digest : str, optional
        Build hash (default :func:`source_hash` of the target); recorded as ``version`` and identity.
    kind : str
        Identity kind (``plant``).
    """
    name = name or f"{vehicle}_me"
    compiler = find_compiler()
    folder = platform_folder()
    digest = digest or source_hash(name)
    iface = plant_interface(vehicle)
    version = f"{package_version()}+{digest}"
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"iqv-cosim/native/{name}/{digest}")) + "}"
    ident = model_identifier(vehicle)
    identity = {"kind": kind, "name": vehicle, "build": digest, "version": package_version()}
    header = config_header(iface, guid, ("P" + digest)[:8])
    with tempfile.TemporaryDirectory(prefix="iqv_native_") as tmp:
        tmp_dir = Path(tmp)
        (tmp_dir / "plant_config.h").write_text(header)
        lib = tmp_dir / f"{ident}.so"
        warnings = compile_shared_library(compiler, PLANT_SOURCE, [tmp_dir, NATIVE_DIR, fmi2_header_dir()], lib)
        files = {
            "modelDescription.xml": model_description(iface, ident, name, guid, version, identity, compiler),
            f"binaries/{folder}/{ident}.so": lib.read_bytes(),
            f"sources/{PLANT_SOURCE.name}": PLANT_SOURCE.read_bytes(),
            f"sources/{SUPPORT_HEADER.name}": SUPPORT_HEADER.read_bytes(),
            "sources/plant_config.h": header.encode(),
        }
        path = write_fmu(Path(dest) / f"{name}.fmu", files)
    return NativeBuild(path, guid, warnings)
