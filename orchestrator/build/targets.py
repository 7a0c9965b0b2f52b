"""The FMUs we build (:data:`TARGETS`) and building them into ``fmus/`` (``iqv-build``: :mod:`orchestrator.cli.build`).

Each FMU is self-contained and safe to load beside any other FMU in one process:

* the packages it needs (``plant_fmu``, and ``controller_fmu`` for controllers)
  are vendored into its ``resources/`` under a private name
  ``iqvlib_<hash>``, where ``<hash>`` is a digest of their sources, the data
  files and the PythonFMU version; a host that has iqv-cosim installed does
  not leak its own copy into the FMU, and an FMU rebuilt from changed sources
  gets new module names (``docs/design.md``, trap F1);
* the FMU's script module is ``iqv_<target>_<hash>`` and its class is unique
  per target (PythonFMU finds it with the regex ``class X(Fmi2Slave):``, so
  the script imports our base class under the name ``Fmi2Slave``);
* ``pythonfmu build`` runs in a subprocess (``orchestrator.build.pythonfmu_worker``),
  which also writes units, ``UnitDefinitions`` and the build hash (as the
  model ``version``) into ``modelDescription.xml``;
* its Linux binary is then the loader shim (:mod:`orchestrator.build.shim`), which
  finds the build's Python in a host without one and fixes PythonFMU's exit-time
  heap corruption (docs/design.md, traps F11, F12); without a C compiler the FMU
  is built without it, with one warning line.

Building is idempotent: an FMU whose recorded hash equals the current one is
left alone.  Built FMUs are build outputs (git-ignored).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from controller_fmu.laws import law_names, law_summary, law_title
from plant_fmu.vehicles import load_vehicle, vehicle_names

from ..fmu.identity import fmu_version
from ..version import package_version
from . import shim
from .lock import build_lock
from .native import NativeBuildError, build_native_plant, find_compiler, native_input_files
from .native import model_identifier as native_model_identifier
from .native import source_hash as native_source_hash
from .native_twins import NativeTwin, TwinTarget, build_native_twins, twin_targets
from .paths import BUILD_DIR, REPO_ROOT, fmu_dir

#: the kinds of FMU we build (written into each FMU's identity)
KINDS = ("plant", "controller", "reference", "disturbance")


@dataclasses.dataclass(frozen=True)
class Target:
    """One FMU to build: ``<name>.fmu`` with class ``class_name`` deriving from ``base``.

    ``kind`` and ``subject`` (the vehicle data file or the law) are the FMU's identity, written
    into its model description at build time and read back at run time (:mod:`orchestrator.fmu.identity`).
    """

    name: str
    class_name: str
    base: str                       # "package.module:Class" inside the vendored library
    attrs: tuple[tuple[str, str], ...]  # class attributes of the generated subclass (repr'd)
    packages: tuple[str, ...]
    doc: str
    kind: str
    subject: str
    #: "pythonfmu" (a PythonFMU slave class) or "native" (C, built by orchestrator.build.native)
    builder: str = "pythonfmu"


def _camel(name: str) -> str:
    return "".join(part[:1].upper() + part[1:].lower() for part in re.split(r"[^0-9A-Za-z]+", name) if part)


def _targets() -> dict[str, Target]:
    """Every FMU we build, derived from the data: one plant per vehicle data file, one controller per
    law of ``controller_fmu/data/gains.json``, the two sources, and one native (C, Model Exchange +
    Co-Simulation) plant ``<vehicle>_me`` per vehicle data file, last (they need a C compiler)."""
    both = ("plant_fmu", "controller_fmu")
    out = [Target(v, f"{_camel(v)}Plant", "plant_fmu.plant_slave:VesselPlant", (("VEHICLE", v),), ("plant_fmu",),
                  f"vessel plant: {load_vehicle(v).title}", "plant", v) for v in vehicle_names()]
    out += [Target(law, f"{_camel(law_title(law))}Controller", "controller_fmu.controller_slave:ControllerSlave",
                   (("LAW", law),), both, law_summary(law), "controller", law) for law in law_names()]
    out += [Target("reference", "PaperReference", "controller_fmu.reference_slave:ReferenceSource", (), both,
                   "desired trajectories of Herman 2025, eqs. 56-57", "reference", "paper"),
            Target("disturbance", "PaperDisturbance", "plant_fmu.disturbance_slave:DisturbanceSource", (),
                   ("plant_fmu",), "time-varying disturbance of Herman 2025, Sec. 5.4", "disturbance", "paper")]
    out += [Target(f"{v}_me", native_model_identifier(v), "plant_fmu/native/plant.c", (), ("plant_fmu",),
                   f"native vessel plant (FMI 2.0 Model Exchange + Co-Simulation, C): {load_vehicle(v).title}",
                   "plant", v, "native") for v in vehicle_names()]
    return {t.name: t for t in out}


#: name -> build target, for every FMU of the package
TARGETS: dict[str, Target] = _targets()
#: ``native/<name>`` -> the native C twin ``fmus/native/<name>.fmu`` of every PythonFMU target (:mod:`.native_twins`)
TWIN_TARGETS = twin_targets(TARGETS)


#: files of the vendored packages that the PythonFMU (FMI 2.0) FMUs leave out: other builds' sources
NOT_VENDORED = ("__pycache__", "*.pyc", "native", "plant_slave_fmi3.py")


def _package_files(pkg: str) -> list[Path]:
    root = REPO_ROOT / pkg
    return sorted(f for f in root.rglob("*")
                  if f.is_file() and f.suffix in (".py", ".json")
                  and not any(fnmatch.fnmatch(part, pat) for part in f.relative_to(root).parts for pat in NOT_VENDORED))


def _input_files(target: Target) -> list[Path]:
    """Every file whose content goes into the FMU (besides the target's own description)."""
    if target.builder == "native":
        return native_input_files()
    files = [Path(__file__), BUILD_DIR / "pythonfmu_worker.py", *shim.SOURCES]
    for pkg in target.packages:
        files += _package_files(pkg)
    return files


def native_twin(target: Target) -> str | None:
    """The file name (under ``fmus/``) of the native build of ``target``: its C twin ``native/<name>.fmu``."""
    if target.builder == "pythonfmu":
        return f"{TWIN_TARGETS[f'native/{target.name}'].name}.fmu" if f"native/{target.name}" in TWIN_TARGETS else None
    return None


def shim_hint(target: Target) -> str:
    """What the loader shim of ``target`` tells a host that lacks the FMU's Python to use instead."""
    twin = native_twin(target)
    if twin:
        return f"use its native build {twin} (no Python needed)"
    return "run it in a Python host (no native build of this FMU yet; README: Which FMU for which host)"


def source_hash(target: Target) -> str:
    """Digest of everything that goes into the FMU (sources, data, template, PythonFMU version, the loader
    shim and the build venv it points to; for a native FMU its C sources and flags)."""
    import pythonfmu

    if target.builder == "native":
        return native_source_hash(target)
    h = hashlib.sha256()
    h.update(f"{package_version()}|{pythonfmu.__version__}|{target!r}".encode())
    for f in _input_files(target):
        if not f.is_relative_to(BUILD_DIR):  # the packages' files by their path too (the build's own by content)
            h.update(str(f.relative_to(REPO_ROOT)).encode())
        h.update(f.read_bytes())
    h.update(shim.hash_input(shim_hint(target)))
    return h.hexdigest()[:10]


#: per build folder: target -> the stat fingerprint of its inputs and of the FMU when last found up to date
STAMPS_FILE = ".iqv-build-stamps.json"


def _fingerprint(target: Target, fmu: Path) -> str:
    """(path, size, mtime) of every input file and of the built FMU: changes whenever a rebuild may be due.

    Checking it costs one ``stat`` per file; only when it changed are the sources read and hashed.
    """
    h = hashlib.sha256(f"{package_version()}|{target!r}".encode())
    if target.builder != "native":  # another venv, or a compiler gained or lost, changes the shim
        h.update(shim.state_key(shim_hint(target)).encode())
    for f in (*_input_files(target), fmu):
        st = f.stat()
        h.update(f"{f}|{st.st_size}|{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _stamps(dest_dir: Path) -> dict[str, str]:
    try:
        data = json.loads((dest_dir / STAMPS_FILE).read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _save_stamp(dest_dir: Path, name: str, fingerprint: str) -> None:
    stamps = _stamps(dest_dir)
    stamps[name] = fingerprint
    tmp = dest_dir / f"{STAMPS_FILE}.{os.getpid()}.tmp"
    try:
        tmp.write_text(json.dumps(stamps, indent=1, sort_keys=True))
        os.replace(tmp, dest_dir / STAMPS_FILE)  # atomic: concurrent builders lose an update, never the file
    except OSError:
        tmp.unlink(missing_ok=True)


def is_up_to_date(target: Target, dest: Path) -> bool:
    """Whether ``dest`` is the build of the current sources: by the stamp (stat only) or else by the hash."""
    if not dest.is_file():
        return False
    fingerprint = _fingerprint(target, dest)
    if _stamps(dest.parent).get(target.name) == fingerprint:
        return True
    if fmu_version(dest) != expected_version(target):
        return False
    _save_stamp(dest.parent, target.name, fingerprint)
    return True


def expected_version(target: Target) -> str:
    return f"{package_version()}+{source_hash(target)}"


def _script(target: Target, lib: str) -> str:
    module, cls = target.base.split(":")
    attrs = "".join(f"    {k} = {v!r}\n" for k, v in target.attrs)
    return (
        f'"""iqv-cosim FMU {target.name}: {target.doc}.\n\n'
        f"Generated by orchestrator.build.targets; edit the sources in the iqv-cosim repository instead.\n"
        f'"""\n\n'
        f"# PythonFMU locates the class with the regex 'class X(Fmi2Slave):', so our base class is\n"
        f"# imported under that name.\n"
        f"from {lib}.{module} import {cls} as Fmi2Slave\n\n"
        f"# PythonFMU 0.7.0 drops one reference to this module's globals per instantiation (it freed\n"
        f"# them on the first load in our tests); IqvSlave.__init__ adds one back, this is the spare.\n"
        f"_KEEP_GLOBALS_ALIVE = [globals()]\n\n\n"
        f"class {target.class_name}(Fmi2Slave):\n"
        f'    """{target.doc}"""\n\n'
        f"    RESOURCE_LIB = {lib!r}\n"
        f"{attrs}\n\n"
        f"# PythonFMU 0.7.0 re-executes this module at every instantiation, and every class object it\n"
        f"# made stays alive (about 11 kB per instance in a long-lived process): keep the first class.\n"
        f"{target.class_name} = globals().setdefault('_FIRST_CLASS', {target.class_name})\n"
    )


def build_one(target: Target, dest_dir: Path, force: bool = False) -> tuple[Path, bool, float]:
    """Build ``target`` into ``dest_dir``; returns (path, built?, seconds)."""
    dest = dest_dir / f"{target.name}.fmu"
    if not force and is_up_to_date(target, dest):
        return dest, False, 0.0
    version = expected_version(target)
    digest = version.split("+")[1]
    t0 = time.perf_counter()
    if target.builder == "native":
        build_native_plant(target.subject, dest_dir, target.name, digest, target.kind)
        _save_stamp(dest_dir, target.name, _fingerprint(target, dest))
        return dest, True, time.perf_counter() - t0
    lib = f"iqvlib_{digest}"
    with tempfile.TemporaryDirectory(prefix="iqv_build_") as tmp:
        stage = Path(tmp) / "stage"
        bundle = stage / lib
        bundle.mkdir(parents=True)
        (bundle / "__init__.py").write_text(f'"""Private copy of iqv-cosim {version} for one FMU."""\n')
        for pkg in target.packages:
            shutil.copytree(REPO_ROOT / pkg, bundle / pkg,
                            ignore=shutil.ignore_patterns(*NOT_VENDORED))
        script = stage / f"iqv_{target.name}_{digest}.py"
        script.write_text(_script(target, lib))
        out = Path(tmp) / f"{target.name}.fmu"
        identity = {"kind": target.kind, "name": target.subject, "build": digest, "version": package_version()}
        cmd = [sys.executable, "-m", "orchestrator.build.pythonfmu_worker", str(script), str(out), str(bundle), version,
               json.dumps(identity)]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), str(stage)]))
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
        if res.returncode != 0:
            msg = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeError(f"building {target.name}.fmu failed: {msg}\n{res.stderr}")
        shim.put_in_front(out, shim_hint(target))
        dest_dir.mkdir(parents=True, exist_ok=True)
        partial = dest.with_suffix(".fmu.part")
        shutil.copyfile(out, partial)
        os.replace(partial, dest)
    _save_stamp(dest_dir, target.name, _fingerprint(target, dest))
    return dest, True, time.perf_counter() - t0


