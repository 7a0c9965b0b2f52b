"""Choosing the native twins for a run and a campaign (orchestrator/cosim/native.py: native_scenario).

``iqv-cosim --native`` and a campaign with ``native = true`` run the twins of fmus/native/ in place of our
PythonFMU FMUs (third-party FMUs stay), and give the PythonFMU runs' numbers bit for bit: the same
timeseries.csv bytes, the same metrics, the paper comparison kept (the twins count as our FMUs).
"""

from __future__ import annotations

import json
import math

import pytest
from helpers import run_cli

from orchestrator.campaign import Campaign, CampaignError, make_factor, run_campaign
from orchestrator.campaign.expand import expand
from orchestrator.cosim.native import native_fmu, native_scenario
from orchestrator.model.scenario import Scenario

METRICS = ("MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "MIAC_tau", "mean_K", "settling_time",
           "final_position_error")


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))   # e.g. no settling time in a short run


def test_native_scenario_replaces_our_pythonfmu_fmus_only(fmus, tmp_path):
    sc = native_scenario(Scenario(plant=str(fmus / "ropos_c1.fmu"), controller="gismc.fmu",
                                  reference=str(fmus / "native" / "reference.fmu"), disturbance="cranger_me.fmu"))
    assert (sc.plant, sc.controller, sc.reference, sc.disturbance) == (
        "native/ropos_c1.fmu", "native/gismc.fmu", str(fmus / "native" / "reference.fmu"), "cranger_me.fmu")
    third_party = tmp_path / "bsiqv.fmu"   # our file name, not our folder: someone else's FMU
    assert native_fmu(str(third_party)) == str(third_party)
    with pytest.raises(Exception, match=r"FMI 3\.0 plants have no native twin; .*cranger\.fmu"):
        native_fmu("fmi3/cranger.fmu")


def test_iqv_cosim_native_gives_the_pythonfmu_run_bit_for_bit(fmus, tmp_path):
    runs = {}
    for name, extra in (("python", ()), ("native", ("--native",))):
        out = tmp_path / name
        res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", "ropos_c2.fmu", "--controller", "adsmc.fmu",
                      *extra, "--out", str(out), "--no-plots")
        assert res.returncode == 0, res.stderr
        runs[name] = (res.stdout, out)
    assert runs["native"][0].splitlines()[0].startswith("native/ropos_c2.fmu + native/adsmc.fmu, linear path")
    (_, py), (_, nat) = runs["python"], runs["native"]
    assert (py / "timeseries.csv").read_bytes() == (nat / "timeseries.csv").read_bytes()
    m_py, m_nat = (json.loads((d / "metrics.json").read_text()) for d in (py, nat))
    assert m_nat["paper"] == m_py["paper"] and m_nat["paper"]          # still the paper's case
    assert all(m_nat[k] == m_py[k] for k in METRICS)
    manifest = json.loads((nat / "manifest.json").read_text())
    assert "fmus/native/adsmc.fmu" in json.dumps(manifest) and "fmus/native/ropos_c2.fmu" in json.dumps(manifest)


@pytest.mark.parametrize("args, says", [
    (["--native", "--plant", "fmi3/cranger.fmu"], "the FMI 3.0 plants have no native twin"),
    (["--native", "--system", "x.ssp"], "--native"),
])
def test_native_refusals_are_one_line(tmp_path, args, says):
    res = run_cli("-m", "orchestrator.cli", "cosim", *args, "--out", str(tmp_path / "o"))
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode in (1, 2) and len(lines) == 1 and says in lines[0], res.stderr


def test_a_native_campaign_gives_the_pythonfmu_campaigns_numbers(client, tmp_path):
    """The same 4 cases with native = true and without: every metric the same double; the native cases name
    the twins (and so have their own keys)."""
    factors = [make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]), make_factor("x0.psi", "0,1.5")]
    tables = {}
    for native in (False, True):
        camp = Campaign(base=Scenario(plant="cranger.fmu", t_final=5.0), factors=factors, native=native)
        tables[native] = {int(r["index"]): r for r in run_campaign(camp, tmp_path / str(native), client=client,
                                                                  progress=False).to_dict("records")}
    assert len(tables[True]) == 4 and all(r["status"] == "ok" for t in tables.values() for r in t.values())
    for i, r in tables[True].items():
        assert all(_same(r[k], tables[False][i][k]) for k in METRICS), (i, {k: (r[k], tables[False][i][k])
                                                                            for k in METRICS})
        assert r["key"] != tables[False][i]["key"]
    cases = expand(Campaign(base=Scenario(plant="cranger.fmu", t_final=5.0), factors=factors, native=True))
    assert {c.scenario["plant"] for c in cases} == {"native/cranger.fmu"}
    assert {c.scenario["controller"] for c in cases} == {"native/bsiqv.fmu", "native/gismc.fmu"}
    assert {c.key for c in cases} == {r["key"] for r in tables[True].values()}
    with pytest.raises(CampaignError, match="native = true chooses the native FMUs; the inprocess engine"):
        Campaign(factors=factors, native=True, engine="inprocess").check()
