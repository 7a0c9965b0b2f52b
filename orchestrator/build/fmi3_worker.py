"""Subprocess half of the FMI 3.0 build: run pythonfmu3's builder, then finish the model description.

Usage: ``python -m orchestrator.build.fmi3_worker SCRIPT OUT.fmu VERSION IDENTITY_JSON PROJECT_DIR...``.
Runs in its own process because pythonfmu3 imports and instantiates the slave class, which must not
leave modules behind in the caller.
"""

from __future__ import annotations

import json
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from pythonfmu3.builder import FmuBuilder

#: Co-Simulation and Model Exchange flags we state explicitly.  pythonfmu3 0.3.4's ``to_xml`` writes
#: ``canHandleVariableCommunicationStepSize`` and ``needsCompletedIntegratorStep`` from a stale loop
#: variable (the value of the last common option), so they are passed to the builder and checked here.
CS_FLAGS = {"canHandleVariableCommunicationStepSize": "true", "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true"}
ME_FLAGS = {"needsCompletedIntegratorStep": "false", "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true"}


def finish_description(xml: bytes, version: str, identity: dict[str, str]) -> bytes:
    """Return ``xml`` with ``version``, the generation tool, the flags and the identity set.

    The identity (kind, name, build hash, package version) goes into FMI 3.0's ``Annotations`` as
    ``<Annotation type="iqv-cosim"><Identity .../></Annotation>`` (FMI 3.0 has no
    ``VendorAnnotations``; the FMI 2.0 FMUs carry the same ``Identity`` element there).

    Raises ``ValueError`` if a variable has no description, a Float64 no unit that is defined, or
    the FMU lacks Model Exchange or Co-Simulation, so that no FMU leaves the build without them.
    """
    root = ET.fromstring(xml)
    root.set("version", version)
    root.set("generationTool", f"iqv-cosim {identity['version']} with {root.get('generationTool', 'pythonfmu3')}")
    for tag, flags in (("ModelExchange", ME_FLAGS), ("CoSimulation", CS_FLAGS)):
        node = root.find(tag)
        if node is None:
            raise ValueError(f"the model description has no {tag} element")
        for k, v in flags.items():
            node.set(k, v)
    defined = {u.get("name") for u in root.iter("Unit")}
    variables = root.find("ModelVariables")
    if variables is None:
        raise ValueError("the model description has no ModelVariables element")
    for var in variables:
        if not var.get("description"):
            raise ValueError(f"variable {var.get('name')} has no description")
        if var.tag == "Float64" and var.get("unit") not in defined:
            raise ValueError(f"Float64 variable {var.get('name')} has no defined unit")
    ann = ET.SubElement(ET.SubElement(root, "Annotations"), "Annotation", type="iqv-cosim")
    ET.SubElement(ann, "Identity", identity)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def main(script: str, out: str, version: str, identity: str, *project_dirs: str) -> None:
    with tempfile.TemporaryDirectory(prefix="iqv_pfmu3_") as tmp:
        built = FmuBuilder.build_FMU(Path(script), dest=tmp, project_files=[Path(p) for p in project_dirs],
                                     **{k: True for k in ("canGetAndSetFMUState", "canSerializeFMUState",
                                                          "canHandleVariableCommunicationStepSize")},
                                     needsCompletedIntegratorStep=False)
        with zipfile.ZipFile(built) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = finish_description(data, version, json.loads(identity))
                item.compress_type = zipfile.ZIP_DEFLATED  # pythonfmu3 stores its members uncompressed
                zout.writestr(item, data)


if __name__ == "__main__":
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    main(*sys.argv[1:])
