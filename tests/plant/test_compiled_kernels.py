"""The compiled path (plant_fmu/compiled.py): optional, bit-identical, cached across processes, off by a switch.

Each side runs in its own interpreter (the switch IQV_NUMBA is read at import).  The compiled
side needs numba; without it those tests are skipped, saying so (CI installs it with the [test] extra).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import PROBES, REPO

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed (pip install -e '.[fast]')")


def run_probe(experiment: str, numba: bool, timeout: float = 900, **kwargs) -> dict:
    """tests/probes/compiled_probe.py in a fresh interpreter, with numba on or off (IQV_NUMBA)."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", IQV_NUMBA="1" if numba else "0")
    env.update(kwargs.pop("env", {}))
    res = subprocess.run([sys.executable, str(PROBES / "compiled_probe.py")], input=json.dumps([experiment, kwargs]),
                         capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)
    for line in res.stdout.splitlines():
        if line.startswith("@@RESULT@@") and res.returncode == 0:
            return json.loads(line[len("@@RESULT@@"):])
    raise AssertionError(f"compiled_probe {experiment} failed (rc {res.returncode}):\n{res.stderr[-3000:]}")


def assert_identical(a: dict, b: dict) -> None:
    """Every column equal bit for bit (values and the sign of zeros)."""
    assert set(a) == set(b), set(a) ^ set(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.shape == y.shape, k
        assert np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), (k, np.abs(x - y).max())


@needs_numba
def test_compiled_and_pure_python_paths_are_bit_identical_over_the_paper_cases(tmp_path):
    """The paper's 18 cases (3 laws x C-Ranger, ROPOS C1, C2 x linear, complex), the Jacobi ordering and
    the options of each law, run in-process once compiled and once as Python: every column of every run
    equal bit for bit (no tolerance: numba without fastmath does the same IEEE operations and calls the
    same C math library)."""
    fast = run_probe("paper_cases", numba=True, out=str(tmp_path / "fast.npz"))
    slow = run_probe("paper_cases", numba=False, out=str(tmp_path / "slow.npz"))
    assert fast["enabled"] is True and slow["enabled"] is False and slow["reason"] == "IQV_NUMBA is not 1"
    assert fast["runs"] == slow["runs"] == 18 + 3 + 10
    with np.load(tmp_path / "fast.npz") as a, np.load(tmp_path / "slow.npz") as b:
        assert_identical(dict(a), dict(b))
        assert len(a.files) >= 31 * 37          # 37 columns with BS-IQV's 8 monitors, 38 with 9


def test_the_switch_gives_plain_python_functions():
    out = subprocess.run([sys.executable, "-c",
                          "from plant_fmu import compiled, kernels; from controller_fmu import bsiqv;"
                          "print(compiled.ENABLED, compiled.REASON, type(kernels.vessel_step).__name__,"
                          " type(bsiqv.step_kernel).__name__, 'numba' in __import__('sys').modules)"],
                         capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(REPO), IQV_NUMBA="0"),
                         cwd=REPO, timeout=120)
    assert out.stdout.split() == ["False", "IQV_NUMBA", "is", "not", "1", "function", "function", "False"], out.stderr


@needs_numba
def test_fmus_compile_once_and_a_second_process_loads_the_machine_code_from_the_cache(fmus, tmp_path):
    """Each FMU instance unzips its own copy of the packages into a new folder; the cache is keyed on what
    is compiled (module name iqvlib_<hash>..., code), so the second process loads every kernel from disk."""
    env = {"IQV_NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    args = dict(plant=str(fmus / "cranger.fmu"), controller=str(fmus / "bsiqv.fmu"), steps=20, env=env)
    first = run_probe("fmu_start", numba=True, **dict(args, env=dict(env)))
    second = run_probe("fmu_start", numba=True, **dict(args, env=dict(env)))
    # both FMUs ran compiled, with the cache folder we gave
    assert len(first["compiled"]) == 2                      # the plant's and the controller's vendored copies
    assert all(enabled and folder == env["IQV_NUMBA_CACHE_DIR"] for _, enabled, _, folder in first["compiled"])
    used = sorted(n for n, (hits, misses) in first["stats"].items() if hits + misses)
    assert {n.split(".", 1)[1] for n in used} == {"plant_fmu.kernels.vessel_step", "plant_fmu.kernels.vessel_observe",
                                                  "controller_fmu.bsiqv.step_kernel"}, used
    for n in used:
        assert first["stats"][n] == [0, 1], n               # compiled (and saved) in the first process ...
        assert second["stats"][n] == [1, 0], n              # ... loaded in the second
    assert first["values"] == second["values"]
    assert any(Path(env["IQV_NUMBA_CACHE_DIR"]).rglob("*.nbc"))


@needs_numba
def test_the_fmus_give_the_same_run_with_and_without_numba_in_the_host(fmus):
    """A host without numba runs the FMUs' pure-Python code: the closed loop through the master is the same
    bit for bit (here 10 s of the default case, and of ADSMC)."""
    for ctrl in ("bsiqv.fmu", "adsmc.fmu"):
        assert_identical(run_probe("scenario", numba=True, t_final=10.0, controller=ctrl),
                         run_probe("scenario", numba=False, t_final=10.0, controller=ctrl))


def test_a_host_whose_numba_cannot_be_imported_runs_the_pure_python_path(tmp_path):
    # a broken or missing numba (here a package of that name that fails to import) is not an error
    (tmp_path / "numba").mkdir()
    (tmp_path / "numba" / "__init__.py").write_text("raise ImportError('no numba in this host')\n")
    code = ("from plant_fmu import compiled, kernels; print(compiled.ENABLED, type(kernels.vessel_step).__name__);"
            "print(compiled.REASON)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO,
                         env=dict(os.environ, IQV_NUMBA="1", PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)])))
    assert res.returncode == 0, res.stderr
    first, reason = res.stdout.splitlines()
    assert first == "False function"
    assert reason == "numba is not importable (ImportError: no numba in this host)"


def test_an_unwritable_cache_folder_only_costs_the_cache(tmp_path):
    """No writable cache folder: functions are compiled in memory (or run as Python) and give the same result."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = ("from plant_fmu.model import VesselDynamics; from plant_fmu.vehicles import load_vehicle;"
            "d = VesselDynamics(load_vehicle('cranger')); print(repr(d.step((0.7, 0.7, 0.8, 0.1, 0, 0), 60.0, 1.0,"
            " 3.0, 0.05, 10)))")
    outs = []
    for extra in ({"IQV_NUMBA_CACHE_DIR": str(blocker / "sub"), "IQV_NUMBA": "1"}, {"IQV_NUMBA": "0"}):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=REPO,
                             env=dict(os.environ, PYTHONPATH=str(REPO), **extra))
        assert res.returncode == 0, res.stderr
        outs.append(res.stdout)
    assert outs[0] == outs[1]
    assert all(math.isfinite(v) for v in eval(outs[0]))  # noqa: S307  (our own repr of six floats)
