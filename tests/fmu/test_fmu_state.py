"""FMU state (get/set/serialize) restores everything, hidden state included, for every FMU we build.

The plant and BS-IQV are covered in test_plant_fmu.py and test_cosim.py; here the two baselines
(whose integrators, latched initial errors and adaptive estimates are hidden state) and the two
sources (whose clock is hidden).  Each run goes past the saved point before the state is restored,
so a piece of state left out of the FMU state makes the replay differ.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import probe


def _samples(n: int = 60) -> list[list[float]]:
    rng = np.random.default_rng(7)
    base = np.array([[0.7 + 0.01 * k, 0.7, 0.8, 0.1, 0.0, 0.05, 0.01 * k, 0.01 * k, 0.2, 0.2, 0.0, 0.0]
                     for k in range(n)])
    return (base + rng.normal(scale=0.01, size=base.shape)).tolist()


@pytest.mark.parametrize("law, moved", [("gismc", "S1"), ("adsmc", "S1")])
def test_baseline_controllers_replay_exactly_after_a_restore(fmus, law, moved):
    res = probe("loop_probe", "controller_state", {"fmu": str(fmus / f"{law}.fmu"), "samples": _samples(),
                                                   "split": 25})
    assert res["a"] == res["b"] == res["c"]                 # bit-identical replays (set, and deserialized)
    assert res["after_reset"] == res["initial"]             # fmi2Reset goes back to the start
    i = res["outputs"].index(moved)
    assert res["a"][-1][i] != res["first_part"][0][i]       # the state really moved before it was saved
    assert '"xc"' in res["blob"]                            # the law's hidden state is in the serialized state


@pytest.mark.parametrize("fmu, params", [("reference", {"trajectory": 1}), ("disturbance", {})])
def test_sources_restore_their_clock(fmus, fmu, params):
    res = probe("loop_probe", "source_state", {"fmu": str(fmus / f"{fmu}.fmu"), "params": params, "n": 80,
                                               "split": 30})
    assert res["restored"] == res["at_split"]               # outputs of the saved instant, not of the last
    assert res["a"] == res["b"] == res["c"]
    assert res["a"][-1] != res["at_split"]                  # time-varying outputs: the clock mattered
    assert '"time"' in res["blob"]
