"""Issue 18 item 4: kernel constants by name, one spelling of anti_windup, one import shim.

* kernels read their constants by name (``c[CI.<field>]``, ``CI = field_index(Constants)``); the index is
  the NamedTuple itself holding positions, so a renamed, added or reordered field cannot shift another;
* the dual-import block (relative inside an FMU, absolute when installed) exists once, in
  ``controller_fmu/_plant.py``, and that shim resolves to the copy it belongs to;
* importing a law does not import PythonFMU (only the FMU wrappers need the slave base class).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from typing import NamedTuple

import pytest
from helpers import REPO

from plant_fmu.compiled import field_index


def test_field_index_holds_each_fields_position_by_name():
    class C(NamedTuple):
        a: float
        b: float
        c: bool

    idx = field_index(C)
    assert type(idx) is C and tuple(idx) == (0, 1, 2) and idx.b == 1
    values = (0.5, 2.0, 1.0)
    assert values[idx.c] == 1.0 and values[idx.a] == 0.5


def test_a_reordered_constants_tuple_still_gives_each_kernel_its_numbers():
    """Swap two fields of BS-IQV's Constants in a fresh interpreter: by name, the kernel's command is unchanged
    (by position, as before, mu1/mu2 style swaps changed the numbers silently)."""
    code = r'''
import sys, typing
import controller_fmu.bsiqv as b
from controller_fmu.laws import gain_preset
from plant_fmu.compiled import field_index, kernel_constants
from plant_fmu.vehicles import load_vehicle
p = load_vehicle("cranger")
law = b.Law(p, gain_preset("bsiqv", "cranger", "linear"))
meas, ref = (0.5, 0.7, 0.8, 0.1, 0.02, 0.01), (0.4, 0.4, 0.2, 0.2, 0.0, 0.0)
before = law.kernel(law.kernel_constants, meas, ref, (0.1, -0.2, 3.0, 4.0), 0.05)
fields = list(b.Constants._fields)
i, j = fields.index("inv_mu1"), fields.index("inv_mu2")
fields[i], fields[j] = fields[j], fields[i]
Swapped = typing.NamedTuple("Constants", [(f, float) for f in fields])
b.CI = field_index(Swapped)
b.Constants = Swapped
c = kernel_constants(Swapped(**law.constants._asdict()))
after = b.step_kernel(c, meas, ref, (0.1, -0.2, 3.0, 4.0), 0.05)
print(before == after, before[2] != (0.1, -0.2, 3.0, 4.0))
'''
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(REPO), IQV_NUMBA="0"))
    assert res.stdout.split() == ["True", "True"], res.stderr


def test_one_import_shim():
    """No module of plant_fmu or controller_fmu has its own relative-or-absolute import block; the shim's
    names are the ones the modules import from it."""
    blocks = []
    for pkg in ("plant_fmu", "controller_fmu"):
        for f in sorted((REPO / pkg).glob("*.py")):
            if re.search(r"^try:\s*#.*\n\s+from \.\.", f.read_text(), re.M):
                blocks.append(f.name)
    assert blocks == []
    from controller_fmu import _plant

    imported = set()
    for f in (REPO / "controller_fmu").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module == "_plant":
                imported |= {a.name for a in node.names}
    assert imported and imported <= set(_plant.SOURCES), imported - set(_plant.SOURCES)
    with pytest.raises(ImportError, match="no_such_name"):
        exec("from controller_fmu._plant import no_such_name", {})   # noqa: S102


def test_the_shim_finds_the_copy_it_belongs_to(tmp_path):
    """Under a private root package (as inside an FMU), controller_fmu uses that root's plant_fmu, not the
    installed one; and importing a law imports no PythonFMU."""
    import shutil

    root = tmp_path / "iqvlib_test"
    root.mkdir()
    (root / "__init__.py").write_text("")
    for pkg in ("plant_fmu", "controller_fmu"):
        shutil.copytree(REPO / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__", "native"))
    code = ("import sys; import iqvlib_test.controller_fmu.bsiqv as b; import iqvlib_test.controller_fmu._plant as s;"
            "print(s.PLANT_PACKAGE, b.saturate.__module__, 'pythonfmu' in sys.modules, 'plant_fmu' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(tmp_path), IQV_NUMBA="0"), cwd=tmp_path)
    assert res.stdout.split() == ["iqvlib_test.plant_fmu", "iqvlib_test.plant_fmu.kernels", "False", "False"], \
        res.stderr
