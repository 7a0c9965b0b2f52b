"""ecos (ecospy), a third FMI 2.0 master: our whole loop from the written system file, the same system
packed as an .ssp archive, and native FMUs in the ``ecos`` program, a host with no Python in it.

Measured here (ecospy 0.7.2, 80 s), ecos against our Jacobi ordering: the paper's default case
4.7e-13 m (x, y), 1.4e-13 rad/s, 5e-11 N (forces up to 120 N), stated 1e-9 relative as for
libcosim; with k = 1.0 and x0 = (1, 0.2, 0.3, 0, 0, 0), a case with much more yaw activity, 3.2e-9
rad/s (r), 2.4e-6 N, 7.4e-8 of tau_r's scale with numpy's M^-1 in the plant and 1.25e-7 with the adjugate
(one M^-1 in every build, issue 19: the same drift, amplified along a trajectory 1e-13 away), stated 3e-7
relative.  ecos accumulates its time (t_1600 = 79.9999999999976 s)
and the reference trajectory sees that; we take it to be the source of the difference (not
isolated further).  The ``ecos`` program writes its CSV with 7 significant digits, so the
comparison there is to 1e-5 relative.  ecos applies an SSD's parameter values only as one named
parameter set (see orchestrator/systems/ecos.py).
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, probe

sys.path.insert(0, str(REPO))

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ecospy") is None or ctypes.util.find_library("tbb") is None,
                                reason="ecospy needs Debian's libtbb12 (apt-get install libtbb12; .ci/run installs it)")


@pytest.mark.parametrize("case", ["paper default", "other parameters"])
def test_ecos_runs_our_loop_from_the_written_system_equal_to_our_jacobi_master(fmus, tmp_path, case):
    kw = {} if case == "paper default" else {"overrides": {"controller.k": 1.0}, "x0": [1.0, 0.2, 0.3, 0.0, 0.0, 0.0]}
    res = probe("ecos_probe", "loop_vs_master", {"folder": str(tmp_path), **kw})
    tol = 1e-9 if case == "paper default" else 3e-7   # see the module docstring: ecos's time drift, amplified
    for col, diff in res["jacobi"].items():
        assert diff <= tol * max(1.0, res["scale"][col]), (col, diff)
    assert (res["first_x"] > 0.99) == (case == "other parameters")   # the file's x0 was applied
    assert res["named_vs_per_component"] == 0.0 and res["ssp_vs_folder"] == 0.0
    # per-component sets (other tools' files) go through ecospy; ours carry one set name, which ecos applies
    assert res["how"] == ["set through ecospy before initialisation", "parameter set 'iqv-cosim' of the file",
                          "parameter set 'iqv-cosim' of the file"]
    assert abs(res["time_end"] - 80.0) < 1e-9


def test_the_written_system_packs_as_an_ssp_archive_that_reads_back_the_same(fmus, tmp_path):
    from helpers import run_cli

    from orchestrator.systems.ssp import pack_ssp, read_ssp, unpack_ssp
    from orchestrator.systems.structure import read_system

    res = run_cli("-m", "orchestrator.cli", "cosim", "--write-system", str(tmp_path / "sys"),
                  "--set", "controller.k=1.1")
    assert res.returncode == 0, res.stderr
    for form in ("SystemStructure.ssd", "OspSystemStructure.xml"):
        ssp = pack_ssp(tmp_path / "sys" / form, tmp_path / f"{form}.ssp")
        with zipfile.ZipFile(ssp) as z:
            names = sorted(z.namelist())
        assert names == ["SystemStructure.ssd", "resources/bsiqv.fmu", "resources/cranger.fmu",
                         "resources/disturbance.fmu", "resources/reference.fmu"]
        orig, back = read_system(tmp_path / "sys" / form), read_ssp(ssp, tmp_path / f"{form}.unpacked")
        assert orig.parameters == back.parameters and orig.h == back.h
        assert [str(c) for c in orig.connections] == [str(c) for c in back.connections]
        for comp, path in back.components.items():
            assert path.read_bytes() == orig.components[comp].read_bytes()
    from orchestrator.errors import ScenarioError

    with pytest.raises(ScenarioError, match="not an SSP archive"):
        unpack_ssp(tmp_path / "sys" / "SystemStructure.ssd", tmp_path / "x")
    evil = tmp_path / "evil.ssp"
    with zipfile.ZipFile(evil, "w") as z:
        z.writestr("SystemStructure.ssd", "<x/>")
        z.writestr("../outside.fmu", b"")
    with pytest.raises(ScenarioError, match="points outside the archive"):
        unpack_ssp(evil, tmp_path / "y")


@pytest.fixture(scope="module")
def native_system(fmus, tmp_path_factory) -> Path:
    """Native plant + thruster, written as SSD with one parameter-set name (ecos applies it whole)."""
    from interop.thruster.build import build_thruster_fmu
    from orchestrator.cosim.master import Connection
    from orchestrator.systems.ecos import unify_parameter_sets
    from orchestrator.systems.structure import SystemSpec, write_ssd

    d = tmp_path_factory.mktemp("native_system")
    thruster = build_thruster_fmu(d / "fmus")
    spec = SystemSpec({"thruster": thruster, "plant": (fmus / "cranger_me.fmu").resolve()},
                      [Connection("thruster", "tau_u", "plant", "tau_u"),
                       Connection("thruster", "tau_r", "plant", "tau_r")],
                      {"thruster": {"tau_u_cmd": 90.0, "tau_r_cmd": 3.0}, "plant": {"f_u": 15.0, "u0": 0.2}},
                      0.05, 0.0, 20.0, "native")
    return unify_parameter_sets(write_ssd(spec, d / "sys"))


def test_ecos_runs_native_fmus_like_our_master(native_system):
    res = probe("ecos_probe", "native_system_vs_master", {"ssd": str(native_system), "t_final": 20.0,
                                                       "fmu_dirs": [str(native_system.parent.parent / "fmus")]})
    assert res["ecos_vs_master"] <= 1e-12
    assert res["master"]["thruster.t_switch_u"][-1] > 0 and res["master"]["plant.x"][-1] > 5.0   # it moved


def test_the_ecos_program_runs_native_fmus_without_python(native_system, tmp_path):
    from orchestrator.systems.ecos import ecos_executable, run_ecos_cli

    exe = ecos_executable(tmp_path / "bin")
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True)
    assert ldd.returncode == 0 and "libpython" not in ldd.stdout           # a host with no Python in it
    assert "LD_PRELOAD" not in os.environ or "python" not in os.environ["LD_PRELOAD"]
    cli = run_ecos_cli(native_system, 20.0, 0.05, tmp_path)
    ref = probe("ecos_probe", "native_system_vs_master", {"ssd": str(native_system), "t_final": 20.0,
                                                       "fmu_dirs": [str(native_system.parent.parent / "fmus")]})
    ref = ref["master"]
    n = len(cli["time"])
    assert n >= 400
    for col in ("plant.x", "plant.y", "plant.psi", "plant.u", "thruster.tau_u", "thruster.thrust_r"):
        want = np.array(ref[col][:n])
        np.testing.assert_allclose(cli[col], want, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(want).max()), err_msg=col)


def test_ecos_refuses_what_it_cannot_run_with_one_line(tmp_path):
    from orchestrator.errors import FmuError
    from orchestrator.systems.ecos import run_ecos, run_ecos_cli

    (tmp_path / "osp").mkdir()
    (tmp_path / "osp" / "OspSystemStructure.xml").write_text("<OspSystemStructure/>")
    with pytest.raises(FmuError, match="ecos reads SSP only"):
        run_ecos(tmp_path / "osp" / "OspSystemStructure.xml", 1, {})
    with pytest.raises(FmuError, match="no SystemStructure.ssd"):
        run_ecos(tmp_path / "osp", 1, {})
    ssd = tmp_path / "two" / "SystemStructure.ssd"
    ssd.parent.mkdir()
    ssd.write_text('<ssd:SystemStructureDescription '
                   'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                   'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="s" version="1.0">'
                   '<ssd:System name="s"><ssv:ParameterSet name="a"/><ssv:ParameterSet name="b"/></ssd:System>'
                   '</ssd:SystemStructureDescription>')
    with pytest.raises(FmuError, match="applies one named parameter set, the file has 2"):
        run_ecos_cli(ssd, 1.0, 0.05, tmp_path / "w")
