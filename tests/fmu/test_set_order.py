"""Parameters go to the FMU in the order given, one call per run of one type (was: one call per variable)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# in a child process (the FMU is loaded there, not in pytest): which names each FMI call carried
_PROBE = """
import json, sys
from orchestrator.fmu import open_fmu
f = open_fmu(sys.argv[1])
calls = []
make = f._cached_setter
f._cached_setter = lambda names: (calls.append(list(names)), make(names))[1]
f.instantiate(0.0, 1.0)
f.set({"m11": 201.0, "m22": 202.0, "n_substeps": 7, "X_u": -3.0, "s23": -1, "psi0": 0.25})
got = f.get(["m11", "m22", "X_u", "psi0"])
print(json.dumps({"calls": calls, "got": got, "ints": f.get(["n_substeps", "s23"])}))
f.close()
"""


def test_values_are_set_in_their_order_one_call_per_run_of_a_type(fmus):
    res = subprocess.run([sys.executable, "-c", _PROBE, str(fmus / "native" / "cranger.fmu")], capture_output=True,
                         text=True, timeout=120, env=dict(os.environ, PYTHONPATH=str(REPO)), cwd=REPO)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["calls"] == [["m11", "m22"], ["n_substeps"], ["X_u"], ["s23"], ["psi0"]]
    assert out["got"] == [201.0, 202.0, -3.0, 0.25] and out["ints"] == [7.0, -1.0]
