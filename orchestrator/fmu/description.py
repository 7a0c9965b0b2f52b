"""An FMU's model description, read and checked once: what the rest of the FMU layer is built on.

:func:`describe_fmu` reads and checks a model description (one line that says which FMU and why when
it is unusable: missing file, not a zip, a hostile or corrupt archive, FMI 1.0, no binary for this
platform) and keeps it per file version, so that a process that plans many runs on the same files
reads each once.  Variables are given in FMI 2 terms for every version (an FMI 3 scalar ``Float64``
is ``Real``, ``Int32`` is ``Integer``).
"""

from __future__ import annotations

import collections
import dataclasses
import io
import zipfile
from pathlib import Path
from typing import Any

from fmpy import platform, platform_tuple, read_model_description

from ..errors import FmuError
from .archive import ArchiveLimits, FmuArchive, check_identifier, parse_description
from .identity import FmuIdentity, read_identity
from .values import UnitDef, unit_definitions

__all__ = ["CS", "ME", "FmuDescription", "describe_fmu", "inspect_fmu", "read_description"]

CS, ME = "CoSimulation", "ModelExchange"
#: FMI 3 scalar types shown under their FMI 2 name (the master connects "Real" to "Real")
_FMI2_NAMES = {"Float64": "Real", "Int32": "Integer"}


@dataclasses.dataclass(frozen=True)
class FmuDescription:
    """An FMU's model description, read once.

    Attributes
    ----------
    path : Path
    md : fmpy.model_description.ModelDescription
        FMPy's description (FMI 3 types under their FMI 3 names).
    identity : FmuIdentity or None
        Ours (``iqv-build``), None for a third-party FMU.
    variables : dict
        Variables by name in FMI 2 terms: an FMI 3 scalar ``Float64`` has ``type == "Real"``, ``Int32``
        ``"Integer"`` (the FMI 3 name stays in ``fmi3_type``); other FMI 3 types and arrays keep theirs.
    fmi_version : str
        "2.0" or "3.0".
    interfaces : tuple of str
        The interfaces that have a binary for this platform ("CoSimulation", "ModelExchange").
    identifiers : dict
        modelIdentifier by interface.
    platform_dir : str
        Folder under ``binaries/`` for this platform ("linux64" for FMI 2, "x86_64-linux" for FMI 3).
    units : dict
        The ``UnitDefinitions`` that have a ``BaseUnit``, by name (:class:`orchestrator.fmu.values.UnitDef`).
    """

    path: Path
    md: Any
    identity: FmuIdentity | None
    variables: dict[str, Any]
    fmi_version: str = "2.0"
    interfaces: tuple[str, ...] = (CS,)
    identifiers: dict[str, str] = dataclasses.field(default_factory=dict)
    platform_dir: str = platform
    units: dict[str, UnitDef] = dataclasses.field(default_factory=dict)


def inspect_fmu(path: str | Path) -> Any:
    """Read and check an FMU's model description; returns FMPy's ``ModelDescription`` (see :func:`describe_fmu`)."""
    return describe_fmu(path).md


#: descriptions already read in this process, by (path as given, device, inode, size, mtime, limits); read-only,
#: at most 64
_DESCRIPTIONS: collections.OrderedDict[tuple[Any, ...], FmuDescription] = collections.OrderedDict()


def describe_fmu(path: str | Path, limits: ArchiveLimits | None = None) -> FmuDescription:
    """Read and check an FMU's model description once per file version in this process.

    A campaign worker plans thousands of cases on the same files: the description of an unchanged file
    (same path, size and modification time) is read once; the object is shared, so treat it as read-only.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    limits : ArchiveLimits, optional
        Size limits for reading the archive (default: from the environment).

    Returns
    -------
    FmuDescription
        The checked description (:func:`read_description`): FMI version, interfaces, variables.

    Raises
    ------
    FmuError
        One line naming the file and what is wrong with it.
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return read_description(p, limits)
    limits = limits if limits is not None else ArchiveLimits.from_env()
    # the path as given with the file's identity (no path resolution: a few lstat calls a name, per case)
    key = (str(p), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, limits)
    desc = _DESCRIPTIONS.get(key)
    if desc is None:
        desc = _DESCRIPTIONS[key] = read_description(p, limits)
        while len(_DESCRIPTIONS) > 64:
            _DESCRIPTIONS.popitem(last=False)
    else:
        _DESCRIPTIONS.move_to_end(key)
    return desc


def read_description(path: str | Path, limits: ArchiveLimits | None = None) -> FmuDescription:
    """Read and check an FMU's model description; raise :class:`FmuError` with one clear line.

    The archive's member names and sizes are checked first (:class:`orchestrator.fmu.archive.FmuArchive`),
    the description is parsed with a locked-down parser, every ``modelIdentifier`` must be a C
    identifier, and at least one declared interface must have a binary for this platform.
    """
    path = Path(path)
    archive = FmuArchive(path, limits)
    xml = archive.read_description()
    root = parse_description(path, xml, archive.limits)
    version = root.get("fmiVersion", "?")
    if version.startswith("1."):
        raise FmuError(f"{path}: FMI {version} FMU; only FMI 2.0 and 3.0 FMUs are supported")
    if not (version.startswith("2.") or version.startswith("3.")):
        raise FmuError(f"{path}: fmiVersion {version!r}; only FMI 2.0 and 3.0 FMUs are supported")
    fmi3 = version.startswith("3.")
    plat = platform_tuple if fmi3 else platform
    identifiers = {kind: check_identifier(path, el.get("modelIdentifier"), kind)
                   for kind in (CS, ME) if (el := root.find(kind)) is not None}
    if not identifiers:
        se = " (only ScheduledExecution, which this master does not run)" if root.find("ScheduledExecution") \
            is not None else ""
        raise FmuError(f"{path}: neither a CoSimulation nor a ModelExchange interface in modelDescription.xml{se}")
    usable = tuple(kind for kind, ident in identifiers.items() if f"binaries/{plat}/{ident}.so" in archive.names)
    if not usable:
        ident = next(iter(identifiers.values()))
        have = sorted({n.split("/")[1] for n in archive.names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuError(f"{path}: no {plat} binary binaries/{plat}/{ident}.so "
                       f"(platforms in the FMU: {', '.join(have) or 'none'})")
    try:
        # FMPy parses exactly the bytes checked above (a one-member zip in memory)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as z:
            z.writestr("modelDescription.xml", xml)
        buf.seek(0)
        md = read_model_description(buf, validate=False)
    except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exceptions)
        raise FmuError(f"{path}: invalid model description: {str(exc).splitlines()[0]}") from None
    variables = {v.name: (_fmi2_view(v) if fmi3 else v) for v in md.modelVariables}
    return FmuDescription(path, md, read_identity(root), variables, "3.0" if fmi3 else "2.0", usable,
                          identifiers, plat, unit_definitions(md))


class Fmi3Variable:
    """An FMI 3 variable in FMI 2 terms: FMPy's variable with ``type`` "Real" for a scalar Float64 and
    "Integer" for a scalar Int32; ``fmi3_type`` is the FMI 3 name; every other attribute is FMPy's."""

    __slots__ = ("_v", "type", "fmi3_type")

    def __init__(self, v: Any) -> None:
        self._v, self.fmi3_type = v, v.type
        self.type = v.type if v.dimensions else _FMI2_NAMES.get(v.type, v.type)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._v, name)

    def __repr__(self) -> str:
        return f"Fmi3Variable({self._v!r}, type={self.type!r})"


def _fmi2_view(v: Any) -> Fmi3Variable:
    return Fmi3Variable(v)
