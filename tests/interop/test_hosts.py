"""Our FMUs in third-party hosts: FMPy's command line, libcosim, ``ecos simulate`` (no Python in it) and our C
hosts, which free, ``dlclose`` and exit as the common importers do (docs/design.md, traps F11, F12, F14).

* PythonFMU's own binary (what the build made before the loader shim) aborts a C host at exit ("free():
  corrupted unsorted chunks"); built without a C compiler, the FMU fixes that from its Python code, and the
  shimmed FMU runs in the same host with nothing preloaded; both exit 0 with the same numbers;
* without the FMU's Python, a host gets a failed instantiation and one line, never a signal;
* every FMU we build runs in every host like our master (the README's hosts table, ``interop/hosts/table.py``),
  except FMI 3.0 in libcosim, which has none (the Reference FMU segfaults there too).

The 500-process counts per host are a measurement (``python -m interop.hosts.exits``), not a test; here each
host runs a few processes.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, probe

from interop.hosts import runners, table
from interop.hosts.exercise import exercise
from orchestrator.build import shim

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shim.unavailable() != "",
                                reason="the C hosts and the loader shim are compiled at build time")


@pytest.fixture(scope="module")
def pythonfmu_built(tmp_path_factory) -> tuple[Path, str]:
    """``cranger.fmu`` built where there is no C compiler (``PATH`` without one, no ``CC``), and the build's stderr."""
    d = tmp_path_factory.mktemp("no_compiler")
    (d / "bin").mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env.update(PATH=str(d / "bin"), PYTHONPATH=str(REPO))
    code = ("import sys; from pathlib import Path; from orchestrator.build.targets import TARGETS, build_one; "
            "build_one(TARGETS['cranger'], Path(sys.argv[1]), force=True)")
    res = subprocess.run([sys.executable, "-c", code, str(d)], capture_output=True, text=True, env=env, cwd=REPO,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    return d / "cranger.fmu", res.stderr


def _members(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as z:
        return {n: z.read(n) for n in z.namelist() if n.startswith("binaries/linux64/") or n.endswith(".cfg")}


def test_without_a_c_compiler_the_build_warns_once_and_python_hosts_still_run_it(pythonfmu_built, fmus, tmp_path):
    path, stderr = pythonfmu_built
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: no C compiler found"), stderr
    assert "without their loader shim" in lines[0] and "LD_PRELOAD" in lines[0]
    plain, ours = _members(path), _members(fmus / "cranger.fmu")
    assert sorted(plain) == ["binaries/linux64/CrangerPlant.so"]                  # PythonFMU's binary, no shim
    assert plain["binaries/linux64/CrangerPlant.so"] == ours["binaries/linux64/CrangerPlant.pythonfmu.so"]
    assert "resources/pythonfmu_shim.cfg" in ours
    from orchestrator.fmu.identity import fmu_version

    assert fmu_version(path) != fmu_version(fmus / "cranger.fmu")                # another build hash
    ex = exercise(path)
    master = runners.run_master([ex], tmp_path)[ex.fmu]
    fmpy = runners.run("fmpy", ex, tmp_path)
    assert fmpy.returncode == 0 and table.deviation(master, fmpy)[0] <= table.TOLERANCE["fmpy"]


def test_pythonfmus_own_binary_aborts_a_c_host_at_exit_and_the_shimmed_fmu_does_not(pythonfmu_built, fmus, tmp_path):
    # the old recipe (libpython preloaded, the venv on PYTHONPATH) loads PythonFMU's binary, runs it right,
    # and then exit() corrupts the heap: PythonFMU releases its static shared_ptr<PyState> again from an ELF
    # destructor after exit() freed it (trap F12); one output keeps the heap layout that detects it here.
    # The build without a compiler carries the Python-side fix (plant_fmu/exit_order.py): switched off, the
    # FMU is PythonFMU's as it was before this fix
    old = exercise(pythonfmu_built[0])
    old = dataclasses.replace(old, outputs=old.outputs[:1])
    off = {"IQV_PYTHONFMU_EXIT_FIX": "0"}
    before = [runners.run("chost", old, tmp_path, preload=True, env=off) for _ in range(3)]
    assert all(len(r.rows) == old.steps + 1 for r in before)                     # the results came out first
    aborted = [r for r in before if r.signal_name == "SIGABRT"]
    assert aborted and all("corrupted" in r.message for r in aborted), [(r.returncode, r.message) for r in before]
    fixed = [runners.run("chost", old, tmp_path, preload=True) for _ in range(3)]  # the build without a compiler
    assert [r.returncode for r in fixed] == [0, 0, 0], [r.message for r in fixed]
    new = dataclasses.replace(old, fmu=(fmus / "cranger.fmu").resolve(), shimmed=True)
    after = [runners.run("chost", new, tmp_path, env=off) for _ in range(3)]      # nothing preloaded
    assert [r.returncode for r in after] == [0, 0, 0], [r.message for r in after]
    assert all(r.rows == before[0].rows and r.leftovers == [] for r in after + fixed)  # the same numbers, bit for bit


def _without_python(src: Path, dst: Path) -> Path:
    """A copy whose shim configuration points at a Python that is not there (another machine's)."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as out:
        for item in z.infolist():
            data = z.read(item)
            if item.filename.endswith(shim.CFG_NAME):
                text = re.sub(r"^(libpython|executable|home)=/", r"\1=/nonexistent/", data.decode(), flags=re.M)
                data = text.encode()
            out.writestr(item, data)
    return dst


@pytest.mark.parametrize("fmu", ["cranger.fmu", "fmi3/cranger.fmu"])
def test_without_the_fmus_python_a_host_gets_a_failed_instantiation_and_one_line(fmus, tmp_path, fmu):
    ex = exercise(_without_python(fmus / fmu, tmp_path / "elsewhere.fmu"))
    res = runners.run("chost", ex, tmp_path)
    assert res.returncode == 3 and not res.signal_name                         # no segfault, no abort
    from interop.chost.run import run_fmu

    out = run_fmu(ex.fmu, 2, outputs=("x",), check=False, build_dir=tmp_path / "bin")
    logged = [ln for ln in out["stderr"].splitlines() if "logStatusError" in ln]
    assert out["returncode"] == 3 and len(logged) == 1, out["stderr"]
    v = f"{sys.version_info.major}.{sys.version_info.minor}"
    native = "cranger_me.fmu (" if fmu.startswith("fmi3/") else "native/cranger.fmu ("  # the twin it names
    for words in (f"needs Python {v}", "/nonexistent/", "IQV_LIBPYTHON=", native, "no Python needed"):
        assert words in logged[0], (words, logged[0])
    # the way out that the line names: IQV_LIBPYTHON (this machine's libpython; the venv's packages from the
    # site= lines of the configuration)
    lib = shim.find_libpython()
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    for extra in ({"IQV_LIBPYTHON": str(lib)}, {"IQV_LIBPYTHON": str(lib), "IQV_PYTHON": sys.executable}):
        again = run_fmu(ex.fmu, 40, outputs=("x",), env={**env, **extra}, build_dir=tmp_path / "bin")
        assert again["returncode"] == 0 and len(again["rows"]) == 41, (extra, again["stderr"])
    # ecos logs the line (at debug level) and carries on with the FMU's start values, exit status 0: its choice
    ecos = runners.run("ecos", ex, tmp_path)
    assert ecos.returncode == 0 and not ecos.signal_name


#: one FMU of each kind we build (a PythonFMU plant, law and source; the native ME plant; an FMI 3.0 plant;
#: a native twin of a plant and of a law): the suite re-runs these rows; the whole table is the script's
SAMPLE = ("cranger.fmu", "bsiqv.fmu", "reference.fmu", "cranger_me.fmu", "fmi3/cranger.fmu",
          "native/cranger.fmu", "native/bsiqv.fmu")


def _targets(fmus: Path) -> list[Path]:
    """The sample of the FMUs we build, in the table's order (other files in fmus/ are not ours to test)."""
    from orchestrator.build.fmi3 import FMI3_TARGETS
    from orchestrator.build.targets import TARGETS, TWIN_TARGETS

    ours = {fmus / f"{name}.fmu" for name in (*TARGETS, *FMI3_TARGETS, *TWIN_TARGETS)}
    assert {fmus / s for s in SAMPLE} <= ours
    return [p for p in table.fmu_files(fmus) if p in ours and str(p.relative_to(fmus)) in SAMPLE]


def test_every_kind_of_fmu_runs_in_every_host_like_our_master_and_as_the_readme_table_says(fmus, tmp_path):
    rows = table.run_table(_targets(fmus), scratch=tmp_path)
    assert len(rows) == len(SAMPLE)
    for r in rows:
        for host, c in r.cells.items():
            if host == "libcosim" and r.interface.startswith("FMI 3.0"):
                assert c.status == "fails" and c.signal == "SIGSEGV"      # libcosim 0.0.6 has no FMI 3.0
            else:
                assert c.status == "ok", (r.fmu, host, c)                # rc 0, every step, Δ ≤ tolerance, TMPDIR empty
    readme = table.readme_table((REPO / "README.md").read_text(encoding="utf-8")).splitlines()
    live = table.render(rows).splitlines()
    # the script's full run (the README) has these rows as this run makes them
    assert [ln for ln in live[2:]] == [ln for ln in readme if any(ln.startswith(f"| `{s}` |") for s in SAMPLE)]


def test_the_readme_hosts_table_is_the_rendering_of_the_last_results_file():
    readme = table.readme_table((REPO / "README.md").read_text(encoding="utf-8"))
    assert readme == table.render(table.load(table.RESULTS))


def test_ecos_simulate_runs_the_paper_loop_of_pythonfmu_fmus_with_no_python_in_it(fmus, tmp_path):
    from orchestrator.systems.ecos import run_ecos_cli

    sys_ = probe("hosts_probe", "paper_system", {"folder": str(tmp_path / "sys"), "t_final": 20.0})
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    cli = run_ecos_cli(sys_["ssd"], 20.0, 0.05, tmp_path / "ecos", env={**env, "TMPDIR": str(tmp_path / "tmp")})
    master = sys_["master"]
    n = len(cli["time"])
    assert n >= 400
    for col in ("plant.x", "plant.y", "plant.psi", "controller.tau_u", "controller.tau_r", "reference.x_d"):
        want = np.array(master[col][:n])
        np.testing.assert_allclose(cli[col], want, rtol=1e-5, atol=2e-6 * max(1.0, np.abs(want).max()), err_msg=col)
    assert cli["plant.x"][-1] > 3.0                                               # it tracked the path


def test_the_exit_count_script_counts(fmus, tmp_path):
    summary = tmp_path / "exits.json"
    res = subprocess.run([sys.executable, "-m", "interop.hosts.exits", "--after", "2", "--before", "0",
                          "--hosts", "chost", "--fmus", str(fmus), "--summary", str(summary)],
                         capture_output=True, text=True, cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)),
                         timeout=300)
    assert res.returncode == 0, res.stderr
    data = json.loads(summary.read_text())["series"]
    assert data["chost/after"]["processes"] == 2 and data["chost/after"]["failed"] == 0
    assert data["chost/after"]["loaded"]["processes"] == 1                       # the second half ran loaded
