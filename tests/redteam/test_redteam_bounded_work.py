"""Red team, bounded work (issue 22): no input makes the tools work without bound before they say no.

Each test failed on the code of issue 22 (f6d82aa):

* an FMU that declares more variables than the limit (the issue's 850,000: a 4.5 MB zip, a 63.8 MiB
  description, under every size limit; here 150,000) is refused in one line (was: loaded and run, 850,000
  in 49 s and 2.1 GB here, 108 s in the issue, in every campaign worker again);
* expanding a campaign without ``--x0`` costs about what it costs with one (was: a freshness walk of the
  source tree per case, 4.4 ms a case against 0.4 ms here, 15 ms in the issue: 10^6 cases = hours);
* the refusal of repeated levels is not quadratic (was: ``keys.count`` per case: 8,000 cases with the
  repeat at the end, 3 s for the check alone, 20,000 cases 10-16 s; 10^6 cases would take days).
"""

from __future__ import annotations

import subprocess
import time
import types

import pytest
from redteam_util import assert_one_line, cosim_cmd, env

from orchestrator.campaign import Campaign, make_factor
from orchestrator.campaign.factors import CampaignError
from orchestrator.model.scenario import Scenario

#: the issue's FMU declared 850,000 (a 63.8 MiB description); just above the default limit of 100,000 shows
#: the same: no size limit stops it, and the old code loaded it all
DECLARED = 150_000


def test_an_fmu_declaring_more_variables_than_the_limit_is_refused_in_one_line(hostile_dir, hostile, tmp_path):
    from redteam_fmus import many_variables_fmu

    big = many_variables_fmu(hostile_dir, DECLARED)
    cmd = cosim_cmd("--plant", str(big), "--vehicle", "cranger", "--t-final", "1", "--out", str(tmp_path / "o"),
                    "--no-plots", "-q")
    proc = subprocess.Popen(cmd, env=env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"still loading {DECLARED:,} variables after 20 s (was: loaded and run with exit 0)")
    res = subprocess.CompletedProcess(cmd, proc.returncode, "", err)
    assert_one_line(res, 1, "iqv-cosim: error: ", "variables")
    assert time.monotonic() - t0 < 20


def _freshness_walks(monkeypatch, n: int, x0) -> int:
    """How many times expanding an ``n``-case campaign asks the build whether an FMU is fresh (a walk over
    the source files each: the per-case cost the old code had)."""
    import orchestrator.cosim.plan as plan
    from orchestrator.campaign.expand import expand

    calls = []
    real = plan.ensure_fmu

    def counted(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(plan, "ensure_fmu", counted)
    camp = Campaign(base=Scenario(t_final=1.0, x0=x0), engine="inprocess",
                    factors=[make_factor("plant.m13", [float(i) for i in range(n)])])
    assert len(expand(camp, 10**6)) == n
    monkeypatch.setattr(plan, "ensure_fmu", real)
    return len(calls)


def test_expansion_without_x0_costs_what_it_costs_with_one(fmus, monkeypatch):
    # counted, not timed (a loaded machine must not fail it); was: 1.3 s against 0.13 s (10x) for 300 cases:
    # resolve_fmu -> ensure_fmu -> a stat of every source file, per case
    n = 300
    given = _freshness_walks(monkeypatch, n, (0.7, 0.7, 0.0, 0.0, 0.0, 0.0))
    derived = _freshness_walks(monkeypatch, n, None)  # x0: the paper's start of the law, per case
    assert derived <= given + 1, f"{n} cases: {derived} freshness walks without --x0, {given} with it"


class _CountedKey(str):
    """A case key that counts how often it is compared (a dict or set compares only on equal hashes)."""

    compared = 0

    def __eq__(self, other: object) -> bool:
        type(self).compared += 1
        return str.__eq__(self, other)

    __hash__ = str.__hash__


def test_the_refusal_of_repeated_levels_is_not_quadratic(fmus, monkeypatch):
    import orchestrator.campaign.expand as ex

    # Only the duplicate check is looked at: the per-case work (scenario, FMU builds, plans) is stubbed, so that
    # 8,000 cases take milliseconds to make. The repeat is at the end, where a per-case count scans them all.
    # The cost is counted, not timed (a loaded machine must not fail it): key comparisons, which a scan of the
    # earlier keys makes once per earlier case (was: keys.count, 32 million comparisons for 8,000 cases).
    monkeypatch.setattr(ex, "apply_factors", lambda base, factors, values, *a: values)
    monkeypatch.setattr(ex, "check_values", lambda sc, where: None)
    monkeypatch.setattr(ex, "builds_of", lambda sc: {})
    monkeypatch.setattr(ex, "ROLES", ())
    monkeypatch.setattr(ex, "check_cases", lambda *a, **k: None)
    monkeypatch.setattr(ex, "make_case", lambda i, sc, engine, builds, factors, point, keep="none":
                        types.SimpleNamespace(key=_CountedKey(repr(sorted(sc.items()))), index=i, factors=factors))
    n = 8_000
    levels = [float(i) for i in range(n - 1)] + [float(n - 2)]
    camp = Campaign(base=Scenario(t_final=1.0), engine="inprocess", factors=[make_factor("plant.m13", levels)])
    _CountedKey.compared = 0
    with pytest.raises(CampaignError, match="same scenario"):
        ex.expand(camp, 10**6)
    assert _CountedKey.compared <= n, f"{n:,} cases with the repeat at the end: {_CountedKey.compared:,} comparisons"
