"""Time the expansion of a campaign (orchestrator.campaign.expand.expand) at N cases: the figures of issue 22,
item 6, before and after.  Not a test (pytest does not collect it); run it as

    nice -n 10 .venv/bin/python tests/redteam/bench_expansion.py 1e3:nox0 1e4:nox0 1e5:nox0 1e5:x0 1e5:x0dup

``nox0``: no x0 in the base (each case gets the paper's start of its law, the path that walked the source
tree per case before issue 22); ``x0``: an explicit x0; ``dup``: the last two levels of the outer factor are
equal, so the first repeated case is near the end (the duplicate check's worst case).  The grid is plant.m13 (N / 100
levels, outer) x plant.m23 (100 levels).  One JSON line per run.
"""

from __future__ import annotations

import json
import sys
import time

from orchestrator.campaign import Campaign, make_factor
from orchestrator.campaign.expand import expand
from orchestrator.campaign.factors import CampaignError
from orchestrator.model.scenario import Scenario


def campaign(n: int, x0: bool, dup: bool) -> Campaign:
    inner = 100
    outer = [float(i) for i in range(n // inner)]
    if dup:
        outer[-1] = outer[-2]
    base = Scenario(t_final=1.0, x0=(0.7, 0.7, 0.0, 0.0, 0.0, 0.0) if x0 else None)
    factors = [make_factor("plant.m13", outer), make_factor("plant.m23", [float(i) for i in range(inner)])]
    return Campaign(base=base, engine="inprocess", factors=factors)


def main(specs: list[str]) -> None:
    for spec in specs:
        size, mode = spec.split(":")
        n = int(float(size))
        camp = campaign(n, mode.startswith("x0"), mode.endswith("dup"))
        t0 = time.perf_counter()
        try:
            result: object = len(expand(camp, 10**6))
        except CampaignError as exc:
            result = str(exc)[:80]
        dt = time.perf_counter() - t0
        print(json.dumps({"n": n, "mode": mode, "seconds": round(dt, 2), "per_case_ms": round(1e3 * dt / n, 3),
                          "result": result}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
