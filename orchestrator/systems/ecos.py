"""Run an SSP system under ecos (Ecos co-simulation engine, via ecospy), a third FMI 2.0 master.

ecos reads SSP only: a folder with ``SystemStructure.ssd`` (what ``iqv-cosim --write-system``
writes, next to the OSP file) or an ``.ssp`` archive (:mod:`orchestrator.systems.ssp`).  Like libcosim it
steps every model on the values exchanged at t_k (a Jacobi scheme), so its result is compared
with our master's ``jacobi`` ordering.

Two ways in:

* :func:`run_ecos` -- in this process through ecospy's C library (``libecosc.so``);
* :func:`run_ecos_cli` -- the ``ecos`` program shipped in the ecospy wheel, a C++ host with no
  Python in it: a native FMU (``fmus/<vehicle>_me.fmu``, the thruster) runs there as it is, without
  any libpython preloaded; PythonFMU FMUs cannot.

Parameter values: ecos applies an SSD's ``ParameterBindings`` only as a *named* parameter set
(``init(parameter_set=NAME)``, ``ecos simulate --parameterSet NAME``), and then only the sets with
that name.  ``iqv-cosim --write-system`` gives every component's ``ParameterSet`` the one name
``iqv-cosim`` (:data:`orchestrator.systems.structure.PARAMETER_SET`), so its files are applied whole; a
file from elsewhere whose sets carry several names can be renamed to one (:func:`unify_parameter_sets`),
and for such a file :func:`run_ecos` sets the values through ecospy before initialisation instead
(measured: without either, ecos silently runs the FMUs' start values).

ecospy's binaries need Intel TBB (Debian: ``apt-get install libtbb12``); without it the import fails
and :class:`~orchestrator.errors.FmuError` says so.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
import stat
import subprocess
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

from ..errors import FmuError

INSTALL_HINT = "pip install ecospy; its binaries need Intel TBB: apt-get install libtbb12"


def _ecospy():  # noqa: ANN202  (the ecospy module)
    try:
        import ecospy
    except ImportError as exc:
        raise FmuError(f"ecospy is not installed ({exc}); {INSTALL_HINT}") from None
    except OSError as exc:  # the wheel's libecosc.so cannot be loaded, e.g. libtbb.so.12 missing
        raise FmuError(f"ecospy's library does not load ({exc}); {INSTALL_HINT}") from None
    return ecospy


def ssp_location(system: str | Path) -> Path:
    """What ecos opens: the folder of a ``SystemStructure.ssd`` (file or folder) or an ``.ssp`` archive."""
    path = Path(system).resolve()
    if path.suffix == ".ssp" and path.is_file():
        return path
    folder = path.parent if path.is_file() else path
    if path.is_file() and path.name != "SystemStructure.ssd":
        raise FmuError(f"{path}: ecos reads SSP only (a SystemStructure.ssd or an .ssp archive), not {path.name}")
    if not (folder / "SystemStructure.ssd").is_file():
        raise FmuError(f"{folder}: no SystemStructure.ssd (ecos reads SSP only; iqv-cosim --write-system writes one)")
    return folder


def parameter_set_names(ssd: bytes) -> list[str]:
    """The distinct ``ParameterSet`` names of an SSD document, in order of appearance."""
    root = ET.fromstring(ssd)
    return list(dict.fromkeys(e.get("name", "") for e in root.iter() if e.tag.endswith("}ParameterSet")))


def unify_parameter_sets(ssd_file: str | Path, name: str = "iqv-cosim") -> Path:
    """Give every ``ParameterSet`` of ``ssd_file`` the name ``name`` (in place), so that ecos applies
    all of them with ``parameter_set=name``; returns the file."""
    path = Path(ssd_file)
    tree = ET.parse(path)
    for prefix, uri in (("ssd", "http://ssp-standard.org/SSP1/SystemStructureDescription"),
                        ("ssc", "http://ssp-standard.org/SSP1/SystemStructureCommon"),
                        ("ssv", "http://ssp-standard.org/SSP1/SystemStructureParameterValues"),
                        ("osp", "http://opensimulationplatform.com/SSP/OSPAnnotations")):
        ET.register_namespace(prefix, uri)
    for e in tree.getroot().iter():
        if e.tag.endswith("}ParameterSet"):
            e.set("name", name)
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


@dataclasses.dataclass
class EcosResult:
    """What :func:`run_ecos` produced: columns ``time`` and ``comp.var`` (rows after steps 1..n) and
    how the parameter values were applied."""

    columns: dict[str, np.ndarray]
    parameters: str

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def run_ecos(system: str | Path, n_steps: int, record: Mapping[str, Sequence[str]],
             h: float | None = None, fmu_dirs: Sequence[str | Path] = ()) -> EcosResult:
    """Step an SSP system ``n_steps`` times under ecos, recording ``record`` (component -> variables).

    ``h`` defaults to the system's ``baseStepSize``.  The rows are the values after steps 1..n,
    like :func:`orchestrator.systems.libcosim.run_libcosim`.  Parameter values: the file's single
    parameter-set name if it has one, else each value set through ecospy before initialisation.
    The system's FMUs must lie where :func:`orchestrator.systems.structure.read_system` allows (its folder,
    our built FMUs, an archive's members) or in ``fmu_dirs``; it is read, and refused, before ecos loads any.
    """
    ecospy = _ecospy()
    location = ssp_location(system)
    spec, ssd, types = _read(location, fmu_dirs)
    h = spec.h if h is None else h
    sets = parameter_set_names(ssd)
    ecospy.EcosLib.set_log_level("err")
    try:
        sim = ecospy.EcosSimulation(ssp_path=str(location), step_size=float(h))
    except Exception as exc:  # noqa: BLE001  (ecospy raises plain Exception with ecos's message)
        raise FmuError(f"ecos could not load {location}: {exc}") from None
    names = [f"{comp}::{var}" for comp, vs in record.items() for var in vs]
    cols = [f"{comp}.{var}" for comp, vs in record.items() for var in vs]
    rows, times = [], []
    try:
        if len(sets) == 1:
            how = f"parameter set {sets[0]!r} of the file"
            ok = sim.init(parameter_set=sets[0])
        else:
            how = "set through ecospy before initialisation" if sets else "none in the file"
            _set_values(sim, spec, types)
            ok = sim.init()
        if not ok:
            raise FmuError(f"ecos could not initialise {location}: {ecospy.EcosLib.get_last_error()}")
        get = sim.get_real
        for k in range(n_steps):
            t = sim.step()
            try:
                rows.append([get(n) for n in names])
            except Exception as exc:  # noqa: BLE001
                raise FmuError(f"ecos at step {k + 1}: {exc}") from None
            times.append(t)
        sim.terminate()
    finally:
        sim.free()
    data = np.array(rows).reshape(len(rows), len(names))
    out = {"time": np.array(times)}
    out.update({c: data[:, i] for i, c in enumerate(cols)})
    return EcosResult(out, how)


def _ssd_bytes(location: Path) -> bytes:
    from .ssp import SSD_NAME

    if location.suffix == ".ssp":
        with zipfile.ZipFile(location) as z:
            return z.read(SSD_NAME)
    return (location / SSD_NAME).read_bytes()


def _read(location: Path, fmu_dirs: Sequence[str | Path] = ()) -> tuple[Any, bytes, dict[str, dict[str, str]]]:
    """(SystemSpec, SSD bytes, {component: {variable: FMI type}}) of a folder or an ``.ssp`` archive."""
    from ..fmu import describe_fmu
    from .ssp import SSD_NAME, read_ssp
    from .structure import read_system

    def types(spec: Any) -> dict[str, dict[str, str]]:
        return {c: {n: v.type for n, v in describe_fmu(p).variables.items()} if Path(p).is_file() else {}
                for c, p in spec.components.items()}

    if location.suffix == ".ssp":
        with tempfile.TemporaryDirectory(prefix="iqv_ecos_") as tmp, zipfile.ZipFile(location) as z:
            spec = read_ssp(location, tmp, fmu_dirs)
            return spec, z.read(SSD_NAME), types(spec)
    spec = read_system(location / SSD_NAME, fmu_dirs)
    return spec, (location / SSD_NAME).read_bytes(), types(spec)


def _set_values(sim: Any, spec: Any, types: Mapping[str, Mapping[str, str]]) -> None:
    """Every parameter value of ``spec`` through ecospy (Integer variables as integers)."""
    for comp, values in spec.parameters.items():
        for var, value in values.items():
            kind = types.get(comp, {}).get(var, "Real")
            try:
                if kind in ("Integer", "Enumeration"):
                    sim.set_integer(f"{comp}::{var}", int(value))
                elif kind == "Boolean":
                    sim.set_bool(f"{comp}::{var}", bool(value))
                else:
                    sim.set_real(f"{comp}::{var}", float(value))
            except Exception as exc:  # noqa: BLE001
                raise FmuError(f"ecos cannot set {comp}.{var} = {value!r}: {exc}") from None


def ecos_executable(dest: Path | None = None) -> Path:
    """The ``ecos`` program of the ecospy wheel, copied to ``dest`` and made executable (the wheel
    installs it without the execute bit)."""
    ecospy = _ecospy()
    src = Path(ecospy.__file__).resolve().parent / "binaries" / "ecos"
    if not src.is_file():
        raise FmuError(f"ecospy has no ecos program at {src}")
    dest = Path(dest) if dest else Path(tempfile.gettempdir()) / f"iqv-ecos-{os.getuid()}"
    dest.mkdir(parents=True, exist_ok=True)
    exe = dest / "ecos"
    if not exe.is_file() or exe.stat().st_size != src.stat().st_size:
        tmp = dest / f"ecos.{os.getpid()}.part"
        shutil.copyfile(src, tmp)
        tmp.chmod(tmp.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        os.replace(tmp, exe)
    return exe


def run_ecos_cli(system: str | Path, t_final: float, h: float, workdir: Path,
                 env: Mapping[str, str] | None = None, timeout: float = 300.0) -> dict[str, np.ndarray]:
    """Run ``ecos simulate`` (no Python in the process) on an SSP system; return its CSV as columns.

    The columns are named ``comp.var`` (ecos writes ``comp::var[REAL]``), plus ``time``; the
    rows are t_0 .. t_final.  The file must carry its parameter values under one parameter-set name
    (:func:`unify_parameter_sets`).  ``env`` defaults to this process's environment without
    ``LD_PRELOAD``, ``PYTHONPATH`` and ``PYTHONHOME``.
    """
    exe = ecos_executable(Path(workdir) / "bin")
    location = ssp_location(system)
    sets = parameter_set_names(_ssd_bytes(location))
    if len(sets) > 1:
        raise FmuError(f"{location}: ecos simulate applies one named parameter set, the file has {len(sets)} "
                       f"({', '.join(sets)}); rename them to one (orchestrator.systems.ecos.unify_parameter_sets)")
    run_env = dict(env) if env is not None else {k: v for k, v in os.environ.items()
                                                 if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    out_dir = Path(workdir) / "run"
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [str(exe), "simulate", "--path", str(location), "--stepSize", repr(float(h)), "--stopTime",
           repr(float(t_final)), "--noParallel", "-l", "err"] + (["--parameterSet", sets[0]] if sets else [])
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=out_dir, env=run_env, timeout=timeout)
    if res.returncode != 0:
        last = (res.stderr.strip() or res.stdout.strip()).splitlines()[-1:] or ["(no output)"]
        raise FmuError(f"ecos simulate exited {res.returncode}: {last[0]}")
    found = sorted(out_dir.rglob("*.csv"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise FmuError(f"ecos simulate wrote no CSV under {out_dir}")
    with open(found[-1], newline="") as fh:
        rows = list(csv.reader(fh))
    header = [c.strip().split("[")[0].replace("::", ".") for c in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}
