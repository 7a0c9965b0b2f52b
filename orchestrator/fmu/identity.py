"""What an FMU says it is: the identity that ``iqv-build`` writes into each of our FMUs.

Our model descriptions carry ``<VendorAnnotations><Tool name="iqv-cosim"><Identity kind="plant"
name="cranger" build="<hash>" version="0.1.0"/></Tool></VendorAnnotations>``: the kind (plant,
controller, reference, disturbance), the vehicle data file or the law, the build hash of the sources
and the package version.  The scenario layer reads it instead of guessing from numbers or names; a
third-party FMU has none and works through variable names and mappings.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree
from xml.etree.ElementTree import Element


@dataclasses.dataclass(frozen=True)
class FmuIdentity:
    """The identity of one of our FMUs."""

    kind: str       #: plant, controller, reference or disturbance
    name: str       #: vehicle data file (plants), law (controllers), "paper" (sources)
    build: str      #: hash of everything that went into the FMU
    version: str    #: iqv-cosim version that built it


def read_identity(root: Element) -> FmuIdentity | None:
    """The identity in a parsed ``modelDescription.xml`` (its root element), or None for a foreign FMU.

    FMI 2.0 keeps it in ``VendorAnnotations/Tool[@name="iqv-cosim"]``, FMI 3.0 (which has no
    VendorAnnotations) in ``Annotations/Annotation[@type="iqv-cosim"]``.
    """
    holders = [t for t in root.iterfind("VendorAnnotations/Tool") if t.get("name") == "iqv-cosim"]
    holders += [a for a in root.iterfind("Annotations/Annotation") if a.get("type") == "iqv-cosim"]
    for holder in holders:
        ident = holder.find("Identity")
        if ident is not None:
            fields: dict[str, Any] = {f.name: ident.get(f.name, "") for f in dataclasses.fields(FmuIdentity)}
            return FmuIdentity(**fields)
    return None


def fmu_version(path: Path) -> str | None:
    """The ``version`` recorded in one of our built FMUs' model description (the build's
    ``<package>+<source hash>``), or None if unreadable.  For our own build outputs only: an FMU
    from elsewhere is read through :func:`orchestrator.fmu.describe_fmu`."""
    try:
        with zipfile.ZipFile(path) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return None
    return root.get("version")
