"""What a non-Python host needs to run an FMU, printed as shell lines (``eval`` them).

``python -m interop.chost.hostenv``
    ``export LD_PRELOAD=<libpython>``, ``export PYTHONPATH=<site-packages>`` and
    ``export PYTHONNOUSERSITE=1`` for the interpreter that runs this module (for a venv: the base
    installation's libpython and the venv's site-packages; :func:`interop.chost.run.find_libpython`):
    what a PythonFMU FMU built *without* the loader shim needs (ours find their Python themselves,
    docs/design.md trap F11).
``python -m interop.chost.hostenv --fmu FMU --unzip DIR``
    unzips the FMU into DIR and prints ``FMU_LIB=...`` (the linux64 binary), ``FMU_GUID=...``,
    ``FMU_RESOURCES=file://...`` and ``VR_<name>=<value reference>`` for every variable whose
    name is a shell identifier.

Every value is shell-quoted, so paths with blanks survive ``eval``.  Nothing here is specific to a
machine: the paths come from ``sysconfig`` and the FMU's own model description.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from .run import HostError, find_libpython, site_packages, xml_attr


def environment_lines() -> list[str]:
    """``export`` lines for LD_PRELOAD, PYTHONPATH and PYTHONNOUSERSITE."""
    return [f"export LD_PRELOAD={shlex.quote(str(find_libpython()))}",
            f"export PYTHONPATH={shlex.quote(':'.join(site_packages()))}",
            "export PYTHONNOUSERSITE=1"]


def fmu_lines(fmu: Path, unzip_dir: Path) -> list[str]:
    """Unzip ``fmu`` into ``unzip_dir``; assignments for its binary, GUID, resources and value references."""
    if not fmu.is_file():
        raise HostError(f"{fmu}: no such FMU (build it with .venv/bin/iqv-build)")
    unzip_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip_dir)
    root = ElementTree.parse(unzip_dir / "modelDescription.xml").getroot()
    ident = xml_attr(root.find("CoSimulation"), "modelIdentifier", f"{fmu}: CoSimulation")
    lib = (unzip_dir / "binaries" / "linux64" / f"{ident}.so").resolve()
    out = [f"FMU_LIB={shlex.quote(str(lib))}", f"FMU_GUID={shlex.quote(xml_attr(root, 'guid', str(fmu)))}",
           f"FMU_RESOURCES={shlex.quote((unzip_dir / 'resources').resolve().as_uri())}"]
    for sv in root.iter("ScalarVariable"):
        name = xml_attr(sv, "name", f"{fmu}: ScalarVariable")
        if name.isidentifier() and name.isascii():
            out.append(f"VR_{name}={sv.get('valueReference')}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.chost.hostenv", description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, help="an FMU to unzip and describe (instead of the environment)")
    ap.add_argument("--unzip", type=Path, metavar="DIR", help="where to unzip --fmu")
    args = ap.parse_args(argv)
    try:
        if args.fmu:
            if not args.unzip:
                ap.error("--fmu needs --unzip DIR")
            lines = fmu_lines(args.fmu, args.unzip)
        else:
            lines = environment_lines()
    except (HostError, OSError, zipfile.BadZipFile) as exc:
        print(f"hostenv: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
