"""Pack a system as an SSP archive (``.ssp``: SSP 1.0, a zip with ``SystemStructure.ssd`` and the FMUs).

:func:`write_ssp` packs a :class:`~orchestrator.systems.structure.SystemSpec`, :func:`pack_ssp` the
system files that ``iqv-cosim --write-system`` writes (``SystemStructure.ssd`` or
``OspSystemStructure.xml``).  Inside the archive the FMUs are ``resources/<file name>.fmu`` and the
SSD refers to them relatively, as SSP 1.0 sec. 4 lays out; the parameter values stay inline.
:func:`unpack_ssp` extracts an archive and :func:`read_ssp` reads it back.  ecos
(:mod:`orchestrator.systems.ecos`) and libcosim run such archives.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path

from ..errors import ScenarioError
from ..fmu.archive import ArchiveLimits
from .structure import SystemSpec, read_system, write_ssd

SSD_NAME = "SystemStructure.ssd"


def _resource_names(spec: SystemSpec) -> dict[Path, str]:
    """A distinct ``resources/`` file name per FMU file (the same file used twice is stored once)."""
    names: dict[Path, str] = {}
    taken: set[str] = set()
    for path in spec.components.values():
        path = Path(path).resolve()
        if path in names:
            continue
        stem, name, n = path.stem, path.name, 1
        while name in taken:
            n += 1
            name = f"{stem}_{n}{path.suffix}"
        names[path] = name
        taken.add(name)
    return names


def write_ssp(spec: SystemSpec, out: str | Path) -> Path:
    """Write ``spec`` as the archive ``out`` (``.ssp``); returns its path."""
    out = Path(out)
    if out.suffix != ".ssp":
        raise ScenarioError(f"{out}: an SSP archive's name ends in .ssp")
    for comp, path in spec.components.items():
        if not Path(path).is_file():
            raise ScenarioError(f"cannot pack {out.name}: component {comp}'s FMU {path} does not exist")
    names = _resource_names(spec)
    with tempfile.TemporaryDirectory(prefix="iqv_ssp_") as tmp:
        stage = Path(tmp)
        (stage / "resources").mkdir()
        for src, name in names.items():
            shutil.copyfile(src, stage / "resources" / name)
        packed = dataclasses.replace(spec, components={
            c: stage / "resources" / names[Path(p).resolve()] for c, p in spec.components.items()})
        ssd = write_ssd(packed, stage)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ScenarioError(f"cannot write {out}: {exc.strerror or exc}") from None
        partial = out.with_name(out.name + ".part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(ssd, SSD_NAME)
            for name in sorted(names.values()):
                z.write(stage / "resources" / name, f"resources/{name}")
        partial.replace(out)
    return out


def pack_ssp(system_file: str | Path, out: str | Path) -> Path:
    """Pack a written system (``SystemStructure.ssd``, ``OspSystemStructure.xml`` or their folder) as ``out``."""
    return write_ssp(read_system(system_file), out)


def unpack_ssp(ssp: str | Path, dest: str | Path) -> Path:
    """Extract ``ssp`` into ``dest``; returns the path of its ``SystemStructure.ssd``."""
    ssp, dest = Path(ssp), Path(dest)
    if not zipfile.is_zipfile(ssp):
        raise ScenarioError(f"{ssp}: not an SSP archive (not a zip file)")
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        if SSD_NAME not in names:
            raise ScenarioError(f"{ssp}: no {SSD_NAME} at the top of the archive")
        limits = ArchiveLimits.from_env()
        if len(names) > limits.max_members:
            raise ScenarioError(f"{ssp}: {len(names)} entries, more than the {limits.max_members} allowed "
                                "(IQV_FMU_MAX_MEMBERS)")
        total = sum(i.file_size for i in z.infolist())
        if total > limits.max_extracted_bytes:
            raise ScenarioError(f"{ssp}: would extract {total / 2**20:.0f} MiB, more than the "
                                f"{limits.max_extracted_bytes / 2**20:.0f} MiB allowed (IQV_FMU_MAX_EXTRACTED_MB)")
        for name in names:
            target = (dest / name).resolve()
            if "\\" in name or not target.is_relative_to(dest.resolve()):
                raise ScenarioError(f"{ssp}: entry {name!r} points outside the archive")
        try:
            z.extractall(dest)
        except (OSError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
            raise ScenarioError(f"{ssp}: corrupt archive ({exc})") from None
    return dest / SSD_NAME


def read_ssp(ssp: str | Path, dest: str | Path | None = None, extra_dirs: Sequence[str | Path] = ()) -> SystemSpec:
    """The :class:`SystemSpec` of an archive, extracted into ``dest`` (component paths point there).

    Without ``dest`` only the structure is read (the component paths then do not exist).  Every component
    must be a member of the archive (an SSD naming ``../../x.fmu`` or an absolute path is refused) unless
    its FMU lies in one of ``extra_dirs`` (folders the user allowed).
    """
    if dest is not None:
        return read_system(unpack_ssp(ssp, dest), extra_dirs, own_fmus=False, archive=str(ssp))
    with tempfile.TemporaryDirectory(prefix="iqv_ssp_") as tmp:
        return read_system(unpack_ssp(ssp, tmp), extra_dirs, own_fmus=False, archive=str(ssp))
