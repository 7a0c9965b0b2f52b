"""Every law has the paper's gains for every vehicle data file and path (read through the vehicle's presets)."""

from __future__ import annotations

import json

import pytest
from helpers import REPO

from controller_fmu.laws import gain_preset, law_class, law_names
from plant_fmu.vehicles import load_vehicle, vehicle_names

GAINS = json.loads((REPO / "controller_fmu" / "data" / "gains.json").read_text())["laws"]


@pytest.mark.parametrize("law", law_names())
@pytest.mark.parametrize("vehicle", vehicle_names())
@pytest.mark.parametrize("trajectory", ["linear", "complex"])
def test_every_law_has_gains_for_every_vehicle_and_path(law, vehicle, trajectory):
    gains = gain_preset(law, vehicle, trajectory)
    assert set(law_class(law).GAINS) <= set(gains) <= set(law_class(law).GAINS) | {"W"}   # W: the model bound
    parent = vehicle.removesuffix("_sym")
    assert gains == gain_preset(law, parent, trajectory)             # a twin uses its parent's gains
    first = next(k for k in (f"{p}/{trajectory}" for p in load_vehicle(vehicle).gain_preset) if k in GAINS[law])
    assert gains == {k: float(v) for k, v in GAINS[law][first].items()}  # the most specific preset wins


def test_adsmc_uses_the_per_case_gains_of_ropos():
    assert gain_preset("adsmc", "ropos_c1", "complex") == {k: float(v) for k, v in
                                                             GAINS["adsmc"]["ropos_c1/complex"].items()}
    assert gain_preset("bsiqv", "ropos_c2", "complex") == {k: float(v) for k, v in
                                                             GAINS["bsiqv"]["ropos/complex"].items()}