def build_fmus(names: Iterable[str] | None = None, dest_dir: Path | None = None,
               force: bool = False, verbose: bool = False) -> list[Path]:
    """Build the named FMUs (default: all) and return their paths; an FMU already up to date is kept.

    The default build includes the native ones (``*_me`` and the twins ``native/*``) when a C compiler is
    found; without one it builds the others and says so in one line (``verbose``).  A native target named
    explicitly needs the compiler.  The twins come last, each after its PythonFMU FMU.

    Parameters
    ----------
    names : iterable of str, optional
        Targets (``cranger``, ``bsiqv``, ``cranger_me``, ``fmi3/cranger``, ``native/bsiqv``, ...; default: all).
    dest_dir : Path, optional
        Output folder (default: :func:`fmu_dir`).
    force : bool, optional
        Rebuild even if up to date.
    verbose : bool, optional
        Print one line per FMU (built in how long, or up to date).

    Returns
    -------
    list of Path
        The FMU files, in the order of ``names``.

    Raises
    ------
    KeyError
        An unknown target (the message lists the known ones).
    RuntimeError
        A build failed (the message ends with the builder's last line).
    """
    from .fmi3 import FMI3_TARGETS  # FMI 3.0 plants: fmi3/<vehicle> -> fmus/fmi3/

    dest_dir = Path(dest_dir) if dest_dir else fmu_dir()
    known: dict[str, Any] = {**TARGETS, **FMI3_TARGETS, **TWIN_TARGETS}
    asked = list(names) if names else list(known)
    unknown = [n for n in asked if n not in known]
    if unknown:
        raise KeyError(f"unknown FMU target(s) {', '.join(unknown)}; known: {', '.join(known)}")
    if not names:
        asked = _without_native_if_no_compiler(asked, verbose)
    twins = [TWIN_TARGETS[n] for n in asked if n in TWIN_TARGETS]
    first = [n for n in asked if n not in TWIN_TARGETS]
    first += [t.twin for t in twins if t.twin not in first]  # a twin is made from its PythonFMU FMU as built now
    with build_lock(dest_dir):  # another process building into this folder finishes first
        return _build_locked(asked, first, twins, dest_dir, force, verbose)


