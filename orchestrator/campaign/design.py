"""Designs: from factors to design points (one dict of factor values per case).

* Grid factors (levels) are crossed in full (the first factor varies slowest).
* Random factors (distributions) get ``samples`` points, drawn by one of

  ``random``  independent draws per factor and case: case i uses ``numpy.random.default_rng`` seeded
              with ``SeedSequence(seed, spawn_key=(i,))``, so one case can be redrawn alone from its
              recorded seed;
  ``lhs``     a Latin hypercube (``scipy.stats.qmc.LatinHypercube(seed=seed)``);
  ``sobol``   a scrambled Sobol sequence (``scipy.stats.qmc.Sobol(seed=seed)``; ``samples`` should be a
              power of two for its balance properties);

  mapped from (0, 1) by each factor's inverse CDF for ``lhs`` and ``sobol``.  The same random points
  are used at every grid point (common random numbers: differences across grid levels are not noise).
"""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from .factors import CampaignError, CampaignWarning, Distribution, Factor

DESIGNS = ("grid", "random", "lhs", "sobol")


@dataclasses.dataclass(frozen=True)
class DesignPoint:
    """The factor values of one case, and where its random part came from."""

    values: dict[str, Any]
    draw: int | None = None     #: index of the random sample (None without random factors)
    seed: int | None = None     #: the seed that reproduces this case's draw (random: per case; lhs/sobol: design)


def _distributions(factors: Sequence[Factor]) -> list[Distribution]:
    """The distributions of random factors (each has one: that is what makes it random)."""
    out = []
    for f in factors:
        assert f.distribution is not None, f.name
        out.append(f.distribution)
    return out


def _levels(factors: Sequence[Factor]) -> list[tuple[Any, ...]]:
    """The levels of grid factors (each has them: a factor without a distribution has levels)."""
    out = []
    for f in factors:
        assert f.levels is not None, f.name
        out.append(f.levels)
    return out


def random_points(factors: Sequence[Factor], design: str, samples: int, seed: int) -> list[DesignPoint]:
    """``samples`` points of the random factors."""
    if not factors:
        return [DesignPoint({})]
    dists = _distributions(factors)
    if design == "random":
        out = []
        for i in range(samples):
            case_seed = int(np.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1, np.uint64)[0] >> 1)
            rng = np.random.default_rng(case_seed)
            out.append(DesignPoint({f.name: d.draw(rng) for f, d in zip(factors, dists)}, i, case_seed))
        return out
    from scipy.stats import qmc

    d = len(factors)
    engine = qmc.LatinHypercube(d=d, seed=seed) if design == "lhs" else qmc.Sobol(d=d, scramble=True, seed=seed)
    with warnings.catch_warnings():  # scipy's own warning (with a source line) is replaced by ours below
        warnings.simplefilter("ignore", UserWarning)
        unit = engine.random(samples)
    if design == "sobol" and samples & (samples - 1):
        lo = 1 << (samples.bit_length() - 1)
        warnings.warn(CampaignWarning(f"design sobol with samples = {samples}: Sobol' points keep their balance "
                                      f"properties only for a power of 2 (e.g. {lo} or {2 * lo}); running "
                                      f"{samples} anyway"), stacklevel=2)
    cols = [d.from_unit(unit[:, j]) for j, d in enumerate(dists)]
    return [DesignPoint({f.name: float(cols[j][i]) for j, f in enumerate(factors)}, i, seed) for i in range(samples)]


def design_points(factors: Sequence[Factor], design: str | None = None, samples: int | None = None,
                  seed: int = 0) -> list[DesignPoint]:
    """Every case's factor values: the full grid of the level factors x the random points."""
    grid = [f for f in factors if not f.random]
    rand = [f for f in factors if f.random]
    chosen = design is not None
    design = design or ("random" if rand else "grid")
    if design not in DESIGNS:
        raise CampaignError(f"design {design!r}: use one of {', '.join(DESIGNS)}")
    if rand and design == "grid":
        raise CampaignError(f"factor(s) {', '.join(f.name for f in rand)} have a distribution: choose design "
                            "random, lhs or sobol (and samples = N)")
    if design != "grid" and not rand:
        raise CampaignError(f"design {design!r} needs at least one factor with a distribution "
                            "(uniform(a, b) or normal(mu, sigma))")
    if design != "grid":
        if samples is None and not chosen:
            raise CampaignError(f"a distribution ({', '.join(f.name for f in rand)}) needs --design random|lhs|sobol "
                                "and --samples N (in a campaign file: [campaign] design = \"random\" and "
                                "samples = N)")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise CampaignError(f"design {design!r} needs samples = a positive integer (--samples N), "
                                f"not {samples!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise CampaignError(f"seed must be a non-negative integer, not {seed!r}")
    elif samples is not None:
        raise CampaignError("samples is for random designs (random, lhs, sobol); a grid takes every level")
    names = [f.name for f in factors]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise CampaignError(f"factor(s) {', '.join(dup)} given twice")
    draws = random_points(rand, design, samples or 1, seed)
    points = []
    for combo in itertools.product(*_levels(grid)):
        fixed = dict(zip((f.name for f in grid), combo))
        for p in draws:
            points.append(DesignPoint({**fixed, **p.values}, p.draw, p.seed))
    return points
