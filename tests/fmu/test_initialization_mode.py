"""Our PythonFMU FMUs in Initialization Mode, driven through FMPy's own FMU2Slave in a subprocess.

Setting only inputs in Initialization Mode recomputes the outputs from the caches the parameters made;
setting a parameter (before or in Initialization Mode) derives everything again.  Either way the outputs,
and the steps after, are those of a full re-initialisation (``plant_fmu.slave_base.IqvSlave._after_set``).
"""

from __future__ import annotations

import math

from helpers import probe

MEAS = {"x": 0.7, "y": 0.7, "psi": 0.35, "u": 0.1, "v": -0.02, "r": 0.01}
REF = {"x_d": 0.0, "y_d": 0.0, "xd_dot": 0.3, "yd_dot": 0.1, "xd_ddot": 0.0, "yd_ddot": 0.0}


def _outputs(fmu, *sequences):
    return probe("init_probe", "outputs", {"fmu": str(fmu), "sequences": list(sequences)})["outputs"]


def test_controller_inputs_in_initialization_give_the_full_reinitialisations_outputs(fmus):
    inputs = ["set", {**MEAS, **REF}]
    only_inputs, forced, new_gain, gain_before = _outputs(
        fmus / "bsiqv.fmu",
        [["enter"], inputs, ["exit"], ["step", 0.05]],
        [["enter"], inputs, ["set", {"W": 0.2}], ["exit"], ["step", 0.05]],  # W's start value: derives all again
        [["enter"], inputs, ["set", {"k": 3.0}], ["exit"], ["step", 0.05]],
        [["set", {"k": 3.0}], ["enter"], inputs, ["exit"], ["step", 0.05]])
    assert only_inputs == forced
    assert new_gain == gain_before  # a gain set in Initialization Mode counts as one set before it
    assert new_gain["tau_u_demand"] != only_inputs["tau_u_demand"]  # (the command itself is at its limit here)
    assert all(math.isfinite(v) for v in only_inputs.values())


def test_plant_initial_state_and_inputs_in_initialization_follow_the_parameters(fmus):
    tau = ["set", {"tau_u": 40.0, "tau_r": -3.0, "f_u": 1.0, "f_v": 0.5, "f_r": 0.1}]
    before, inside, inputs_after, stepped, stepped_forced = _outputs(
        fmus / "cranger.fmu",
        [["set", {"psi0": 0.4, "u0": 0.2}], ["enter"], tau, ["exit"]],
        [["enter"], tau, ["set", {"psi0": 0.4, "u0": 0.2}], ["exit"]],
        [["enter"], ["set", {"psi0": 0.4, "u0": 0.2}], tau, ["exit"]],
        [["set", {"psi0": 0.4, "u0": 0.2}], ["enter"], tau, ["exit"], ["step", 0.05]],
        [["set", {"psi0": 0.4, "u0": 0.2}], ["enter"], tau, ["set", {"n_substeps": 10}], ["exit"], ["step", 0.05]])
    assert before["psi"] == 0.4 and before["u"] == 0.2 and before["zeta1"] != 0.0
    assert before == inside == inputs_after
    assert stepped == stepped_forced and stepped["psi"] != 0.4
