"""The loader shim of the PythonFMU FMUs (orchestrator/build/shim.py): compiled cleanly, exporting what PythonFMU's
binary exports, and part of every build hash (a shim change, another venv or a lost compiler rebuilds)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator.build import fmi3, shim, targets

pytestmark = pytest.mark.skipif(shim.unavailable() != "", reason="no C compiler or Python.h: the shim is not built")


def _exports(lib: bytes, tmp_path, name: str) -> set[str]:
    path = tmp_path / name
    path.write_bytes(lib)
    out = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True).stdout
    return {f[2] for f in (ln.split() for ln in out.splitlines()) if len(f) == 3 and f[1] == "T"}


@pytest.mark.skipif(shutil.which("nm") is None or shutil.which("readelf") is None, reason="binutils not installed")
@pytest.mark.parametrize("fmu, folder", [("cranger.fmu", "linux64"), ("fmi3/cranger.fmu", "x86_64-linux")])
def test_the_shim_compiles_cleanly_and_exports_exactly_what_pythonfmus_binary_exports(fmus, tmp_path, fmu, folder):
    version = 3 if fmu.startswith("fmi3") else 2
    built = shim.binary(version)
    assert built.warnings == ""                                               # -Wall -Wextra: nothing
    with zipfile.ZipFile(fmus / fmu) as z:
        ident = next(n for n in z.namelist() if n.endswith(shim.BACKEND_SUFFIX)).split("/")[-1].split(".")[0]
        front = z.read(f"binaries/{folder}/{ident}.so")
        backend = z.read(f"binaries/{folder}/{ident}{shim.BACKEND_SUFFIX}")
    assert front == built.data
    prefix = f"fmi{version}"
    ours = _exports(front, tmp_path, "front.so")
    assert ours == {s for s in _exports(backend, tmp_path, "backend.so") if s.startswith(prefix)}
    assert len(ours) == {2: 34, 3: 75}[version]
    dyn = subprocess.run(["readelf", "-d", str(tmp_path / "front.so")], capture_output=True, text=True).stdout
    assert "NODELETE" in dyn                                                  # the exit handler outlives dlclose()
    assert [ln.split("[")[1].rstrip("]") for ln in dyn.splitlines() if "(NEEDED)" in ln] == ["libc.so.6"]


def test_another_venv_a_shim_change_or_a_lost_compiler_changes_the_build_hash(monkeypatch, fmus):
    t2, t3, native = targets.TARGETS["cranger"], fmi3.FMI3_TARGETS["fmi3/cranger"], targets.TARGETS["cranger_me"]
    before = (targets.source_hash(t2), fmi3.source_hash(t3), targets.source_hash(native))
    stamp = targets._fingerprint(t2, fmus / "cranger.fmu")
    monkeypatch.setattr(sys, "prefix", "/another/venv")                       # another venv: its paths in the cfg
    monkeypatch.setattr(sys, "executable", "/another/venv/bin/python")
    assert targets.source_hash(t2) != before[0] and fmi3.source_hash(t3) != before[1]
    assert targets._fingerprint(t2, fmus / "cranger.fmu") != stamp            # the stat stamp does not hide it
    assert targets.source_hash(native) == before[2]                           # a native FMU needs no Python
    monkeypatch.undo()
    assert (targets.source_hash(t2), fmi3.source_hash(t3)) == before[:2]
    monkeypatch.setattr(shim, "unavailable", lambda: "no C compiler found")    # built without the shim
    assert targets.source_hash(t2) != before[0] and targets._fingerprint(t2, fmus / "cranger.fmu") != stamp
    monkeypatch.undo()
    monkeypatch.setattr(shim, "SOURCES", (*shim.SOURCES, targets.BUILD_DIR / "paths.py"))  # the shim's sources
    assert targets.source_hash(t2) != before[0] and fmi3.source_hash(t3) != before[1]


def test_the_configuration_names_this_machines_python_and_the_way_out():
    text = shim.config_text("use its native build cranger_me.fmu (no Python needed)")
    values = dict(ln.split("=", 1) for ln in text.splitlines() if "=" in ln and not ln.startswith("#"))
    assert Path(values["executable"]).resolve() == Path(sys.executable).resolve()
    # one name whichever link of the venv runs the build (iqv-build's python3, .venv/bin/python): one hash
    assert values["executable"] == f"{sys.prefix}/bin/python{sys.version_info[0]}"
    assert values["version"] == f"{sys.version_info[0]}.{sys.version_info[1]}"
    assert values["libpython"] == str(shim.find_libpython()) and "libpython3" in values["libpython"]
    assert values["hint"].startswith("use its native build cranger_me.fmu")
    assert "IQV_LIBPYTHON" in text                                            # the comment says what to do elsewhere
