"""Subprocess half of ``iqv-build``: run PythonFMU's builder, then add units to the model description.

Usage: ``python -m orchestrator.build.pythonfmu_worker SCRIPT OUT.fmu BUNDLE_DIR VERSION IDENTITY_JSON``.
Runs in its own process because PythonFMU imports and instantiates the slave
class, which must not leave modules behind in the caller (docs/design.md, trap F1).
"""

from __future__ import annotations

import importlib.util
import json
import py_compile
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from pythonfmu.builder import FmuBuilder, get_model_class


def add_units(xml: bytes, units: dict[str, str], unit_defs: dict[str, dict[str, int]],
              version: str, identity: dict[str, str] | None = None) -> bytes:
    """Return ``xml`` with a unit on every Real, UnitDefinitions, ``version`` set and the identity.

    The identity (kind, name, build hash, package version) goes into ``VendorAnnotations`` as
    ``<Tool name="iqv-cosim"><Identity .../></Tool>`` and into ``generationTool``; see
    :mod:`orchestrator.fmu.identity`, which reads it back.

    Raises ``ValueError`` if a Real variable has no declared unit or any variable
    lacks a description, so that no FMU leaves the build without them.
    """
    root = ET.fromstring(xml)
    root.set("version", version)
    used: set[str] = set()
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name")
        if not sv.get("description"):
            raise ValueError(f"variable {name} has no description")
        real = sv.find("Real")
        if real is None:
            continue
        if name not in units:
            raise ValueError(f"Real variable {name} has no unit")
        real.set("unit", units[name])
        used.add(units[name])
    ud = ET.Element("UnitDefinitions")
    for u in sorted(used):
        unit = ET.SubElement(ud, "Unit", name=u)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in unit_defs[u].items()})
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise ValueError("the model description has no CoSimulation element")
    root.insert(list(root).index(cosim) + 1, ud)
    if identity:
        root.set("generationTool", f"iqv-cosim {identity['version']} with {root.get('generationTool', 'PythonFMU')}")
        va = ET.Element("VendorAnnotations")
        ET.SubElement(ET.SubElement(va, "Tool", name="iqv-cosim"), "Identity", identity)
        variables = root.find("ModelVariables")
        if variables is None:
            raise ValueError("the model description has no ModelVariables element")
        root.insert(list(root).index(variables), va)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def main(script: str, out: str, bundle: str, version: str, identity: str) -> None:
    script_path = Path(script)
    built = FmuBuilder.build_FMU(script_path, dest=out, project_files=[Path(bundle)],
                                 canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    cls = get_model_class(script_path)
    inst = cls(instance_name="unitProbe")
    from plant_fmu.slave_base import UNITS  # noqa: PLC0415  (the repository copy; same table as the bundle)

    tmp = Path(str(built) + ".tmp")
    with zipfile.ZipFile(built) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = add_units(data, inst.units, UNITS, version, json.loads(identity))
            zout.writestr(item, data)
        for name, data in bytecode(zin).items():
            zout.writestr(name, data)
    tmp.replace(built)


def bytecode(fmu: zipfile.ZipFile) -> dict[str, bytes]:
    """``__pycache__`` entries for every Python file in ``resources/``, compiled by this interpreter.

    Every instance unzips into a new folder, so without them the host compiles each module of the
    FMU from source at every load (measured: 0.14 s of a 0.6 s ``iqv-cosim`` run).  They are
    hash-checked pycs (PEP 552): valid whatever the files' modification times after extraction,
    checked against the source they were compiled from, and ignored by another Python version.
    """
    out: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory(prefix="iqv_pyc_") as tmp:
        for name in fmu.namelist():
            if not (name.startswith("resources/") and name.endswith(".py")):
                continue
            src = Path(tmp) / name
            src.parent.mkdir(parents=True, exist_ok=True)
            src.write_bytes(fmu.read(name))
            cfile = importlib.util.cache_from_source(str(src))
            py_compile.compile(str(src), cfile=cfile, dfile=name, doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
            out[str(Path(cfile).relative_to(tmp))] = Path(cfile).read_bytes()
    return out


if __name__ == "__main__":
    if len(sys.argv) != 6:
        sys.exit(__doc__)
    main(*sys.argv[1:])
