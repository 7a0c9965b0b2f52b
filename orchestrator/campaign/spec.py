"""A campaign: a base scenario, factors and a design; read from TOML (``tomllib``) or built in Python.

Campaign file::

    [campaign]
    name = "heading"              # optional (default: the file stem)
    description = "..."           # optional, copied into campaign.json
    design = "grid"               # grid (default without distributions) | random | lhs | sobol
    samples = 200                 # random designs: number of random points
    seed = 1                      # random designs [0]
    engine = "fmu"                # fmu (default: the FMUs through our master) | inprocess
    nominal_model = "follows"     # or "keeps" (see orchestrator.campaign.factors)
    keep_timeseries = false       # a run folder (timeseries.csv, metrics.json, manifest.json) per case
    native = false                # the native C twins of our FMUs (fmus/native/; orchestrator.cosim.native)

    [base]                        # any field of an iqv-cosim scenario file
    plant = "cranger.fmu"
    controller = "bsiqv.fmu"
    trajectory = "linear"
    t_final = 80.0
    sets = ["controller.anti_windup=1"]

    [factors]                     # name = values (see orchestrator.campaign.factors)
    "x0.psi" = {start = "-pi", stop = "pi", num = 16, endpoint = false}
    "plant.m13" = "0:36:7"
    "error.m11" = {uniform = [-0.2, 0.2]}
    com_shift = {scale = ["plant.m13", "plant.m23"], values = "0:3:7"}
    pair = [{plant = "cranger.fmu", controller = "bsiqv.fmu"}, {plant = "ropos_c1.fmu", controller = "gismc.fmu"}]
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..model.overrides import parse_overrides
from ..model.scenario import Scenario
from ..user_files import read_user_text
from .design import DESIGNS
from .factors import DEFAULT_MAX_CASES, NOMINAL_MODELS, CampaignError, Factor, make_factor

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ENGINES = ("fmu", "inprocess")
CAMPAIGN_KEYS = ("name", "description", "design", "samples", "seed", "engine", "nominal_model", "keep_timeseries",
                 "native")
#: the type each [campaign] key takes: (Python types, how a message names it)
CAMPAIGN_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "name": ((str,), "a string"), "description": ((str,), "a string"), "design": ((str,), "a string"),
    "samples": ((int,), "an integer"), "seed": ((int,), "an integer"), "engine": ((str,), "a string"),
    "nominal_model": ((str,), "a string"), "keep_timeseries": ((bool,), "true or false"),
    "native": ((bool,), "true or false")}


@dataclasses.dataclass
class Campaign:
    """What a campaign runs; :func:`orchestrator.campaign.expand.expand` turns it into cases.

    Attributes
    ----------
    base : Scenario
        The scenario every case starts from.
    factors : list of Factor
        What varies: levels (a full grid) or distributions (random designs).
    name, description : str
        Names the campaign in its manifest and tables.
    design : {"grid", "random", "lhs", "sobol"} or None
        How the factors are combined (None: grid, or random when a factor has a distribution).
    samples : int or None
        Points of a random design.
    seed : int
        The random designs' seed.
    engine : {"fmu", "inprocess"}
        The FMUs through our master, or the in-process twin (:mod:`orchestrator.cosim.inprocess`).
    nominal_model : {"follows", "keeps"}
        Whether the controller's nominal model follows the plant's changed parameters.
    keep_timeseries : bool
        A run folder (``timeseries.csv``, ``metrics.json``, ``manifest.json``) per case.
    native : bool
        Every case on the native twins of our FMUs (``fmus/native/``, :mod:`orchestrator.cosim.native`).
    source : str or None
        The campaign file's text, for the manifest.
    """

    base: Scenario = dataclasses.field(default_factory=Scenario)
    factors: list[Factor] = dataclasses.field(default_factory=list)
    name: str = "campaign"
    description: str = ""
    design: str | None = None
    samples: int | None = None
    seed: int = 0
    engine: str = "fmu"
    nominal_model: str = "follows"
    keep_timeseries: bool = False
    native: bool = False              #: every case on the native twins of our FMUs (:mod:`orchestrator.cosim.native`)
    source: str | None = None         #: the campaign file's text, for the manifest

    def check(self) -> None:
        """One line naming the first bad setting (the factors check themselves when made)."""
        for key, (types, what) in CAMPAIGN_TYPES.items():
            value = getattr(self, key)
            if value is None and key in ("design", "samples"):
                continue
            if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
                raise CampaignError(f"[campaign] {key} must be {what}, not {value!r}")
        if self.engine not in ENGINES:
            raise CampaignError(f"engine {self.engine!r}: use {' or '.join(ENGINES)}")
        if self.nominal_model not in NOMINAL_MODELS:
            raise CampaignError(f"nominal_model {self.nominal_model!r}: use {' or '.join(NOMINAL_MODELS)}")
        if self.design is not None and self.design not in DESIGNS:
            raise CampaignError(f"design {self.design!r}: use one of {', '.join(DESIGNS)}")
        self.base.check("campaign base scenario")
        if self.native and self.engine != "fmu":
            raise CampaignError(f"native = true chooses the native FMUs; the {self.engine} engine runs no FMUs")
        if self.engine == "inprocess":
            from .checks import check_inprocess

            check_inprocess(self.base, self.keep_timeseries)


def _base(table: Any, where: str) -> Scenario:
    if not isinstance(table, dict):
        raise CampaignError(f"{where}: [base] must be a table of scenario fields")
    try:
        return Scenario.from_data(table, f"{where}: [base]")
    except CampaignError:
        raise
    except ScenarioError as exc:
        raise CampaignError(str(exc)) from None


def load_campaign(path: str | Path, max_cases: int = DEFAULT_MAX_CASES) -> Campaign:
    """Read a campaign file (TOML); one line naming the problem if it is not a valid campaign.

    Parameters
    ----------
    path : str or Path
        The campaign file (``campaigns/*.toml``).
    max_cases : int, optional
        No factor may have more levels (the whole campaign is checked by
        :func:`orchestrator.campaign.checks.check_case_count`).

    Returns
    -------
    Campaign
        The campaign, checked.

    Raises
    ------
    CampaignError
        One line naming the file and the problem.
    """
    path = Path(path)
    try:  # bounded, a regular UTF-8 file (a FIFO or /dev/zero is not read: orchestrator.user_files)
        text = read_user_text(path, "campaign file")
    except ScenarioError as exc:
        raise CampaignError(str(exc)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"campaign file {path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise CampaignError(f"campaign file {path}: nested too deeply to be a campaign") from None
    unknown = sorted(set(data) - {"campaign", "base", "factors"})
    if unknown:
        raise CampaignError(f"campaign file {path}: unknown table(s) {', '.join(unknown)} "
                            "(use [campaign], [base], [factors])")
    head = data.get("campaign", {})
    if not isinstance(head, dict):
        raise CampaignError(f"campaign file {path}: [campaign] must be a table of settings")
    bad = sorted(set(head) - set(CAMPAIGN_KEYS))
    if bad:
        raise CampaignError(f"campaign file {path}: [campaign]: unknown key(s) {', '.join(bad)} "
                            f"(known: {', '.join(CAMPAIGN_KEYS)})")
    factors_table = data.get("factors", {})
    if not isinstance(factors_table, dict):
        raise CampaignError(f"campaign file {path}: [factors] must be a table of name = values")
    for key, value in head.items():
        types, what = CAMPAIGN_TYPES[key]
        if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
            raise CampaignError(f"campaign file {path}: [campaign] {key} must be {what}, not {value!r}")
    camp = Campaign(base=_base(data.get("base", {}), f"campaign file {path}"),
                    factors=[make_factor(n, v, max_cases) for n, v in factors_table.items()],
                    name=head.get("name", path.stem), description=head.get("description", ""),
                    design=head.get("design"), samples=head.get("samples"), seed=head.get("seed", 0),
                    engine=head.get("engine", "fmu"), nominal_model=head.get("nominal_model", "follows"),
                    keep_timeseries=head.get("keep_timeseries", False), native=head.get("native", False),
                    source=text)
    camp.check()
    if "seed" in head and (camp.design or ("random" if any(f.random for f in camp.factors) else "grid")) == "grid":
        raise CampaignError(f"campaign file {path}: [campaign] seed is for random designs (random, lhs, sobol); "
                            "a grid has no random draws")
    return camp


def with_overrides(camp: Campaign, fields: dict[str, Any], sets: Sequence[str], factors: Sequence[Factor]) -> Campaign:
    """The campaign with command-line scenario fields, ``--set`` entries and ``--vary`` factors added."""
    base = dataclasses.replace(camp.base, **{k: v for k, v in fields.items() if v is not None})
    base.overrides = {**base.overrides, **parse_overrides(sets)}  # the command line's --set win
    known = {f.name for f in camp.factors}
    twice = [f.name for f in factors if f.name in known]
    if twice:
        raise CampaignError(f"--vary {twice[0]}: the campaign file already varies {twice[0]}")
    out = dataclasses.replace(camp, base=base, factors=[*camp.factors, *factors])
    out.check()
    return out