def _build_locked(asked: list[str], first: list[str], twins: list[TwinTarget], dest_dir: Path, force: bool,
                  verbose: bool) -> list[Path]:
    from .fmi3 import FMI3_TARGETS, build_one_fmi3

    paths = {}
    for n in first:
        if n in FMI3_TARGETS:  # (known[n] is FMI3_TARGETS[n] then, else TARGETS[n])
            path, built, secs = build_one_fmi3(FMI3_TARGETS[n], dest_dir, force)
        else:
            path, built, secs = build_one(TARGETS[n], dest_dir, force)
        if verbose:
            print(f"{path}: " + (f"built in {secs:.2f} s" if built else "up to date"))
        paths[n] = path

    def report(twin: NativeTwin) -> None:
        if verbose:
            print(f"{twin.path}: " + (f"built in {twin.seconds:.2f} s" if twin.built else "up to date"))

    for t, twin in zip(twins, build_native_twins(twins, dest_dir, force, report)):
        paths[t.name] = twin.path
    return [paths[n] for n in asked]


def _without_native_if_no_compiler(names: list[str], verbose: bool) -> list[str]:
    """``names`` without the native targets when there is no C compiler (one line says so)."""
    native = [n for n in names if n in TWIN_TARGETS or (n in TARGETS and TARGETS[n].builder == "native")]
    if not native:
        return names
    try:
        find_compiler()
    except NativeBuildError as exc:
        if verbose:
            shim_why = shim.unavailable()
            also = ("; and without their loader shim, so they run in Python hosts only (README: Which FMU for "
                    "which host)") if shim_why else ""
            print(f"iqv-build: {exc}; building the PythonFMU FMUs only{also}", file=sys.stderr)
            if shim_why:
                shim.mark_warned(shim_why)  # this line said it: no second warning for the shim
        return [n for n in names if n not in native]
    return names


def ensure_fmu(name: str, dest_dir: Path | None = None) -> Path:
    """Path of ``<name>.fmu``, building it first if it is missing or stale.

    Parameters
    ----------
    name : str
        The target (see :func:`build_fmus`).
    dest_dir : Path, optional
        The folder (default: :func:`fmu_dir`).

    Returns
    -------
    Path
        The up-to-date FMU file.
    """
    return build_fmus([name], dest_dir)[0]
